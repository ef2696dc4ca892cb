"""Chart detection where cv2.mcc alone goes wrong, and look-alikes that must stay refused.

The captures are the CLI's ``--preset real-style`` camera with the ``response`` tone curve (a
strong shoulder) under the CLI's default light (ambient 1): the chart's irradiance is about 1.8,
so the white patch clips. On such captures mcc finds the chart but puts its grid a row off and
mirrored; the old detector then sampled outside the image ("a chart too small to sample: 0
pixels in a patch"). Each case below failed that way before the chart's placement was searched
on the lattice of patches (module docstring of photofit.calibrate.chart).
"""

from dataclasses import replace

import numpy as np
import pytest

from photofit.calibrate.chart import detect_chart, patch_values
from photofit.calibrate.colour import fit_colour_correction
from photofit.calibrate.levels import clipped_mask
from photofit.calibrate.tone import encode
from photofit.camera import framing_camera
from photofit.errors import PhotofitError
from photofit.io.images import read_image
from photofit.mesh import icosphere
from photofit.model import Light, Material
from photofit.synth.capture import synthesize, write_capture
from photofit.synth.chart import chart_albedos
from photofit.synth.scene import Scene, sphere_scene
from photofit.synth.sensor import Sensor, response_decode

MATERIAL = Material(kd=0.8, ka=0.1)  # the CLI's defaults
# the CLI's real-style preset with --tone-curve response
SENSOR = Sensor(
    exposure=0.9,
    gains=(1.12, 1.0, 0.88),
    vignetting=0.3,
    full_well=4000.0,
    read_noise=4.0,
    black_level=0.02,
    tone_curve="response",
    bit_depth=8,
    jpeg_quality=92,
)
WHITE, NEUTRAL_8 = 18, 19

# name: (size, exposure, light direction, sphere centre in the frame, margin)
CASES = {
    "the report's capture at 256 px": (256, 0.9, (0.3, 0.5, 0.8), None, 2.0),
    "brighter, 384 px": (384, 1.5, (0.3, 0.5, 0.8), None, 2.0),
    "light from the camera": (256, 0.9, (0.0, 0.0, 1.0), None, 2.0),
    "chart in the top-left corner": (256, 0.9, (0.3, 0.5, 0.8), (0.6, -0.2), 1.1),
}


def capture(tmp_path, size, exposure, light_dir, centre, margin, chart=True, tone_curve=None):
    """Synthesize (scanline), write as JPEG, read back: stored values and the chart's truth."""
    light = Light(direction=light_dir, colour=[1.0, 1.0, 1.0], ambient=[1.0, 1.0, 1.0])
    sensor = replace(SENSOR, exposure=exposure, tone_curve=tone_curve or SENSOR.tone_curve)
    if centre is None:
        scene = sphere_scene(MATERIAL, light, size, size, margin=margin, subdivisions=4)
    else:  # the camera framed on the origin, the sphere off to one side: another corner free
        camera = framing_camera(size, size, (0.0, 0.0, 0.0), 1.0, margin=margin)
        mesh = icosphere(4, 1.0, (centre[0], centre[1], 0.0))
        scene = Scene(mesh, {"kind": "sphere"}, camera, MATERIAL, light)
    made = synthesize(scene, sensor, renderer="scanline", chart=chart, seed=0)
    stored, _ = read_image(write_capture(made, str(tmp_path / "cap")).replace(".json", ".jpg"))
    return stored, made.sidecar["truth"].get("chart")


def true_centres(truth):
    return np.array(
        [
            [(x0 + x1) / 2, (y0 + y1) / 2]
            for x0, y0, x1, y1 in (p["box_px"] for p in truth["patches"])
        ]
    )


@pytest.fixture(scope="module", params=sorted(CASES))
def clipped_chart(request, tmp_path_factory):
    stored, truth = capture(tmp_path_factory.mktemp("clipped"), *CASES[request.param])
    return request.param, stored, truth


@pytest.fixture(scope="module")
def reported(tmp_path_factory):
    """The report's capture (256 px) and its detection."""
    stored, truth = capture(
        tmp_path_factory.mktemp("reported"), *CASES["the report's capture at 256 px"]
    )
    return stored, truth, detect_chart(stored, where="t.jpg")


def test_a_chart_with_clipped_bright_patches_is_found(clipped_chart):
    name, stored, truth = clipped_chart
    white = truth["patches"][WHITE]["box_px"]
    # the case is what it says: the white patch is clipped (most of it at the top code)
    patch = stored[white[1] + 2 : white[3] - 2, white[0] + 2 : white[2] - 2]
    assert np.mean(patch.max(axis=-1) >= 254 / 255) > 0.5, name
    detection = detect_chart(stored, where=name)
    np.testing.assert_allclose(detection.centres, true_centres(truth), atol=1.0, err_msg=name)
    np.testing.assert_allclose(detection.corners, truth["corners_px"], atol=1.0, err_msg=name)
    for k, p in enumerate(truth["patches"]):  # every region clear of its patch's edge pixels
        x0, y0, x1, y1 = p["box_px"]
        clear = np.zeros(stored.shape[:2], bool)
        clear[y0 + 1 : y1 - 1, x0 + 1 : x1 - 1] = True
        mask = detection.region_mask(k, stored.shape)
        assert mask.sum() >= 9 and not (mask & ~clear).any(), (name, p["name"])
    assert detection.refined >= 20, name


def test_clipped_patches_are_left_out_and_the_rest_calibrate(reported):
    stored, _, detection = reported
    linear = response_decode(stored) - SENSOR.black_level  # the camera's curve, known here
    values = patch_values(linear, detection, clipped=clipped_mask(stored, 0.99, 2))
    left_out = np.flatnonzero(np.isnan(values).any(axis=1))
    assert WHITE in left_out and NEUTRAL_8 in left_out
    assert len(left_out) <= 12  # the shoulder saturates some bright colours' red channel too
    correction = fit_colour_correction(values)
    assert np.isnan(correction.delta_e[WHITE])
    # measured 1.31 mean, 2.12 max: the shoulder leaves ~4 % per code at the top of the range,
    # and vignetting (0.3) shades the chart in its corner unevenly
    print(
        f"left out {[chart_albedos()[1][k] for k in left_out]}; CIEDE2000 mean "
        f"{correction.delta_e_mean:.2f} max {correction.delta_e_max:.2f}"
    )
    assert correction.delta_e_mean <= 2.0
    assert correction.delta_e_max <= 3.5
    # no colour matrix in this camera: the gains undo its white-balance error (measured 3 %)
    np.testing.assert_allclose(
        correction.gains, SENSOR.gains[1] / np.array(SENSOR.gains), rtol=0.06
    )


TRANSFORMS = {  # image transform, and where it takes a point (x, y) of a w x h image
    "turned 90": (lambda a: np.rot90(a, 1), lambda x, y, w, h: (y, w - x)),
    "turned 180": (lambda a: np.rot90(a, 2), lambda x, y, w, h: (w - x, h - y)),
    "turned 270": (lambda a: np.rot90(a, 3), lambda x, y, w, h: (h - y, x)),
    "mirrored left-right": (lambda a: a[:, ::-1], lambda x, y, w, h: (w - x, y)),
    "mirrored up-down": (lambda a: a[::-1], lambda x, y, w, h: (x, h - y)),
    "transposed": (lambda a: a.transpose(1, 0, 2), lambda x, y, w, h: (y, x)),
}


@pytest.mark.parametrize("transform", sorted(TRANSFORMS))
def test_a_turned_or_mirrored_chart_is_labelled_patch_by_patch(reported, transform):
    stored, truth, _ = reported
    turn, move = TRANSFORMS[transform]
    height, width = stored.shape[:2]
    detection = detect_chart(np.ascontiguousarray(turn(stored)), where=transform)
    expected = np.array([move(x, y, width, height) for x, y in true_centres(truth)])
    np.testing.assert_allclose(detection.centres, expected, atol=1.0, err_msg=transform)


def grid_image(colours, seed, pitch=30):
    """A 6x4 grid of squares of the given stored colours on a dark card, a little noise."""
    image = np.full((4 * pitch + 40, 6 * pitch + 40, 3), 0.08)
    for k, colour in enumerate(colours):
        row, col = divmod(k, 6)
        y, x = 20 + row * pitch, 20 + col * pitch
        image[y + 4 : y + pitch - 4, x + 4 : x + pitch - 4] = colour
    noise = np.random.default_rng(seed).normal(0.0, 0.01, image.shape)
    return np.clip(image + noise, 0.0, 1.0)


def test_a_grid_with_the_charts_neutral_row_but_other_colours_is_refused():
    chart = encode(chart_albedos()[0], "srgb")
    # control: the chart's own colours in place make a chart
    assert detect_chart(grid_image(chart, 0), where="chart.png").refined >= 20
    # the chart's neutral row (white at the bottom left, as on the chart) under the chart's
    # other 18 colours shuffled (odd seeds) or random colours (even seeds): the neutral ladder
    # alone let all of these through
    for seed in range(6):
        rng = np.random.default_rng(seed)
        colours = chart.copy()
        colours[:18] = chart[:18][rng.permutation(18)] if seed % 2 else rng.uniform(0, 1, (18, 3))
        with pytest.raises(PhotofitError, match=r"^grid\.png: no ColorChecker found$"):
            detect_chart(grid_image(colours, seed), where="grid.png")


@pytest.mark.parametrize("name", ["astronaut", "chelsea", "coffee", "rocket"])
def test_photographs_without_a_chart_are_refused(name):
    import cv2
    import skimage.data

    photo = getattr(skimage.data, name)()[..., :3].astype(float) / 255.0
    photo = cv2.resize(
        photo, (photo.shape[1] // 2, photo.shape[0] // 2), interpolation=cv2.INTER_AREA
    )
    for turned in (photo, np.rot90(photo), photo[:, ::-1]):
        with pytest.raises(PhotofitError, match=rf"^{name}: no ColorChecker found$"):
            detect_chart(np.ascontiguousarray(turned), where=name)


def test_a_real_style_capture_without_a_chart_is_refused(tmp_path):
    stored, _ = capture(tmp_path, 256, 1.5, (0.3, 0.5, 0.8), None, 2.0, chart=False)
    with pytest.raises(PhotofitError, match=r"^plain\.jpg: no ColorChecker found$"):
        detect_chart(stored, where="plain.jpg")


def test_a_chart_saturated_almost_everywhere_is_refused_saying_why(tmp_path):
    stored, _ = capture(tmp_path, 256, 4.0, (0.3, 0.5, 0.8), None, 2.0, tone_curve="srgb")
    with pytest.raises(
        PhotofitError,
        match=r"^over\.jpg: no ColorChecker found \(only \d of 24 "
        r"patches unsaturated, 8 needed .*exposure\)$",
    ):
        detect_chart(stored, where="over.jpg")
