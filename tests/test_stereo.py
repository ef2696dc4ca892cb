"""Photometric stereo: Woodham, robust and non-Lambertian normals of the capsule, depth, the CLI.

The light sets are the capsule mesh (samples/meshes/capsule.obj) rendered by the scanline shader
(Phong shading: the exact model at the G-buffer's normals, which are the truth) under
photofit's own spread of lights, through a 16-bit sensor with or without shot and read noise.
"""

import json
from pathlib import Path

import numpy as np
import pytest
from photofit_cli.main import main

from photofit import PhotofitError
from photofit.model import Light, Material
from photofit.stereo import angular_errors, estimate_normals
from photofit.stereo.integrate import integrate_normals
from photofit.stereo.lambert import grey_observations, robust_lambert, woodham

ROOT = Path(__file__).resolve().parents[1]
CAPSULE = ROOT / "samples" / "meshes" / "capsule.obj"
SIZE = 96


def render_set(material, lights=96, noise=True, seed=0):
    """(values (K, P, 3), truth normals (P, 3), directions, intensities) of the capsule."""
    from photofit.raster import render
    from photofit.synth.capture import exact_normals
    from photofit.synth.lightset import spread_lights
    from photofit.synth.scene import mesh_scene, pose_matrix
    from photofit.synth.sensor import Sensor

    dark = Light(ambient=[0.0, 0.0, 0.0])
    scene = mesh_scene(CAPSULE, material, dark, SIZE, SIZE, pose=pose_matrix((70, 0, 30)))
    directions, intensities = spread_lights(lights, seed=3)
    intensities = 0.8 * intensities
    sensor = Sensor(bit_depth=16, full_well=20000 if noise else None, read_noise=5 if noise else 0)
    rng = np.random.default_rng(seed)
    images = []
    for direction, intensity in zip(directions, intensities, strict=True):
        frame = render(
            scene.mesh,
            scene.camera,
            material,
            Light(direction=direction, colour=intensity, ambient=[0, 0, 0]),
            "phong",
        )
        images.append(sensor.capture(frame.image, rng).astype(np.float64) / 65535)
    mask = frame.mask
    values = np.stack([image[mask] for image in images])
    return values, exact_normals(scene)[mask].astype(np.float64), directions, intensities


MATTE = Material(kd=0.7, ka=0.0, ks=0.0, surface_colour=[0.9, 0.6, 0.4])


def mean_error(estimate, truth):
    return float(np.mean(angular_errors(estimate.normals, truth)))


def test_woodham_is_exact_where_every_light_is_in_front():
    rng = np.random.default_rng(1234)
    normals = rng.normal(size=(500, 3)) * 0.2 + [0, 0, 1]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    light = np.array([[0.1, 0.2, 0.97], [-0.3, 0.1, 0.95], [0.2, -0.3, 0.93], [0, 0, 1.0]])
    light /= np.linalg.norm(light, axis=1, keepdims=True)
    albedo = rng.uniform(0.2, 0.9, 500)
    grey = albedo[:, None] * (normals @ light.T)
    assert (grey > 0).all()
    estimate = woodham(grey, light)
    np.testing.assert_allclose(estimate.normals, normals, atol=1e-12)
    np.testing.assert_allclose(estimate.albedo, albedo, rtol=1e-12)


def test_robust_leaves_out_injected_shadows_and_highlights():
    rng = np.random.default_rng(1234)
    normals = np.tile([0.0, 0.0, 1.0], (300, 1)) + rng.normal(0, 0.2, (300, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    from photofit.synth.lightset import spread_lights

    light, _ = spread_lights(24, seed=5)
    grey = 0.6 * np.maximum(normals @ light.T, 0) + rng.normal(0, 1e-3, (300, 24))
    corrupt = rng.random(grey.shape) < 0.1
    grey[corrupt] = np.where(rng.random(corrupt.sum()) < 0.5, 0.0, grey[corrupt] + 0.5)
    plain = mean_error(woodham(grey, light), normals)
    robust = mean_error(robust_lambert(grey, light), normals)
    assert robust < 0.75 and robust < plain / 10, (plain, robust)  # measured 6.37° and 0.24°


def test_lambertian_capsule_noise_free_and_noisy():
    values, truth, directions, intensities = render_set(MATTE, noise=False)
    exact = estimate_normals(values, directions, intensities, method="robust")["estimate"]
    assert mean_error(exact, truth) <= 0.05  # measured 0.006°
    values, truth, directions, intensities = render_set(MATTE, noise=True)
    grey, _ = grey_observations(values, intensities)
    noisy = robust_lambert(grey, directions)
    errors = angular_errors(noisy.normals, truth)
    assert errors.mean() <= 0.5  # measured 0.055°
    # the angular standard error is the root mean square angle error: calibrated within 30%
    rms = np.sqrt(np.mean(errors**2))
    assert 0.7 < np.sqrt(np.mean(noisy.std_deg**2)) / rms < 1.3


@pytest.mark.slow  # 5.2 and 4.2 CPU-s measured
@pytest.mark.parametrize(("ks", "shininess"), [(0.6, 20.0), (0.2, 200.0)])
def test_glossy_capsule_robust_and_refined_normals_and_material(ks, shininess):
    from photofit.fit.joint import fit_known_lights

    material = Material(kd=0.7, ka=0.0, ks=ks, shininess=shininess, surface_colour=[0.9, 0.6, 0.4])
    values, truth, directions, intensities = render_set(material, noise=True, seed=7)
    plain = mean_error(
        estimate_normals(values, directions, intensities, method="woodham")["estimate"], truth
    )
    robust = mean_error(
        estimate_normals(values, directions, intensities, method="robust")["estimate"], truth
    )
    refined_result = estimate_normals(values, directions, intensities, method="refined")
    refined = refined_result["estimate"]
    error = mean_error(refined, truth)
    print(
        f"ks {ks} n {shininess}: Woodham {plain:.3f}°, robust {robust:.3f}°, refined {error:.3f}°"
    )
    assert robust <= plain / 2
    assert error <= plain / 4 and error <= 1.0
    assert refined.material["specular"] == pytest.approx(ks, rel=0.15)
    assert refined.material["shininess"] == pytest.approx(shininess, rel=0.15)
    # the material fitted on the estimated normals, by the joint known-lights fit
    every = slice(None, None, 4)
    fitted = fit_known_lights(
        values[:, every],
        refined.normals[every],
        np.tile([0.0, 0.0, 1.0], (len(truth[every]), 1)),
        directions,
        intensities,
    )
    kd_cs = np.array(fitted["diffuse_rgb"]["value"])
    np.testing.assert_allclose(kd_cs, 0.7 * np.array([0.9, 0.6, 0.4]), rtol=0.05)
    assert np.mean(fitted["specular_rgb"]["value"]) == pytest.approx(ks, rel=0.15)
    assert fitted["shininess"]["value"] == pytest.approx(shininess, rel=0.15)


def test_depth_of_a_sphere_from_its_normals():
    size, radius = 80, 30.0
    rows, cols = np.mgrid[0:size, 0:size]
    x, y = cols + 0.5 - size / 2, size / 2 - (rows + 0.5)
    mask = x**2 + y**2 < (0.9 * radius) ** 2
    z = np.sqrt(np.maximum(radius**2 - x**2 - y**2, 0))
    normals = np.dstack([x, y, z]) / radius
    truth = np.where(mask, z, np.nan)
    truth -= np.nanmean(truth)
    for method, tolerance in (("poisson", 0.01), ("fft", 0.1)):
        depth = integrate_normals(normals, mask, method=method)
        rms = np.sqrt(np.nanmean((depth - truth) ** 2))
        assert rms < tolerance * np.nanmax(truth), (method, rms)


def write_capsule_set(folder, lights=12):
    from photofit.synth.lightset import spread_lights, write_light_set
    from photofit.synth.scene import mesh_scene, pose_matrix
    from photofit.synth.sensor import Sensor

    material = Material(kd=0.7, ka=0.0, ks=0.3, shininess=40, surface_colour=[0.9, 0.6, 0.4])
    scene = mesh_scene(
        CAPSULE, material, Light(ambient=[0, 0, 0]), 64, 64, pose=pose_matrix((70, 0, 30))
    )
    directions, intensities = spread_lights(lights, seed=2)
    write_light_set(
        folder,
        scene,
        Sensor(bit_depth=16, full_well=20000, read_noise=5),
        directions,
        0.8 * intensities,
        renderer="scanline",
        seed=4,
    )


@pytest.mark.slow  # 7.7 CPU-s measured
def test_the_command_writes_diligent_outputs_and_refuses_to_overwrite(tmp_path, capsys):
    import trimesh

    from photofit.io.normalmap import read_normal_map

    folder, out = tmp_path / "capsule", tmp_path / "out"
    write_capsule_set(folder, lights=24)
    assert main(["normals", str(folder), "--report", "--material", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    fitted = json.loads((out / "material.json").read_text())  # kd 0.7 C_s .9,.6,.4, ks .3, n 40
    np.testing.assert_allclose(fitted["diffuse_rgb"]["value"], [0.63, 0.42, 0.28], rtol=0.05)
    assert fitted["uncertainty"]["groups"] == 10  # the normals' errors in the intervals
    assert np.mean(fitted["specular_rgb"]["value"]) == pytest.approx(0.3, rel=0.15)
    assert fitted["shininess"]["value"] == pytest.approx(40, rel=0.15)
    assert "angular error against Normal_gt.png" in printed
    summary = json.loads((out / "stereo.json").read_text())
    assert summary["angular_error_deg"]["mean"] < 0.35, summary["angular_error_deg"]  # 0.110°
    normals, mask = read_normal_map(out / "normal.png")
    stored = np.load(out / "normal.npy")
    assert (
        np.degrees(np.arccos(np.clip(np.sum(normals[mask] * stored[mask], 1), -1, 1))).max() < 0.01
    )  # 16-bit codes
    mesh = trimesh.load(out / "depth.ply", process=False)
    assert len(mesh.vertices) == int(np.isfinite(np.load(out / "depth.npy")).sum())
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 1 and "Gouraud" in page
    before = (out / "stereo.json").read_bytes()
    assert main(["normals", str(folder), "-o", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err
    assert (out / "stereo.json").read_bytes() == before


def test_lights_from_another_folder_must_match(tmp_path, capsys):
    folder = tmp_path / "capsule"
    write_capsule_set(folder)
    other = tmp_path / "lights"
    other.mkdir()
    (other / "filenames.txt").write_text("001.png\n002.png\n")
    (other / "light_directions.txt").write_text("0 0 1\n0 1 1\n")
    assert main(["normals", str(folder), "--lights", str(other), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "lists 2 lights for 12 images" in err
    with pytest.raises(PhotofitError, match="method: unknown value"):
        estimate_normals(np.ones((3, 5, 3)), np.eye(3), method="magic")


def test_normals_help_imports_nothing_heavy_and_its_choices_are_the_librarys():
    import subprocess
    import sys

    from cli import normals
    from photofit.stereo import METHODS
    from photofit.stereo.integrate import INTEGRATORS
    from photofit.stereo.refine import LOBES

    assert normals.METHODS == METHODS and normals.INTEGRATORS == INTEGRATORS
    assert normals.REFINEMENT_LOBES == (*LOBES, "auto")
    # the parser of this command alone (the others are tests/test_cli_speed.py's)
    probe = (
        "import argparse, sys\nfrom cli import normals\n"
        "commands = argparse.ArgumentParser(prog='photofit').add_subparsers()\n"
        "normals.add_parser(commands)\n"
        "print(sorted(m for m in ('numpy', 'scipy', 'numba', 'cv2', 'trimesh') "
        "if m in sys.modules))"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert done.stdout.strip() == "[]"


def test_bundled_twelve_light_sphere_with_ambient_light():
    # pyrender's renders (an independent renderer), ka 0.1 under ambient light, ks 0.2, n 20
    from photofit.pipeline.normals import normals_from_folder

    result = normals_from_folder(ROOT / "samples" / "lights12", ambient=True, integrate=None)
    summary = result["summary"]
    assert summary["angular_error_deg"]["mean"] < 0.45  # measured 0.140° (median 0.011°)
    assert summary["material"]["specular"] == pytest.approx(0.2, rel=0.05)  # measured 0.197
    assert summary["material"]["shininess"] == pytest.approx(20, rel=0.05)  # measured 19.9


def test_a_set_without_lists_takes_the_lights_of_another_folder(tmp_path):
    import shutil

    from photofit.pipeline.normals import normals_from_folder

    folder = tmp_path / "capsule"
    write_capsule_set(folder)
    lights = tmp_path / "lights"
    lights.mkdir()
    for name in ("filenames.txt", "light_directions.txt", "light_intensities.txt"):
        shutil.move(folder / name, lights / name)
    result = normals_from_folder(folder, lights=str(lights), method="robust", integrate=None)
    assert result["summary"]["angular_error_deg"]["mean"] < 1.2  # measured 0.41° (12 lights)
    with pytest.raises(PhotofitError, match="light_directions.txt"):
        normals_from_folder(folder, method="robust")


def test_mitsuba_renders_of_the_capsule_and_pixels_never_lit():
    # an independent renderer: Mitsuba 3's own diffuse BSDF, ray traced (a few silhouette
    # pixels are black under every light: they are reported, not guessed)
    pytest.importorskip("mitsuba")
    from photofit.synth.capture import exact_normals
    from photofit.synth.lightset import spread_lights
    from photofit.synth.mitsuba_render import render_mitsuba
    from photofit.synth.scene import mesh_scene, pose_matrix

    scene = mesh_scene(
        CAPSULE, MATTE, Light(ambient=[0, 0, 0]), SIZE, SIZE, pose=pose_matrix((70, 0, 30))
    )
    directions, _ = spread_lights(24, seed=3)
    images = []
    for direction in directions:
        radiance, coverage = render_mitsuba(
            scene.with_light(Light(direction=direction, ambient=[0, 0, 0])),
            {"type": "diffuse", "reflectance": [0.8, 0.6, 0.4]},
            spp=1,
        )
        images.append(radiance)
    mask = coverage > 0.5
    truth = exact_normals(scene)[mask]
    values = np.stack([image[mask] for image in images])
    values[:, :5] = 0.0  # and five pixels of the mask that no light reaches
    for method in ("robust", "refined"):
        result = estimate_normals(values, directions, method=method)
        normals = result["estimate"].normals
        measured = np.all(np.isfinite(normals), axis=1)
        assert not measured[:5].any() and result["summary"]["pixels_unmeasured"] <= 10
        errors = angular_errors(normals[measured], truth[measured])
        assert errors.mean() <= 0.05  # measured 0.0056° (robust) and 0.0057° (refined)
        np.testing.assert_allclose(
            np.median(result["albedo_rgb"][measured], axis=0), [0.8, 0.6, 0.4], rtol=0.01
        )


def test_a_perspective_camera_needs_each_pixels_view_vector():
    from photofit.raster import render
    from photofit.synth.capture import exact_normals
    from photofit.synth.lightset import spread_lights
    from photofit.synth.scene import mesh_scene, pose_matrix
    from photofit.synth.sensor import Sensor

    material = Material(kd=0.7, ka=0.0, ks=0.4, shininess=50, surface_colour=[0.9, 0.6, 0.4])
    scene = mesh_scene(
        CAPSULE,
        material,
        Light(ambient=[0, 0, 0]),
        SIZE,
        SIZE,
        pose=pose_matrix((70, 0, 30)),
        projection="perspective",
        fov_y_deg=40,
    )
    directions, intensities = spread_lights(48, seed=3)
    sensor, rng = Sensor(bit_depth=16, full_well=20000, read_noise=5), np.random.default_rng(0)
    frames = [
        render(scene.mesh, scene.camera, material, Light(direction=d, colour=e, ambient=[0, 0, 0]))
        for d, e in zip(directions, intensities, strict=True)
    ]
    mask = frames[0].mask
    values = np.stack([sensor.capture(f.image, rng)[mask] / 65535.0 for f in frames])
    _, rays = scene.camera.pixel_rays()
    view = -rays.reshape(-1, 3)[np.flatnonzero(mask.ravel())]
    result = estimate_normals(values, directions, intensities, view=view)
    assert mean_error(result["estimate"], exact_normals(scene)[mask]) <= 0.25  # measured 0.078°
    lobe = result["estimate"].material
    assert lobe["specular"] == pytest.approx(0.4, rel=0.05)  # measured 0.3994 (0.253 with
    assert lobe["shininess"] == pytest.approx(50, rel=0.05)  # V = (0, 0, 1)); 50.003 (39.4)


@pytest.mark.slow  # 4.1 CPU-s measured
def test_the_sets_sidecar_names_the_tone_curve(tmp_path, capsys):
    # an 8-bit gamma-2.2 set (photofit.json image.encoding gamma): read as linear, the
    # normals were 10.5° off (mean); decoded by the sidecar's curve, 0.115°
    folder = tmp_path / "set"
    assert (
        main(
            [
                "synth",
                "--sphere",
                "--lights",
                "8",
                "--size",
                "64",
                "--tone-curve",
                "gamma",
                "--bit-depth",
                "8",
                "--ka",
                "0",
                "-o",
                str(folder),
            ]
        )
        == 0
    )
    assert (
        main(["normals", str(folder), "--integrate", "none", "-o", str(tmp_path / "n") + "/"]) == 0
    )
    out = capsys.readouterr().out
    assert f"wrote {tmp_path / 'n'}/ (" in out  # one slash, however the folder was written
    assert "tone curve: gamma 2.2, the sidecar's image.encoding" in out
    summary = json.loads((tmp_path / "n" / "stereo.json").read_text())
    assert summary["tone_curve"]["curve"] == "gamma"
    assert summary["angular_error_deg"]["mean"] < 0.35, summary["angular_error_deg"]
    assert main(["normals", str(folder), "--gamma", "2", "-o", str(tmp_path / "m")]) == 2
    assert capsys.readouterr().err.startswith("photofit: error: --gamma: only with")
    # no sidecar of its own: the curve of the light calibration (what photofit lights decided
    # for the sphere, same camera); an 8-bit sRGB Mitsuba capsule read as linear was 3.66° off
    # (mean), with its calibration's sRGB 0.21°
    calibration = tmp_path / "cal"
    calibration.mkdir()
    for name in ("filenames.txt", "light_directions.txt", "light_intensities.txt"):
        (calibration / name).write_bytes((folder / name).read_bytes())
    (folder / "photofit.json").rename(calibration / "photofit.json")
    argv = ["normals", str(folder), "--lights", str(calibration), "--integrate", "none"]
    assert main([*argv, "-o", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    source = f"the light calibration's ({calibration / 'photofit.json'}: image.encoding)"
    assert f"tone curve: gamma 2.2, {source}" in out, out
    summary = json.loads((tmp_path / "c" / "stereo.json").read_text())
    assert summary["angular_error_deg"]["mean"] < 0.35, summary["angular_error_deg"]
    (folder / "light_directions.txt").unlink()
    assert main(["normals", str(folder), "-o", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err
    assert err.endswith(
        "light_directions.txt: no such file (the lights must be known: --lights "
        "DIR, e.g. what photofit lights wrote from a sphere under them)\n"
    ), err


@pytest.mark.slow  # 20.0 CPU-s measured (set fits on a given and an estimated map)
def test_fit_a_folder_on_a_normal_map_given_or_estimated(tmp_path, capsys):
    """``photofit fit DIR --normals MAP``: the object's material jointly over its 12 images with
    their listed lights, on its ground-truth map and on the map ``photofit normals`` estimated
    (kd 0.7 x C_s (0.9, 0.6, 0.4), ks 0.3, n 40)."""
    folder = tmp_path / "capsule"
    write_capsule_set(folder)
    assert main(["normals", str(folder), "-o", str(tmp_path / "stereo")]) == 0
    for name, normals in (
        ("given", folder / "Normal_gt.png"),
        ("estimated", tmp_path / "stereo" / "normal.npy"),
    ):
        out = tmp_path / f"{name}.json"
        assert main(["fit", str(folder), "--normals", str(normals), "-o", str(out)]) == 0
        data = json.loads(out.read_text())
        print(
            name,
            data["diffuse_rgb"]["value"],
            data["specular_rgb"]["value"],
            data["shininess"]["value"],
        )
        assert data["model"] == "phong" and data["images"] == 12
        np.testing.assert_allclose(data["diffuse_rgb"]["value"], [0.63, 0.42, 0.28], rtol=0.05)
        np.testing.assert_allclose(data["specular_rgb"]["value"], 0.3, rtol=0.15)
        assert data["shininess"]["value"] == pytest.approx(40, rel=0.15)
        low, high = data["diffuse_rgb"]["ci95"]
        assert np.all(np.array(high) > np.array(low))
        assert data["assumed"]["normals"].startswith(f"normal map {normals.name}")
        assert data["uncertainty"]["method"].startswith("delete-a-group jackknife over pixels")
        assert np.all(
            np.array(data["specular_rgb"]["std"])
            >= np.array(data["uncertainty"]["classical_std"]["specular_rgb"])
        )
        assert "sphere" not in data["assumed"]
    assert "wrote" in capsys.readouterr().out
    small = tmp_path / "small.npy"
    np.save(small, np.load(tmp_path / "stereo" / "normal.npy")[:32])
    assert main(["fit", str(folder), "--normals", str(small), "-o", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "small.npy" in err, err
    assert not (tmp_path / "x.json").exists()


@pytest.mark.slow  # 19 CPU-s measured (30 seeds; 50 were 31.6)
def test_material_intervals_on_estimated_normals_cover_over_thirty_seeded_sets():
    """The material's 95% intervals on the normals photometric stereo estimated, over 30 seeded
    sets (the glossy capsule, 48x48, 12 lights, 16-bit noise; photofit.stereo.coverage).

    The classical intervals take the normals as exact and are 2.5x too narrow for ks and n;
    the jackknife over pixels measures the spread the normals add (its standard errors are the
    seeds' spread within 17%). What it cannot count is a bias the estimated normals leave in
    ks and n (about 1.5 standard errors, 2% of ks): their coverage stays below 0.95, the gap
    this test records."""
    from photofit.stereo.coverage import coverage_study

    study = coverage_study(range(30), size=48, lights=12)
    classical, jackknife = study["classical"], study["jackknife"]
    ratio = study["se_ratio"]["jackknife"]
    print(
        "classical",
        classical.round(2),
        "jackknife",
        jackknife.round(2),
        "bias/se",
        study["bias_over_se"].round(2),
        "se ratio",
        ratio.round(2),
        study["se_ratio"]["classical"].round(2),
    )
    # measured on seeds 0-29 (kd R G B | ks R G B | n): classical 0.97 1.00 1.00 | 0.33 0.37
    # 0.20 | 0.30; jackknife 0.97 1.00 1.00 | 0.67 0.73 0.67 | 0.80; bias/se 0.71 -0.05 -0.69 |
    # -1.48 -1.27 -1.62 | -1.04; se ratio jackknife 1.10 1.01 1.08 | 1.17, classical 0.35-0.43.
    # On seeds 0-49 (before): classical 0.94 1.00 1.00 | 0.32 0.36 0.22 | 0.30; jackknife 0.96
    # 1.00 1.00 | 0.68 0.74 0.64 | 0.80; bias/se -1.48 -1.37 -1.60 | -1.15; se ratio 1.02-1.12
    assert np.all(jackknife[:3] >= 0.9)  # kd*C_s: covered
    assert np.all(ratio[3:] > 0.85) and np.all(ratio[3:] < 1.3)  # measured 1.01-1.17
    assert np.all(study["se_ratio"]["classical"][3:] < 0.6)  # measured 0.35-0.43
    assert np.all(jackknife[3:] >= classical[3:] + 0.25)  # measured +0.34 to +0.50
    # the known gap: ks and n are biased low by the estimated normals (-1.3 to -1.6 and -1.0
    # standard errors measured), so their coverage is 0.67-0.80, not 0.95
    assert np.all(study["bias_over_se"][3:] < -0.8) and np.all(jackknife[3:] < 0.9)


@pytest.mark.slow  # three Mitsuba sets and 13 estimates, 3 of them lobe="auto": 8.7 CPU-s
def test_mitsuba_diffuse_and_roughplastic_capsule_under_twelve_lights():
    """Mitsuba 3's ray-traced capsule, 64x64, photofit's 12 lights, noise-free: its diffuse BSDF
    is photofit's Lambert; its GGX rough plastic is not the notes' Phong or Blinn (Fresnel on
    the diffuse part too): the error that stays with those is the model's gap, recorded here.
    The refinement on the registry's GGX family (rough-coated diffuse) is Mitsuba's model and
    closes most of it (photofit.stereo.refine.LOBES)."""
    pytest.importorskip("mitsuba")
    from photofit.synth.capture import exact_normals
    from photofit.synth.lightset import spread_lights
    from photofit.synth.mitsuba_render import render_mitsuba
    from photofit.synth.scene import mesh_scene, pose_matrix

    scene = mesh_scene(
        CAPSULE, MATTE, Light(ambient=[0, 0, 0]), 64, 64, pose=pose_matrix((70, 0, 30))
    )
    directions, _ = spread_lights(12, seed=3)
    errors = {}
    for name, bsdf in (
        ("diffuse", {"type": "diffuse", "reflectance": [0.8, 0.6, 0.4]}),
        (
            "roughplastic 0.1",
            {"type": "roughplastic", "alpha": 0.1, "diffuse_reflectance": [0.8, 0.6, 0.4]},
        ),
        (
            "roughplastic 0.2",
            {"type": "roughplastic", "alpha": 0.2, "diffuse_reflectance": [0.8, 0.6, 0.4]},
        ),
    ):
        images = [
            render_mitsuba(scene.with_light(Light(direction=d, ambient=[0, 0, 0])), bsdf, spp=1)
            for d in directions
        ]
        mask = images[0][1] > 0.5
        truth = exact_normals(scene)[mask]
        values = np.stack([radiance[mask] for radiance, _ in images])
        extra = {"diffuse": ("auto",), "roughplastic 0.1": ("ggx",), "roughplastic 0.2": ("auto",)}
        for method in ("woodham", "robust", "refined") + extra[name]:
            options = {"lobe": "blinn"} if method == "refined" else {}
            if method in ("ggx", "auto"):
                options = {"method": "refined", "lobe": method}
            estimate = estimate_normals(values, directions, **{"method": method, **options})[
                "estimate"
            ]
            normals = estimate.normals
            measured = np.all(np.isfinite(normals), axis=1)
            errors[name, method] = float(
                np.mean(angular_errors(normals[measured], truth[measured]))
            )
            if method in ("ggx", "auto"):
                errors[name, "lobe"] = estimate.material["lobe"]
                errors[name, "alpha"] = estimate.material.get("alpha")
                errors[name, "ggx"] = errors.pop((name, method))
    print(errors)
    # the registry's GGX family: measured 0.126 deg, alpha 0.1071 (alpha 0.1); 0.268 deg, alpha
    # 0.2004 (alpha 0.2), chosen there by lobe="auto" (Tukey losses: phong 42,102, ggx 3,324,
    # beckmann 25,274); on the diffuse capsule "auto" keeps Phong (345 against 38,030 and
    # 45,607; GGX forced there: 0.758 deg, alpha 1)
    assert errors["diffuse", "lobe"] == "phong" and errors["diffuse", "ggx"] <= 0.05
    assert errors["roughplastic 0.2", "lobe"] == "ggx"
    assert errors["roughplastic 0.1", "ggx"] <= 0.4
    assert errors["roughplastic 0.2", "ggx"] <= 0.8
    assert errors["roughplastic 0.1", "alpha"] == pytest.approx(0.1, rel=0.21)
    assert errors["roughplastic 0.2", "alpha"] == pytest.approx(0.2, rel=0.01)
    # measured: diffuse 6.25 / 0.006 / 0.006; rough plastic 0.1: 6.40 / 3.17 / 3.20; 0.2: 6.28 /
    # 3.27 / 1.73 (Woodham / robust / refined, mean degrees)
    assert errors["diffuse", "robust"] <= 0.05 and errors["diffuse", "refined"] <= 0.05
    for alpha in ("0.1", "0.2"):
        plain = errors[f"roughplastic {alpha}", "woodham"]
        assert errors[f"roughplastic {alpha}", "robust"] <= plain / 1.8
        assert 2.5 < errors[f"roughplastic {alpha}", "robust"] < 4.0  # the gap: not <= 1 deg
    assert errors["roughplastic 0.2", "refined"] < 0.6 * errors["roughplastic 0.2", "robust"]
