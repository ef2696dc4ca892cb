"""Calibration pieces: vignetting from a flat field."""

import numpy as np
import pytest

from photofit import PhotofitError
from photofit.calibrate.vignetting import fit_vignetting
from photofit.synth.sensor import Sensor, vignetting_gain


@pytest.mark.parametrize("falloff", [0.1, 0.3, 0.5])
def test_vignetting_from_a_noisy_flat_field(falloff):
    """The sensor's own flat field (shot and read noise, 16-bit): residual <= 0.5%."""
    sensor = Sensor(
        vignetting=falloff, full_well=20000.0, read_noise=3.0, bit_depth=16, tone_curve="linear"
    )
    height, width = 120, 160
    stored = sensor.capture(np.full((height, width, 3), 0.8), np.random.default_rng(5))
    fitted = fit_vignetting(stored / 65535.0)
    truth = vignetting_gain(height, width, falloff)
    estimate = fitted.gain((height, width))
    scale = np.median(truth / estimate)  # the flat field's brightness is not part of the gain
    assert np.max(np.abs(estimate * scale / truth - 1)) <= 0.005
    assert fitted.centre_px == pytest.approx((width / 2, height / 2), abs=1.0)


def test_correction_flattens_the_flat_field():
    sensor = Sensor(vignetting=0.4, bit_depth=32)
    flat = sensor.expose(np.full((64, 96, 3), 0.5), np.random.default_rng(0))
    corrected = fit_vignetting(flat).correct(flat)
    assert np.ptp(corrected) / corrected.mean() < 1e-3


def test_bad_flat_fields():
    with pytest.raises(PhotofitError, match="at least 8x8"):
        fit_vignetting(np.ones((4, 4)))
    with pytest.raises(PhotofitError, match="finite"):
        fit_vignetting(np.full((16, 16), np.nan))


def test_clipped_flat_field_is_refused():
    with pytest.raises(PhotofitError, match="clipped"):
        fit_vignetting(np.ones((32, 32)))


def test_an_exactly_uniform_flat_field_has_no_vignetting():
    """An ideal sensor's flat field (below the clip) is no vignetting, not an error."""
    fitted = fit_vignetting(np.full((24, 32, 3), 0.5))
    assert fitted.coefficients == (0.0, 0.0, 0.0)
    assert np.array_equal(fitted.gain((24, 32)), np.ones((24, 32)))
