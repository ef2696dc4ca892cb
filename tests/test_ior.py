"""The coating's index of refraction (#13): a given material constant of the Fresnel lobes, passed
to the kernels at run time, with the rough coating's transmittance table at that index."""

import json

import numpy as np
import pytest

from photofit.coating import AIR_IOR, MITSUBA_IOR, coating, current_ior
from photofit.errors import PhotofitError
from photofit.fit import fit_surface
from photofit.io import load_material
from photofit.io.material import write_material
from photofit.lobes import evaluate
from photofit.lobes._fresnel import MITSUBA_ETA, dielectric_fresnel
from photofit.lobes.medium import coating_medium, transmittance_at
from photofit.lobes.rough_coated import TABLES
from photofit.lobes.rough_transmittance import LOG_ALPHA_NODES, MU_NODES, directional_albedo
from photofit.model import Material
from photofit.synth.mitsuba_notes import notes_bsdf
from tests.conftest import run_photofit

LIGHT = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
RHO, AMBIENT, SIGMA = np.array([0.6, 0.5, 0.4]), np.array([0.03, 0.02, 0.02]), 0.35


def _sphere_points(count=64):
    """Normals of an orthographic unit sphere's pixels (count x count), view +z."""
    u = (np.arange(count) + 0.5) / count * 2.0 - 1.0
    x, y = np.meshgrid(u, -u)
    inside = x * x + y * y < 0.97
    normals = np.stack([x[inside], y[inside], np.sqrt(1.0 - x[inside] ** 2 - y[inside] ** 2)], 1)
    return normals, np.broadcast_to([0.0, 0.0, 1.0], normals.shape).copy()


def _values(family_lobes, alpha, ior, normals, view):
    specular, diffuse = family_lobes
    out = evaluate(LIGHT, normals, view, specular, diffuse, alpha, ior=ior)
    return np.outer(out[:, 0], RHO) + AMBIENT + SIGMA * out[:, 3][:, None]


def test_the_default_is_mitsubas_plastic_and_the_stored_table():
    assert current_ior() == MITSUBA_IOR == 1.49
    assert MITSUBA_IOR / AIR_IOR == MITSUBA_ETA  # the same float as before the option
    eta, table = coating_medium(4 + 8 * 3)  # Beckmann with the rough-coated diffuse
    assert eta == MITSUBA_ETA
    assert np.array_equal(table, TABLES[1])
    normals, view = _sphere_points(16)
    for specular in ("ggx", "beckmann"):
        default = evaluate(LIGHT, normals, view, specular, "rough-coated", 0.2)
        assert np.array_equal(
            default, evaluate(LIGHT, normals, view, specular, "rough-coated", 0.2, ior=1.49)
        )
        with coating(1.49):
            assert np.array_equal(
                default, evaluate(LIGHT, normals, view, specular, "rough-coated", 0.2)
            )


def test_the_coating_is_scoped_and_checked():
    with coating(1.33) as index:
        assert index == current_ior() == 1.33
        with coating(None):  # None leaves the current one
            assert current_ior() == 1.33
    assert current_ior() == MITSUBA_IOR
    for bad in (0.5, float("nan"), float("inf"), 3.5, "glass", True):
        with pytest.raises(PhotofitError, match=r"^ior: "), coating(bad):
            pass
    with pytest.raises(PhotofitError, match=r"^ior: "):
        Material(ior=0.5).validate()


def test_a_table_at_another_index_is_the_integral_at_that_index():
    table = transmittance_at("ggx", 1.33)
    assert not table.flags.writeable
    eta = 1.33 / AIR_IOR
    # the 96 x 48 quadrature against the 96 x 96 one: measured within 6e-5 (GGX) at 1.49
    for i, j in ((10, 20), (32, 40), (50, 63), (64, 5)):
        alpha = float(np.exp(LOG_ALPHA_NODES[i]))
        fine = directional_albedo(MU_NODES[j], alpha, "ggx", transmitted=True, eta=eta)
        assert table[i, j] == pytest.approx(fine, abs=3e-4)
    # at alpha 0.01 the rough coating is the smooth one, 1 - F at this index (measured 1e-3
    # at 1.49 for cosines above 0.25)
    smooth = 1 - np.array([dielectric_fresnel(mu, eta)[0] for mu in MU_NODES[16:]])
    assert np.abs(table[0, 16:] - smooth).max() < 1e-3
    # water reflects less than polypropylene, so it lets more light through a smooth-ish
    # coating (alpha <= 0.2, cosines >= 0.25; at large alpha and grazing light the refracted
    # ray's masking turns it round)
    rows, cols = LOG_ALPHA_NODES <= np.log(0.2), MU_NODES >= 0.25
    assert np.all(table[rows][:, cols] > TABLES[0][rows][:, cols])


def test_the_fresnel_lobes_depend_on_the_index_and_the_others_do_not():
    normals, view = _sphere_points(16)
    for specular, diffuse in (("ggx", "rough-coated"), ("beckmann", "coated")):
        low = evaluate(LIGHT, normals, view, specular, diffuse, 0.2, ior=1.33)
        high = evaluate(LIGHT, normals, view, specular, diffuse, 0.2, ior=1.7)
        assert np.abs(low[:, [0, 3]] - high[:, [0, 3]]).max() > 1e-3
    for specular, diffuse in (("phong", "lambert"), ("gltf", "lambert")):
        value = 20.0 if specular == "phong" else 0.2
        low = evaluate(LIGHT, normals, view, specular, diffuse, value, ior=1.33)
        assert np.array_equal(low, evaluate(LIGHT, normals, view, specular, diffuse, value))


def test_the_derivatives_at_another_index_are_the_values_slopes():
    normals, view = _sphere_points(12)
    t1 = np.cross(LIGHT, [1.0, 0.0, 0.0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(LIGHT, t1)
    h = 1e-6
    for specular in ("ggx", "beckmann"):
        out = evaluate(
            LIGHT, normals, view, specular, "rough-coated", 0.3, ior=1.7, tangents=(t1, t2)
        )
        for k, t in ((1, t1), (2, t2)):
            plus = evaluate(
                np.cos(h) * LIGHT + np.sin(h) * t,
                normals,
                view,
                specular,
                "rough-coated",
                0.3,
                ior=1.7,
            )
            minus = evaluate(
                np.cos(h) * LIGHT - np.sin(h) * t,
                normals,
                view,
                specular,
                "rough-coated",
                0.3,
                ior=1.7,
            )
            for column, value in ((k, 0), (k + 3, 3)):
                numeric = (plus[:, value] - minus[:, value]) / (2 * h)
                np.testing.assert_allclose(out[:, column], numeric, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(
    "family, lobes, alpha",
    [("ggx", ("ggx", "rough-coated"), 0.2), ("beckmann", ("beckmann", "rough-coated"), 0.1)],
)
def test_a_fit_given_the_index_recovers_its_sphere_exactly(family, lobes, alpha):
    normals, view = _sphere_points(64)
    values = _values(lobes, alpha, 1.33, normals, view)
    with coating(1.33):
        result = fit_surface(values, normals, view, model=family)
    assert result, result.message
    data = result.data
    error = np.degrees(np.arccos(np.clip(np.dot(data["light"]["direction"], LIGHT), -1, 1)))
    assert error <= 0.01  # below arccos resolution (0.0) measured
    assert data["roughness"]["alpha"] == pytest.approx(alpha, rel=1e-3)  # 1e-10 measured
    assert data["roughness"]["ior"] == 1.33
    np.testing.assert_allclose(data["specular_rgb"]["value"], SIGMA, rtol=1e-3)
    # the physical ks is sigma over the peak F0(1.33) / (4 pi alpha^2)
    f0 = ((1.33 / AIR_IOR - 1) / (1.33 / AIR_IOR + 1)) ** 2
    np.testing.assert_allclose(
        data["roughness"]["ks_physical_rgb"], SIGMA * 4 * np.pi * alpha**2 / f0, rtol=1e-3
    )
    # the same pixels fitted at the default 1.49 land elsewhere (the index matters)
    wrong = fit_surface(values, normals, view, model=family).data
    wrong_error = np.degrees(np.arccos(np.clip(np.dot(wrong["light"]["direction"], LIGHT), -1, 1)))
    assert wrong_error > 0.015  # 0.049 (GGX) and 0.071 deg (Beckmann) measured


def test_the_material_carries_its_index_to_files_renders_and_mitsuba(tmp_path):
    material = Material(
        ks=0.3,
        diffuse_lobe="rough-coated",
        specular_lobe="ggx",
        lobe_parameters={"alpha": 0.2},
        ior=1.33,
    ).validate()
    assert material.to_dict()["ior"] == 1.33
    assert "ior" not in Material().to_dict()  # the default keeps the old files and case ids
    path = tmp_path / "water.json"
    write_material(path, material)
    assert json.loads(path.read_text())["ior"] == 1.33
    assert load_material(path).ior == 1.33
    assert notes_bsdf(material)["int_ior"] == 1.33
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"schema": "photofit.material", "schema_version": 2, "ior": 0.5}))
    with pytest.raises(PhotofitError, match="ior"):
        load_material(bad)


@pytest.mark.parametrize("value, says", [("0.5", "must be in"), ("nan", "finite")])
def test_a_bad_ior_flag_is_one_line_naming_it(tmp_path, value, says):
    commands = (
        ["fit", tmp_path / "none.png"],
        ["lights", tmp_path / "none", "-o", tmp_path / "out"],
        ["synth", "-o", tmp_path / "x.png"],
    )
    for command in commands:
        done = run_photofit(*command, "--ior", value, cwd=tmp_path)
        assert done.returncode == 2
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and "--ior" in lines[0] and says in lines[0], done.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("distribution, ior", [("ggx", 1.33), ("beckmann", 1.7)])
def test_mitsubas_substrate_at_another_index_is_the_rough_coated_lobe(distribution, ior):
    # roughplastic with no specular part at int_ior 1.33 / 1.7: rho T(n.l) T(n.v) n.l with T
    # at that index (the 1.49 table leaves 1.2e-2 and 5.7e-3 of the peak, measured)
    from photofit.geometry import sphere_surface
    from photofit.synth.mitsuba_render import render_mitsuba_sphere

    bsdf = {
        "type": "roughplastic",
        "distribution": distribution,
        "alpha": 0.3,
        "diffuse_reflectance": 0.6,
        "specular_reflectance": 0.0,
        "int_ior": ior,
    }
    r = render_mitsuba_sphere(bsdf, LIGHT, 96)
    surface = sphere_surface(r.camera, r.geometry["centre_camera"], 1.0, edge_margin_px=0)
    value = surface.values(r.image)[:, 0].astype(float)
    misfit = {}
    for given in (ior, MITSUBA_IOR):
        d = evaluate(
            LIGHT, surface.normals, surface.view, distribution, "rough-coated", 0.3, ior=given
        )[:, 0]
        misfit[given] = np.abs(value - (d @ value) / (d @ d) * d).max() / value.max()
    # 1.1e-3 (GGX 1.33) and 2.2e-3 (Beckmann 1.7) of the peak measured at the right index
    assert misfit[ior] < 4e-3
    assert misfit[MITSUBA_IOR] > 2 * misfit[ior]


def test_a_mitsuba_plastic_of_water_is_fitted_with_its_index():
    # Beckmann alpha 0.3, int_ior 1.33, 16-bit with noise, 128 px: the README's 0.27 deg case
    from photofit.bench.mitsuba_check import REFLECTANCE, MitsubaCase, _angle_deg, _capture
    from photofit.fit import fit

    case = MitsubaCase(
        {
            "type": "roughplastic",
            "distribution": "beckmann",
            "alpha": 0.3,
            "diffuse_reflectance": REFLECTANCE,
            "int_ior": 1.33,
        },
        "16-bit",
        size=128,
    )
    stored, sensor, render, _ = _capture(case)
    errors = {}
    for given in (1.33, None):
        result = fit(
            stored,
            render.camera,
            render.geometry,
            model="beckmann",
            tone_curve=sensor.tone_curve,
            saturation=0.95,
            ior=given,
        )
        assert result, result.message
        data = result.data
        errors[given] = _angle_deg(data["light"]["direction"], case.light)
        if given is not None:
            assert data["assumed"]["ior"] == data["roughness"]["ior"] == 1.33
            assert data["roughness"]["alpha"] == pytest.approx(0.3, rel=4e-3)  # +0.12% measured
            # the physical ks is Mitsuba's specular_reflectance 1 times E = pi: 1.1-1.3% measured
            # (at the default 1.49 it reads 0.53 pi: ks and F0 come only as their product)
            np.testing.assert_allclose(data["roughness"]["ks_physical_rgb"], np.pi, rtol=0.04)
    assert errors[1.33] < 0.03  # 0.0092 deg measured
    assert errors[None] > 0.15  # 0.261 deg measured at the default 1.49


def test_the_benchmarks_ior_grid_gives_each_sphere_its_index():
    from photofit.bench.mitsuba_check import ior_cases

    cases = ior_cases(64)
    assert len(cases) == 24 and {c.bsdf["int_ior"] for c in cases} == {1.33, 1.49, 1.7}
    assert len({(c.name, c.encoding) for c in cases}) == 24  # the index is in the case's name
    assert all(c.models == ("auto",) and c.size == 64 for c in cases)
