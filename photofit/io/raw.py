r"""Camera RAW files (DNG, CR2, NEF, ARW, ...) through rawpy (LibRaw): linear data directly.

A raw file holds the sensor's counts before any tone curve. photofit asks LibRaw for the plain
linear image: demosaiced, the black level subtracted and the white level scaled to 1,

.. math::

    x = \frac{c - b}{w - b},

in the camera's own colour space, with no white balance, no colour matrix, no automatic
brightening and no highlight reconstruction (clipped stays clipped, at 1). What is left to
calibrate is the colour (a chart) and the vignetting (a flat field); the tone curve is linear.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..errors import PhotofitError

__all__ = ["RAW_SUFFIXES", "is_raw", "raw_size", "read_raw"]

#: File suffixes read as camera RAW.
RAW_SUFFIXES = (
    ".dng",
    ".cr2",
    ".cr3",
    ".nef",
    ".nrw",
    ".arw",
    ".raf",
    ".orf",
    ".rw2",
    ".pef",
    ".srw",
    ".3fr",
    ".iiq",
    ".erf",
    ".kdc",
    ".mrw",
    ".x3f",
)


def is_raw(path: str | os.PathLike[str]) -> bool:
    """Whether ``path``'s suffix is a camera RAW format."""
    return os.path.splitext(os.fspath(path))[1].lower() in RAW_SUFFIXES


def _open(path):
    import rawpy  # start-up cost: LibRaw (rawpy) loads only for camera RAW files

    try:
        return rawpy.imread(os.fspath(path))
    except (rawpy.LibRawError, OSError, ValueError) as exc:
        raise PhotofitError(f"{path}: not a camera RAW file LibRaw can read ({exc})") from None


def raw_size(path: str | os.PathLike[str]) -> tuple[int, int]:
    """(width, height) of the developed image, from the file's header."""
    with _open(path) as raw:
        return int(raw.sizes.width), int(raw.sizes.height)


def read_raw(path: str | os.PathLike[str]) -> tuple[np.ndarray, dict[str, Any]]:
    """Read a camera RAW file as linear float32 (H, W, 3) values in [0, 1].

    Returns
    -------
    image : (H, W, 3) float32
        ``(counts - black) / (white - black)``, demosaiced, camera colour space.
    metadata : dict
        ``black_level`` (per CFA channel, counts), ``white_level`` (counts), ``camera_wb``
        (the camera's as-shot multipliers, not applied), ``colour_description``.
    """
    import rawpy  # start-up cost: LibRaw (rawpy) loads only for camera RAW files

    with _open(path) as raw:
        try:
            developed = raw.postprocess(
                gamma=(1.0, 1.0),
                no_auto_bright=True,
                output_bps=16,
                user_wb=[1.0, 1.0, 1.0, 1.0],
                output_color=rawpy.ColorSpace.raw,
                highlight_mode=rawpy.HighlightMode.Clip,
                adjust_maximum_thr=0.0,
                user_flip=0,
            )
        except (rawpy.LibRawError, ValueError) as exc:
            raise PhotofitError(f"{path}: LibRaw could not develop the raw data ({exc})") from None
        metadata = {
            "black_level": [int(b) for b in raw.black_level_per_channel],
            "white_level": int(raw.white_level),
            "camera_wb": [float(v) for v in raw.camera_whitebalance],
            "colour_description": raw.color_desc.decode("ascii", "replace"),
        }
    image = developed.astype(np.float32) / 65535.0
    return np.ascontiguousarray(image), metadata
