"""Light calibration over photo sets: matte and chrome spheres, TGA files, bad folders."""

import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from photofit import PhotofitError
from photofit.fit.lights import calibrate_light_set
from photofit.io.diligent import read_light_set

PHOTOFIT = str(Path(sys.executable).with_name("photofit"))
SAMPLES = Path(__file__).resolve().parents[1] / "samples"


def synth_set(folder, *material):
    result = subprocess.run([PHOTOFIT, "synth", "--lights", "12", "--size", "160", *material,
                             "-o", str(folder)], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr


def test_matte_sphere_lights_within_three_tenths_of_a_degree(tmp_path):
    synth_set(tmp_path / "matte", "--kd", "0.8", "--ka", "0.02", "--ks", "0")
    errors = calibrate_light_set(tmp_path / "matte")["angle_errors_deg"]
    assert np.median(errors) <= 0.3, errors


def test_chrome_sphere_uses_the_mirror_direction(tmp_path):
    # a mirror-like sphere: only a tight highlight, at N = normalize(L + V)
    synth_set(tmp_path / "chrome", "--kd", "0", "--ka", "0", "--ks", "1", "--shininess", "1000")
    result = calibrate_light_set(tmp_path / "chrome", chrome=True)
    assert np.median(result["angle_errors_deg"]) <= 0.3, result["angle_errors_deg"]


def test_glossy_sample_set_and_the_command(tmp_path):
    out = tmp_path / "estimated"
    run = subprocess.run([PHOTOFIT, "lights", str(SAMPLES / "lights12"), "-o", str(out)],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert "median" in run.stdout
    estimated = read_light_set(out)
    truth = read_light_set(SAMPLES / "lights12")
    cosines = np.sum(estimated.directions * truth.directions, axis=1)
    assert np.degrees(np.arccos(np.clip(cosines, -1, 1))).max() < 0.3
    assert estimated.intensities.max() == pytest.approx(1.0)


def test_without_photofit_json_the_sphere_is_found_in_the_mask(tmp_path):
    folder = tmp_path / "set"
    shutil.copytree(SAMPLES / "lights12", folder)
    (folder / "photofit.json").unlink()
    errors = calibrate_light_set(folder)["angle_errors_deg"]
    assert np.median(errors) <= 0.3, errors


def test_eight_bit_tga_images_are_read(tmp_path):
    from PIL import Image

    folder = tmp_path / "tga"
    shutil.copytree(SAMPLES / "lights12", folder)
    names = []
    for line in (folder / "filenames.txt").read_text().split():
        image = cv2.imread(str(folder / line), cv2.IMREAD_UNCHANGED)[..., ::-1]
        name = line.replace(".png", ".tga")
        Image.fromarray((image // 257).astype(np.uint8)).save(folder / name)
        names.append(name)
    (folder / "filenames.txt").write_text("\n".join(names) + "\n")
    errors = calibrate_light_set(folder)["angle_errors_deg"]
    assert np.median(errors) <= 0.5, errors


def test_lists_of_different_lengths_are_refused(tmp_path):
    folder = tmp_path / "set"
    shutil.copytree(SAMPLES / "lights12", folder)
    lines = (folder / "light_directions.txt").read_text().splitlines()
    (folder / "light_directions.txt").write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(PhotofitError, match="must agree"):
        read_light_set(folder)
    run = subprocess.run([PHOTOFIT, "lights", str(folder), "-o", str(tmp_path / "out")],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 2 and "must agree" in run.stderr


def test_filenames_outside_the_folder_are_refused(tmp_path):
    folder = tmp_path / "set"
    shutil.copytree(SAMPLES / "lights12", folder)
    (folder / "filenames.txt").write_text("../escape.png\n" * 12)
    with pytest.raises(PhotofitError, match="outside the folder"):
        read_light_set(folder)


def test_joint_material_fit_over_images_with_known_lights():
    import json

    from photofit.fit.joint import fit_known_lights
    from photofit.geometry import sphere_surface
    from photofit.io.images import read_image

    folder = SAMPLES / "lights12"
    light_set = read_light_set(folder)
    sidecar = json.loads((folder / "photofit.json").read_text())
    from photofit.camera import camera_from_dict

    camera = camera_from_dict(sidecar["camera"])
    mask = cv2.imread(str(folder / "mask.png"), cv2.IMREAD_GRAYSCALE) == 255
    surface = sphere_surface(camera, sidecar["geometry"]["centre_camera"], 1.0, mask)
    values = np.stack([surface.values(read_image(light_set.image_path(k))[0])
                       for k in range(len(light_set.filenames))])
    result = fit_known_lights(values, surface.normals, surface.view, light_set.directions,
                              light_set.intensities)
    truth = sidecar["truth"]["material"]
    albedo = truth["kd"] * np.array(truth["surface_colour"])
    np.testing.assert_allclose(result["diffuse_rgb"]["value"], albedo, rtol=2e-3)
    np.testing.assert_allclose(result["specular_rgb"]["value"], truth["ks"], rtol=5e-3)
    assert result["shininess"]["value"] == pytest.approx(truth["shininess"], rel=5e-3)
