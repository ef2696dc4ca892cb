"""The glTF lobe (photofit.lobes.gltf) is pyrender's metallic-roughness shader: its formula
written again from pyrender's mesh.frag in numpy, and a fit of a pyrender-pbr render with
the view vectors that shader uses (fixed seed, no noise)."""

import numpy as np
import pytest

from photofit.fit.lambert import fit_lambert
from photofit.fit.refine import initial_shininess, refine
from photofit.geometry import sphere_surface
from photofit.lobes import LOBES, evaluate
from photofit.model import Light, Material
from photofit.synth.scene import sphere_scene

RNG = np.random.default_rng(5)


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def mesh_frag_specular(light, normals, view, roughness):
    """pyrender 0.1.45 shaders/mesh.frag, compute_brdf's specular term times n_l."""
    h = unit(light + view)
    nl = np.clip(normals @ light, 0.001, 1.0)
    nv = np.clip(np.abs(np.sum(normals * view, -1)), 0.001, 1.0)
    nh = np.clip(np.sum(normals * h, -1), 0.0, 1.0)
    vh = np.clip(np.sum(view * h, -1), 0.0, 1.0)
    f = 0.04 + 0.96 * np.clip(1.0 - vh, 0.0, 1.0) ** 5
    k = (roughness + 1.0) ** 2 / 8.0
    g = nv / (nv * (1.0 - k) + k) * nl / (nl * (1.0 - k) + k)
    a2 = roughness**4
    d = a2 / (np.pi * (nh * nh * (a2 - 1.0) + 1.0) ** 2)
    return nl * f * g * d / (4.0 * nl * nv + 0.001)


@pytest.mark.parametrize("roughness", [0.2, 0.47, 0.8])
def test_gltf_lobe_is_pyrenders_shader(roughness):
    normals = unit(RNG.normal(size=(500, 3)) * [1, 1, 0.5] + [0, 0, 0.6])
    view = unit(RNG.normal(size=(500, 3)) * 0.3 + [0, 0, 1])
    light = unit(np.array([0.3, -0.4, 0.8]))
    alpha = roughness**2
    lobe = LOBES["gltf"]
    value = evaluate(light, normals, view, "gltf", "lambert", alpha)[:, 3] * lobe.scale_at(alpha)
    expected = mesh_frag_specular(light, normals, view, roughness)
    assert np.abs(value - expected).max() <= 1e-12 * expected.max()
    assert (normals @ light <= 0).any() and value[normals @ light <= 0].max() > 0  # the clamp


def _fit(values, normals, view):
    """The single-image fitter's gltf family: Lambert start, slot grid, robust LM."""
    start = fit_lambert(values, normals).light_direction
    slot = initial_shininess(values, normals, view, start, lobe="gltf")
    return refine(values, normals, view, start, slot, robust=True, lobe="gltf")


def _angle(a, b):
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))))


def test_a_pyrender_pbr_render_is_described_exactly():
    """pyrender-pbr sphere (glossy: roughnessFactor (2/42)^(1/4), alpha 0.218), fitted with the
    gltf family on the view vectors pyrender's shader uses: toward the camera's position, also
    for an orthographic camera. The light to 0.02 deg, alpha to 1%."""
    from photofit.synth.capture import render_scene

    material = Material(kd=0.6, ka=0.05, ks=0.4, shininess=40, surface_colour=[0.9, 0.5, 0.2])
    light = Light(direction=[0.25, 0.43, 0.87])
    scene = sphere_scene(material, light, 160, 160)
    image, coverage = render_scene(scene, "pyrender-pbr")
    centre = np.asarray(scene.geometry["centre_camera"], float)
    surface = sphere_surface(scene.camera, centre, 1.0, (coverage >= 1)
                             & np.all(image < 0.999, axis=-1))
    values = surface.values(image).astype(np.float64)
    points = centre + surface.normals
    view = -points / np.linalg.norm(points, axis=1, keepdims=True)  # the camera at the origin
    fitted = _fit(values, surface.normals, view)
    angle = _angle(fitted.light_direction, light.direction)
    assert angle <= 0.02
    alpha = LOBES["gltf"].shape.from_slot(fitted.shininess)
    assert alpha == pytest.approx((2.0 / 42.0) ** 0.5, rel=0.01)
    # with the parallel view an orthographic camera has, the same render is 0.1-0.3 deg off
    parallel = _fit(values, surface.normals, np.broadcast_to(surface.view, view.shape))
    assert _angle(parallel.light_direction, light.direction) > 5 * angle
