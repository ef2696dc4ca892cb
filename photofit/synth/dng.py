r"""Synthetic camera RAW files: linear sensor values as a Bayer-mosaic DNG.

The sensor values :math:`x \in [0, 1]` (after exposure, vignetting, colour mixing, gains and
noise: :meth:`photofit.synth.sensor.Sensor.expose` less the sensor's black level, which the DNG's
own black level :math:`b` stands for) are sampled through an
RGGB colour filter array and stored as 14-bit counts

.. math::

    c = \operatorname{round}\bigl(b + x\,(w - b)\bigr), \qquad b = 512,\; w = 16383,

with the DNG tags a raw developer needs (CFA pattern, black and white levels, an identity
colour matrix). LibRaw reads them back (:func:`photofit.io.raw.read_raw`).
"""

from __future__ import annotations

import os

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError
from ..io.files import atomic_output

__all__ = ["DNG_BLACK", "DNG_WHITE", "mosaic", "write_dng"]

DNG_BLACK, DNG_WHITE = 512, 16383
#: RGGB: the colour of each position of the 2x2 CFA tile (0 red, 1 green, 2 blue).
_RGGB = np.array([[0, 1], [1, 2]])


def mosaic(values: np.ndarray) -> np.ndarray:
    """(H, W, 3) -> (H, W): each pixel keeps the channel its RGGB filter passes."""
    values = np.asarray(values)
    rows, cols = np.indices(values.shape[:2])
    return np.take_along_axis(values, _RGGB[rows % 2, cols % 2][..., None], axis=2)[..., 0]


def write_dng(path: str | os.PathLike[str], values: ArrayLike, force: bool = False) -> None:
    """Write linear sensor values (H, W, 3) in [0, 1] as an RGGB DNG (see the module docstring).

    Values are clipped to [0, 1] (the sensor saturates at the white level).
    """
    import tifffile  # start-up cost: tifffile loads only to write a DNG

    values = np.asarray(values, np.float64)
    if values.ndim != 3 or values.shape[2] != 3 or min(values.shape[:2]) < 2:
        raise PhotofitError(
            f"{path}: expected sensor values of shape (H, W, 3), got {values.shape}"
        )
    if not np.all(np.isfinite(values)):
        raise PhotofitError(f"{path}: sensor values have NaN or infinite entries")
    counts = np.rint(DNG_BLACK + np.clip(mosaic(values), 0.0, 1.0) * (DNG_WHITE - DNG_BLACK))
    identity = (1, 1, 0, 1, 0, 1, 0, 1, 1, 1, 0, 1, 0, 1, 0, 1, 1, 1)  # 3x3 SRATIONAL
    tags = [
        (50706, "B", 4, (1, 4, 0, 0), True),  # DNGVersion
        (50708, "s", 0, "photofit synthetic", True),  # UniqueCameraModel
        (33421, "H", 2, (2, 2), True),  # CFARepeatPatternDim
        (33422, "B", 4, tuple(_RGGB.ravel()), True),  # CFAPattern
        (50714, "H", 1, (DNG_BLACK,), True),  # BlackLevel
        (50717, "H", 1, (DNG_WHITE,), True),  # WhiteLevel
        (50721, "2i", 9, identity, True),  # ColorMatrix1
        (50778, "H", 1, (21,), True),  # CalibrationIlluminant1: D65
        (50728, "2I", 3, (1, 1, 1, 1, 1, 1), True),
    ]  # AsShotNeutral
    with atomic_output(path, force) as temporary:
        tifffile.imwrite(
            temporary, counts.astype(np.uint16), photometric=32803, extratags=tags, metadata=None
        )
