"""The re-render report: the fit shaded in flat, Gouraud and Phong, metrics, figures, HTML.

The capture: a glossy sphere (kd 0.7, ks 0.4, n 40) rendered by the scanline shader at 160 px and
passed through an 8-bit sRGB camera with shot and read noise (seed 0). The report re-renders it
as an icosphere of 3 subdivisions (1,280 faces), coarse enough for the notes' differences between
the shading modes to show.
"""

import base64
import io
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from photofit_cli.main import main

from photofit.errors import PhotofitError
from photofit.fit import fit_capture
from photofit.model import Light, Material
from photofit.report import build_report, rerender_modes, write_report
from photofit.report.metrics import delta_e2000, image_metrics, linear_srgb_to_lab
from photofit.synth.capture import synthesize, write_capture
from photofit.synth.scene import sphere_scene
from photofit.synth.sensor import Sensor

MATERIAL = Material(kd=0.7, ka=0.1, ks=0.4, shininess=40, surface_colour=[0.9, 0.6, 0.3])
LIGHT = Light(direction=[0.3, 0.5, 0.8])
SENSOR = Sensor(bit_depth=8, tone_curve="srgb", full_well=4000.0, read_noise=2.0)
CHROMIUM = shutil.which("chromium")
DATA_URI = re.compile(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)"')


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    root = tmp_path_factory.mktemp("report")
    scene = sphere_scene(MATERIAL, LIGHT, 160, 160)
    write_capture(synthesize(scene, SENSOR, "scanline", seed=0), str(root / "glossy"))
    return root / "glossy.png"


@pytest.fixture(scope="module")
def fitted(capture):
    result = fit_capture(capture)
    assert result and result.data["model"] == "phong", result.message
    return result


@pytest.fixture(scope="module")
def report(capture, fitted):
    return build_report(capture, fitted)


@pytest.fixture(scope="module")
def page(report, tmp_path_factory):
    path = tmp_path_factory.mktemp("page") / "report.html"
    write_report(report, path)
    return path


# ---- the re-render goes through the renderer's own shading paths --------------------------


def test_products_shade_as_the_material_they_come_from():
    """rho = kd C_s, alpha = ka C_s, sigma = ks (I = 1): the fit's colour function, shaded by
    the scanline shader, gives the same image as rendering the Material in every mode."""
    from photofit.raster import render

    scene = sphere_scene(MATERIAL, LIGHT, 96, 96, subdivisions=2)
    data = {"model": "phong", "light": {"direction": LIGHT.direction.tolist()},
            "diffuse_rgb": {"value": (MATERIAL.kd * MATERIAL.surface_colour).tolist()},
            "ambient_rgb": {"value": (MATERIAL.ka * MATERIAL.surface_colour).tolist()},
            "specular_rgb": {"value": [MATERIAL.ks] * 3},
            "shininess": {"value": MATERIAL.shininess}}
    images, mask = rerender_modes(data, scene.mesh, scene.camera)
    for mode, image in images.items():
        expected = render(scene.mesh, scene.camera, MATERIAL, LIGHT, mode)
        assert np.array_equal(mask, expected.mask)
        # model.shade evaluates float32 normals in float32, and the n = 40 power multiplies
        # its relative rounding (6e-8) by 40; the products are evaluated in float64
        assert np.max(np.abs(image - expected.image)) < 1e-5, mode
    flat = images["flat"]
    assert not np.allclose(flat, images["phong"])  # the modes differ on 320 faces


# ---- metrics ---------------------------------------------------------------------------


def test_metrics_by_hand():
    rng = np.random.default_rng(1234)
    reference = rng.uniform(0.1, 0.9, (32, 32, 3))
    mask = np.zeros((32, 32), bool)
    mask[4:28, 4:28] = True
    same = image_metrics(reference, reference, mask)
    assert same["rmse"] == 0 and same["psnr_db"] == np.inf
    assert same["ssim"] == pytest.approx(1.0) and same["delta_e2000_p95"] == 0
    offset = image_metrics(reference, reference + 0.1, mask)
    assert offset["rmse"] == pytest.approx(0.1) and offset["psnr_db"] == pytest.approx(20.0)
    outside_only = reference.copy()
    outside_only[~mask] = 0.0  # differences outside the mask do not count
    assert image_metrics(reference, outside_only, mask)["ssim"] == pytest.approx(1.0)
    noisy = image_metrics(reference, reference + rng.normal(0, 0.05, reference.shape), mask)
    assert 0 < noisy["ssim"] < 0.99 and 0 < noisy["delta_e2000_mean"] < noisy["delta_e2000_p95"]


def test_lab_of_linear_srgb():
    assert linear_srgb_to_lab([1.0, 1.0, 1.0]) == pytest.approx([100.0, 0.0, 0.0], abs=0.01)
    assert linear_srgb_to_lab([0.0, 0.0, 0.0]) == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    assert linear_srgb_to_lab([0.18] * 3)[0] == pytest.approx(49.5, abs=0.1)  # mid grey
    assert float(delta_e2000([0.5, 0.2, 0.1], [0.5, 0.2, 0.1])) == 0.0


def test_report_metrics_follow_the_notes(report):
    """On a coarse tessellation Phong beats Gouraud beats flat, and Gouraud loses the
    highlight that Phong keeps (the notes' comparison), measured against the capture."""
    m = report.metrics
    for values in m.values():
        assert all(np.isfinite(v) for v in values.values())
        assert values["psnr_db"] == pytest.approx(-20 * np.log10(values["rmse"]))
        assert 0 < values["ssim"] <= 1
    assert m["phong"]["psnr_db"] > m["gouraud"]["psnr_db"] > m["flat"]["psnr_db"]
    assert m["phong"]["ssim"] > m["gouraud"]["ssim"] > m["flat"]["ssim"]
    assert (m["phong"]["delta_e2000_mean"] < m["gouraud"]["delta_e2000_mean"]
            < m["flat"]["delta_e2000_mean"])
    assert m["phong"]["highlight_rmse"] < 0.5 * m["gouraud"]["highlight_rmse"]
    # measured: flat 34.97, Gouraud 37.82, Phong 40.98 dB; Phong is limited by the 8-bit noise
    assert m["phong"]["psnr_db"] >= 39.0
    assert report.details["faces"] == 1280
    assert report.details["object_pixels_not_covered"] == 0
    assert report.details["pixels_compared"] > 0.95 * np.pi * (160 / 2.2) ** 2


def test_a_fine_tessellation_brings_the_modes_together(capture, fitted, report):
    fine = build_report(capture, fitted, subdivisions=5)
    spread = {name: r.metrics["phong"]["psnr_db"] - r.metrics["flat"]["psnr_db"]
              for name, r in (("coarse", report), ("fine", fine))}
    assert spread["fine"] < 0.5 * spread["coarse"]


SAMPLES = Path(__file__).resolve().parents[1] / "samples"


@pytest.mark.parametrize("sample", ["capsule.png", "matte-sphere.png"])
def test_mesh_and_detected_sphere_captures(sample, tmp_path):
    """A mesh at its pose (1,152 faces), and a sphere found in an image without a sidecar."""
    from photofit.fit import fit_detected_sphere

    if sample == "capsule.png":
        path = SAMPLES / sample
        result = fit_capture(path)
    else:
        path = tmp_path / sample
        shutil.copy(SAMPLES / sample, path)
        result = fit_detected_sphere(path)
    assert result, result.message
    m = build_report(path, result).metrics
    assert m["phong"]["psnr_db"] > m["gouraud"]["psnr_db"] > m["flat"]["psnr_db"] > 25.0


# ---- the page ----------------------------------------------------------------------------


def test_page_is_self_contained(page, report, fitted):
    from PIL import Image

    text = page.read_text(encoding="utf-8")
    markup = DATA_URI.sub("<img>", text)
    for outside in ("http:", "https:", "//", "<script", "<link", "url(", "@import", "<iframe",
                    "file:"):
        assert outside not in markup, outside
    assert re.findall(r'src="([^"]{0,22})', text) == ["data:image/png;base64,"] * 3
    images = [Image.open(io.BytesIO(base64.b64decode(b))) for b in DATA_URI.findall(text)]
    assert [im.size[0] > 100 for im in images] == [True] * 3
    for needle in ("flat", "Gouraud", "Phong", "icosphere, 3 subdivisions", "1,280 faces",
                   "95% interval", "SSIM", "ΔE2000"):
        assert needle in text, needle
    assert f"{report.metrics['phong']['psnr_db']:.2f}" in text
    assert fitted.message.replace(",", "") in text.replace(",", "")


def _probe(page, tmp_path):
    """Open a copy of the page with a probe script in headless Chromium; each image's
    (complete, naturalWidth), read back from the DOM after the load event."""
    probe = tmp_path / "probe.html"
    script = ("<img id=broken src='data:image/png;base64,AAAA'><script>"
              "window.addEventListener('load', () => document.body.setAttribute('data-widths',"
              " JSON.stringify(Array.from(document.images, i => [i.complete, i.naturalWidth]))))"
              "</script></body>")
    probe.write_text(page.read_text(encoding="utf-8").replace("</body>", script),
                     encoding="utf-8")
    result = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
                             "--disable-dev-shm-usage", f"--user-data-dir={tmp_path / 'profile'}",
                             "--dump-dom", probe.as_uri()],
                            capture_output=True, text=True, timeout=120)
    found = re.search(r'data-widths="([^"]*)"', result.stdout)
    assert found, result.stderr[-2000:]
    return json.loads(found.group(1).replace("&quot;", '"'))


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed "
                    "(make test installs it: make test-deps)")
def test_every_figure_decodes_in_headless_chromium(page, tmp_path):
    from PIL import Image

    widths = _probe(page, tmp_path)
    text = page.read_text(encoding="utf-8")
    expected = [Image.open(io.BytesIO(base64.b64decode(b))).size[0]
                for b in DATA_URI.findall(text)]
    assert len(expected) == 3
    assert widths[:-1] == [[True, w] for w in expected]
    assert widths[-1] == [True, 0], "the probe's broken image must not decode"


# ---- API errors -----------------------------------------------------------------------


def test_bad_fits_are_refused(capture, fitted):
    with pytest.raises(PhotofitError, match="the fit failed"):
        build_report(capture, {"success": False, "message": "nothing is lit"})
    with pytest.raises(PhotofitError, match="not a photofit fit"):
        build_report(capture, {"schema": "photofit.capture"})
    with pytest.raises(PhotofitError, match="missing field 'diffuse_rgb'"):
        build_report(capture, {"light": {"direction": [0, 0, 1]}})
    with pytest.raises(PhotofitError, match="joint fit"):
        build_report(capture, {"schema": "photofit.fit", "success": True, "images": 12})
    other = dict(fitted.data, capture={"image": "another.png", "sidecar": "another.json"})
    with pytest.raises(PhotofitError, match="made from 'another.png'"):
        build_report(capture, other)


def test_a_calibrated_fit_needs_its_profile(capture):
    from photofit.calibrate.profile import CalibrationProfile

    profile = CalibrationProfile(tone={"curve": "srgb", "source": "given"})
    result = fit_capture(capture, profile=profile)
    assert result, result.message
    with pytest.raises(PhotofitError, match="calibration profile"):
        build_report(capture, result)
    calibrated = build_report(capture, result, profile=profile)
    assert calibrated.details["tone_curve"] == "calibration profile"
    assert calibrated.metrics["phong"]["psnr_db"] > 39.0


# ---- the commands ------------------------------------------------------------------------


def run(capsys, *args):
    status = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err


def test_report_command(capture, fitted, tmp_path, capsys):
    fit_json = tmp_path / "fit.json"
    fit_json.write_text(json.dumps(fitted.to_dict()))
    out_page = tmp_path / "page.html"
    status, out, err = run(capsys, "report", capture, fit_json, "-o", out_page)
    assert status == 0, err
    assert out_page.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    assert re.search(r"phong +RMSE [0-9.]+ +PSNR +4[0-9]\.[0-9]+ dB", out), out
    status, _, err = run(capsys, "report", capture, fit_json, "-o", out_page)
    assert status == 2 and "already exists" in err


def test_fit_command_writes_the_report_unless_told_not_to(capture, tmp_path, capsys,
                                                          monkeypatch):
    monkeypatch.chdir(tmp_path)
    status, out, err = run(capsys, "fit", capture, "--no-report")
    assert status == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["glossy_fit.json"]
    (tmp_path / "results").mkdir()
    status, out, err = run(capsys, "fit", capture, "-o", "results/g.json")
    assert status == 0, err
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == ["g.json",
                                                                      "glossy_report.html"]
    assert "wrote results/glossy_report.html" in out
    status, out, err = run(capsys, "fit", capture, "-o", "h.json", "--report", "mine.html")
    assert status == 0 and (tmp_path / "mine.html").exists(), err


def _bad_inputs(root, capture, fitted):
    """name -> (arguments, words expected in the one-line error)."""
    good = root / "good_fit.json"
    good.write_text(json.dumps(fitted.to_dict()))
    failed = root / "failed_fit.json"
    failed.write_text(json.dumps({"schema": "photofit.fit", "schema_version": 1,
                                  "success": False, "message": "nothing is lit"}))
    sidecar = capture.with_suffix(".json")
    notjson = root / "broken.json"
    notjson.write_text("{broken")
    for name in ("small", "other"):
        write_capture(synthesize(sphere_scene(MATERIAL, LIGHT, 96, 96), SENSOR, "scanline"),
                      str(root / name))
    data = json.loads((root / "small.json").read_text())
    data["camera"]["width"] = 50
    (root / "small.json").write_text(json.dumps(data))
    return {
        "a capture sidecar given as the fit": ([capture, sidecar], "not a photofit fit"),
        "fit file not JSON": ([capture, notjson], "not valid JSON"),
        "fit file missing": ([capture, root / "nothing.json"], "no such file"),
        "a failed fit": ([capture, failed], "the fit failed (nothing is lit)"),
        "capture of another size than its camera": ([root / "small.png", good],
                                                     "small.json"),
        "another capture than the fitted one": ([root / "other.png", good],
                                                "made from 'glossy.png'"),
    }


def test_bad_input_gets_one_line_and_no_page(capture, fitted, tmp_path, capsys):
    cases = _bad_inputs(tmp_path, capture, fitted)
    assert len(cases) == 6
    for name, (args, expected) in cases.items():
        out_page = tmp_path / "page.html"
        status, _, err = run(capsys, "report", *args, "-o", out_page)
        lines = err.strip().splitlines()
        assert status == 2 and len(lines) == 1 and expected in lines[0], (name, err)
        assert lines[0].startswith("photofit: error: ")
        assert not out_page.exists(), name
