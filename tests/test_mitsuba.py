"""Mitsuba 3 as an independent renderer: its camera is photofit's exactly, its diffuse sphere is
fitted to the issue's targets, and the current fitter's figures on its glossy BSDFs are held
(the baseline that microfacet lobes must beat)."""

import json
import sys
from dataclasses import replace

import numpy as np
import pytest
from photofit_cli.main import main

from photofit import PhotofitError
from photofit.bench.mitsuba_check import REFLECTANCE, MitsubaCase, run_case
from photofit.camera import OrthographicCamera, PerspectiveCamera, look_at
from photofit.fit import fit
from photofit.geometry import mesh_surface, sphere_surface
from photofit.mesh import icosphere
from photofit.model import Light, Material
from photofit.pipeline.capture import fit_capture
from photofit.synth.mitsuba_render import (
    _mitsuba,
    check_bsdf,
    render_mitsuba,
    render_mitsuba_light_set,
    render_mitsuba_sphere,
)
from photofit.synth.scene import Scene, _sphere_geometry, mesh_scene, pose_matrix

L = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
DIFFUSE = {"type": "diffuse", "reflectance": REFLECTANCE}


def lambert(normals, light, reflectance):
    return np.clip(normals @ light, 0, None)[:, None] * np.asarray(reflectance, float)


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
@pytest.mark.parametrize("size", [64, (80, 60), (60, 80)])
def test_diffuse_sphere_is_lambert_at_every_pixel_centre(projection, size):
    r = render_mitsuba_sphere(DIFFUSE, L, size, projection)
    surface = sphere_surface(r.camera, r.geometry["centre_camera"], 1.0, edge_margin_px=0)
    assert np.array_equal(surface.mask, r.mask)  # same pixels covered, to the last one
    # E = pi: radiance = reflectance * cos, float32 rounding only
    assert np.abs(surface.values(r.image) - lambert(surface.normals, L, REFLECTANCE)).max() < 1e-4
    assert np.all(r.image[~r.mask] == 0)


@pytest.mark.parametrize(
    "camera",
    [
        OrthographicCamera(
            100,
            80,
            30.0,
            33.0,
            cx=47.3,
            cy=44.1,
            pose=look_at([2, 1.5, 2.5], [0.1, 0.2, -0.1], [0.2, 1, 0]),
        ),
        PerspectiveCamera(
            100,
            80,
            90.0,
            90.0,
            cx=53.6,
            cy=37.2,
            pose=look_at([2, 1.5, 2.5], [0.1, 0.2, -0.1], [0.2, 1, 0]),
        ),
    ],
)
def test_any_pose_and_principal_point(camera):
    light = np.array([-0.2, 0.4, 0.7]) / np.linalg.norm([-0.2, 0.4, 0.7])
    centre = [0.1, 0.2, -0.1]
    scene = Scene(
        icosphere(0, 0.8, centre),
        _sphere_geometry(camera, centre, 0.8),
        camera,
        Material(),
        Light(direction=light),
    )
    image, coverage = render_mitsuba(scene, {"type": "diffuse", "reflectance": 0.7})
    surface = sphere_surface(camera, scene.geometry["centre_camera"], 0.8, edge_margin_px=0)
    assert np.array_equal(surface.mask, coverage > 0.5)
    assert (
        np.abs(surface.values(image)[:, 0] - 0.7 * np.clip(surface.normals @ light, 0, None)).max()
        < 1e-4
    )


# The diffuse targets: light <= 0.01 deg, albedo <= 0.2%, in every encoding and
# projection. Measured at 256 px (photofit bench mitsuba): light 1e-5 deg (float),
# 0.0033 / 0.0033 deg (ortho 16-bit / 8-bit sRGB), 0.0007 / 0.0011 deg (perspective); albedo
# 1e-5 % (float), 0.009-0.021 %.
@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
@pytest.mark.parametrize("encoding", ["float", "16-bit", "8-bit-srgb"])
def test_diffuse_targets(projection, encoding):
    row = run_case(MitsubaCase(DIFFUSE, encoding, projection, 256, models=("lambert",)))
    result = row["lambert"]
    assert result["success"]
    assert result["light_error_deg"] <= 0.01
    assert result["albedo_error_pct"] <= 0.2
    # against Mitsuba's noise-free radiance: 139 dB (float), 77-80 dB (noisy) measured at 128 px
    assert result["clean_psnr_db"] >= (120 if encoding == "float" else 65)
    if encoding == "float":  # noise-free: exact to the solver's precision
        assert result["light_error_deg"] < 1e-3 and result["albedo_error_pct"] < 1e-3


# The targets on Mitsuba's glossy spheres at 128 px, under auto: BIC picks the
# microfacet family of the BSDF's own distribution (a microfacet family over Phong), light
# <= 0.2 deg (8-bit 0.4), re-render PSNR against Mitsuba's noise-free radiance >= 40 dB, alpha
# within 10%. Measured (light deg, clean PSNR dB, alpha error %) in each row; the light is held
# to 3x its measured error (at least 0.005 deg), the PSNR to 9.5 dB under it (3x the RMSE).
# Before (Phong first, the highlight rule on every family) the smooth plastic was Lambert at
# 1.37 deg (Lambert). At 256 px, 60 such cases (x 3 encodings x 2 projections): 60/60 met.
def rough(kind, distribution, alpha):
    extra = {"diffuse_reflectance": REFLECTANCE} if kind == "roughplastic" else {"material": "Al"}
    return {"type": kind, "distribution": distribution, "alpha": alpha, **extra}


ORTHO, PERSP = "orthographic", "perspective"
GLOSSY = [
    (rough("roughplastic", "ggx", 0.05), "float", ORTHO, 0.0008, 99.4),  # alpha -0.02%
    (rough("roughplastic", "ggx", 0.1), "float", ORTHO, 0.0039, 87.9),  # -0.06%
    (rough("roughplastic", "ggx", 0.2), "float", ORTHO, 0.0045, 79.4),  # -0.17%
    (rough("roughplastic", "ggx", 0.4), "float", ORTHO, 0.0027, 81.4),  # -0.8%
    (rough("roughplastic", "beckmann", 0.05), "float", ORTHO, 0.0001, 120.2),  # 0.0%
    (rough("roughplastic", "beckmann", 0.1), "float", ORTHO, 0.0007, 98.5),  # 0.0%
    (rough("roughplastic", "beckmann", 0.2), "float", ORTHO, 0.0008, 75.9),  # -0.01%
    (rough("roughplastic", "beckmann", 0.4), "float", ORTHO, 0.0012, 67.3),  # 0.6%
    (rough("roughconductor", "ggx", 0.1), "float", ORTHO, 0.0000, 152.3),  # 0.0%
    (rough("roughconductor", "ggx", 0.3), "float", ORTHO, 0.0000, 145.6),  # 0.0%
    (rough("roughplastic", "ggx", 0.1), "8-bit-srgb", ORTHO, 0.0014, 77.7),  # 0.01%
    (rough("roughconductor", "ggx", 0.1), "8-bit-srgb", ORTHO, 0.0071, 76.1),  # -0.44%
    (rough("roughplastic", "beckmann", 0.2), "16-bit", PERSP, 0.0096, 73.8),  # 0.03%
    (rough("roughplastic", "ggx", 0.4), "8-bit-srgb", PERSP, 0.0247, 74.4),  # -0.87%
]


@pytest.mark.parametrize("bsdf, encoding, projection, light_deg, psnr_db", GLOSSY)
def test_glossy_targets(bsdf, encoding, projection, light_deg, psnr_db):
    case = MitsubaCase(bsdf, encoding, projection, size=128, models=("auto",))
    result = run_case(case)["auto"]
    assert result["success"]
    assert result["chosen"] == bsdf["distribution"]
    assert result["light_error_deg"] <= min(
        max(3 * light_deg, 0.005), 0.4 if "8" in encoding else 0.2
    )
    assert result["clean_psnr_db"] >= max(psnr_db - 9.5, 40.0)
    assert abs(result["alpha_error_pct"]) <= 10.0


# Neither is a family photofit fits: the principled BSDF (a GGX specular over a Disney diffuse)
# at 128 px, measured (chosen, light deg, clean PSNR dB): roughness 0.3 glTF, 0.0026, 68.0;
# roughness 0.6 GGX, 0.222, 41.2 (the light 0.245 and 36.9 dB with Phong before).
@pytest.mark.parametrize("roughness, light_deg, psnr_db", [(0.3, 0.0026, 68.0), (0.6, 0.222, 41.2)])
def test_principled_baseline(roughness, light_deg, psnr_db):
    bsdf = {"type": "principled", "base_color": REFLECTANCE, "roughness": roughness}
    result = run_case(MitsubaCase(bsdf, size=128, models=("auto",)))["auto"]
    assert result["success"]
    assert result["light_error_deg"] <= max(3 * light_deg, 0.005)
    assert result["clean_psnr_db"] >= psnr_db - 9.5


def walter_microfacet(normals, view, light, alpha, distribution):
    r"""Radiance of a perfect rough mirror (F = 1) under E = pi, written from Walter et al. 2007:
    :math:`L = \pi D(h) G_1(v) G_1(l) / (4\,n\cdot v)` with :math:`\alpha` as given (not
    squared), separable Smith masking, and Walter's rational approximation of Beckmann's G1."""
    half = view + light
    half /= np.linalg.norm(half, axis=-1, keepdims=True)
    nh = np.clip(np.sum(normals * half, -1), 1e-12, 1)
    nv, nl = np.sum(normals * view, -1), np.sum(normals * light, -1)
    lit = (nl > 0) & (nv > 0)
    nv, nl = np.where(lit, nv, 1), np.where(lit, nl, 1)
    if distribution == "ggx":
        d = alpha**2 / (np.pi * (nh**2 * (alpha**2 - 1) + 1) ** 2)

        def g1(c):
            return 2 / (1 + np.sqrt(1 + alpha**2 * (1 - c**2) / c**2))
    else:
        d = np.exp(-(1 - nh**2) / (nh**2 * alpha**2)) / (np.pi * alpha**2 * nh**4)

        def g1(c):
            b = c / (alpha * np.sqrt(np.maximum(1 - c**2, 1e-300)))
            return np.where(
                b < 1.6, (3.535 * b + 2.181 * b**2) / (1 + 2.276 * b + 2.577 * b**2), 1.0
            )

    return np.where(lit, np.pi * d * g1(nv) * g1(nl) / (4 * nv), 0)


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
@pytest.mark.parametrize("distribution, alpha", [("ggx", 0.1), ("beckmann", 0.3)])
def test_roughconductor_is_walters_microfacet(projection, distribution, alpha):
    # pins Mitsuba's microfacet conventions for the lobes that will be fitted to it
    r = render_mitsuba_sphere(
        {
            "type": "roughconductor",
            "distribution": distribution,
            "alpha": alpha,
            "material": "none",
        },
        L,
        64,
        projection,
    )
    surface = sphere_surface(r.camera, r.geometry["centre_camera"], 1.0, edge_margin_px=0)
    expected = walter_microfacet(surface.normals, surface.view, L, alpha, distribution)
    difference = np.abs(surface.values(r.image)[:, 0] - expected)
    assert difference.max() < 1e-5 * expected.max()  # 1.6e-6 measured


def dielectric_fresnel(cosine, eta):
    """Unpolarised Fresnel reflectance entering a dielectric of relative index eta > 1."""
    transmitted = np.sqrt(np.clip(1 - (1 - cosine**2) / eta**2, 0, None))
    rs = (cosine - eta * transmitted) / (cosine + eta * transmitted)
    rp = (eta * cosine - transmitted) / (eta * cosine + transmitted)
    return 0.5 * (rs**2 + rp**2)


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_plastic_is_the_fresnel_weighted_substrate(projection):
    # pins Mitsuba's smooth plastic for a coated-diffuse lobe: under E = pi,
    # L = rho (1 - F(n.v)) (1 - F(n.l)) n.l / (eta^2 (1 - F_dr)), F_dr the internal diffuse
    # Fresnel reflectance by Egan and Hilgeman's fit at 1/eta (as Mitsuba computes it)
    eta = 1.49 / 1.000277
    inverse = 1 / eta
    fdr = -1.4399 * inverse**2 + 0.7099 * inverse + 0.6681 + 0.0636 / inverse  # 0.5905
    r = render_mitsuba_sphere({"type": "plastic", "diffuse_reflectance": 0.6}, L, 64, projection)
    surface = sphere_surface(r.camera, r.geometry["centre_camera"], 1.0, edge_margin_px=0)
    nl = surface.normals @ L
    nv = np.clip(np.sum(surface.normals * surface.view, -1), 1e-9, 1)
    expected = np.where(
        nl > 0,
        0.6
        * (1 - dielectric_fresnel(nv, eta))
        * (1 - dielectric_fresnel(np.clip(nl, 1e-9, 1), eta))
        * nl
        / (eta**2 * (1 - fdr)),
        0,
    )
    # 8e-6 (ortho), 6e-5 (perspective, at grazing view) of a 0.61 peak measured
    assert np.abs(surface.values(r.image)[:, 0] - expected).max() < 2e-4


@pytest.mark.parametrize(
    "distribution, alpha", [("ggx", 0.1), ("ggx", 0.4), ("beckmann", 0.1), ("beckmann", 0.4)]
)
def test_roughplastic_substrate_is_the_rough_coated_lobe(distribution, alpha):
    # with no specular part, roughplastic is its substrate seen through the rough coating:
    # rho T(n.l) T(n.v) n.l, T the coating's tabulated transmittance (photofit.lobes.rough_coated)
    from photofit.lobes import evaluate

    r = render_mitsuba_sphere(
        {
            "type": "roughplastic",
            "distribution": distribution,
            "alpha": alpha,
            "diffuse_reflectance": 0.6,
            "specular_reflectance": 0.0,
        },
        L,
        96,
    )
    surface = sphere_surface(r.camera, r.geometry["centre_camera"], 1.0, edge_margin_px=0)
    value = surface.values(r.image)[:, 0].astype(float)
    d = evaluate(L, surface.normals, surface.view, distribution, "rough-coated", alpha)[:, 0]
    scale = (d @ value) / (d @ d)  # rho / (pi eta^2 (1 - R_int)) E, fitted
    # 1.0e-3 to 2.4e-3 of the peak measured (Mitsuba's own 32 x 32 quadrature of T); the smooth
    # coating's 1 - F leaves 16% to 37%, Lambert 12% to 33%
    assert np.abs(value - scale * d).max() < 4e-3 * value.max()


@pytest.mark.parametrize("distribution, alpha", [("ggx", 0.1), ("beckmann", 0.3)])
def test_roughplastic_coating_is_fresnel_times_microfacet(distribution, alpha):
    # with a black substrate, roughplastic is its coating alone: the dielectric's exact Fresnel
    # reflectance at the half vector times Walter's microfacet (1.9e-6 of the peak measured)
    r = render_mitsuba_sphere(
        {
            "type": "roughplastic",
            "distribution": distribution,
            "alpha": alpha,
            "diffuse_reflectance": 0.0,
        },
        L,
        64,
    )
    surface = sphere_surface(r.camera, r.geometry["centre_camera"], 1.0, edge_margin_px=0)
    half = surface.view + L
    half /= np.linalg.norm(half, axis=-1, keepdims=True)
    expected = walter_microfacet(
        surface.normals, surface.view, L, alpha, distribution
    ) * dielectric_fresnel(half @ L, 1.49 / 1.000277)
    difference = np.abs(surface.values(r.image)[:, 0] - expected)
    assert difference.max() < 1e-5 * expected.max()


def test_mesh_capture_matches_the_gbuffer():
    light = Light(direction=L)
    scene = mesh_scene(
        "photofit/bench/capsule.obj", Material(), light, 96, 96, pose_matrix((30, 20, 0))
    )
    image, coverage = render_mitsuba(scene, {"type": "diffuse", "reflectance": 0.7})
    surface = mesh_surface(scene.mesh, scene.camera, edge_margin_px=0)  # every covered pixel
    assert np.array_equal(surface.mask, coverage > 0.5)
    # the default leaves out the outline's pixels: those with an uncovered 8-neighbour (2,576
    # pixels, 2,336 kept here; scipy's erosion is the reference)
    from scipy import ndimage  # the reference only

    inner = mesh_surface(scene.mesh, scene.camera)
    assert np.array_equal(inner.mask, ndimage.binary_erosion(surface.mask, np.ones((3, 3))))
    difference = np.abs(surface.values(image)[:, 0] - 0.7 * np.clip(surface.normals @ L, 0, None))
    # Mitsuba shadows a few pixels near the terminator, where the interpolated normal faces
    # the light but the triangle does not (9 of 2,576 here); the rest agree to float32
    assert np.median(difference) < 1e-6
    assert np.mean(difference > 1e-3) < 0.01
    result = fit(
        image, scene.camera, {"kind": "mesh", "mesh": scene.mesh}, model="lambert", saturation=None
    )
    assert result and np.degrees(np.arccos(result.light_direction @ L)) < 0.06  # 0.019


def test_ambient_is_the_constant_environment():
    # a convex Lambertian sphere in a constant environment L_e reflects rho * L_e everywhere;
    # sampled from the BSDF every sample carries exactly that
    r = render_mitsuba_sphere(DIFFUSE, L, 96, ambient=0.2, seed=1)
    result = fit(r.image, r.camera, r.geometry, model="lambert", saturation=None)
    ambient = np.asarray(result.data["ambient_rgb"]["value"])
    assert np.allclose(ambient, 0.2 * np.asarray(REFLECTANCE), rtol=1e-4)
    assert np.allclose(r.truth["notes_model_equivalent"]["alpha"], 0.2 * np.asarray(REFLECTANCE))
    assert np.degrees(np.arccos(result.light_direction @ L)) < 1e-3
    assert np.all(r.image[~r.mask] == 0)


def test_many_samples_antialias():
    r = render_mitsuba_sphere(DIFFUSE, L, 64, spp=16, seed=3)
    assert np.unique(r.coverage).size > 2  # fractional coverage on the silhouette
    assert abs(r.coverage.sum() / (np.pi * r.geometry["radius_image_px"] ** 2) - 1) < 0.01
    again = render_mitsuba_sphere(DIFFUSE, L, 64, spp=16, seed=3)
    assert np.array_equal(r.image, again.image)  # same seed, same image


def test_light_set_and_irradiance_scale():
    directions = [[0.3, 0.5, 0.8], [-0.4, 0.2, 0.9]]
    images, first, truths = render_mitsuba_light_set(DIFFUSE, directions, [np.pi, [1, 2, 3]], 48)
    assert images.shape == (2, 48, 48, 3)
    surface = sphere_surface(first.camera, first.geometry["centre_camera"], 1.0)
    second = np.asarray(directions[1]) / np.linalg.norm(directions[1])
    expected = lambert(surface.normals, second, REFLECTANCE) * np.array([1, 2, 3]) / np.pi
    assert np.abs(surface.values(images[1]) - expected).max() < 1e-4
    assert truths[1]["light"]["irradiance"] == [1.0, 2.0, 3.0]
    assert np.allclose(truths[1]["light"]["direction"], second)


def test_cli_capture_sidecar_and_fit(tmp_path):
    out = tmp_path / "sphere.png"
    assert (
        main(
            [
                "synth",
                "--renderer",
                "mitsuba",
                "--bsdf",
                "diffuse",
                "--reflectance",
                "0.6,0.5,0.4",
                "--size",
                "128",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    sidecar = json.loads((tmp_path / "sphere.json").read_text())
    truth = sidecar["truth"]
    assert truth["renderer"] == "mitsuba" and truth["bsdf"] == {
        "type": "diffuse",
        "reflectance": REFLECTANCE,
    }
    assert truth["light"]["irradiance"] == [np.pi] * 3 and truth["sensor"]["bit_depth"] == 16
    assert sidecar["image"] == {"bit_depth": 16, "encoding": "linear"}
    result = fit_capture(str(tmp_path / "sphere.json"), model="lambert")
    assert np.degrees(np.arccos(result.light_direction @ L)) < 0.01
    assert np.allclose(result.data["diffuse_rgb"]["value"], REFLECTANCE, rtol=2e-3)

    glossy = tmp_path / "glossy.exr"
    assert (
        main(
            [
                "synth",
                "--renderer",
                "mitsuba",
                "--bsdf",
                "roughplastic",
                "--distribution",
                "beckmann",
                "--alpha",
                "0.2",
                "--size",
                "32",
                "-o",
                str(glossy),
            ]
        )
        == 0
    )
    bsdf = json.loads((tmp_path / "glossy.json").read_text())["truth"]["bsdf"]
    assert bsdf["distribution"] == "beckmann" and bsdf["alpha"] == 0.2


def _status(argv):
    """``main``'s exit status: its return value, or argparse's ``SystemExit`` for a bad option."""
    try:
        return main(argv)
    except SystemExit as exit_:
        return exit_.code


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--alpha", "0.1"], "--alpha: the diffuse BSDF has no such parameter"),
        (["--ks", "0.3"], "--ks: not used by --renderer mitsuba"),
        (["--ambient", "0.5,0.5,0.5"], "--ambient: not used by --renderer mitsuba"),
        (["--bsdf", "roughplastic", "--alpha", "2"], "bsdf --alpha: must be in (0, 1]"),
        (["--lights", "3", "--irradiance", "1,1,1"], "--irradiance: not used with --lights"),
        (["--spp", "0"], "--spp: must be in 1..4,096"),
    ],
)
def test_cli_bad_input(tmp_path, capsys, argv, message):
    out = tmp_path / ("set" if "--lights" in argv else "x.png")
    assert _status(["synth", "--renderer", "mitsuba", "--size", "16", "-o", str(out), *argv]) == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []  # nothing half-written


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--bsdf", "plastic"], "--bsdf: only with --renderer mitsuba (not scanline)"),
        (["--env-radiance", "0.1,0.1,0.1"], "--env-radiance: only with --renderer mitsuba"),
        (["--spp", "4"], "--spp: only with --renderer mitsuba"),
    ],
)
def test_cli_mitsuba_flags_need_mitsuba(tmp_path, capsys, argv, message):
    out = tmp_path / "x.png"
    assert main(["synth", "--renderer", "scanline", "--size", "16", "-o", str(out), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_bsdf_checks():
    with pytest.raises(PhotofitError, match=r"bsdf alpha: must be in \(0, 1\] \(one number\)"):
        check_bsdf({"type": "roughplastic", "alpha": [0.1, 0.1, 0.1]})
    assert check_bsdf("roughconductor") == {
        "type": "roughconductor",
        "distribution": "ggx",
        "alpha": 0.1,
        "material": "Al",
    }
    with pytest.raises(PhotofitError, match="bsdf type"):
        check_bsdf({"type": "mirror"})
    with pytest.raises(PhotofitError, match="has no parameter 'shininess'"):
        check_bsdf({"type": "plastic", "shininess": 3})
    with pytest.raises(PhotofitError, match="bsdf reflectance"):
        check_bsdf({"type": "diffuse", "reflectance": [1, 2]})
    with pytest.raises(PhotofitError, match="bsdf distribution"):
        check_bsdf({"type": "roughplastic", "distribution": "phong"})
    with pytest.raises(PhotofitError, match="Mitsuba refused"):
        render_mitsuba_sphere({"type": "roughconductor", "material": "Unobtainium"}, L, 8)
    with pytest.raises(PhotofitError, match="spp"):
        render_mitsuba_sphere("diffuse", L, 8, spp=0)
    scene = render_mitsuba_sphere("diffuse", L, 8).scene
    stretched = replace(scene, camera=PerspectiveCamera(8, 8, 20.0, 18.0))
    with pytest.raises(PhotofitError, match="square pixels"):
        render_mitsuba(stretched, "diffuse")


def test_missing_mitsuba_is_one_line(monkeypatch):
    _mitsuba.cache_clear()
    monkeypatch.setitem(sys.modules, "mitsuba", None)  # what an absent package looks like
    try:
        with pytest.raises(PhotofitError, match=r"Mitsuba 3 is not installed \(pip install"):
            render_mitsuba_sphere("diffuse", L, 8)
    finally:
        _mitsuba.cache_clear()


def test_bench_matrix_renderer_axis():
    from photofit.bench.case import run_case as run_matrix_case
    from photofit.bench.matrix import parse_definition

    definition = parse_definition(
        {
            "name": "mitsuba",
            "settings": {"size": 96},
            "axes": {
                "renderer": ["mitsuba"],
                "material": [
                    {
                        "name": "matte",
                        "kd": 0.8,
                        "ka": 0.05,
                        "ks": 0.0,
                        "surface_colour": [0.8, 0.7, 0.6],
                    },
                    {"name": "glossy", "kd": 0.6, "ka": 0.05, "ks": 0.4, "shininess": 40},
                ],
                "sensor": [{"name": "linear-16bit", "tone_curve": "linear", "bit_depth": 16}],
            },
        },
        "mitsuba.json",
    )
    matte, glossy = (run_matrix_case(case, "mitsuba") for case in definition.cases)
    # matte: Mitsuba's diffuse BSDF in a constant environment is the notes' Lambert exactly
    assert matte["success"] and matte["metrics"]["model"] == "lambert"
    assert matte["metrics"]["angle_error_deg"] < 0.01  # 1e-5 measured
    for key in ("diffuse_max", "ambient_max"):
        assert abs(matte["metrics"]["rel_error"][key]) < 2e-3  # <= 1e-4 measured
    # glossy: a GGX rough plastic (alpha 0.22) in a constant environment, nominal truth; BIC
    # takes the microfacet family (Phong before). 0.21 deg measured, 0.045 with Phong: the
    # environment's reflection off the coating (rising toward the silhouette) is no model's
    # constant ambient term, and here it pulls the GGX fit's light more than Phong's
    assert glossy["success"] and glossy["metrics"]["model"] == "ggx"
    assert glossy["metrics"]["angle_error_deg"] < 0.3
    with pytest.raises(PhotofitError, match="unknown renderer 'povray'"):
        parse_definition({"name": "x", "axes": {"renderer": ["povray"]}}, "x.json")


def test_chart_under_mitsubas_light():
    from photofit.synth.mitsuba_capture import synthesize_mitsuba
    from photofit.synth.scene import sphere_scene
    from photofit.synth.sensor import Sensor

    scene = sphere_scene(Material(), Light(direction=L), 128, 128, margin=1.8, subdivisions=0)
    capture = synthesize_mitsuba(
        scene, "diffuse", Sensor(), irradiance=3.0, ambient=0.1, chart=True
    )
    white = capture.sidecar["truth"]["chart"]["patches"][18]
    x0, y0, x1, y1 = white["box_px"]
    # a Lambertian patch facing the camera: albedo * (E / pi * L_z + L_e)
    expected = np.asarray(white["albedo_linear_srgb"]) * (3.0 / np.pi * L[2] + 0.1)
    assert np.allclose(capture.pixels[(y0 + y1) // 2, (x0 + x1) // 2], expected, rtol=1e-5)


def test_cli_light_set(tmp_path):
    from photofit.io.diligent import read_light_set
    from photofit.io.images import read_image

    folder = tmp_path / "set"
    assert (
        main(
            [
                "synth",
                "--renderer",
                "mitsuba",
                "--bsdf",
                "diffuse",
                "--reflectance",
                "0.6,0.5,0.4",
                "--lights",
                "4",
                "--size",
                "64",
                "-o",
                str(folder),
            ]
        )
        == 0
    )
    light_set = read_light_set(str(folder))
    truth = json.loads((folder / "photofit.json").read_text())["truth"]
    assert truth["renderer"] == "mitsuba" and truth["bsdf"]["type"] == "diffuse"
    assert "material" not in truth and truth["ambient"] is None
    # each image: reflectance x intensity x cos (irradiance pi x intensity), 16-bit linear
    surface = sphere_surface(render_mitsuba_sphere("diffuse", L, 64).camera, [0.0, 0.0, -3.0], 1.0)
    image, _ = read_image(str(folder / light_set.filenames[0]))
    expected = (
        lambert(surface.normals, light_set.directions[0], REFLECTANCE) * light_set.intensities[0]
    )
    assert np.abs(surface.values(image) - expected).max() < 1e-4


def test_matte_capsule_with_shadowed_pixels_fits():
    # Mitsuba shadows a few pixels at the capsule's terminator (0 where the model says lit):
    # on exact data they shifted the Lambert least squares by more than the inliers' spread,
    # every pixel fell outside the outlier band, and the fit failed ("no shading variation");
    # the band is now centred on the residuals' median. Measured: light 0.0115 deg.
    from photofit.bench.case import run_case as run_matrix_case
    from photofit.bench.matrix import parse_definition

    definition = parse_definition(
        {
            "name": "capsule",
            "settings": {"size": 256},
            "axes": {
                "renderer": ["mitsuba"],
                "geometry": [{"name": "capsule", "mesh": "capsule.obj", "rotate_deg": [70, 0, 30]}],
                "material": [
                    {
                        "name": "matte",
                        "kd": 0.8,
                        "ka": 0.05,
                        "ks": 0.0,
                        "surface_colour": [0.8, 0.7, 0.6],
                    }
                ],
                "light": [{"name": "35deg", "angle_deg": 35, "azimuth_deg": 60}],
                "sensor": [{"name": "linear-16bit", "tone_curve": "linear", "bit_depth": 16}],
            },
        },
        "capsule.json",
    )
    row = run_matrix_case(definition.cases[0], "capsule")
    assert row["success"], row["message"]
    assert row["metrics"]["angle_error_deg"] < 0.035


def test_bench_table_and_its_command(tmp_path, capsys):
    from photofit.bench.mitsuba_check import format_table, run_mitsuba_check

    cases = [
        MitsubaCase(DIFFUSE, "8-bit-srgb", "perspective", 64, models=("lambert",)),
        MitsubaCase(rough("roughplastic", "beckmann", 0.2), size=48),
    ]
    rows = run_mitsuba_check(cases)
    table = format_table(rows).splitlines()
    assert len(table) == 4 and table[2].startswith("| diffuse | 8-bit-srgb | persp | lambert |")
    assert table[3].startswith("| roughplastic beckmann a=0.2 | float | ortho | beckmann |")
    assert rows[1]["bsdf"]["alpha"] == 0.2
    assert set(rows[1]["auto"]["bic"]) == {
        "lambert",
        "phong",
        "ggx",
        "beckmann",
        "gltf",
        "oren-nayar",
    }
    assert abs(rows[1]["auto"]["alpha_error_pct"]) < 10
    assert _status(["bench", "mitsuba", "--size", "8"]) == 2
    assert "--size: must be in 32..2,048" in capsys.readouterr().err
