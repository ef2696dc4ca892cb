"""Synthetic captures: cross-renderer agreement, the sensor model piece by piece, headless
OpenGL, released renderers, seeds, and bad input."""

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from photofit import PhotofitError
from photofit.calibrate.tone import srgb_decode
from photofit.io.diligent import read_light_set
from photofit.model import Light, Material, shade
from photofit.raster import render
from photofit.synth.capture import render_scene, synthesize, write_capture
from photofit.synth.offscreen import select_gl_platform
from photofit.synth.scene import sphere_scene
from photofit.synth.sensor import Sensor, response_decode, response_encode, vignetting_gain
from tests.conftest import analytic_sphere, psnr, run_photofit

GLOSSY = Material(kd=0.7, ka=0.1, ks=0.4, shininess=30.0, surface_colour=[0.9, 0.6, 0.3])
LIGHT = Light(direction=[0.3, 0.5, 0.8], colour=[1.0, 0.95, 0.9], ambient=[0.8, 0.8, 1.0])


def interior(coverage, mask, pixels=3):
    """Pixels fully covered in both renderings, away from the silhouette."""
    both = ((coverage >= 1.0) & mask).astype(np.uint8)
    return cv2.erode(both, np.ones((2 * pixels + 1, 2 * pixels + 1), np.uint8)).astype(bool)


@pytest.fixture(scope="module", params=["orthographic", "perspective"])
def scene(request):
    return sphere_scene(GLOSSY, LIGHT, 256, 256, projection=request.param, fov_y_deg=40.0)


@pytest.mark.parametrize("shading", ["phong", "gouraud", "flat"])
def test_pyrender_phong_and_scanline_agree(scene, shading):
    gl_image, coverage = render_scene(scene, "pyrender-phong", shading)
    frame = render(scene.mesh, scene.camera, scene.material, scene.light, shading)
    inside = interior(coverage, frame.mask)
    assert inside.sum() > 20_000
    value = psnr(frame.image[inside], gl_image[inside])
    assert value >= 45.0, f"{shading}: PSNR {value:.1f} dB"


@pytest.mark.parametrize("renderer", ["pyrender-phong", "scanline"])
def test_each_renderer_agrees_with_the_analytic_model(scene, renderer):
    image, coverage = render_scene(scene, renderer, "phong")
    hit, normal, point, margin = analytic_sphere(scene.camera, [0, 0, 0], 1.0)
    reference = shade(
        np.where(hit[..., None], normal, 0.0), scene.camera.view_dirs(point), GLOSSY, LIGHT
    )
    inside = hit & (coverage >= 1.0) & (margin > 3)
    value = psnr(reference[inside], image[inside])
    assert value >= 45.0, f"{renderer}: PSNR {value:.1f} dB"


def test_pyrender_pbr_is_a_plausible_mismatch(scene):
    matte = Material(kd=0.8, ka=0.05, ks=0.0, shininess=1.0, surface_colour=[0.9, 0.6, 0.3])
    image, coverage = render_scene(scene.with_material(matte), "pyrender-pbr")
    assert image.dtype == np.float32 and 0.0 <= image.min() and image.max() <= 1.0
    lit = scene.light.direction
    hit, normal, _, margin = analytic_sphere(scene.camera, [0, 0, 0], 1.0)
    inside = hit & (coverage >= 1.0) & (margin > 3)
    brightness = image[inside].mean(axis=1)
    # a rough dielectric is nearly Lambertian: the same light, another reflectance model
    assert np.corrcoef(brightness, np.clip(normal[inside] @ lit, 0, None))[0, 1] > 0.95


# ---- the sensor model, stage by stage ----------------------------------------------------------


def test_poisson_gaussian_noise_statistics(rng):
    sensor = Sensor(full_well=1000.0, read_noise=5.0, bit_depth=32)
    x = 0.3
    values = sensor.expose(np.full((300, 300, 3), x), rng)
    expected_var = x / 1000.0 + (5.0 / 1000.0) ** 2
    assert abs(values.mean() - x) < 4 * np.sqrt(expected_var / values.size)
    assert values.var() == pytest.approx(expected_var, rel=0.03)


def test_vignetting_profile():
    sensor = Sensor(vignetting=0.4, bit_depth=32)
    values = sensor.expose(np.ones((101, 151, 3)), np.random.default_rng(0))[..., 1]
    np.testing.assert_allclose(values, vignetting_gain(101, 151, 0.4), atol=1e-12)
    assert values[50, 75] == pytest.approx(1.0, abs=1e-3)
    assert values[0, 0] == pytest.approx(0.6, abs=0.02)  # 40% fall-off at the corners


@pytest.mark.parametrize("curve", ["srgb", "gamma", "response", "linear"])
def test_tone_curve_round_trip(curve):
    sensor = Sensor(tone_curve=curve, gamma=1.8, bit_depth=16)
    x = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(sensor.decode(sensor.encode(x)), x, atol=1e-12)
    assert np.all(np.diff(sensor.encode(x)) > 0)  # monotone


def test_response_curve_has_a_shoulder():
    x = np.array([0.0, 0.1, 0.5, 1.0])
    np.testing.assert_allclose(response_decode(response_encode(x)), x, atol=1e-12)
    assert response_encode(1.0) == pytest.approx(1.0)
    assert response_encode(0.5) > 0.5 ** (1 / 2.2)  # compresses the highlights


@pytest.mark.parametrize("bits, dtype", [(8, np.uint8), (16, np.uint16)])
def test_bit_depth_black_level_and_saturation(bits, dtype):
    sensor = Sensor(black_level=0.05, tone_curve="linear", bit_depth=bits)
    radiance = np.zeros((1, 3, 3))
    radiance[0, 1] = 0.5
    radiance[0, 2] = 2.0  # saturates
    codes = sensor.capture(radiance, np.random.default_rng(0))
    top = 2**bits - 1
    assert codes.dtype == dtype
    np.testing.assert_array_equal(codes[0, :, 0], np.rint(np.array([0.05, 0.55, 1.0]) * top))


def test_colour_matrix_then_gains():
    matrix = ((0.8, 0.2, 0.0), (0.1, 0.8, 0.1), (0.0, 0.3, 0.7))
    sensor = Sensor(colour_matrix=matrix, gains=(1.2, 1.0, 0.9), bit_depth=32)
    x = np.array([[[0.2, 0.5, 0.1]]])
    np.testing.assert_allclose(
        sensor.expose(x, np.random.default_rng(0))[0, 0],
        (np.array(matrix) @ x[0, 0]) * [1.2, 1.0, 0.9],
    )


def test_eight_bit_srgb_capture_decodes_to_the_radiance(rng):
    sensor = Sensor(tone_curve="srgb", bit_depth=8)
    radiance = rng.uniform(0, 1, size=(20, 20, 3))
    codes = sensor.capture(radiance, rng)
    np.testing.assert_allclose(srgb_decode(codes / 255.0), radiance, atol=0.01)


@pytest.mark.parametrize(
    "field, value",
    [
        ("vignetting", 0.7),
        ("exposure", 0.0),
        ("black_level", -0.1),
        ("tone_curve", "log"),
        ("gains", (1.0, 0.0, 1.0)),
    ],
)
def test_bad_sensor(field, value):
    with pytest.raises(PhotofitError, match=field):
        replace(Sensor(bit_depth=8, tone_curve="srgb"), **{field: value}).validate()


# ---- headless OpenGL, released renderers ------------------------------------------------------


def test_egl_is_chosen_by_default(monkeypatch):
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    assert select_gl_platform() in ("egl", "osmesa")
    import ctypes.util

    if ctypes.util.find_library("EGL"):
        assert os.environ["PYOPENGL_PLATFORM"] == "egl"


def test_osmesa_is_the_fallback(monkeypatch):
    import ctypes.util

    real = ctypes.util.find_library
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    monkeypatch.setattr(
        ctypes.util, "find_library", lambda name: None if name == "EGL" else real(name)
    )
    assert select_gl_platform() == "osmesa"


@pytest.mark.slow  # 4.6 CPU-s measured (a fresh OSMesa process)
def test_rendering_through_osmesa_gives_the_same_image(tmp_path):
    script = (
        "import numpy as np\n"
        "from photofit.model import Light, Material\n"
        "from photofit.synth.scene import sphere_scene\n"
        "from photofit.synth.capture import render_scene\n"
        "s = sphere_scene(Material(ks=0.3), Light(), 64, 64, subdivisions=3)\n"
        "image, _ = render_scene(s, 'pyrender-phong')\n"
        f"np.save({str(tmp_path)!r} + '/' + __import__('os').environ['PYOPENGL_PLATFORM'],"
        " image)\n"
    )
    for platform in ("egl", "osmesa"):
        env = dict(os.environ, PYOPENGL_PLATFORM=platform)
        result = subprocess.run(
            [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300
        )
        assert result.returncode == 0, result.stderr[-2000:]
    egl, osmesa = np.load(tmp_path / "egl.npy"), np.load(tmp_path / "osmesa.npy")
    assert psnr(egl, osmesa) > 60


@pytest.mark.slow  # 230 renders in a fresh process: ~20 s
def test_repeated_renders_do_not_grow_memory():
    # The growth slope of the resident set over 200 renders after a warm-up, by least squares
    # over one sample every 10 renders. Measured without a leak: 0.2-4.8 kB per render (the
    # allocator's noise; the old test allowed 5% of 345 MB over 950 renders, 18 kB each); a
    # 20 kB per render leak put in on purpose reads 17. A leaked OpenGL context costs far more.
    # pyrender's OffscreenRenderer.delete runs gc.collect() at every render: gc.freeze() after
    # the warm-up leaves the objects alive by then out of those collections (0.055 of the 0.125
    # CPU-s a render); what a render leaves behind is still collected, or counted if it stays.
    script = (
        "import gc\n"
        "import numpy as np\n"
        "from photofit.model import Light, Material\n"
        "from photofit.synth.scene import sphere_scene\n"
        "from photofit.synth.capture import render_scene\n"
        "def rss():\n"
        "    for line in open('/proc/self/status'):\n"
        "        if line.startswith('VmRSS'):\n"
        "            return int(line.split()[1])\n"
        "s = sphere_scene(Material(ks=0.3), Light(), 16, 16, subdivisions=1)\n"
        "for _ in range(30):\n"
        "    render_scene(s, 'pyrender-phong')\n"
        "gc.freeze()\n"
        "samples = []\n"
        "for i in range(200):\n"
        "    render_scene(s, 'pyrender-phong')\n"
        "    if i % 10 == 9:\n"
        "        samples.append(rss())\n"
        "slope = np.polyfit(np.arange(10, 201, 10), samples, 1)[0]\n"
        "print(samples[0], slope)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stderr[-2000:]
    warm, slope = map(float, result.stdout.split())
    assert slope <= 10.0, f"RSS grows by {slope:.1f} kB per render (from {warm:.0f} kB)"


# ---- files, seeds, bad input -------------------------------------------------------------------


def synth(*args):
    return run_photofit("synth", *args, timeout=300)


REAL_STYLE = [
    "--subdivisions",
    4,
    "--size",
    160,
    "--ks",
    0.3,
    "--preset",
    "real-style",
    "--chart",
    "--margin",
    1.9,
    "--bracket=-1,1",
    "--flat-field",
    "--normals",
]


@pytest.mark.slow  # 8 s idle: three real-style synth commands (bracket, flat field, chart)
def test_same_seed_same_bytes_and_another_seed_differs(tmp_path):
    for name, seed in (("a", 7), ("b", 7), ("c", 8)):
        (tmp_path / name).mkdir()
        result = synth(*REAL_STYLE, "--seed", seed, "-o", tmp_path / name / "cap.jpg")
        assert result.returncode == 0, result.stderr
    files = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert len(files) == 7
    for name in files:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert (tmp_path / "a" / "cap.jpg").read_bytes() != (tmp_path / "c" / "cap.jpg").read_bytes()


def test_sidecar_separates_truth_from_what_is_known(tmp_path):
    import json

    scene = sphere_scene(GLOSSY, LIGHT, 96, 96, margin=1.8, subdivisions=4)
    capture = synthesize(scene, Sensor(tone_curve="srgb", bit_depth=8), "scanline", chart=True)
    sidecar = json.loads(Path(write_capture(capture, str(tmp_path / "cap"))).read_text())
    assert sidecar["schema"] == "photofit.capture" and sidecar["schema_version"] == 1
    assert set(sidecar) >= {"camera", "geometry", "truth", "files", "image"}
    assert "material" not in json.dumps({k: v for k, v in sidecar.items() if k != "truth"})
    assert sidecar["truth"]["material"]["ks"] == GLOSSY.ks
    assert sidecar["geometry"]["kind"] == "sphere"
    assert sidecar["geometry"]["centre_image"] == [48.0, 48.0]
    assert sidecar["geometry"]["radius_image_px"] == pytest.approx(96 / 2 / 1.8)
    assert len(sidecar["truth"]["chart"]["patches"]) == 24


def test_diligent_set_reads_back(tmp_path):
    folder = tmp_path / "set"
    result = synth("--lights", 5, "--subdivisions", 3, "--size", 64, "--ks", 0.2, "-o", folder)
    assert result.returncode == 0, result.stderr
    light_set = read_light_set(folder)
    assert len(light_set.filenames) == 5
    np.testing.assert_allclose(np.linalg.norm(light_set.directions, axis=1), 1.0, atol=1e-8)
    image = cv2.imread(light_set.image_path(0), cv2.IMREAD_UNCHANGED)
    assert image.dtype == np.uint16 and image.shape == (64, 64, 3)
    assert cv2.imread(str(folder / "mask.png"), cv2.IMREAD_UNCHANGED).max() == 255
    assert (folder / "Normal_gt.png").exists()


BAD_SYNTH = {
    "zero light direction": (["--light-dir", "0,0,0"], "light direction"),
    "negative ks": (["--ks", "-0.1"], "ks"),
    "n out of range": (["--shininess", "0.5"], "shininess"),
    "unknown renderer": (["--renderer", "povray"], "--renderer"),
    "vignetting out of range": (["--vignetting", "0.9"], "vignetting"),
    "unknown output type": (["-o", "{d}/cap.gif"], "cap.gif"),
}


@pytest.mark.parametrize("case", list(BAD_SYNTH))
def test_bad_synth_input(tmp_path, case):
    args, expected = BAD_SYNTH[case]
    args = [a.format(d=tmp_path) for a in args]
    if "-o" not in args:
        args += ["-o", str(tmp_path / "cap.png")]
    result = synth("--subdivisions", 1, "--size", 16, *args)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0] and "Traceback" not in result.stderr
    assert list(tmp_path.iterdir()) == []


def test_unwritable_output_folder(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip("running as a user who can write anywhere (root)")
        result = synth("--subdivisions", 1, "--size", 16, "-o", locked / "cap.png")
        assert result.returncode == 2 and "not writable" in result.stderr
    finally:
        locked.chmod(0o700)


def test_existing_outputs_are_kept_without_force(tmp_path):
    target = tmp_path / "cap.png"
    sidecar = tmp_path / "cap.json"
    sidecar.write_text("the user's notes")
    result = synth("--subdivisions", 1, "--size", 16, "-o", target)
    assert result.returncode == 2 and "--force" in result.stderr
    assert sidecar.read_text() == "the user's notes" and not target.exists()
    assert synth("--subdivisions", 1, "--size", 16, "-o", target, "--force").returncode == 0
    assert target.exists() and sidecar.read_text() != "the user's notes"


def _same_numbers(a, b, path=""):
    """``a == b`` for parsed JSON, floats to 1e-12 relative: the truth blocks' derived numbers
    (a chart's patch values) move in the last bit with the numpy/colour-science release (numpy
    2.4.6, colour-science 0.4.7: real-style.json's patches by 1 ulp, every image byte the same)."""
    if isinstance(a, float) or isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-12, abs=1e-15), path
    elif isinstance(a, dict) and isinstance(b, dict):
        assert a.keys() == b.keys(), path
        for key in a:
            _same_numbers(a[key], b[key], f"{path}.{key}")
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), path
        for index, (x, y) in enumerate(zip(a, b, strict=True)):
            _same_numbers(x, y, f"{path}[{index}]")
    else:
        assert a == b, path


@pytest.mark.slow  # 6 s idle: every bundled sample rendered again
def test_bundled_samples_regenerate_byte_for_byte(tmp_path):
    samples = Path(__file__).resolve().parents[1] / "samples"
    result = subprocess.run(
        [sys.executable, str(samples / "make_samples.py"), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    made = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert len(made) > 30
    for name in made:
        ours, again = (samples / name).read_bytes(), (tmp_path / name).read_bytes()
        if name.suffix == ".json":  # the images byte for byte, the sidecars' numbers to 1e-12
            _same_numbers(json.loads(ours), json.loads(again), str(name))
        else:
            assert ours == again, name
