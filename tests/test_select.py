"""Model choice under "auto": Phong first, the microfacet families only where Phong's fit leaves a
misfit (photofit.fit.select), on photofit's own Phong captures and on a Mitsuba GGX one."""

import numpy as np
import pytest

from photofit.fit import fit
from photofit.fit.select import AFTER_PHONG, families_not_fitted
from photofit.geometry import sphere_surface
from photofit.model import Light, Material, shade
from photofit.synth.scene import sphere_scene

LIGHT = Light(direction=[0.3, 0.5, 0.8])
MATERIAL = Material(kd=0.7, ka=0.1, ks=0.4, shininess=30, surface_colour=[0.9, 0.6, 0.3])


def structure(block, rms, peak=1.0):
    return {"block_ratio": block, "residual_rms": [rms, rms / 2, rms / 3], "peak": peak}


@pytest.mark.parametrize(
    "block, rms, skipped",
    [
        (1.1, 0.01, True),  # noise-like residuals (8x8-block means as white noise leaves them)
        (13.8, 2e-5, True),  # structured but tiny (the 16-bit glossy sample: 2e-5 of the peak)
        (13.8, 0.01, False),  # structured and large: the other shapes may describe it
        (3.01, 0.0011, False),  # just past both limits
    ],
)
def test_the_rule(block, rms, skipped):
    not_fitted = families_not_fitted("auto", structure(block, rms))
    assert set(not_fitted) == (set(AFTER_PHONG) if skipped else set())
    assert all(
        reason.startswith("not fitted: Phong's residuals are not structured")
        for reason in not_fitted.values()
    )


def test_only_auto_skips_and_only_with_a_noise_floor():
    assert families_not_fitted("auto-all", structure(1.0, 1e-6)) == {}
    assert families_not_fitted("phong", structure(1.0, 1e-6)) == {}
    assert families_not_fitted("auto", None) == {}  # no floor measured (a float render)
    assert families_not_fitted("auto", {**structure(1.0, 1e-6), "block_ratio": None}) == {}


def own_phong_capture(sigma, seed=0):
    """photofit's own Phong render of a sphere, 128 px, with Gaussian noise of ``sigma``."""
    scene = sphere_scene(MATERIAL, LIGHT, 128, 128)
    camera, geometry = scene.camera, scene.geometry
    surface = sphere_surface(camera, geometry["centre_camera"], geometry["radius"])
    image = np.zeros(camera.shape + (3,))
    image.reshape(-1, 3)[surface.pixels] = shade(surface.normals, surface.view, MATERIAL, LIGHT)
    image += np.random.default_rng(seed).normal(0.0, sigma, image.shape)
    return np.clip(image, 0.0, None), camera, geometry


@pytest.mark.parametrize("sigma", [0.002, 0.02])
def test_a_phong_capture_does_not_pay_for_the_microfacet_families(sigma):
    image, camera, geometry = own_phong_capture(sigma)
    auto = fit(image, camera, geometry, model="auto", saturation=None).data
    selection = auto["model_selection"]
    assert selection["chosen"] == "phong"
    assert set(selection["candidates"]) == {"lambert", "phong"}
    assert set(selection["not_fitted"]) == set(AFTER_PHONG)
    # the fit is Phong's own: what --model phong gives
    phong = fit(image, camera, geometry, model="phong", saturation=None).data
    np.testing.assert_array_equal(auto["light"]["direction"], phong["light"]["direction"])
    for block in ("diffuse_rgb", "ambient_rgb", "specular_rgb", "shininess"):
        np.testing.assert_array_equal(auto[block]["value"], phong[block]["value"])
    # auto-all still compares every family
    every = fit(image, camera, geometry, model="auto-all", saturation=None).data
    assert set(AFTER_PHONG) <= set(every["model_selection"]["candidates"])
    assert "not_fitted" not in every["model_selection"]


@pytest.mark.parametrize("encoding", ["16-bit", "8-bit-srgb"])
def test_a_mitsuba_ggx_capture_still_gets_its_microfacet_lobe(encoding):
    # Mitsuba's rough plastic, GGX alpha 0.2: Phong leaves structured residuals (measured at
    # 256 px: 8x8-block ratio 29-30, RMS 1.2e-2, 35.6 dB), so GGX and Beckmann are fitted
    # and GGX is chosen, as before the rule
    pytest.importorskip("mitsuba")
    from photofit.bench.mitsuba_check import REFLECTANCE, MitsubaCase, _capture

    case = MitsubaCase(
        {
            "type": "roughplastic",
            "distribution": "ggx",
            "alpha": 0.2,
            "diffuse_reflectance": REFLECTANCE,
        },
        encoding,
        "orthographic",
        128,
    )
    stored, sensor, render, _ = _capture(case)
    result = fit(
        stored,
        render.camera,
        render.geometry,
        model="auto",
        tone_curve=sensor.tone_curve,
        saturation=0.95,
    )
    assert result, result.message
    selection = result.data["model_selection"]
    assert "not_fitted" not in selection
    assert set(AFTER_PHONG) <= set(selection["candidates"])
    assert selection["chosen"] == "ggx"
    assert result.data["roughness"]["alpha"] == pytest.approx(0.2, rel=0.1)
