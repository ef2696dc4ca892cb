"""Exposure times from the EXIF block of JPEG and TIFF files (for exposure brackets)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from ..errors import PhotofitError

__all__ = ["exposure_times_from_exif"]

EXIF_IFD, EXIF_EXPOSURE_TIME = 0x8769, 0x829A


def exposure_times_from_exif(paths: Sequence[str | os.PathLike[str]]) -> list[float]:
    """Exposure times in seconds from the EXIF ExposureTime tag (0x829A) of JPEG/TIFF files.

    The tag is read from the Exif sub-IFD (where cameras write it) or from IFD0 (where TIFF
    files keep it). A file without it, unreadable, or with a value that is not finite and > 0,
    raises a :class:`PhotofitError` naming the file.
    """
    from PIL import Image, UnidentifiedImageError  # start-up cost: Pillow loads only to read EXIF

    times = []
    for path in paths:
        try:
            with Image.open(path) as image:
                exif = image.getexif()
                value = exif.get_ifd(EXIF_IFD).get(EXIF_EXPOSURE_TIME, exif.get(EXIF_EXPOSURE_TIME))
        except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
            raise PhotofitError(f"{path}: cannot read its EXIF ({exc})") from None
        if value is None:
            raise PhotofitError(f"{path}: no ExposureTime in its EXIF")
        try:
            seconds = float(value)
        except (TypeError, ValueError, ZeroDivisionError):
            raise PhotofitError(f"{path}: EXIF ExposureTime {value!r} is not a number") from None
        if not np.isfinite(seconds) or seconds <= 0:
            raise PhotofitError(f"{path}: EXIF ExposureTime {value!r} is not a time > 0")
        times.append(seconds)
    return times
