"""The glTF screen after an unstructured Phong fit (photofit.fit.screen): a noisy pyrender-pbr
sphere of the standard matrix whose Phong residuals look like noise now gets the gltf family
(it used to stay Phong, 0.24 deg off with no roughness), and photofit's own Phong captures are
not sent to it."""

import copy
import json
from pathlib import Path

import numpy as np
import pytest

import photofit.bench as bench
from photofit.bench.case import (
    CALIBRATIONS,
    DEFAULT_CLIP,
    _fit_geometry,
    capture_values,
    synthesise_case,
)
from photofit.bench.matrix import parse_definition
from photofit.fit import fit
from photofit.fit.lambert import fit_lambert
from photofit.fit.refine import refine
from photofit.fit.screen import screen
from photofit.geometry import sphere_surface
from tests.test_select import own_phong_capture

STANDARD = Path(bench.__file__).parent / "standard.json"


def _pbr_case(material, light, noise):
    """One case of the standard matrix: pyrender-pbr sphere, 16-bit linear, seed 0."""
    definition = copy.deepcopy(json.loads(STANDARD.read_text()))
    axes = definition["axes"]
    axes["renderer"], axes["geometry"], axes["seed"] = ["pyrender-pbr"], ["sphere"], [0]
    axes["sensor"] = axes["sensor"][:1]
    axes["material"] = [m for m in axes["material"] if m["name"] == material]
    axes["light"] = [x for x in axes["light"] if x["name"] == light]
    axes["noise"] = [x for x in axes["noise"] if x["name"] == noise]
    (case,) = parse_definition(definition, "pbr.json").cases
    return case


@pytest.mark.slow  # a 256 px pyrender render and a fit: about 2.5 CPU-s
def test_a_noisy_pbr_sphere_gets_the_gltf_family():
    """Glossy, light at 60 deg, high noise: Phong's residuals are unstructured (GGX and
    Beckmann are not fitted), the screen's gltf RSS at Phong's light is 0.88x Phong's, so gltf
    is fitted and chosen: alpha 0.2183 against pyrender's 0.2182 (0.05%), light 0.054 deg
    (Phong, without the screen: 0.236 deg, no roughness)."""
    case = _pbr_case("glossy", "60deg", "high")
    synthesised = synthesise_case(case)
    stored = capture_values(synthesised.pixels, synthesised.sensor)
    calibrate = CALIBRATIONS[case.params["calibration"]]
    linear, clipped = calibrate(stored, synthesised.sensor, clamp_radiance=True)
    geometry = _fit_geometry(synthesised.scene)
    result = fit(
        linear,
        synthesised.scene.camera,
        geometry,
        model="auto",
        clipped=clipped,
        clip=DEFAULT_CLIP.known_mask(),
    ).data
    selection = result["model_selection"]
    assert {"ggx", "beckmann"} <= set(selection["not_fitted"])  # Phong's residuals: noise
    assert "gltf" not in selection["not_fitted"]
    assert selection["chosen"] == "gltf"
    truth = np.sqrt(2.0 / (case.params["material"]["shininess"] + 2.0))
    assert result["roughness"]["alpha"] == pytest.approx(truth, rel=0.005)
    light = np.asarray(case.params["light"]["direction"], float)
    cosine = np.dot(result["light"]["direction"], light / np.linalg.norm(light))
    assert np.degrees(np.arccos(min(cosine, 1.0))) <= 0.16


@pytest.mark.parametrize("sigma, floor", [(0.002, 2.4), (0.01, 1.08)])
def test_a_phong_capture_is_not_sent_to_gltf(sigma, floor):
    """photofit's own Phong sphere (128 px): gltf's best RSS at Phong's light is 7.1x (sigma
    0.002) and 1.24x (sigma 0.01) Phong's, so the screen keeps gltf out (floors: a third of
    the margin over 1 kept, 2.4 and 1.08)."""
    image, camera, geometry = own_phong_capture(sigma)
    surface = sphere_surface(camera, geometry["centre_camera"], geometry["radius"])
    values = surface.values(image).astype(np.float64)
    normals, view = surface.normals, np.broadcast_to(surface.view, surface.normals.shape)
    start = fit_lambert(values, normals).light_direction
    phong = refine(values, normals, view, start, 30.0, robust=True)
    result = screen(phong, values, normals, view)
    assert result["ratio"] > floor
    assert result["rss"] > result["phong_rss"]
