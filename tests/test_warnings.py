"""Each warning of fit.json: a capture that triggers it and one that must not."""

import json

import cv2
import numpy as np
import pytest

from photofit.fit import fit
from photofit.geometry import sphere_surface
from photofit.model import Light, Material, shade
from photofit.pipeline.capture import fit_capture
from photofit.synth.capture import synthesize, write_capture
from photofit.synth.scene import sphere_scene
from photofit.synth.sensor import Sensor

LIGHT = Light(direction=[0.3, 0.5, 0.8])
GLOSSY = Material(kd=0.6, ka=0.05, ks=0.4, shininess=30, surface_colour=[0.9, 0.6, 0.3])


def capture(
    material=GLOSSY, size=128, exposure=0.85, offset=0.0, vignetting=0.0, sigma=0.004, seed=0
):
    """An 8-bit linear capture of the notes' model, with optional unmodelled effects."""
    scene = sphere_scene(material, LIGHT, size, size)
    surface = sphere_surface(
        scene.camera, scene.geometry["centre_camera"], scene.geometry["radius"]
    )
    values = exposure * shade(surface.normals, surface.view, material, LIGHT) + offset
    if vignetting:
        rows, cols = np.divmod(surface.pixels, size)
        r2 = ((rows - size / 2) ** 2 + (cols - size / 2) ** 2) / (size / 2) ** 2
        values = values * (1 - vignetting * r2)[:, None]
    values = values + np.random.default_rng(seed).normal(0, sigma, values.shape)
    image = np.zeros((size, size, 3))
    image.reshape(-1, 3)[surface.pixels] = np.round(np.clip(values, 0, 1) * 255) / 255
    return image, scene


def unit(v):
    return np.asarray(v, float) / np.linalg.norm(v)


def codes(image, scene, **kwargs):
    result = fit(image, scene.camera, scene.geometry, **kwargs)
    assert result, result.message
    return {w["code"]: w for w in result.data["warnings"]}


def test_a_clean_capture_has_no_warnings():
    assert codes(*capture()) == {}


def test_clipped_highlight():
    warning = codes(*capture(exposure=1.6))["highlight_clipped"]
    assert 0 < warning["fraction"] <= 1 and warning["pixels"] > 0
    assert f"{warning['fraction']:.0%}" in warning["message"]


def test_parameter_at_bound_and_optimum_outside():
    found = codes(*capture(offset=-0.08), model="phong")
    assert "ambient R/G/B at 0" in found["parameter_at_bound"]["parameters"]
    assert found["optimum_outside_bounds"]["z"] > 3
    mild = codes(
        *capture(
            material=Material(kd=0.6, ka=0.0, ks=0.4, shininess=30, surface_colour=[0.9, 0.6, 0.3])
        ),
        model="phong",
    )
    assert "optimum_outside_bounds" not in mild  # ka's truth is 0: at the bound, not past it


def test_structured_residuals_say_where():
    """A vignetting (30% at the image's half width) the fit is told not to model, against the
    same capture without it."""
    warning = codes(*capture(vignetting=0.3), vignetting=False)["residuals_structured"]
    assert warning["ratio"] > 3 and warning["where"]
    assert "residuals_structured" not in codes(*capture(), vignetting=False)


def jpeg(image, quality=92):
    """The image stored as a JPEG (OpenCV, 4:2:0 chroma) and read back."""
    _, stored = cv2.imencode(
        ".jpg",
        np.round(image * 255).astype(np.uint8)[..., ::-1],
        [cv2.IMWRITE_JPEG_QUALITY, quality],
    )
    return cv2.imdecode(stored, cv2.IMREAD_UNCHANGED)[..., ::-1] / 255.0


def test_jpeg_block_noise_is_not_structure():
    """A JPEG of the exact model: its 8x8 blocks' means are 7x what the white-noise floor leaves
    in them, but their power does not grow from 8 to 32 px blocks (0.49-1.15 over seeds 0-3);
    the same JPEG with the 30% vignetting left unmodelled grows it 2.56-2.61, and warns."""
    image, scene = capture()
    assert "residuals_structured" not in codes(jpeg(image), scene, vignetting=False)
    image, scene = capture(vignetting=0.3)
    warning = codes(jpeg(image), scene, vignetting=False)["residuals_structured"]
    assert warning["ratio"] > 3 and warning["scale_growth"] > 1.8


@pytest.mark.slow  # 3.8 CPU-s measured (5.2 before the gain was profiled only in contention)
def test_vignetting_fitted():
    """The same vignetting, fitted: 1 - 0.3 (d / half width)^2 is 1 + a q with a = -0.6 (q
    over the half diagonal^2); the residuals are then unstructured. The clean capture has no
    such warning (test_a_clean_capture_has_no_warnings)."""
    found = codes(*capture(vignetting=0.3))
    warning = found["vignetting_fitted"]
    assert abs(warning["a"] + 0.6) < 0.03 and warning["std"] < 0.01, warning
    assert "residuals_structured" not in found
    # the model chosen with it: Phong (without it a microfacet lobe takes part of the gain)
    result = fit(
        *capture(vignetting=0.3)[:1], *[getattr(capture()[1], k) for k in ("camera", "geometry")]
    )
    assert result.data["model"] == "phong" and result.data["vignetting"]["kept"]
    # GGX, chosen without the gain, keeps none; Phong can win with one (its subsample's profile
    # predicts RSS 0.545 against GGX's 2.26) and is profiled in full; Lambert, Oren-Nayar (25.6,
    # 25.8), Beckmann (1.57) and glTF (0.97, against Phong's 0.54 by then) cannot, and their
    # profiles end after the subsample (fit.gain_keep.gains_in_contention)
    vignetting = result.data["vignetting"]
    assert vignetting["models_compared_with_it"] == ["ggx", "phong"], vignetting
    assert vignetting["models_out_of_contention"] == ["beckmann", "gltf", "lambert", "oren-nayar"]


def test_too_few_pixels_near_the_highlight():
    sharp = Material(kd=0.6, ka=0.05, ks=0.6, shininess=900, surface_colour=[0.9, 0.6, 0.3])
    warning = codes(*capture(material=sharp, size=64), model="phong")
    assert warning["highlight_underdetermined"]["pixels"] < 25
    assert "highlight_underdetermined" not in codes(*capture(), model="phong")


@pytest.mark.parametrize("encoding_given", [True, False])
def test_tone_curve_assumed_unless_the_sidecar_says(tmp_path, encoding_given):
    scene = sphere_scene(GLOSSY, LIGHT, 96, 96)
    sidecar = write_capture(
        synthesize(
            scene, Sensor(bit_depth=16, tone_curve="linear", full_well=20000.0), "scanline", seed=0
        ),
        str(tmp_path / "cap"),
    )
    if not encoding_given:
        path = tmp_path / "cap.json"
        data = json.loads(path.read_text())
        del data["image"]["encoding"]
        path.write_text(json.dumps(data))
    result = fit_capture(sidecar)
    assert result, result.message
    found = {w["code"] for w in result.data["warnings"]}
    assert ("tone_curve_assumed" in found) is not encoding_given


@pytest.mark.slow  # 8.3 CPU-s measured
def test_tone_curve_assumed_for_an_image_without_sidecar(tmp_path, monkeypatch):
    from photofit.io.images import write_image
    from photofit.pipeline import capture as capture_module
    from photofit.pipeline.capture import fit_detected_sphere

    image, _ = capture(material=Material(kd=0.7, ka=0.1, ks=0.0, surface_colour=[1, 1, 1]))
    write_image(str(tmp_path / "ball.png"), image.astype(np.float32), bit_depth=8)
    assumed = fit_detected_sphere(str(tmp_path / "ball.png"))  # the circle's refits: dense
    monkeypatch.setattr(capture_module, "SPARSE_RADIUS_PX", 0.0)  # ... and on a quarter
    told = fit_detected_sphere(str(tmp_path / "ball.png"), tone_curve="srgb")
    assert assumed and told
    assert "tone_curve_assumed" in {w["code"] for w in assumed.data["warnings"]}
    assert "tone_curve_assumed" not in {w["code"] for w in told.data["warnings"]}
    # the detected circle's error widens the light's cone (photofit.fit.geometry_term)
    assert 0 < assumed.data["light"]["cone95_geometry_deg"] <= assumed.data["light"]["cone95_deg"]
    light = told.data["light"]
    assert 0 < light["cone95_geometry_deg"] <= light["cone95_deg"]
    error = np.degrees(np.arccos(min(1.0, told.light_direction @ unit(LIGHT.direction))))
    assert error < light["cone95_deg"], (error, light)
    from photofit_cli.fit import _light_interval

    # the summary of the session-7 Mitsuba photograph (fit photo.png --detect-sphere)
    measured = {"angle_std_deg": 0.056, "cone95_deg": 0.11, "cone95_noise_deg": 0.0054}
    text = _light_interval({**measured, "cone95_geometry_deg": 0.109})
    assert text.endswith("the misfit term and the detected circle (0.11° alone)"), text
