"""Clipped pixels as censored observations: a glossy sphere whose highlight core is clipped
over 0-80% of its area still gives n and ks, and the fit says how much was clipped.

Measured (160x160, sigma 0.003, linear encoding; relative errors of n / ks, censored vs the old
dropping of clipped pixels with their 2-pixel margin, ``censor=False``): censored within
0.6% / 0.3% for every n in 20, 100, 500, fraction 0-80%, 8 and 16 bits; dropped as good for
n 20 and 100 but at n 500, 16 bits: -2.2% / -3.9% (20% clipped), -11% / -32% (50%), -11% / -30%
(80%). The table: ``python -m photofit.bench.coverage clipping``.
"""

import numpy as np
import pytest

from photofit.bench.coverage import clipped_capture
from photofit.fit import fit

SATURATION = 0.95


CASES = [(n, fraction, bits) for n in (20, 500) for fraction in (0.0, 0.2, 0.5, 0.8)
         for bits in (8, 16)]


@pytest.mark.parametrize("n, fraction, bits", CASES)
def test_clipped_highlight_still_gives_n_and_ks(n, fraction, bits):
    image, scene, exposure = clipped_capture(n, fraction, bits, seed=n + bits)
    result = fit(image, scene.camera, scene.geometry, model="phong", saturation=SATURATION)
    assert result, result.message
    data = result.data
    n_error = data["shininess"]["value"] / n - 1
    ks_error = np.mean(data["specular_rgb"]["value"]) / (exposure * 0.5) - 1
    warning = [w for w in data["warnings"] if w["code"] == "highlight_clipped"]
    if fraction <= 0.5:
        # measured at most 0.6% and 0.3%: the 10% and 5%
        assert abs(n_error) <= 0.10 and abs(ks_error) <= 0.05, (n_error, ks_error)
    if fraction == 0:
        assert not warning and data["metrics"]["pixels_censored"] == 0
    else:
        assert warning and data["metrics"]["pixels_censored"] > 0
        assert warning[0]["fraction"] == pytest.approx(fraction, abs=0.1)
        assert ("more than half" in warning[0]["message"]) == (warning[0]["fraction"] > 0.5)


def test_dropping_the_clipped_core_is_the_worse_line():
    """The old treatment (clipped pixels and a 2-pixel margin left out) on the sharp lobe
    half clipped: measured n -11%, ks -32%, against 0.1% and 0.1% censored."""
    image, scene, exposure = clipped_capture(500, 0.5, 16, seed=516)
    errors = {}
    for censor in (True, False):
        data = fit(image, scene.camera, scene.geometry, model="phong", saturation=SATURATION,
                   censor=censor).data
        errors[censor] = abs(np.mean(data["specular_rgb"]["value"]) / (exposure * 0.5) - 1)
    assert errors[True] < 0.02 and errors[False] > 0.1, errors


def test_a_clipped_channel_keeps_the_pixels_other_channels():
    """A red highlight clips in R only: G and B of those pixels are plain observations."""
    image, scene, exposure = clipped_capture(60, 0.5, 16, seed=7)
    image[..., 1:] *= 0.5  # G, B far from the clip
    result = fit(image, scene.camera, scene.geometry, model="phong", saturation=SATURATION)
    assert result and result.data["metrics"]["pixels_censored"] > 0
    ks = np.array(result.data["specular_rgb"]["value"]) / (exposure * 0.5 * np.array([1, .5, .5]))
    assert np.max(np.abs(ks - 1)) < 0.02 and abs(result.data["shininess"]["value"] / 60 - 1) < 0.02
