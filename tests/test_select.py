"""Model choice under "auto": Phong first, the microfacet families only where Phong's fit leaves a
misfit (photofit.fit.select), on photofit's own Phong captures and on a Mitsuba GGX one."""

from dataclasses import replace

import numpy as np
import pytest

from photofit.fit import fit
from photofit.fit.bounds import HELD, _bounded_inverse
from photofit.fit.covariance import UNDETERMINED, lack_of_fit_covariance, positive_part
from photofit.fit.select import AFTER_PHONG, HIGHLIGHT_RULE_FAMILIES, families_not_fitted
from photofit.geometry import sphere_surface
from photofit.lobes import FAMILIES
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


# ---- a held parameter the data do not inform (alpha without a highlight) --------------------


def test_a_held_parameter_without_information_leaves_the_others_finite():
    # parameter 2 has no effect on the model (a microfacet alpha whose lobe is 0): J^T J is
    # singular, and its variance if freed is infinite; the free block's inverse is unaffected
    # (it was inf for every parameter, and inf * 0 made the sandwich NaN)
    jacobian = np.random.default_rng(0).normal(size=(400, 5))
    jacobian[:, 2] = 0.0
    matrix = jacobian.T @ jacobian
    state = np.array([0, 0, HELD, -1, 0], np.int8)  # and parameter 3 at a bound
    inverse, full = _bounded_inverse(matrix, state)
    free = np.array([0, 1, 4])
    np.testing.assert_allclose(
        inverse[np.ix_(free, free)], np.linalg.inv(matrix[np.ix_(free, free)]), rtol=1e-12
    )
    assert full[2] == np.inf
    # the informed held parameter: its variance freed alone (the Schur complement)
    alone = np.array([0, 1, 3, 4])
    assert full[3] == pytest.approx(np.linalg.inv(matrix[np.ix_(alone, alone)])[2, 2], rel=1e-10)
    # the covariance stores it as the largest float; the misfit terms keep the determined
    # parameters' parts and add nothing to it (inf * 0 made NaN on the held diagonal)
    noise = np.zeros((5, 5))
    noise[np.ix_(free, free)] = np.linalg.inv(matrix[np.ix_(free, free)])
    noise[3, 3], noise[2, 2] = full[3], UNDETERMINED
    part = positive_part(noise - 0.5 * noise)
    assert part[2, 2] == 0.0
    np.testing.assert_allclose(
        np.delete(np.delete(part, 2, 0), 2, 1),
        0.5 * np.delete(np.delete(noise, 2, 0), 2, 1),
        atol=1e-15,
    )
    padded = np.pad(noise, ((0, 7), (0, 7)))  # the per-channel rows after the five
    informed = padded.copy()
    informed[2, 2] = 1.0  # the same matrix with the parameter determined
    for rho in (1.0, 2.0):  # no excess, then some
        rms = {"ratio": rho, "residual_rms": [rho] * 3, "noise_sigma": [1.0] * 3}
        excess = lack_of_fit_covariance(padded, rms, specular=True)
        assert excess[2, 2] == 0.0 and np.all(np.isfinite(excess))
        reference = lack_of_fit_covariance(informed, rms, specular=True)
        reference[2, :] = reference[:, 2] = 0.0
        np.testing.assert_array_equal(excess, reference)


#: The families with a coated diffuse, taken on BIC alone (no highlight needed).
COATED = [name for name, (specular, _) in FAMILIES.items() if specular]
COATED = [name for name in COATED if name not in HIGHLIGHT_RULE_FAMILIES]


def mitsuba_plastic(encoding, projection, model):
    pytest.importorskip("mitsuba")
    from photofit.bench.mitsuba_check import REFLECTANCE, MitsubaCase, run_case

    case = MitsubaCase(
        {"type": "plastic", "diffuse_reflectance": REFLECTANCE}, encoding, projection, 128
    )
    return run_case(replace(case, models=(model,)))[model]


# Mitsuba's smooth plastic: its delta highlight never meets the delta light, but the substrate
# seen through the coating (the Fresnel fall-off) is the coated-diffuse families' alpha -> 0
# limit. Measured at 128 px: beckmann/ggx chosen in all six encodings and projections, light
# 0.0004-0.0103 deg, clean PSNR 75-89 dB; Lambert before (the highlight rule), 1.37-1.61 deg.
@pytest.mark.parametrize(
    "encoding, projection",
    [("float", "orthographic"), ("16-bit", "perspective"), ("8-bit-srgb", "orthographic")],
)
def test_smooth_plastic_gets_its_coated_diffuse(encoding, projection):
    result = mitsuba_plastic(encoding, projection, "auto")
    assert result["chosen"] in COATED
    assert result["light_error_deg"] < 0.03  # 0.0004 / 0.010 / 0.0099 measured
    assert result["clean_psnr_db"] > 65  # 88.6 / 75.1 / 78.4 measured


def test_a_held_alpha_keeps_the_light_cone_finite():
    # Beckmann forced on the float smooth plastic: no highlight, alpha at its bound and held,
    # J^T J singular; every variance was inf (the light's cone too) and the sandwich NaN
    pytest.importorskip("mitsuba")
    from photofit.bench.mitsuba_check import REFLECTANCE, MitsubaCase, _capture

    case = MitsubaCase({"type": "plastic", "diffuse_reflectance": REFLECTANCE}, size=128)
    stored, _, render, _ = _capture(case)
    data = fit(stored, render.camera, render.geometry, model="beckmann", saturation=None).data
    assert data["light"]["cone95_deg"] < 0.006  # 0.00196 deg measured (inf before)
    assert np.all(np.isfinite(data["diffuse_rgb"]["std"]))
    assert data["shininess"].get("std") is None or not np.isfinite(data["shininess"]["std"])
