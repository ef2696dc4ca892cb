"""Photometric calibration: tone and response curves, levels, vignetting, colour, the light.

A :class:`CalibrationProfile` (``profile.py``) holds every stage and applies them to stored
pixels; :func:`make_profile` (``estimate.py``) estimates them from calibration frames:

* ``tone.py`` — sRGB, gamma and linear curves; a gamma estimated from a bracket or patches;
* ``response.py`` — a camera response curve from an exposure bracket (OpenCV's Debevec or
  Robertson), with its stability over subsets of the bracket;
* ``levels.py`` — black level, saturation level, the clipped-pixel mask;
* ``vignetting.py`` — a radial gain from a flat field;
* ``chart.py`` (with ``chart_grid.py``) — a ColorChecker found in an image, its patches'
  sampling regions and values; ``reference.py`` — the chart's layout and albedos;
* ``colour.py`` — white balance and a 3x3 colour correction fitted to the patches, ΔE2000,
  the light's irradiance on the chart.

Nothing here reads or writes files (:mod:`photofit.io.profile` does).
"""

from .chart import ChartDetection, detect_chart, patch_values
from .colour import ColourCorrection, chart_light, delta_e_2000, fit_colour_correction
from .estimate import make_profile
from .levels import black_level, clipped_mask, grow_mask, saturation_level
from .profile import PROFILE_SCHEMA, PROFILE_SCHEMA_VERSION, CalibrationProfile
from .response import ResponseCurve, fit_response, response_stability
from .tone import (
    TONE_CURVES,
    decode,
    encode,
    estimate_gamma,
    estimate_gamma_from_patches,
    srgb_decode,
    srgb_encode,
)
from .vignetting import Vignetting, fit_vignetting, radial_distance2

__all__ = [
    "PROFILE_SCHEMA",
    "PROFILE_SCHEMA_VERSION",
    "TONE_CURVES",
    "CalibrationProfile",
    "ChartDetection",
    "ColourCorrection",
    "ResponseCurve",
    "Vignetting",
    "black_level",
    "chart_light",
    "clipped_mask",
    "decode",
    "delta_e_2000",
    "detect_chart",
    "encode",
    "estimate_gamma",
    "estimate_gamma_from_patches",
    "fit_colour_correction",
    "fit_response",
    "fit_vignetting",
    "grow_mask",
    "make_profile",
    "patch_values",
    "radial_distance2",
    "response_stability",
    "saturation_level",
    "srgb_decode",
    "srgb_encode",
]
