"""Tone-curve calibration: response curves from a bracket, gamma, black and saturation levels.

Every capture comes from the simulated camera (``photofit.synth.sensor.Sensor``): 8-bit, shot
noise (full well 4000 e-) and read noise (4 e-), black level 0.02, and a known tone curve whose
inverse is the truth. Brackets are six exposures one stop apart, 1/8 .. 4.
"""

import json
from dataclasses import replace

import numpy as np
import pytest
from PIL import ExifTags, Image, TiffImagePlugin

from photofit import PhotofitError
from photofit.calibrate.levels import black_level, clipped_mask, saturation_level
from photofit.calibrate.response import (
    ResponseCurve,
    fit_response,
    response_stability,
)
from photofit.calibrate.tone import estimate_gamma, estimate_gamma_from_patches
from photofit.io.exif import exposure_times_from_exif
from photofit.synth.sensor import Sensor

TIMES = 2.0 ** np.arange(-3, 3)  # -3 .. +2 stops
BLACK = 0.02
#: Response-curve target of the calibration issue: RMS error <= 1% of the range.
CURVE_RMS_TARGET = 0.01
#: Gamma target of the issue: within 1%.
GAMMA_TARGET = 0.01


def noisy_sensor(tone_curve, gamma=2.2):
    return Sensor(
        full_well=4000.0,
        read_noise=4.0,
        black_level=BLACK,
        tone_curve=tone_curve,
        gamma=gamma,
        bit_depth=8,
    )


def ramp_radiance(size=128):
    """A log ramp over three decades left to right (x 0.7..1 top to bottom), tinted per channel."""
    across = 10.0 ** (-3.0 + 3.0 * np.linspace(0.0, 1.0, size))
    down = np.linspace(0.7, 1.0, size)
    grey = down[:, None] * across[None, :]
    return np.stack([grey, 0.8 * grey, 0.6 * grey], axis=-1)


def bracket(sensor, radiance, seed=0, times=TIMES):
    rng = np.random.default_rng(seed)
    return [replace(sensor, exposure=float(t)).capture(radiance, rng) for t in times]


@pytest.fixture(scope="module")
def sphere_radiance():
    """A Lambert sphere (scanline renderer) on a gradient background, 96x96."""
    from photofit.model import Light, Material
    from photofit.synth.capture import render_scene
    from photofit.synth.scene import sphere_scene

    scene = sphere_scene(
        Material(kd=0.8, ka=0.05, ks=0.0, shininess=10, surface_colour=[0.9, 0.7, 0.5]),
        Light(direction=[0.3, 0.5, 0.8]),
        96,
        96,
    )
    radiance, coverage = render_scene(scene, renderer="scanline", shading="phong")
    background = np.linspace(0.002, 0.3, 96)[None, :, None] * np.ones((96, 1, 3))
    return radiance + (1.0 - coverage[..., None]) * background


# ---- response curves ---------------------------------------------------------------------------


def curve_error(curve, sensor):
    """RMS and max |s g - truth| / range over the measured codes, one scale s per channel.

    The truth is the sensor's linear value above black, F^-1(z/255) - b: Debevec's and
    Robertson's model Z = f(E t) has no offset, so the recovered g is exposure above black.
    The curve's own scale (1 at the top measured code) is arbitrary, hence the fitted s.
    """
    low, high = curve.codes_measured
    truth = sensor.decode(np.arange(256) / 255.0)[low : high + 1] - BLACK
    g = curve.table[low : high + 1]
    scale = (g * truth[:, None]).sum(axis=0) / (g * g).sum(axis=0)
    error = (g * scale - truth[:, None]) / (truth[-1] - truth[0])
    return float(np.sqrt(np.mean(error**2))), float(np.abs(error).max())


@pytest.mark.parametrize("method", ["debevec", "robertson"])
@pytest.mark.parametrize("tone_curve, gamma", [("response", 2.2), ("gamma", 2.4)])
def test_response_curve_matches_the_sensor(method, tone_curve, gamma):
    """RMS error <= 1% of the range over the measured codes.

    The codes compared are ``codes_measured``: from the lowest code seen at least 16 times in
    every channel (the black level's code, about 128 for the response camera and 50 for gamma
    2.4: lower codes are never exposed) to 4 codes below the clip at 255 (noise truncates the
    codes next to it).
    """
    sensor = noisy_sensor(tone_curve, gamma)
    curve = fit_response(bracket(sensor, ramp_radiance()), TIMES, method)
    rms, worst = curve_error(curve, sensor)
    print(
        f"{method} on {tone_curve} {gamma}: codes {curve.codes_measured}, RMS error "
        f"{rms:.2%}, max {worst:.2%} of the range"
    )
    assert rms <= CURVE_RMS_TARGET
    assert curve.codes_measured[1] == 255 - 1 - 4
    assert curve.codes_measured[0] <= (130 if tone_curve == "response" else 52)
    assert np.all(np.diff(curve.table, axis=0) >= 0)
    np.testing.assert_allclose(curve.table[curve.codes_measured[1]], 1.0)


def test_channels_are_in_rgb_order():
    """Red, green and blue from cameras of gamma 1.8, 2.2 and 2.4: each curve is its own.

    OpenCV works in BGR; a missed reversal would give red the blue camera's curve.
    """
    gammas = (1.8, 2.2, 2.4)
    radiance = ramp_radiance()
    per_channel = [
        bracket(noisy_sensor("gamma", g), radiance, seed=c) for c, g in enumerate(gammas)
    ]
    images = [
        np.stack([per_channel[c][k][..., c] for c in range(3)], axis=-1) for k in range(len(TIMES))
    ]
    curve = fit_response(images, TIMES, "robertson")
    low, high = curve.codes_measured
    codes = np.arange(low, high + 1) / 255.0
    for c, g in enumerate(gammas):
        errors = []
        for truth_gamma in (gammas[c], gammas[2 - c]):
            truth = codes**truth_gamma - BLACK
            g_c = curve.table[low : high + 1, c]
            scale = g_c @ truth / (g_c @ g_c)
            errors.append(np.sqrt(np.mean((g_c * scale - truth) ** 2)) / (truth[-1] - truth[0]))
        print(
            f"channel {'RGB'[c]} (gamma {g}): RMS {errors[0]:.2%} against its own camera, "
            f"{errors[1]:.2%} against the mirrored channel's"
        )
        assert errors[0] <= CURVE_RMS_TARGET
        if c != 1:
            assert errors[1] > 3 * CURVE_RMS_TARGET


def test_decode_interpolates_the_table():
    table = np.repeat(np.linspace(0.0, 1.0, 256)[:, None] ** 2, 3, axis=1)
    curve = ResponseCurve(table, "debevec", (10, 250))
    codes = np.array([[0, 17, 255], [100, 101, 254]], float)
    stored = np.stack([codes / 255.0] * 3, axis=-1)
    np.testing.assert_allclose(
        curve.decode(stored), np.stack([table[codes.astype(int), 0]] * 3, axis=-1), atol=1e-12
    )
    midway = curve.decode(np.full((1, 3), 100.5 / 255.0))
    np.testing.assert_allclose(midway, 0.5 * (table[100] + table[101])[None], rtol=1e-12)
    assert curve.decode(np.array([[-0.5, 1.5, 0.5]]))[0, 0] == table[0, 0]
    with pytest.raises(ValueError):
        curve.table[0, 0] = 5.0  # read-only: the dataclass is frozen all the way down


def test_response_curve_round_trips_through_json():
    sensor = noisy_sensor("response")
    curve = fit_response(bracket(sensor, ramp_radiance(64)), TIMES, "robertson")
    again = ResponseCurve.from_dict(json.loads(json.dumps(curve.to_dict())))
    np.testing.assert_array_equal(again.table, curve.table)
    assert (again.method, again.codes_measured) == (curve.method, curve.codes_measured)


def valid_dict():
    return ResponseCurve(
        np.tile(np.linspace(0, 1, 256)[:, None], 3), "robertson", (5, 250)
    ).to_dict()


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("method", "mitsunaga", "method: unknown value 'mitsunaga'"),
        ("table", [[0.0, 0.0, 0.0]] * 10, "table: expected 256 rows"),
        ("table", "steep", "table: not an array of numbers"),
        ("table", [[1.0, 1.0, 1.0]] + [[0.5, 0.5, 0.5]] * 255, "table: values must not decrease"),
        ("table", [[float("nan")] * 3] * 256, "table: values must be finite"),
        ("codes_measured", [250, 5], "codes_measured: expected"),
        ("codes_measured", [0.5, 200], "codes_measured: expected"),
        ("schema_version", 7, "schema_version: unsupported 7"),
    ],
)
def test_bad_response_dicts_name_the_field(field, value, message):
    data = valid_dict()
    data[field] = value
    with pytest.raises(PhotofitError, match=message):
        ResponseCurve.from_dict(data)


@pytest.mark.parametrize("field", ["table", "method", "codes_measured"])
def test_a_response_dict_without_a_field_names_it(field):
    data = valid_dict()
    del data[field]
    with pytest.raises(PhotofitError, match=f"^response curve: missing field '{field}'$"):
        ResponseCurve.from_dict(data)


# ---- stability -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "method",
    [pytest.param("debevec", marks=pytest.mark.slow), "robertson"],  # debevec 5.5 CPU-s measured
)
def test_a_good_bracket_is_stable(method):
    sensor = noisy_sensor("response")
    report = response_stability(bracket(sensor, ramp_radiance()), TIMES, method)
    print(
        f"{method}: leave-one-out max deviation {report['max_deviation']:.2%}, RMS "
        f"{report['rms_deviation']:.2%} of the range (threshold {report['threshold']:.0%})"
    )
    assert report["stable"] is True
    assert report["max_deviation"] <= report["threshold"] == 0.02
    assert len(report["subsets"]) == len(TIMES)
    json.dumps(report)  # JSON-ready


def test_a_mislabelled_bracket_is_unstable():
    """One exposure recorded with the wrong time (x 1.9, about a stop): the subsets disagree."""
    sensor = noisy_sensor("response")
    images = bracket(sensor, ramp_radiance())
    wrong = TIMES.copy()
    wrong[3] = TIMES[3] * 1.9  # still increasing, but the image was taken at TIMES[3]
    report = response_stability(images, wrong, "robertson")
    print(f"mislabelled: max deviation {report['max_deviation']:.2%}")
    assert report["stable"] is False


# ---- gamma -----------------------------------------------------------------------------------


@pytest.mark.parametrize("gamma", [1.8, 2.4])
def test_gamma_from_a_bracket(gamma, sphere_radiance):
    sensor = noisy_sensor("gamma", gamma)
    result = estimate_gamma(bracket(sensor, sphere_radiance, seed=3), TIMES)
    error = result["gamma"] / gamma - 1
    print(
        f"bracket, gamma {gamma}: {result['gamma']:.4f} +- {result['gamma_std']:.4f} "
        f"({error:+.2%}), black {np.round(result['black_level'], 5)}, "
        f"{result['pixels']} pixel-channels"
    )
    assert abs(error) <= GAMMA_TARGET
    assert abs(result["gamma"] - gamma) <= 4 * result["gamma_std"] + 1e-3  # honest std
    np.testing.assert_allclose(result["black_level"], BLACK, atol=5e-4)
    json.dumps(result)


def test_gamma_from_a_16_bit_bracket(sphere_radiance):
    sensor = replace(noisy_sensor("gamma", 2.2), bit_depth=16)
    images = bracket(sensor, sphere_radiance, seed=4, times=TIMES[1:5])
    assert images[0].dtype == np.uint16
    result = estimate_gamma(images, TIMES[1:5], samples=1000)
    print(f"16-bit bracket, gamma 2.2: {result['gamma']:.4f} +- {result['gamma_std']:.4f}")
    assert abs(result["gamma"] / 2.2 - 1) <= GAMMA_TARGET


@pytest.fixture(scope="module")
def neutral_albedos():
    from photofit.calibrate.reference import chart_albedos

    return chart_albedos()[0][18:24]  # the chart's neutral row, white to black


@pytest.mark.parametrize("gamma", [1.8, 2.4])
def test_gamma_from_chart_patches(gamma, neutral_albedos):
    """The six neutral patches of a ColorChecker, 24x24 pixels each, averaged per patch."""
    size, count = 24, len(neutral_albedos)
    radiance = 0.9 * np.repeat(neutral_albedos[None, :, None, :], size, axis=0)
    radiance = np.repeat(radiance, size, axis=2).reshape(size, count * size, 3)
    sensor = replace(noisy_sensor("gamma", gamma), gains=(1.0, 0.9, 0.8))
    stored = sensor.capture(radiance, np.random.default_rng(7)) / 255.0
    patches = stored.reshape(size, count, size, 3).mean(axis=(0, 2))
    result = estimate_gamma_from_patches(patches, neutral_albedos)
    error = result["gamma"] / gamma - 1
    print(
        f"patches, gamma {gamma}: {result['gamma']:.4f} +- {result['gamma_std']:.4f} "
        f"({error:+.2%}), black {np.round(result['black_level'], 5)}"
    )
    assert abs(error) <= GAMMA_TARGET
    np.testing.assert_allclose(result["black_level"], BLACK, atol=1e-3)


def test_gamma_from_patches_without_noise_is_exact():
    albedo = np.array([0.03, 0.09, 0.2, 0.36, 0.59, 0.9])
    encoded = (0.01 + 0.7 * albedo) ** (1 / 2.2)
    result = estimate_gamma_from_patches(encoded, albedo)
    assert result["gamma"] == pytest.approx(2.2, abs=1e-6)
    assert result["black_level"] == pytest.approx([0.01], abs=1e-7)


def test_bad_patches():
    albedo = np.array([0.1, 0.2, 0.4, 0.8])
    with pytest.raises(PhotofitError, match="patch 3 channel 0 is 1, clipped"):
        estimate_gamma_from_patches(np.array([0.3, 0.5, 0.7, 1.0]), albedo)
    with pytest.raises(PhotofitError, match="3 patches cannot fix gamma"):
        estimate_gamma_from_patches(np.array([0.3, 0.5, 0.7]), albedo[:3])
    with pytest.raises(PhotofitError, match="relative_linear has shape"):
        estimate_gamma_from_patches(np.array([0.3, 0.5, 0.7, 0.8]), albedo[:3])
    with pytest.raises(PhotofitError, match="all equal"):
        estimate_gamma_from_patches(np.array([0.3, 0.5, 0.7, 0.8]), np.ones(4))


# ---- levels ----------------------------------------------------------------------------------


@pytest.mark.parametrize("tone_curve, gamma", [("gamma", 2.4), ("response", 2.2)])
def test_black_level_from_a_dark_frame(tone_curve, gamma):
    """Within 1e-4 of the range (0.5% of b): the mean of 4096 pixels of read noise 1e-3 has a
    standard error of 1.6e-5, and the noise (about one code) dithers the quantisation."""
    sensor = noisy_sensor(tone_curve, gamma)
    dark = sensor.capture(np.zeros((64, 64, 3)), np.random.default_rng(1))
    dark[5, 7] = dark[40, 2] = 255  # hot pixels are left out
    level = black_level(dark, decode=sensor.decode)
    print(f"black level ({tone_curve}): {level}")
    np.testing.assert_allclose(level, BLACK, atol=1e-4)


def test_black_level_from_an_estimate():
    assert black_level(estimate={"black_level": [0.01, 0.02, 0.03]}).tolist() == [0.01, 0.02, 0.03]
    with pytest.raises(PhotofitError, match="either a dark frame or an estimate, not neither"):
        black_level()
    with pytest.raises(PhotofitError, match="not both"):
        black_level(np.zeros((4, 4, 3), np.uint8), estimate={"black_level": [0, 0, 0]})
    with pytest.raises(PhotofitError, match="estimate: has no black_level"):
        black_level(estimate={"gamma": 2.2})


def test_saturation_level():
    """The sensor clips at code 255; a camera whose processing clips at 235 piles up there.

    Tolerance: exact (the pile-up is one code). A bracket's dark exposure, which does not
    clip, reports the top (1.0) rather than a false level.
    """
    images = bracket(noisy_sensor("gamma", 2.4), ramp_radiance(96))
    assert saturation_level(images) == 1.0
    assert saturation_level(images[-1]) == 1.0
    assert saturation_level(images[0]) == 1.0  # nothing clipped: no pile-up found
    processed = [np.minimum(image, 235).astype(np.uint8) for image in images]
    assert saturation_level(processed) == 235 / 255
    assert saturation_level(processed[0]) == 1.0  # the darkest does not reach 235
    sixteen = processed[-1].astype(np.uint16) * 257
    assert saturation_level(sixteen) == 235 * 257 / 65535
    with pytest.raises(PhotofitError, match="image 0: expected 8- or 16-bit"):
        saturation_level(images[0] / 255.0)


def test_clipped_mask_grows_by_the_margin():
    stored = np.zeros((20, 20, 3), np.uint8)
    stored[10, 10, 2] = 250  # one channel at the level is enough
    stored[2, 15, :] = 249  # just below
    level = 250 / 255
    assert clipped_mask(stored, level, margin_px=0).sum() == 1
    grown = clipped_mask(stored, level, margin_px=2)
    assert grown.sum() == 25 and grown[8:13, 8:13].all()
    np.testing.assert_array_equal(clipped_mask(stored / 255.0, level), grown)  # floats too
    with pytest.raises(PhotofitError, match="saturation_level: expected a level in"):
        clipped_mask(stored, 1.5)
    with pytest.raises(PhotofitError, match="margin_px: expected a whole number"):
        clipped_mask(stored, level, margin_px=-1)


# ---- EXIF --------------------------------------------------------------------------------------


def write_jpeg(path, exposure=None, exif_ifd=True):
    exif = Image.Exif()
    if exposure is not None:
        rational = TiffImagePlugin.IFDRational(*exposure)
        if exif_ifd:
            exif.get_ifd(ExifTags.IFD.Exif)[0x829A] = rational
        else:
            exif[0x829A] = rational
    Image.fromarray(np.full((8, 8, 3), 128, np.uint8)).save(path, exif=exif)
    return path


def test_exposure_times_from_exif(tmp_path):
    paths = [
        write_jpeg(tmp_path / "a.jpg", (1, 250)),
        write_jpeg(tmp_path / "b.jpg", (1, 60)),
        write_jpeg(tmp_path / "c.jpg", (2, 1), exif_ifd=False),
    ]
    tiff = tmp_path / "d.tif"
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(
        tiff, tiffinfo={0x829A: TiffImagePlugin.IFDRational(1, 8)}
    )
    assert exposure_times_from_exif(paths + [tiff]) == pytest.approx([1 / 250, 1 / 60, 2.0, 1 / 8])


def test_exif_problems_name_the_file(tmp_path):
    missing = write_jpeg(tmp_path / "nothing.jpg")
    with pytest.raises(PhotofitError, match="nothing.jpg: no ExposureTime"):
        exposure_times_from_exif([missing])
    zero = write_jpeg(tmp_path / "zero.jpg", (0, 1))
    with pytest.raises(PhotofitError, match="zero.jpg: EXIF ExposureTime .* not a time > 0"):
        exposure_times_from_exif([zero])
    text = tmp_path / "notes.jpg"
    text.write_text("not an image")
    with pytest.raises(PhotofitError, match="notes.jpg: cannot read its EXIF"):
        exposure_times_from_exif([text])


# ---- bad brackets ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_bracket():
    return bracket(noisy_sensor("gamma", 2.2), ramp_radiance(32), times=TIMES[:3])


@pytest.mark.parametrize("entry", [fit_response, estimate_gamma, response_stability])
def test_bad_brackets_are_named(entry, small_bracket):
    images, times = small_bracket, TIMES[:3]
    with pytest.raises(
        PhotofitError, match="^bracket: a bracket needs at least 2 exposures, got 1$"
    ):
        entry(images[:1], times[:1])
    with pytest.raises(
        PhotofitError,
        match=r"exposure_times\[2\] = 0.25 is not above "
        r"exposure_times\[1\] = 0.25",
    ):
        entry(images, [0.125, 0.25, 0.25])
    with pytest.raises(PhotofitError, match=r"exposure_times\[0\] is -1"):
        entry(images, [-1, 0.25, 0.5])
    with pytest.raises(PhotofitError, match=r"exposure_times\[1\] is nan"):
        entry(images, [0.1, float("nan"), 0.5])
    with pytest.raises(PhotofitError, match="3 images but 2 exposure times"):
        entry(images, times[:2])
    with pytest.raises(PhotofitError, match="image 2 is 16x32, image 0 is 32x32"):
        entry(images[:2] + [images[2][:, :16]], times)
    with pytest.raises(PhotofitError, match=r"image 1 has shape \(32, 32\), expected"):
        entry([images[0], images[1][..., 0], images[2]], times)
    with pytest.raises(PhotofitError, match="^shots: a bracket needs"):
        entry(images[:1], times[:1], where="shots")


def test_response_needs_8_bit(small_bracket):
    sixteen = [image.astype(np.uint16) * 257 for image in small_bracket]
    with pytest.raises(PhotofitError, match="image 0 is uint16, not 8-bit"):
        fit_response(sixteen, TIMES[:3])
    with pytest.raises(PhotofitError, match="image 0 is float64, not 8-bit"):
        fit_response([image / 255.0 for image in small_bracket], TIMES[:3])
    with pytest.raises(PhotofitError, match="method: unknown value 'mitsunaga'"):
        fit_response(small_bracket, TIMES[:3], "mitsunaga")
    with pytest.raises(PhotofitError, match="stability needs at least 3 exposures"):
        response_stability(small_bracket[:2], TIMES[:2])


def test_a_flat_bracket_is_refused():
    """A uniform grey card seen without noise: one code per exposure, no curve."""
    sensor = replace(noisy_sensor("gamma", 2.2), full_well=None)
    images = bracket(sensor, np.full((32, 32, 3), 0.1), times=TIMES[2:4])
    with pytest.raises(PhotofitError, match="bracket: only codes .* are well exposed"):
        fit_response(images, TIMES[2:4])


@pytest.mark.parametrize("true_black", [0.0, 0.002])
def test_black_level_near_zero_is_not_biased_by_the_clip(true_black):
    """Read noise of 8 e- in a 2000 e- well (sigma 0.004) around a black level of 0 clips half
    the dark frame at 0; the mean of the rest would be biased by sigma / sqrt(2 pi) = 0.0016.
    The censored fit recovers the level within 2e-4 (its standard error here is about 8e-5:
    sigma over the square root of the ~2,500 pixels above 0)."""
    sensor = Sensor(
        full_well=2000.0, read_noise=8.0, black_level=true_black, tone_curve="linear", bit_depth=16
    )
    dark = sensor.capture(np.zeros((64, 64, 3)), np.random.default_rng(4))
    level = black_level(dark)
    naive = (dark / 65535.0).reshape(-1, 3).mean(axis=0)
    print(f"black level {true_black}: censored {level}, plain mean {naive}")
    np.testing.assert_allclose(level, true_black, atol=2e-4)
    assert np.all(naive - true_black > 5e-4)  # the bias the censored fit removes
