"""End to end: real-style 8-bit JPEG captures, fitted without and with a calibration profile.

One set of calibration frames (a dark frame, a flat field, a chart in the frame) makes the
profile with ``photofit calibrate``; ``photofit linearize`` applies it, unchanged, to a folder of
captures of other seeds. The camera has a colour matrix, a white-balance error, vignetting, a
black level, Poisson-Gaussian noise, sRGB and JPEG compression.

Truth for the identifiable products: the profile's colour correction keeps the camera's green
scale (white-balance gains with green = 1, matrix rows summing to 1), so the corrected image is
``exposure * gain_green`` times the scene's linear sRGB radiance.

The frames are 512² so that the chart's patches are about 21 px across: at 384² (16 px) the
colour matrix fitted on the noisy JPEG patches is off enough to bias the weak blue channel of
this orange sphere by 1-2%, over the 1% target.
"""

import numpy as np
import pytest

from photofit.io.profile import read_profile
from photofit.model import Light, Material
from photofit.pipeline.capture import fit_capture
from photofit.synth.capture import synthesize, write_capture
from photofit.synth.scene import sphere_scene
from photofit.synth.sensor import Sensor
from tests.conftest import run_photofit

MATERIAL = Material(kd=0.7, ka=0.1, ks=0.4, shininess=30, surface_colour=[0.9, 0.6, 0.3])
LIGHT = Light(direction=[0.3, 0.5, 0.8], ambient=[0.05] * 3)
SENSOR = Sensor(
    exposure=0.9,
    gains=(1.12, 1.0, 0.88),
    colour_matrix=((0.8, 0.15, 0.05), (0.1, 0.8, 0.1), (0.05, 0.2, 0.75)),
    vignetting=0.3,
    full_well=4000.0,
    read_noise=4.0,
    black_level=0.02,
    tone_curve="srgb",
    bit_depth=8,
    jpeg_quality=92,
)
SEEDS = range(1, 9)


def errors(data):
    """Light angle (degrees) and relative errors of kd*C_s (worst channel), ks and n."""
    scale = SENSOR.exposure * SENSOR.gains[1]
    light = np.asarray(data["light"]["direction"])
    angle = np.degrees(np.arccos(np.clip(light @ LIGHT.direction, -1, 1)))
    kd = np.array(data["diffuse_rgb"]["value"]) / (scale * MATERIAL.kd * MATERIAL.surface_colour)
    ks = np.mean(data["specular_rgb"]["value"]) / (scale * MATERIAL.ks)
    return [
        angle,
        np.max(np.abs(kd - 1)),
        abs(ks - 1),
        abs(data["shininess"]["value"] / MATERIAL.shininess - 1),
    ]


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2e")
    scene = sphere_scene(MATERIAL, LIGHT, 512, 512, margin=2.0)
    calibration = synthesize(
        scene, SENSOR, "pyrender-phong", seed=0, chart=True, flat_field=True, dark_frame=True
    )
    write_capture(calibration, str(root / "cal"))
    (root / "shots").mkdir()
    for seed in SEEDS:
        write_capture(
            synthesize(scene, SENSOR, "pyrender-phong", seed=seed, chart=True),
            str(root / "shots" / f"shot{seed}"),
        )
    made = run_photofit(
        "calibrate",
        "--dark",
        "cal_dark.jpg",
        "--flat",
        "cal_flat.jpg",
        "--chart",
        "cal.jpg",
        "--light-sphere",
        "cal.jpg",
        "-o",
        "camera.json",
        cwd=root,
    )
    assert made.returncode == 0, made.stderr
    assert "wrote camera.json" in made.stdout, made.stdout
    (root / "linear").mkdir()
    applied = run_photofit("linearize", "--calib", "camera.json", "shots", "-o", "linear", cwd=root)
    assert applied.returncode == 0, applied.stderr
    return root


@pytest.mark.slow
def test_a_profile_makes_real_style_jpegs_fit(calibrated):
    profile = read_profile(calibrated / "camera.json")
    delta_e = profile.quality["chart_delta_e2000"]
    assert delta_e["mean"] <= 1.0 and delta_e["max"] <= 3.0, delta_e
    # the light, calibrated on the chart's white patches and the sphere of the calibration frame
    light = profile.light
    direction_error = np.degrees(
        np.arccos(np.clip(np.dot(light["direction"], LIGHT.direction), -1, 1))
    )
    assert direction_error <= 0.3, direction_error
    # irradiance on the chart: exposure * gain_green * (I_i L_z + I_a); the intensity divides
    # by L_z, so the ambient light on the chart stays in it (documented)
    scale = SENSOR.exposure * SENSOR.gains[1]
    irradiance = scale * (LIGHT.colour * LIGHT.direction[2] + LIGHT.ambient)
    assert np.array(light["irradiance"]) == pytest.approx(irradiance, rel=0.01)
    assert np.array(light["intensity"]) == pytest.approx(irradiance / LIGHT.direction[2], rel=0.01)
    # each 512² fit costs about 0.9 CPU-s: the uncalibrated comparison line and the linearized
    # folder's check on the first three seeds (the folder's fit is the profile's within float32
    # rounding, and the uncalibrated errors are the sensor's, the same in every seed)
    raw, corrected, folder = [], [], []
    for seed in SEEDS:
        shot = calibrated / "shots" / f"shot{seed}.jpg"
        with_profile = fit_capture(shot, model="phong", profile=profile)
        corrected.append(errors(with_profile.data))
        if seed > SEEDS[2]:
            continue
        raw.append(errors(fit_capture(shot, model="phong").data))
        from_folder = fit_capture(calibrated / "linear" / f"shot{seed}.json", model="phong")
        folder.append(errors(from_folder.data))
        # the folder's EXR is the profile applied once: the same fit within float32 rounding
        assert from_folder.data["light"]["direction"] == pytest.approx(
            with_profile.data["light"]["direction"], abs=1e-5
        )
    print("uncalibrated errors, seed by seed", np.round(raw, 4))
    raw, corrected, folder = (np.median(e, axis=0) for e in (raw, corrected, folder))
    print(
        "median errors (light deg, kd, ks, n): uncalibrated",
        np.round(raw, 4),
        "calibrated",
        np.round(corrected, 4),
        "linearized folder",
        np.round(folder, 4),
    )
    # the fitter issue's real-style targets, met with the profile ...
    for angle, kd, ks, n in (corrected, folder):
        assert angle <= 0.3 and kd <= 0.01 and ks <= 0.05 and n <= 0.10
    # ... and measurably missed without it (sRGB undone, nothing else): the black level,
    # vignetting and colour stay in the data
    assert raw[0] > 0.3 and raw[1] > 0.05, raw


@pytest.mark.slow
def test_a_reference_sphere_of_known_albedo_makes_the_coefficients_absolute(calibrated):
    """A white matte reference sphere (kd = ka = 0.9) under the same light: the light's and the
    ambient's intensities from its fit over its albedo, so the fit reports kd, C_s and ka
    themselves (no ambient bias, unlike the chart's irradiance)."""
    root = calibrated
    reference = Material(kd=0.9, ka=0.9, ks=0.0, surface_colour=[1.0, 1.0, 1.0])
    scene = sphere_scene(reference, LIGHT, 512, 512, margin=2.0)
    write_capture(synthesize(scene, SENSOR, "pyrender-phong", seed=20), str(root / "white"))
    made = run_photofit(
        "calibrate",
        "--dark",
        "cal_dark.jpg",
        "--flat",
        "cal_flat.jpg",
        "--chart",
        "cal.jpg",
        "--light-sphere",
        "white.jpg",
        "--sphere-albedo",
        "0.9",
        "-o",
        "absolute.json",
        cwd=root,
    )
    assert made.returncode == 0, made.stderr
    profile = read_profile(root / "absolute.json")
    scale = SENSOR.exposure * SENSOR.gains[1]
    assert np.array(profile.light["intensity"]) == pytest.approx(scale * LIGHT.colour, rel=0.01)
    assert np.array(profile.light["ambient"]) == pytest.approx(scale * LIGHT.ambient, rel=0.05)
    kd, ka, colour = [], [], []
    for seed in SEEDS:
        coefficients = fit_capture(
            root / "shots" / f"shot{seed}.jpg", model="phong", profile=profile
        ).data["coefficients"]
        assert coefficients["scale"] == "absolute"
        kd.append(coefficients["kd"])
        ka.append(coefficients["ka"])
        colour.append(coefficients["surface_colour"])
    kd, ka, colour = np.median(kd), np.median(ka), np.median(colour, axis=0)
    print("absolute: kd", kd, "ka", ka, "surface colour", colour)
    # the fit's convention: kd is the largest channel of kd*C_s, the colour is kd*C_s / kd, and
    # ka is relative to that colour (so the truth is ka * max(C_s))
    brightest = np.max(MATERIAL.surface_colour)
    assert kd * colour == pytest.approx(MATERIAL.kd * MATERIAL.surface_colour, rel=0.01)
    assert ka == pytest.approx(MATERIAL.ka * brightest, rel=0.05)
