"""Property tests (hypothesis) on the model, the rasterizer and the fitter."""

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from photofit.camera import OrthographicCamera, look_at
from photofit.fit import fit_surface
from photofit.geometry import sphere_surface
from photofit.mesh import icosphere
from photofit.model import Light, Material, normalize, shade
from photofit.raster import FrameBuffers, project_mesh, rasterize, render

FAST = settings(
    max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
unit = (
    st.tuples(*[st.floats(-1, 1)] * 3)
    .filter(lambda v: 0.1 < np.linalg.norm(v))
    .map(lambda v: np.array(v) / np.linalg.norm(v))
)
facing = unit.filter(lambda v: v[2] > 0.35)  # lights the camera-facing half well enough
material = st.builds(
    Material,
    kd=st.floats(0.05, 1),
    ka=st.floats(0.0, 0.5),
    ks=st.floats(0.05, 1),
    shininess=st.floats(2, 200),
    surface_colour=st.tuples(*[st.floats(0.1, 1)] * 3).map(np.array),
)


@FAST
@given(normal=unit, light=unit, view=unit, mat=material)
def test_model_is_finite_and_non_negative_for_unit_inputs(normal, light, view, mat):
    colour = shade(normal, view, mat, Light(direction=light))
    assert np.all(np.isfinite(colour)) and np.all(colour >= 0)


@FAST
@given(rx=st.floats(-180, 180), ry=st.floats(-180, 180), size=st.integers(24, 80))
def test_rasterizer_covers_each_pixel_once_per_layer_at_any_pose(rx, ry, size):
    from scipy.spatial.transform import Rotation

    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("xy", [rx, ry], degrees=True).as_matrix()
    mesh = icosphere(2).transformed(pose)
    camera = OrthographicCamera.fit_extent(size, size, 1.2, pose=look_at([0, 0, 3.0]))
    counts = []
    for cull in ("back", "front"):
        buffers = FrameBuffers(size, size, count_coverage=True)
        counts.append(rasterize(project_mesh(mesh, camera), camera, cull, buffers).coverage.copy())
    assert counts[0].max() == 1 and np.array_equal(counts[0], counts[1])
    image = render(mesh, camera, Material(ks=0.5), Light()).image
    assert np.all(np.isfinite(image))


SCENE_CAMERA = OrthographicCamera.fit_extent(48, 48, 1.1, pose=look_at([0, 0, 3.0]))
SURFACE = sphere_surface(SCENE_CAMERA, [0.0, 0.0, -3.0], 1.0)


def exact_values(mat, light):
    return shade(SURFACE.normals, SURFACE.view, mat, light)


@settings(FAST, max_examples=80)
@given(light=facing, mat=material)
@example(
    light=np.array([1.0, 1.0, 5.0]) / np.sqrt(27.0),  # found by a random run once
    mat=Material(
        kd=0.125, ka=0.0, ks=1.0, shininess=2.0, surface_colour=np.array([1.0, 0.5, 0.125])
    ),
)
def test_exact_model_data_the_intervals_contain_the_truth(light, mat):
    result = fit_surface(
        exact_values(mat, Light(direction=light)),
        SURFACE.normals,
        SURFACE.view,
        model="phong",
        robust=False,
    )
    if not result:  # a failure with a reason is allowed; a confident wrong answer is not
        assert result.message
        return
    data = result.data
    truth = {"diffuse_rgb": mat.kd * mat.surface_colour, "specular_rgb": mat.ks * np.ones(3)}
    for key, values in truth.items():
        low, high = np.array(data[key]["ci95"]).T
        assert np.all((low <= values) & (values <= high)), (key, low, values, high)
    angle = np.degrees(np.arccos(np.clip(np.dot(data["light"]["direction"], light), -1, 1)))
    assert angle <= data["light"]["cone95_deg"] + 1e-9


@FAST
@given(light=facing, mat=material, axis=unit, angle=st.floats(-40, 40))
def test_rotating_the_scene_rotates_the_fitted_light(light, mat, axis, angle):
    from scipy.spatial.transform import Rotation

    rotation = Rotation.from_rotvec(np.radians(angle) * axis).as_matrix()
    values = exact_values(mat, Light(direction=light))
    first = fit_surface(values, SURFACE.normals, SURFACE.view, model="phong", robust=False)
    turned = fit_surface(
        values, SURFACE.normals @ rotation.T, SURFACE.view @ rotation.T, model="phong", robust=False
    )
    # the same data turned: a fit that holds must hold turned (a failure with a reason is
    # test_exact_model_data_...'s case; hypothesis refuses a run where it always fails)
    assume(first)
    assert turned, turned.message
    expected = rotation @ np.array(first.data["light"]["direction"])
    got = np.array(turned.data["light"]["direction"])
    assert np.degrees(np.arccos(np.clip(expected @ got, -1, 1))) < 1e-3


@FAST
@given(light=facing, scale=st.floats(0.1, 10))
def test_scaling_the_image_scales_the_diffuse_coefficients(light, scale):
    mat = Material(kd=0.6, ka=0.1, ks=0.0, surface_colour=np.array([0.9, 0.6, 0.3]))
    values = exact_values(mat, Light(direction=light))
    base = fit_surface(values, SURFACE.normals, SURFACE.view, model="lambert")
    scaled = fit_surface(values * scale, SURFACE.normals, SURFACE.view, model="lambert")
    assert base and scaled
    np.testing.assert_allclose(
        scaled.data["diffuse_rgb"]["value"],
        scale * np.array(base.data["diffuse_rgb"]["value"]),
        rtol=1e-6,
    )


def test_normalize_is_idempotent():
    v = normalize(np.random.default_rng(3).normal(size=(50, 3)))
    np.testing.assert_allclose(normalize(v), v, atol=1e-15)


def _other_data(kind, mat, light, offset, noise, seed):
    """Pixels of the notes' model or of others: Lambert, black shadows, Blinn-Phong, an
    over-subtracted black level, seeded noise."""
    from photofit.model import diffuse_factor, specular_factor

    if kind == "lambert":
        mat = Material(kd=mat.kd, ka=mat.ka, ks=0.0, surface_colour=mat.surface_colour)
    if kind == "black shadows":
        mat = Material(
            kd=mat.kd, ka=0.0, ks=mat.ks, shininess=mat.shininess, surface_colour=mat.surface_colour
        )
    if kind == "blinn":
        d = diffuse_factor(light, SURFACE.normals)
        s = specular_factor(light, SURFACE.normals, SURFACE.view, mat.shininess, lobe="blinn")
        values = (
            np.outer(d, mat.kd * mat.surface_colour)
            + mat.ka * mat.surface_colour
            + mat.ks * s[:, None]
        )
    else:
        values = exact_values(mat, Light(direction=light))
    rng = np.random.default_rng(seed)
    return values - offset + rng.normal(0.0, noise, values.shape)


@pytest.mark.slow  # 26.5 CPU-s measured (60 hypothesis examples, each a fit, auto often)
@settings(FAST, max_examples=60)
@given(
    kind=st.sampled_from(["phong", "lambert", "black shadows", "blinn"]),
    light=unit.filter(lambda v: v[2] > -0.3),
    mat=material,
    offset=st.sampled_from([0.0, 0.0, 0.05]),
    noise=st.sampled_from([0.0, 0.01]),
    seed=st.integers(0, 2**16),
    model=st.sampled_from(["auto", "lambert", "phong", "blinn"]),
    vignetting=st.sampled_from([None, 0.0, 0.3]),
)
# nothing lit above a 0.05 offset: the fit fails, and must not warn from a singular covariance
@example(
    kind="lambert",
    light=np.array([0.0, 1.0, 0.0]),
    mat=Material(kd=0.5, ka=0.0, ks=1.0, shininess=2.0, surface_colour=[0.125] * 3),
    offset=0.05,
    noise=0.0,
    seed=0,
    model="auto",
    vignetting=0.0,
)
def test_no_fitted_coefficient_is_ever_negative(
    kind, light, mat, offset, noise, seed, model, vignetting
):
    """kd, ka, ks >= 0 over random captures, the notes' model's and others', whatever model is
    fitted, with and without a vignetting (the fit's gain profiled: photofit.fit.gain); a
    coefficient at 0 is marked at its bound with an interval from 0."""
    from photofit.fit.gain import gain_basis

    values = _other_data(kind, mat, light, offset, noise, seed)
    extra = {}
    if vignetting is not None:
        rows, cols = np.divmod(SURFACE.pixels, SCENE_CAMERA.width)
        q = gain_basis(rows, cols, SCENE_CAMERA.height, SCENE_CAMERA.width)
        values = values * (1.0 - vignetting * q)[:, None]
        extra = {"gain_basis": q, "pixel_rc": (rows, cols)}
    result = fit_surface(values, SURFACE.normals, SURFACE.view, model=model, **extra)
    if not result:
        assert result.message
        return
    data = result.data
    for key in ("diffuse_rgb", "ambient_rgb", "specular_rgb"):
        if key not in data:
            continue
        block = data[key]
        assert min(block["value"]) >= 0.0, (key, block["value"])
        for value, bound, (low, _) in zip(
            block["value"], block.get("at_bound", [None] * 3), block["ci95"], strict=True
        ):
            assert (bound == "lower") == (value == 0.0) and (bound != "lower" or low == 0.0)
    coefficients = data["coefficients"]
    assert coefficients["kd"] >= 0 and coefficients["ka"] >= 0 and coefficients.get("ks", 0) >= 0
