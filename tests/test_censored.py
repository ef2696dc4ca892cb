"""Clipped pixels as censored observations: a glossy sphere whose highlight core is clipped
over 0-80% of its area still gives n and ks, and the fit says how much was clipped.

Measured (160x160, sigma 0.003, linear encoding; relative errors of n / ks, censored vs the old
dropping of clipped pixels with their 2-pixel margin, ``censor=False``): censored within
0.7% / 0.3% for every n in 20, 100, 500, fraction 0-80%, 8 and 16 bits (Tobit terms, the
noise at the clip measured from the residuals); dropped as good for
n 20 and 100 but at n 500, 16 bits: -2.2% / -3.9% (20% clipped), -11% / -32% (50%), -11% / -30%
(80%). The table: ``python -m photofit.bench.coverage clipping``.
"""

import numpy as np
import pytest

from photofit.bench.coverage import clipped_capture
from photofit.fit import fit
from photofit.fit.bounds import Censored, tobit_terms
from photofit.fit.refine import refine
from photofit.geometry import sphere_surface

SATURATION = 0.95


CASES = [
    (n, fraction, bits) for n in (20, 500) for fraction in (0.0, 0.2, 0.5, 0.8) for bits in (8, 16)
]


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
        # measured at most 0.7% and 0.3%: the 10% and 5%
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
        data = fit(
            image, scene.camera, scene.geometry, model="phong", saturation=SATURATION, censor=censor
        ).data
        errors[censor] = abs(np.mean(data["specular_rgb"]["value"]) / (exposure * 0.5) - 1)
    assert errors[True] < 0.02 and errors[False] > 0.1, errors


def test_a_clipped_channel_keeps_the_pixels_other_channels():
    """A red highlight clips in R only: G and B of those pixels are plain observations."""
    image, scene, exposure = clipped_capture(60, 0.5, 16, seed=7)
    image[..., 1:] *= 0.5  # G, B far from the clip
    result = fit(image, scene.camera, scene.geometry, model="phong", saturation=SATURATION)
    assert result and result.data["metrics"]["pixels_censored"] > 0
    ks = np.array(result.data["specular_rgb"]["value"]) / (exposure * 0.5 * np.array([1, 0.5, 0.5]))
    assert np.max(np.abs(ks - 1)) < 0.02 and abs(result.data["shininess"]["value"] / 60 - 1) < 0.02


def test_tobit_terms_are_the_censored_likelihoods_derivatives():
    """Score residual -1/2 d(rho^2)/dm and weight 1/2 d^2(rho^2)/dm^2 of rho^2 = -2 sigma^2
    ln Phi((m - c) / sigma), numerically; far below the clip the plain residual c - m with
    weight 1, far above 0; sigma 0 is the one-sided residual max(c - m, 0)."""
    model = np.array([-40.0, -3.0, -1.0, 0.0, 0.5, 2.0, 6.0]) * 0.01
    level, sigma, h = 0.0, 0.01, 1e-6
    cost, residual, weight = tobit_terms(model, level, sigma)
    up, down = tobit_terms(model + h, level, sigma)[0], tobit_terms(model - h, level, sigma)[0]
    np.testing.assert_allclose(residual, -(up - down) / (4 * h), rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(weight, (up + down - 2 * cost) / (2 * h * h), rtol=1e-3, atol=1e-6)
    assert residual[0] == pytest.approx(0.40, rel=1e-3) and weight[0] == pytest.approx(1, 1e-3)
    assert residual[-1] < 1e-8 and weight[-1] < 1e-6
    cost0, residual0, weight0 = tobit_terms(model, level, 0.0)
    np.testing.assert_array_equal(residual0, np.maximum(-model, 0.0))
    np.testing.assert_array_equal(weight0, (model < 0).astype(float))


def _clipped_refinements(seeds, noise):
    """ks relative errors of the refinement on half-clipped highlights with noise 0.03: with
    the Tobit terms (the true sigma) and with the one-sided residual (noise None)."""
    errors = {True: [], False: []}
    for seed in range(seeds):
        image, scene, exposure = clipped_capture(100, 0.5, 16, seed=seed, size=128, sigma=noise)
        surface = sphere_surface(
            scene.camera, scene.geometry["centre_camera"], scene.geometry["radius"]
        )
        values = surface.values(image)
        clipped = values >= SATURATION
        pixel = clipped.any(axis=1)
        values = np.where(clipped, SATURATION, values)
        for tobit in (True, False):
            tails = Censored(
                values[pixel],
                surface.normals[pixel],
                surface.view[pixel],
                clipped[pixel],
                np.full(3, noise) if tobit else None,
            )
            shading = refine(
                values[~pixel],
                surface.normals[~pixel],
                surface.view[~pixel],
                scene.light.direction,
                100.0,
                robust=False,
                censored=tails,
            )
            errors[tobit].append(np.mean(shading.specular) / (exposure * 0.5) - 1)
    return {k: np.array(v) for k, v in errors.items()}


def test_tobit_term_removes_the_one_sided_residuals_bias():
    """Unclipped pixels near the clip are a sample truncated at y < c; the one-sided residual
    leaves them unbalanced and ks comes out low. Measured (16 seeds, sigma 0.03, n 100, half
    the core clipped): ks -0.16% +- 0.21% with the Tobit terms, -0.78% +- 0.22% one-sided."""
    errors = _clipped_refinements(16, 0.03)
    assert abs(errors[True].mean()) < 0.004, errors[True].mean()
    assert errors[False].mean() < -0.005, errors[False].mean()
