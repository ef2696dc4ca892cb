"""Tone curves: round trips, and the sRGB formula against colour-science."""

import colour
import numpy as np
import pytest

from photofit import PhotofitError
from photofit.calibrate.tone import TONE_CURVES, decode, encode, srgb_encode


def test_srgb_matches_colour_science():
    x = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(srgb_encode(x), colour.cctf_encoding(x, function="sRGB"), atol=1e-12)


@pytest.mark.parametrize("curve", TONE_CURVES)
def test_round_trip(curve):
    x = np.linspace(0, 1, 257)
    np.testing.assert_allclose(decode(encode(x, curve, 1.8), curve, 1.8), x, atol=1e-12)


def test_values_are_clipped_before_encoding():
    np.testing.assert_allclose(encode([-1.0, 2.0]), [0.0, 1.0], atol=1e-12)


def test_unknown_curve_and_bad_gamma():
    with pytest.raises(PhotofitError, match="valid: srgb, gamma, linear"):
        encode([0.5], "log")
    with pytest.raises(PhotofitError, match="gamma"):
        encode([0.5], "gamma", gamma=0)
