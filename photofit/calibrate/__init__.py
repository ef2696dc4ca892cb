"""Photometric calibration: tone curves and vignetting (more as the calibration issue lands)."""

from .tone import TONE_CURVES, decode, encode, srgb_decode, srgb_encode
from .vignetting import Vignetting, fit_vignetting, radial_distance2

__all__ = ["TONE_CURVES", "Vignetting", "decode", "encode", "fit_vignetting",
           "radial_distance2", "srgb_decode", "srgb_encode"]
