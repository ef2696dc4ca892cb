"""The fitter: exact-model accuracy, model choice, failures with reasons, and bad input."""

import json
from pathlib import Path

import numpy as np
import pytest

from photofit.fit import fit_surface
from photofit.fit.refine import refine
from photofit.geometry import sphere_surface
from photofit.model import Light, Material, shade
from photofit.pipeline.capture import fit_capture
from photofit.synth.capture import synthesize, write_capture
from photofit.synth.scene import sphere_scene
from photofit.synth.sensor import Sensor
from tests.conftest import run_photofit

FLOAT = Sensor(bit_depth=32)


def angle_deg(a, b):
    return float(
        np.degrees(np.arccos(np.clip(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))
    )


def relative(fitted, truth):
    return np.max(np.abs(np.asarray(fitted) / np.asarray(truth) - 1.0))


def write(tmp_path, scene, renderer="scanline", sensor=FLOAT, name="cap"):
    capture = synthesize(scene, sensor, renderer)
    return write_capture(capture, str(tmp_path / name))


EXACT_CASES = [
    (
        "scanline",
        "orthographic",
        [0.3, 0.5, 0.8],
        Material(kd=0.7, ka=0.1, ks=0.4, shininess=30, surface_colour=[0.9, 0.6, 0.3]),
    ),
    (
        "pyrender-phong",
        "perspective",
        [0.0, 0.0, 1.0],
        Material(kd=0.5, ka=0.2, ks=0.6, shininess=120, surface_colour=[0.4, 0.8, 0.6]),
    ),
    (
        "pyrender-phong",
        "orthographic",
        [-0.6, 0.2, 0.5],
        Material(kd=0.8, ka=0.05, ks=0.3, shininess=8, surface_colour=[1, 1, 1]),
    ),
]


@pytest.mark.parametrize("renderer, projection, direction, material", EXACT_CASES)
def test_exact_model_captures_are_recovered(tmp_path, renderer, projection, direction, material):
    light = Light(direction=direction)
    scene = sphere_scene(material, light, 256, 256, projection=projection, fov_y_deg=35.0)
    result = fit_capture(write(tmp_path, scene, renderer), model="phong")
    assert result, result.message
    data = result.data
    assert angle_deg(data["light"]["direction"], light.direction) <= 0.01
    albedo = material.kd * material.surface_colour
    assert relative(data["diffuse_rgb"]["value"], albedo) <= 1e-3
    assert relative(data["ambient_rgb"]["value"], material.ka * material.surface_colour) <= 1e-3
    assert relative(data["specular_rgb"]["value"], material.ks * np.ones(3)) <= 1e-3
    assert abs(data["shininess"]["value"] / material.shininess - 1) <= 0.005
    assert data["coefficients"]["ks"] == pytest.approx(material.ks, rel=1e-3)


def test_lambert_surface_is_recognised_and_exact(tmp_path):
    material = Material(kd=0.8, ka=0.05, ks=0.0, surface_colour=[0.8, 0.7, 0.6])
    light = Light(direction=[0.4, 0.3, 0.87])
    result = fit_capture(write(tmp_path, sphere_scene(material, light, 200, 200)))
    assert result and result.data["model"] == "lambert"
    assert angle_deg(result.data["light"]["direction"], light.direction) <= 0.01
    assert relative(result.data["diffuse_rgb"]["value"], 0.8 * material.surface_colour) <= 1e-3
    assert "specular_rgb" not in result.data


def test_known_light_intensity_gives_absolute_coefficients(tmp_path):
    material = Material(kd=0.6, ka=0.2, ks=0.3, shininess=20, surface_colour=[1.0, 0.8, 0.6])
    light = Light(direction=[0.2, 0.3, 0.93], colour=[2.0, 2.0, 2.0], ambient=[1.5, 1.5, 1.5])
    path = write(tmp_path, sphere_scene(material, light, 200, 200))
    relative_fit = fit_capture(path, model="phong")
    absolute_fit = fit_capture(
        path, model="phong", light_colour=light.colour, ambient_colour=light.ambient
    )
    assert relative_fit.data["coefficients"]["kd"] == pytest.approx(1.2, rel=1e-3)
    assert absolute_fit.data["coefficients"]["kd"] == pytest.approx(0.6, rel=1e-3)
    assert absolute_fit.data["coefficients"]["ka"] == pytest.approx(0.2, rel=1e-3)
    assert absolute_fit.data["coefficients"]["ks"] == pytest.approx(0.3, rel=1e-3)
    assert absolute_fit.data["coefficients"]["scale"] == "absolute"


def test_noisy_fits_are_close_and_their_intervals_are_honest():
    """Exact-model data plus seeded Gaussian noise: errors near the reported uncertainty."""
    material = Material(kd=0.7, ka=0.1, ks=0.4, shininess=30, surface_colour=[0.9, 0.6, 0.3])
    light = Light(direction=[0.3, 0.5, 0.8])
    scene = sphere_scene(material, light, 128, 128)
    surface = sphere_surface(scene.camera, scene.geometry["centre_camera"], 1.0)
    clean = shade(surface.normals, surface.view, material, light)
    inside, estimates, stds = 0, [], []
    cases = 40
    for seed in range(cases):
        rng = np.random.default_rng(seed)
        noisy = clean + rng.normal(0.0, 0.01, clean.shape)
        result = fit_surface(noisy, surface.normals, surface.view, model="phong", robust=False)
        assert result, result.message
        low, high = result.data["shininess"]["ci95"]
        inside += low <= material.shininess <= high
        estimates.append(result.data["shininess"]["value"])
        stds.append(result.data["shininess"]["std"])
        assert angle_deg(result.data["light"]["direction"], light.direction) < 0.3
    assert inside >= 0.85 * cases, f"{inside}/{cases} intervals contain the truth"
    # not too wide either: the reported std against the spread of the 40 estimates, measured
    # 1.18 (0.098 against 0.083); a 40-case std is itself uncertain by about 11%
    ratio = np.mean(stds) / np.std(estimates, ddof=1)
    assert 0.67 <= ratio <= 1.5, ratio


@pytest.mark.parametrize(
    "size, fraction, seed, plain_measured, measured",
    [(128, 0.05, 0, 0.272, 0.0188), (256, 0.10, 2, 0.191, 0.0078)],
)
def test_a_robust_fit_started_at_the_plain_optimum_re_weights_until_its_weights_settle(
    size, fraction, seed, plain_measured, measured
):
    """Outliers (a share of the pixels brightened by 0.2-0.5: speckle, a reflection) and a
    robust refine started at the plain least-squares optimum (a refit's start). The fit
    settles there at once on its first weights (all 1): it must re-weight and go on, not stop.
    128 px is one stage; 256 px two, whose subsample stage settles before its scheduled
    re-weighting (R3 of session 10). The parameters are the light errors measured, in degrees
    (plain, robust); 1094016's robust fits: 0.272 and 0.052 (934b4d7's: 0.272 and passes).
    About 0.1 CPU-s.
    """
    material = Material(kd=0.7, ka=0.1, ks=0.4, shininess=30, surface_colour=[0.9, 0.6, 0.3])
    light = Light(direction=[0.3, 0.5, 0.8])
    scene = sphere_scene(material, light, size, size)
    surface = sphere_surface(scene.camera, scene.geometry["centre_camera"], 1.0)
    rng = np.random.default_rng(seed)
    values = shade(surface.normals, surface.view, material, light)
    values = values + rng.normal(0.0, 0.005, values.shape)
    outliers = rng.random(len(values)) < fraction
    values[outliers] += rng.uniform(0.2, 0.5, (int(outliers.sum()), 1))
    normals, view = surface.normals, surface.view
    plain = refine(values, normals, view, light.direction, 30.0, sample_pixels=10**9)
    robust = refine(values, normals, view, plain.light_direction, plain.shininess, robust=True)
    assert angle_deg(plain.light_direction, light.direction) > plain_measured / 3
    assert angle_deg(robust.light_direction, light.direction) < 3 * measured


@pytest.mark.parametrize(
    "image, reason",
    [
        (np.zeros((128, 128, 3)), "nothing is lit"),
        (np.ones((128, 128, 3)), "saturated"),
        (np.full((128, 128, 3), 0.4), "no shading variation"),
    ],
)
def test_degenerate_inputs_fail_with_the_reason(image, reason):
    from photofit.fit import fit

    scene = sphere_scene(Material(), Light(), 128, 128)
    result = fit(image, scene.camera, scene.geometry)
    assert not result and reason in result.message


def test_too_few_pixels_fail_with_the_reason():
    from photofit.fit import fit

    scene = sphere_scene(Material(), Light(), 128, 128)
    mask = np.zeros((128, 128), bool)
    mask[64, 60:66] = True
    image = np.random.default_rng(0).uniform(0.1, 0.5, (128, 128, 3))
    result = fit(image, scene.camera, scene.geometry, mask=mask)
    assert not result and "too few object pixels" in result.message


def fit_command(*args, cwd):
    return run_photofit("fit", *args, cwd=cwd, timeout=300)


def test_fit_command_writes_a_result(tmp_path):
    material = Material(kd=0.6, ka=0.05, ks=0.5, shininess=40, surface_colour=[0.9, 0.5, 0.2])
    sidecar = write(tmp_path, sphere_scene(material, Light(), 160, 160), name="glossy")
    result = fit_command(tmp_path / "glossy.exr", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    data = json.loads((tmp_path / "glossy_fit.json").read_text())
    assert data["schema"] == "photofit.fit" and data["schema_version"] == 1
    assert data["success"] and data["model"] == "phong"
    assert "light direction" in result.stdout
    assert Path(sidecar).exists()


def test_failed_fit_exits_1_with_the_reason(tmp_path):
    capture = synthesize(sphere_scene(Material(), Light(), 96, 96), FLOAT, "scanline")
    capture.pixels[:] = 0.0
    write_capture(capture, str(tmp_path / "black"))
    result = fit_command(tmp_path / "black.exr", cwd=tmp_path)
    assert result.returncode == 1 and "nothing is lit" in result.stdout
    assert json.loads((tmp_path / "black_fit.json").read_text())["success"] is False


def _edit_sidecar(path, edit):
    data = json.loads(Path(path).read_text())
    edit(data)
    Path(path).write_text(json.dumps(data))


BAD_FIT = {
    "sidecar not JSON": (lambda p: Path(p).write_text("{broken"), "not valid JSON"),
    "missing field": (
        lambda p: _edit_sidecar(p, lambda d: d["geometry"].pop("radius")),
        "geometry: missing field 'radius'",
    ),
    "wrong type": (
        lambda p: _edit_sidecar(p, lambda d: d.update(schema_version="one")),
        "schema_version: expected int",
    ),
    "unknown schema version": (
        lambda p: _edit_sidecar(p, lambda d: d.update(schema_version=9)),
        "schema_version: 9 is not supported",
    ),
    "extra field": (
        lambda p: _edit_sidecar(p, lambda d: d.update(colour="red")),
        "unknown field 'colour'",
    ),
    "camera of another size": (
        lambda p: _edit_sidecar(p, lambda d: d["camera"].update(width=50)),
        "says camera 50x96",
    ),
}


@pytest.mark.parametrize("case", list(BAD_FIT))
def test_bad_captures_get_one_line_naming_the_file(tmp_path, case):
    edit, expected = BAD_FIT[case]
    sidecar = write(tmp_path, sphere_scene(Material(), Light(), 96, 96))
    edit(sidecar)
    result = fit_command(tmp_path / "cap.exr", cwd=tmp_path)
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0] and "cap." in lines[0], result.stderr
    assert not (tmp_path / "cap_fit.json").exists()


def test_mask_of_another_size_and_empty_mask(tmp_path):
    import cv2

    write(tmp_path, sphere_scene(Material(), Light(), 96, 96))
    cv2.imwrite(str(tmp_path / "small.png"), np.full((40, 40), 255, np.uint8))
    cv2.imwrite(str(tmp_path / "empty.png"), np.zeros((96, 96), np.uint8))
    small = fit_command(tmp_path / "cap.exr", "--mask", tmp_path / "small.png", cwd=tmp_path)
    assert small.returncode == 2 and "mask" in small.stderr and "(40, 40)" in small.stderr
    empty = fit_command(tmp_path / "cap.exr", "--mask", tmp_path / "empty.png", cwd=tmp_path)
    assert empty.returncode == 2 and "empty" in empty.stderr


def test_image_with_nan_is_refused(tmp_path):
    capture = synthesize(sphere_scene(Material(), Light(), 96, 96), FLOAT, "scanline")
    capture.pixels[40, 40] = np.nan
    from photofit.io.images import _write_exr  # write the NaN through (write_image refuses it)

    write_capture(
        synthesize(sphere_scene(Material(), Light(), 96, 96), FLOAT, "scanline"),
        str(tmp_path / "cap"),
    )
    _write_exr(str(tmp_path / "cap.exr"), capture.pixels)
    result = fit_command(tmp_path / "cap.exr", cwd=tmp_path)
    assert result.returncode == 2 and "NaN" in result.stderr


@pytest.mark.slow  # 4.2 CPU-s measured
def test_sphere_found_in_an_image_without_sidecar(tmp_path):
    material = Material(kd=0.7, ka=0.05, ks=0.3, shininess=25, surface_colour=[0.9, 0.7, 0.5])
    light = Light(direction=[0.3, 0.4, 0.87])
    capture = synthesize(
        sphere_scene(material, light, 256, 256, margin=1.4), FLOAT, "pyrender-phong"
    )
    write_capture(capture, str(tmp_path / "cap"))
    (tmp_path / "cap.json").unlink()
    result = fit_command(tmp_path / "cap.exr", "--detect-sphere", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    data = json.loads((tmp_path / "cap_fit.json").read_text())
    circle = data["capture"]["detected_sphere_px"]
    assert circle["u"] == pytest.approx(128, abs=0.3) and circle["v"] == pytest.approx(128, abs=0.3)
    assert circle["radius"] == pytest.approx(128 / 1.4, abs=0.5)
    assert angle_deg(data["light"]["direction"], light.direction) < 0.5


def test_no_sphere_in_the_image(tmp_path):
    from photofit.io.images import write_image

    image = np.zeros((96, 96, 3), np.float32)
    image[20:70, 10:80] = 0.6  # a bright rectangle, not a circle
    write_image(tmp_path / "box.png", image)
    result = fit_command(tmp_path / "box.png", "--detect-sphere", cwd=tmp_path)
    assert result.returncode == 2 and "sphere: not found" in result.stderr
    no_sidecar = fit_command(tmp_path / "box.png", cwd=tmp_path)
    assert no_sidecar.returncode == 2 and "no sidecar" in no_sidecar.stderr


@pytest.mark.slow
def test_real_style_captures_with_the_known_sensor_undone():
    """8-bit sRGB JPEG, noise, vignetting, black level, white-balance error (50 seeds).

    The known sensor is undone (tone curve, black level, vignetting); the white-balance gains
    and the exposure stay in the identifiable products, so the truth compared with is
    exposure * gain_c * kd * C_s (and exposure * gain_c * ks).
    """
    import cv2

    from photofit.fit import fit
    from photofit.synth.capture import render_scene

    material = Material(kd=0.7, ka=0.1, ks=0.4, shininess=30, surface_colour=[0.9, 0.6, 0.3])
    light = Light(direction=[0.3, 0.5, 0.8])
    scene = sphere_scene(material, light, 256, 256)
    sensor = Sensor(
        exposure=0.9,
        gains=(1.12, 1.0, 0.88),
        vignetting=0.3,
        full_well=4000.0,
        read_noise=4.0,
        black_level=0.02,
        tone_curve="srgb",
        bit_depth=8,
        jpeg_quality=92,
    )
    radiance, _ = render_scene(scene, "pyrender-phong")
    effective = sensor.exposure * np.array(sensor.gains)
    errors = []
    for seed in range(50):
        pixels = sensor.capture(radiance, np.random.default_rng(seed))
        _, jpeg = cv2.imencode(".jpg", pixels[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 92])
        stored = cv2.imdecode(jpeg, cv2.IMREAD_UNCHANGED)[..., ::-1] / 255.0
        linear, clipped = sensor.linearize(stored, saturation=0.95)
        result = fit(linear, scene.camera, scene.geometry, model="phong", clipped=clipped)
        assert result, result.message
        data = result.data
        kd = np.array(data["diffuse_rgb"]["value"]) / (
            effective * material.kd * material.surface_colour
        )
        ks = np.array(data["specular_rgb"]["value"]) / (effective * material.ks)
        errors.append(
            [
                angle_deg(data["light"]["direction"], light.direction),
                np.max(np.abs(kd - 1)),
                abs(np.mean(ks) - 1),
                abs(data["shininess"]["value"] / material.shininess - 1),
            ]
        )
    angle, kd, ks, n = np.median(errors, axis=0)
    assert angle <= 0.3 and kd <= 0.01 and ks <= 0.05 and n <= 0.10, (angle, kd, ks, n)


def test_blinn_phong_data_is_recognised():
    """Exact Blinn-Phong pixels: the Blinn fit recovers them and auto-all prefers it."""
    from photofit.model import diffuse_factor, specular_factor

    scene = sphere_scene(Material(), Light(), 160, 160)
    surface = sphere_surface(scene.camera, scene.geometry["centre_camera"], 1.0)
    light = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
    d = diffuse_factor(light, surface.normals)
    s = specular_factor(light, surface.normals, surface.view, 60.0, lobe="blinn")
    values = np.outer(d, [0.6, 0.4, 0.2]) + [0.05, 0.04, 0.03] + np.outer(s, [0.5, 0.5, 0.5])
    result = fit_surface(values, surface.normals, surface.view, model="auto-all")
    assert result and result.data["model"] == "blinn"
    assert angle_deg(result.data["light"]["direction"], light) <= 0.01
    assert result.data["shininess"]["value"] == pytest.approx(60.0, rel=1e-3)


def test_mesh_capture_is_fitted_through_the_g_buffer():
    samples = Path(__file__).resolve().parents[1] / "samples"
    result = fit_capture(samples / "capsule.png")
    truth = json.loads((samples / "capsule.json").read_text())["truth"]
    assert result, result.message
    assert angle_deg(result.data["light"]["direction"], truth["light"]["direction"]) < 0.05
    assert result.data["shininess"]["value"] == pytest.approx(
        truth["material"]["shininess"], rel=0.01
    )
    # the outline's pixels, which mix the background in, are left out (geometry.mesh_surface):
    # the cone is 0.035 deg (70 deg with them in), the light 0.0010 deg off (0.0025)
    assert result.data["light"]["cone95_deg"] < 0.1


PBR_CASES = [
    (
        Material(kd=0.7, ka=0.1, ks=0.4, shininess=30, surface_colour=[0.9, 0.6, 0.3]),
        [0.3, 0.5, 0.8],
    ),
    (
        Material(kd=0.6, ka=0.05, ks=0.2, shininess=80, surface_colour=[0.4, 0.7, 0.9]),
        [-0.5, 0.2, 0.84],
    ),
    (
        Material(kd=0.8, ka=0.1, ks=0.0, shininess=10, surface_colour=[0.8, 0.8, 0.8]),
        [0.0, 0.6, 0.8],
    ),
]


@pytest.mark.slow  # 6.1 CPU-s a case measured (pyrender's PBR render and the fit)
@pytest.mark.parametrize("material, direction", PBR_CASES)
def test_pyrender_pbr_captures_light_and_phong_rerender(material, direction):
    """Model mismatch: pyrender's metallic-roughness shading, fitted with the notes' model."""
    from photofit.fit import fit
    from photofit.report import psnr, rerender_phong
    from photofit.synth.capture import render_scene

    light = Light(direction=direction)
    scene = sphere_scene(material, light, 256, 256)
    image, coverage = render_scene(scene, "pyrender-pbr")
    result = fit(image, scene.camera, scene.geometry, mask=coverage >= 1, saturation=0.999)
    assert result, result.message
    assert angle_deg(result.data["light"]["direction"], light.direction) <= 2.0
    rendered, mask = rerender_phong(result.data, scene.mesh, scene.camera)
    inside = mask & (coverage >= 1)
    value = psnr(image[inside], np.clip(rendered[inside], 0, 1))  # the capture clips at 1
    assert value >= 35.0, f"Phong re-render PSNR {value:.1f} dB"


@pytest.mark.slow
def test_intervals_cover_the_truth_on_real_style_captures():
    """200 seeded 8-bit sRGB captures with noise, vignetting, black level and white-balance
    error (known sensor undone): each parameter's 95% interval holds the truth 90-99% of the
    time."""
    from photofit.fit import fit
    from photofit.synth.capture import render_scene

    material = Material(kd=0.7, ka=0.1, ks=0.4, shininess=30, surface_colour=[0.9, 0.6, 0.3])
    light = Light(direction=[0.3, 0.5, 0.8])
    scene = sphere_scene(material, light, 128, 128)
    sensor = Sensor(
        exposure=0.9,
        gains=(1.12, 1.0, 0.88),
        vignetting=0.3,
        full_well=4000.0,
        read_noise=4.0,
        black_level=0.02,
        tone_curve="srgb",
        bit_depth=8,
    )
    radiance, _ = render_scene(scene, "pyrender-phong")
    effective = sensor.exposure * np.array(sensor.gains)
    truth = {
        "diffuse_rgb": effective * material.kd * material.surface_colour,
        "ambient_rgb": effective * material.ka * material.surface_colour,
        "specular_rgb": effective * material.ks,
    }
    inside = {key: np.zeros(3) for key in truth}
    shininess_inside = 0
    cases = 200
    for seed in range(cases):
        stored = sensor.capture(radiance, np.random.default_rng(seed)) / 255.0
        linear, clipped = sensor.linearize(stored, saturation=0.95)
        result = fit(linear, scene.camera, scene.geometry, model="phong", clipped=clipped)
        assert result, result.message
        for key, values in truth.items():
            low, high = np.array(result.data[key]["ci95"]).T
            inside[key] += (low <= values) & (values <= high)
        low, high = result.data["shininess"]["ci95"]
        shininess_inside += low <= material.shininess <= high
    coverage = {key: value / cases for key, value in inside.items()}
    coverage["shininess"] = shininess_inside / cases
    for value in coverage.values():
        assert np.all((0.90 <= np.asarray(value)) & (np.asarray(value) <= 0.99)), coverage
