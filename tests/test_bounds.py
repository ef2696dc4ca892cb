"""Physical bounds inside the estimator: kd, ka, ks >= 0 by a bounded solve, n in its range,
coefficients at a bound reported as such, and model choice at the edges."""

import numpy as np
import pytest
from scipy.optimize import nnls

from photofit.fit import fit_surface
from photofit.fit.bounds import nonnegative_gram_solve
from photofit.geometry import sphere_surface
from photofit.model import Light, Material, shade
from photofit.pipeline.capture import fit_capture
from photofit.synth.capture import synthesize, write_capture
from photofit.synth.scene import sphere_scene
from photofit.synth.sensor import Sensor

SCENE = sphere_scene(Material(), Light(), 96, 96)
SURFACE = sphere_surface(SCENE.camera, SCENE.geometry["centre_camera"], 1.0)


@pytest.mark.parametrize("seed", range(20))
def test_bounded_gram_solve_is_scipys_nnls(seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(40, 3)) @ np.diag(rng.uniform(0.1, 3, 3))
    y = a @ rng.normal(size=3) + rng.normal(0, 0.3, 40)
    x = nonnegative_gram_solve(a.T @ a, a.T @ y)
    reference, _ = nnls(a, y)
    np.testing.assert_allclose(x, reference, atol=1e-9)
    assert np.all(x >= 0)


def test_free_variables_are_not_bounded():
    a = np.column_stack([np.ones(10), np.arange(10.0)])
    y = -3.0 + 0.5 * np.arange(10.0)
    x = nonnegative_gram_solve(a.T @ a, a.T @ y, bounded=[False, True])
    np.testing.assert_allclose(x, [-3.0, 0.5], atol=1e-12)


def _values(material, light, offset=0.0, noise=0.0, seed=0):
    clean = shade(SURFACE.normals, SURFACE.view, material, light)
    return clean + offset + np.random.default_rng(seed).normal(0, noise, clean.shape)


def test_negative_offset_holds_ambient_at_zero_with_a_one_sided_interval():
    """A black level subtracted twice: the unbounded ambient would be -0.03; bounded it is 0,
    reported at its bound with a one-sided interval, not counted in BIC, and the fit says the
    unbounded optimum lies far outside."""
    material = Material(kd=0.7, ka=0.0, ks=0.0, surface_colour=[0.9, 0.6, 0.3])
    values = _values(material, Light(direction=[0.3, 0.4, 0.87]), offset=-0.03, noise=0.002)
    result = fit_surface(values, SURFACE.normals, SURFACE.view, model="lambert")
    assert result, result.message
    ambient = result.data["ambient_rgb"]
    assert ambient["value"] == [0.0, 0.0, 0.0]
    assert ambient["at_bound"] == ["lower"] * 3
    assert all(low == 0.0 and high > 0 for low, high in ambient["ci95"])
    assert result.data["model_selection"]["candidates"]["lambert"]["parameters"] == 2 + 3
    codes = [w["code"] for w in result.data["warnings"]]
    assert "parameter_at_bound" in codes and "optimum_outside_bounds" in codes


def test_free_coefficients_carry_no_bound_mark():
    material = Material(kd=0.7, ka=0.1, ks=0.4, shininess=30, surface_colour=[0.9, 0.6, 0.3])
    values = _values(material, Light(direction=[0.3, 0.4, 0.87]), noise=0.002)
    result = fit_surface(values, SURFACE.normals, SURFACE.view, model="phong")
    assert result, result.message
    for key in ("diffuse_rgb", "ambient_rgb", "specular_rgb", "shininess"):
        assert "at_bound" not in result.data[key]
    assert result.data["warnings"] == []


def test_lambert_data_fitted_as_phong_holds_ks_at_zero_or_n_at_one():
    material = Material(kd=0.7, ka=0.05, ks=0.0, surface_colour=[0.8, 0.7, 0.6])
    values = _values(material, Light(direction=[0.3, 0.4, 0.87]), noise=0.003, seed=3)
    result = fit_surface(values, SURFACE.normals, SURFACE.view, model="phong")
    assert result, result.message
    specular = result.data["specular_rgb"]
    assert min(specular["value"]) >= 0.0
    assert (
        specular.get("at_bound")
        or result.data["shininess"].get("at_bound")
        or max(specular["value"]) < 0.01
    ), specular
    auto = fit_surface(values, SURFACE.normals, SURFACE.view)
    assert auto and auto.data["model"] == "lambert"


def test_small_lambert_jpeg_is_fitted_as_lambert(tmp_path):
    """The issue's case: a 64x64 Lambert sphere stored as an 8-bit sRGB JPEG."""
    material = Material(kd=0.8, ka=0.05, ks=0.0, surface_colour=[0.8, 0.7, 0.6])
    sensor = Sensor(
        bit_depth=8, tone_curve="srgb", full_well=4000.0, read_noise=2.0, jpeg_quality=85
    )
    for seed in range(3):
        scene = sphere_scene(material, Light(direction=[0.4, 0.3, 0.87]), 64, 64)
        path = write_capture(
            synthesize(scene, sensor, "scanline", seed=seed), str(tmp_path / f"lambert{seed}")
        )
        result = fit_capture(path)
        assert result and result.data["model"] == "lambert", result.data.get("model")


def test_matte_sphere_capture_is_lambert_and_succeeds(tmp_path):
    material = Material(kd=0.6, ka=0.02, ks=0.0, surface_colour=[1.0, 1.0, 1.0])
    sensor = Sensor(bit_depth=16, tone_curve="linear", full_well=20000.0, read_noise=3.0)
    scene = sphere_scene(material, Light(direction=[-0.3, 0.2, 0.93]), 160, 160)
    path = write_capture(synthesize(scene, sensor, "scanline", seed=1), str(tmp_path / "matte"))
    result = fit_capture(path)
    assert result and result.data["model"] == "lambert"
    assert min(result.data["ambient_rgb"]["value"]) >= 0.0
