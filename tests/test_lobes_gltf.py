"""The glTF lobe (photofit.lobes.gltf) is pyrender's metallic-roughness shader: its formula
written again from pyrender's mesh.frag in numpy; pyrender-pbr renders equal to it pixel by
pixel with the camera's own view vectors (parallel under an orthographic camera: the renderer's
patched mesh.frag; toward the eye under a perspective one), and a fit of one (fixed seed, no
noise)."""

from pathlib import Path

import numpy as np
import pytest

from photofit.errors import PhotofitError
from photofit.fit.lambert import fit_lambert
from photofit.fit.refine import initial_shininess, refine
from photofit.geometry import sphere_surface
from photofit.lobes import LOBES, evaluate
from photofit.lobes.gltf import F0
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


GLOSSY = Material(kd=0.6, ka=0.05, ks=0.4, shininess=40, surface_colour=[0.9, 0.5, 0.2])
LIGHT = Light(direction=[0.25, 0.43, 0.87])
#: pbr_material's GGX alpha for shininess 40: sqrt(2 / 42) (roughnessFactor its square root).
ALPHA = (2.0 / 42.0) ** 0.5


def _pbr_sphere(projection):
    """A pyrender-pbr glossy sphere (160 px): its pixels, exact normals and view vectors."""
    from photofit.synth.capture import render_scene

    scene = sphere_scene(GLOSSY, LIGHT, 160, 160, projection=projection)
    image, coverage = render_scene(scene, "pyrender-pbr")
    centre = np.asarray(scene.geometry["centre_camera"], float)
    surface = sphere_surface(
        scene.camera, centre, 1.0, (coverage >= 1) & np.all(image < 0.999, axis=-1)
    )
    view = np.broadcast_to(surface.view, surface.normals.shape)
    return surface.values(image).astype(np.float64), surface.normals, view


def _mesh_frag_pixels(normals, view):
    """pyrender's whole metallic-roughness pixel for a dielectric under one directional light
    (intensity pi, pyrender_scene's), with photofit's gltf lobe as its specular term:
    pi c (n_l (1 - F(V.H)) c_diff / pi + s) + base * ambient, c_diff = base (1 - F0)."""
    light = np.asarray(LIGHT.direction, float)
    spec = evaluate(light, normals, view, "gltf", "lambert", ALPHA)[:, 3]
    spec = spec * LOBES["gltf"].scale_at(ALPHA)
    half = unit(light + view)
    fresnel = F0 + (1.0 - F0) * (1.0 - np.sum(view * half, -1)) ** 5
    nl = np.clip(normals @ light, 0.001, 1.0)
    base = np.clip(np.asarray(GLOSSY.surface_colour) * GLOSSY.kd, 0.0, 1.0)
    colour = np.clip(np.asarray(LIGHT.colour, float), 0.0, None)
    diffuse = (nl * (1.0 - fresnel))[:, None] * base * (1.0 - F0) / np.pi
    return np.pi * colour * (diffuse + spec[:, None]) + base * np.asarray(LIGHT.ambient) * GLOSSY.ka


def test_orthographic_pbr_pixels_are_the_lobe_with_parallel_views():
    """Orthographic: the render equals the gltf lobe on the camera's parallel view vectors, rms
    3.5e-5 of a 0.72 peak. Without the renderer's mesh.frag patch (pyrender's point eye 3 radii
    away) the rms is 8.6e-3, so this fails unless the patch is applied."""
    values, normals, view = _pbr_sphere("orthographic")
    assert np.allclose(view, [0.0, 0.0, 1.0])
    error = values - _mesh_frag_pixels(normals, view)
    assert np.sqrt(np.mean(error**2)) <= 2e-4


def test_perspective_pbr_pixels_are_the_lobe_toward_the_eye():
    """Perspective: pyrender's own shader, unchanged, whose view vectors point at the eye, as
    the perspective camera's are."""
    values, normals, view = _pbr_sphere("perspective")
    assert np.ptp(view, axis=0).max() > 0.1
    error = values - _mesh_frag_pixels(normals, view)
    assert np.sqrt(np.mean(error**2)) <= 2e-4


def test_the_view_patch_replaces_three_lines_or_raises():
    """parallel_view_source on the installed pyrender's mesh.frag: the directional, point and
    spot lights' view vector, each; a shader without those three lines is an error."""
    import pyrender

    from photofit.synth.pyrender_render import POINT_VIEW, parallel_view_source

    source = (Path(pyrender.__file__).parent / "shaders" / "mesh.frag").read_text()
    patched = parallel_view_source(source, [0.0, 0.0, 2.0])
    assert POINT_VIEW not in patched
    assert patched.count("vec3 v = vec3(0.0, 0.0, 1.0)") == 3
    with pytest.raises(PhotofitError, match="2 view-vector lines"):
        parallel_view_source(source.replace(POINT_VIEW, "vec3 v = vec3(0.0)", 1), [0, 0, 1])


def test_a_pyrender_pbr_render_is_described_exactly():
    """An orthographic pyrender-pbr glossy sphere (alpha 0.218) fitted with the gltf family on
    the camera's parallel view vectors: the light to 0.02 deg, alpha to 1%."""
    values, normals, view = _pbr_sphere("orthographic")
    fitted = _fit(values, normals, view)
    assert _angle(fitted.light_direction, LIGHT.direction) <= 0.02
    alpha = LOBES["gltf"].shape.from_slot(fitted.shininess)
    assert alpha == pytest.approx(ALPHA, rel=0.01)
