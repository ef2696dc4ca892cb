"""The noise floor at the noise part's scale (photofit.fit.noise) and the misfit part per group
of parameters (photofit.fit.misfit), on synthetic residuals over a disc: white noise, noise
with an offset common to each 8x8 block (JPEG-like), and white noise plus a smooth misfit.

Measured over seeds 1-6 (sigma 0.01, block offsets sigma 0.01, misfit 0.004 cos(row / 18)):
white: every ratio 0.95-1.10; blocky: adjacent-pixel ratio 1.34-1.39, block ratio 7.3-7.8,
lagged ratio 0.993-1.023, block-noise ratio 0.91-1.13; smooth: block ratio 2.27-2.41,
block-noise ratio 2.07-2.19.
"""

import numpy as np
import pytest

from photofit.fit.covariance import lack_of_fit_covariance, positive_part
from photofit.fit.misfit import misfit_covariance
from photofit.fit.noise import (
    NOISE_LAG,
    _binned_noise,
    block_ratio,
    correlation_factors,
    scale_growth,
)
from photofit.fit.surface import CLUSTER_PX

SIGMA = 0.01


def disc_residuals(kind, seed=5):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:128, 0:128]
    disc = (yy - 63.5) ** 2 + (xx - 63.5) ** 2 < 56**2
    rows, cols = yy[disc], xx[disc]
    fitted = np.repeat((0.2 + 0.6 * cols / 127.0)[:, None], 3, axis=1)
    residuals = rng.normal(0, SIGMA, (len(rows), 3))
    if kind == "blocky":
        offsets = rng.normal(0, SIGMA, (16 * 16, 3))
        residuals += offsets[(rows // 8) * 16 + cols // 8]
    elif kind == "smooth":
        residuals += 0.004 * np.cos(rows / 18.0)[:, None]
    elif kind == "local":  # a misfit in one part of the object, where it is brightest
        bump = np.exp(-((rows - 60.0) ** 2 + (cols - 100.0) ** 2) / (2 * 4.0**2))
        residuals += 0.05 * bump[:, None]
    return residuals, rows, cols, fitted


def ratios(kind):
    residuals, rows, cols, fitted = disc_residuals(kind)
    adjacent = _binned_noise(residuals, rows, cols, fitted)
    power = np.mean(adjacent[1].mean(axis=0))  # residual_structure's noise power
    lagged, block = correlation_factors(residuals, rows, cols, fitted, adjacent)
    ratio = np.sqrt(np.mean(residuals**2) / power)
    blocks = block_ratio(residuals, rows, cols, power)
    return {
        "adjacent": ratio,
        "lagged": ratio / np.sqrt(lagged),
        "block": blocks,
        "block_noise": blocks / np.sqrt(block),
    }


def test_the_lag_is_the_noise_parts_largest_cluster():
    assert NOISE_LAG == CLUSTER_PX


def test_white_noise_every_floor_agrees():
    for name, value in ratios("white").items():
        assert abs(value - 1.0) < 0.15, (name, value)


def test_noise_common_to_a_block_is_noise_at_the_blocks_scale():
    """Adjacent pixels in one block share its offset, so their differences miss it (ratio
    1.36, block ratio 7.5 at seed 5); pairs 8 px apart and neighbouring blocks do not
    (1.02, 1.13)."""
    got = ratios("blocky")
    assert got["adjacent"] > 1.25 and got["block"] > 6.0, got
    assert abs(got["lagged"] - 1.0) < 0.06, got
    assert abs(got["block_noise"] - 1.0) < 0.2, got


def test_a_smooth_misfit_is_seen_by_both_block_statistics():
    got = ratios("smooth")
    assert got["block"] > 2.0 and got["block_noise"] > 1.8, got


def test_a_local_misfit_is_not_taken_for_correlated_noise():
    """A bump (0.05, 4 px) in the brightest part: the correlation factors are medians over the
    object's bins of fitted value, so it keeps its block ratio against neighbouring blocks
    (2.40-3.09 over seeds 1-6) about as against adjacent pixels (2.66-2.81): their quotient
    0.87-1.10."""
    got = ratios("local")
    assert got["block"] > 2.0, got
    assert abs(got["block_noise"] / got["block"] - 1.0) < 0.3, got


def structure(block, block_noise, rho, rho_lagged):
    return {
        "ratio": rho,
        "ratio_lagged": rho_lagged,
        "block_ratio": block,
        "block_noise_ratio": block_noise,
        "residual_rms": [rho * SIGMA] * 3,
        "noise_sigma": [SIGMA] * 3,
    }


@pytest.mark.parametrize("specular", [True, False])
def test_misfit_part_per_group(specular):
    """JPEG-like statistics (block ratio 4.8 against the adjacent floor, 1.0 against the
    neighbouring blocks'; lack of fit 1.9 and 1.0): no misfit on the light and the lobe's
    shape, the calibrated one on the coefficients; white-noise statistics: one rule for all."""
    p = 12 if specular else 8
    shared = 3 if specular else 2
    rng = np.random.default_rng(3)
    basis = rng.normal(size=(p, p))
    noise = basis @ basis.T * 1e-6
    coarse = noise + np.diag(np.full(p, 0.5e-6))
    misfit, weights = misfit_covariance(noise, coarse, structure(4.8, 1.0, 1.9, 1.0), specular)
    assert weights == (0.0, 6.0)
    assert np.all(np.abs(misfit[:shared, :shared]) < 1e-18), misfit[:shared, :shared]
    assert np.all(np.diag(misfit)[shared:] > 2e-6), np.diag(misfit)
    white = structure(1.5, 1.5, 1.2, 1.2)
    misfit, weights = misfit_covariance(noise, coarse, white, specular)
    assert weights[0] == weights[1] == pytest.approx(6.0 * 1.25 / 8.0)
    single = weights[0] * positive_part(coarse - noise)  # the one weight of before
    single = single + positive_part(lack_of_fit_covariance(noise, white, specular) - single)
    assert np.allclose(misfit, single, rtol=1e-12, atol=1e-24)


def test_scale_growth_tells_block_noise_from_smooth_misfit():
    """The block means' power from 8 to 32 px blocks: flat for white noise and for noise
    independent from one 8x8 block to the next (0.65-1.37 and 0.90-1.38 over seeds 1-6), grown
    by a misfit smooth over the object (2.88-3.32)."""
    for kind, low, high in (("white", 0.0, 1.8), ("blocky", 0.0, 1.8), ("smooth", 1.8, 4.5)):
        growth = scale_growth(*disc_residuals(kind)[:3])
        assert low < growth < high, (kind, growth)


def test_the_noise_bins_and_cluster_sums_are_the_same_for_any_number_of_threads():
    """photofit.fit.threads: each channel's bins and each row's cluster sums are computed
    alone, so one thread and two give the same bits (a 256x256 disc: its pairs and pixels are
    above the size that is shared among threads)."""
    from photofit.fit.covariance import _segment_sums
    from photofit.fit.threads import MIN_PARALLEL_ELEMENTS, set_fit_threads

    rng = np.random.default_rng(2)
    yy, xx = np.mgrid[0:256, 0:256]
    disc = (yy - 127.5) ** 2 + (xx - 127.5) ** 2 < 120**2
    rows, cols = yy[disc], xx[disc]
    fitted = np.repeat((0.2 + 0.6 * cols / 255.0)[:, None], 3, axis=1)
    fitted[::7] = 0.3  # ties at a bin's first value, as an attached shadow's ka makes
    residuals = rng.normal(0, SIGMA, (len(rows), 3))
    scores = rng.normal(size=(5, len(rows)))
    assert len(rows) > MIN_PARALLEL_ELEMENTS
    found = []
    try:
        for threads in (1, 2):
            set_fit_threads(threads)
            binned = _binned_noise(residuals, rows, cols, fitted)
            found.append((*binned, _segment_sums(scores, (rows // 4) * 64 + cols // 4)))
    finally:
        set_fit_threads(None)
    for one, two in zip(*found, strict=True):
        assert np.array_equal(one, two)
