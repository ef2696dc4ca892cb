"""The re-render report: the fit shaded in flat, Gouraud and Phong, metrics, figures, HTML.

The capture: a glossy sphere (kd 0.7, ks 0.4, n 40) rendered by the scanline shader at 160 px and
passed through an 8-bit sRGB camera with shot and read noise (seed 0), exposed at 0.7 so that no
pixel clips: the notes' difference between Gouraud and Phong shading is in the highlight, and
clipped pixels are left out of the comparison (at exposure 1 the highlight's 272 brightest pixels
clip; the tests of clipped captures use that one and a brighter one). The report re-renders it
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
from photofit.model import Light, Material
from photofit.pipeline.capture import fit_capture
from photofit.report import build_report, rerender_modes, write_report
from photofit.report.fit_data import check_fit_data
from photofit.report.metrics import image_metrics
from photofit.synth.capture import synthesize, write_capture
from photofit.synth.scene import sphere_scene
from photofit.synth.sensor import Sensor

MATERIAL = Material(kd=0.7, ka=0.1, ks=0.4, shininess=40, surface_colour=[0.9, 0.6, 0.3])
LIGHT = Light(direction=[0.3, 0.5, 0.8])
SENSOR = Sensor(exposure=0.7, bit_depth=8, tone_curve="srgb", full_well=4000.0, read_noise=2.0)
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
    data = {
        "model": "phong",
        "light": {"direction": LIGHT.direction.tolist()},
        "diffuse_rgb": {"value": (MATERIAL.kd * MATERIAL.surface_colour).tolist()},
        "ambient_rgb": {"value": (MATERIAL.ka * MATERIAL.surface_colour).tolist()},
        "specular_rgb": {"value": [MATERIAL.ks] * 3},
        "shininess": {"value": MATERIAL.shininess},
    }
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


def test_colour_differences_are_the_calibrations_ciede2000(monkeypatch):
    """One CIEDE2000 in photofit (calibrate.colour.delta_e_2000): the report calls it. By hand,
    for greys (a* = b* = 0) CIEDE2000 is |dL*| / S_L, S_L = 1 + 0.015 (Lm - 50)^2 /
    sqrt(20 + (Lm - 50)^2), Lm the mean L*: white (L* 100) against black (0) is 100, and
    linear 0.18 (L* = 116 0.18^(1/3) - 16 = 49.496) against black is 49.496 / 1.37297."""
    import photofit.calibrate.colour as calibration_colour

    shared = calibration_colour.delta_e_2000
    calls = []

    def spy(linear_rgb, reference_rgb, reference_lab=None):
        calls.append(np.shape(linear_rgb))
        return shared(linear_rgb, reference_rgb, reference_lab)

    monkeypatch.setattr(calibration_colour, "delta_e_2000", spy)
    mask = np.zeros((24, 24), bool)
    mask[4:20, 4:20] = True
    black = np.zeros((24, 24, 3))
    assert image_metrics(black, black + 1.0, mask)["delta_e2000_mean"] == pytest.approx(100, 1e-6)
    assert calls == [(256, 3)]
    lightness = 116 * 0.18 ** (1 / 3) - 16
    mean_l = lightness / 2
    s_l = 1 + 0.015 * (mean_l - 50) ** 2 / np.sqrt(20 + (mean_l - 50) ** 2)
    grey = image_metrics(black, black + 0.18, mask)
    assert grey["delta_e2000_mean"] == pytest.approx(lightness / s_l, rel=1e-4)  # 36.05
    assert grey["delta_e2000_p95"] == pytest.approx(lightness / s_l, rel=1e-4)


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
    assert (
        m["phong"]["delta_e2000_mean"]
        < m["gouraud"]["delta_e2000_mean"]
        < m["flat"]["delta_e2000_mean"]
    )
    assert m["phong"]["highlight_rmse"] < 0.5 * m["gouraud"]["highlight_rmse"]
    # measured: flat 37.60, Gouraud 39.90, Phong 42.535 dB; Phong is limited by the 8-bit noise
    # (highlight RMSE: Gouraud 0.0277, Phong 0.0099). Over noise seeds 0-5 Phong is 42.535 to
    # 42.624 dB (std 0.03 dB): the bound is 3x that below seed 0's figure. A Phong re-render
    # whose gain is 1% off measures 42.24 dB (0.99: 41.91 dB) and fails it.
    assert m["phong"]["psnr_db"] >= 42.45
    assert report.details["faces"] == 1280
    assert report.details["object_pixels_not_covered"] == 0
    assert report.details["pixels_clipped"] == 0
    assert report.details["pixels_compared"] > 0.95 * np.pi * (160 / 2.2) ** 2


def test_a_fine_tessellation_brings_the_modes_together(capture, fitted, report):
    fine = build_report(capture, fitted, subdivisions=5)
    spread = {
        name: r.metrics["phong"]["psnr_db"] - r.metrics["flat"]["psnr_db"]
        for name, r in (("coarse", report), ("fine", fine))
    }
    assert spread["fine"] < 0.5 * spread["coarse"]


def test_the_report_is_the_same_for_any_number_of_threads(capture, fitted, report):
    # the figures and the modes' metrics are shared among threads (report.build._run_tasks):
    # one thread, two and four give the same page, byte for byte
    page = report.html()
    for jobs in (1, 2, 4):
        assert build_report(capture, fitted, jobs=jobs).html() == page


SAMPLES = Path(__file__).resolve().parents[1] / "samples"


@pytest.mark.slow  # 5.5 (capsule) and 6.7 (matte sphere) CPU-s measured
@pytest.mark.parametrize("sample", ["capsule.png", "matte-sphere.png"])
def test_mesh_and_detected_sphere_captures(sample, tmp_path):
    """A mesh at its pose (1,152 faces), and a sphere found in an image without a sidecar."""
    from photofit.pipeline.capture import fit_detected_sphere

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
    for outside in (
        "http:",
        "https:",
        "//",
        "<script",
        "<link",
        "url(",
        "@import",
        "<iframe",
        "file:",
    ):
        assert outside not in markup, outside
    assert re.findall(r'src="([^"]{0,22})', text) == ["data:image/png;base64,"] * 3
    images = [Image.open(io.BytesIO(base64.b64decode(b))) for b in DATA_URI.findall(text)]
    assert [im.size[0] > 100 for im in images] == [True] * 3
    for needle in (
        "flat",
        "Gouraud",
        "Phong",
        "icosphere, 3 subdivisions",
        "1,280 faces",
        "95% interval",
        "SSIM",
        "ΔE2000",
    ):
        assert needle in text, needle
    assert f"{report.metrics['phong']['psnr_db']:.2f}" in text
    assert fitted.message.replace(",", "") in text.replace(",", "")


def _probe(page, tmp_path):
    """Open a copy of the page with a probe script in headless Chromium; each image's
    (complete, naturalWidth), read back from the DOM after the load event."""
    probe = tmp_path / "probe.html"
    script = (
        "<img id=broken src='data:image/png;base64,AAAA'><script>"
        "window.addEventListener('load', () => document.body.setAttribute('data-widths',"
        " JSON.stringify(Array.from(document.images, i => [i.complete, i.naturalWidth]))))"
        "</script></body>"
    )
    probe.write_text(page.read_text(encoding="utf-8").replace("</body>", script), encoding="utf-8")
    result = subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            f"--user-data-dir={tmp_path / 'profile'}",
            "--dump-dom",
            probe.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    found = re.search(r'data-widths="([^"]*)"', result.stdout)
    assert found, result.stderr[-2000:]
    return json.loads(found.group(1).replace("&quot;", '"'))


@pytest.mark.skipif(
    CHROMIUM is None,
    reason="Debian's chromium is not installed (make test installs it: make test-deps)",
)
def test_every_figure_decodes_in_headless_chromium(page, tmp_path):
    from PIL import Image

    widths = _probe(page, tmp_path)
    text = page.read_text(encoding="utf-8")
    expected = [Image.open(io.BytesIO(base64.b64decode(b))).size[0] for b in DATA_URI.findall(text)]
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


# ---- clipped pixels ----------------------------------------------------------------------

#: name -> (sensor, whether the fit and the report correct it with a calibration profile). The
#: offset camera has a black level of 0.05 and gains 0.8, 1, 1.2: its profile's corrected full
#: scale is (1 - 0.05) g^-1, not 1.
CLIPPING = {
    "exposure 1": (Sensor(bit_depth=8, tone_curve="srgb", full_well=4000.0, read_noise=2.0), False),
    "exposure 1.6": (
        Sensor(exposure=1.6, bit_depth=8, tone_curve="srgb", full_well=4000.0, read_noise=2.0),
        False,
    ),
    "exposure 1.6, offset, profile": (
        Sensor(
            exposure=1.6,
            black_level=0.05,
            gains=(0.8, 1.0, 1.2),
            bit_depth=8,
            tone_curve="srgb",
            full_well=4000.0,
            read_noise=2.0,
        ),
        True,
    ),
}


def _offset_profile():
    from photofit.calibrate.colour import ColourCorrection
    from photofit.calibrate.profile import CalibrationProfile

    gains = ColourCorrection(
        np.array([1 / 0.8, 1.0, 1 / 1.2]), np.eye(3), 1.0, np.full(24, np.nan), 0.0, 0.0, "linear"
    )
    return CalibrationProfile(
        tone={"curve": "srgb", "source": "given"}, black_level=(0.05, 0.05, 0.05), colour=gains
    )


@pytest.mark.parametrize("name", list(CLIPPING))
def test_clipped_pixels_are_left_out_as_the_fit_left_them_out(name, tmp_path):
    """The pixels the fit found clipped (stored value >= 0.95 grown by 2 px, or the profile's
    mask) are not scored; with a profile the re-renders are not clipped at 1. Measured before
    the report left them out (PSNR flat / Gouraud / Phong): exposure 1: 34.97 / 37.82 / 40.98 dB;
    1.6: 27.89 / 28.55 / 28.61; offset with its profile: 26.43 / 26.89 / 26.93. After:
    36.58 / 40.13 / 41.06; 33.65 / 39.99 / 40.38; 33.72 / 38.89 / 39.17."""
    sensor, calibrated = CLIPPING[name]
    profile = _offset_profile() if calibrated else None
    scene = sphere_scene(MATERIAL, LIGHT, 160, 160)
    write_capture(synthesize(scene, sensor, "scanline", seed=0), str(tmp_path / "clipped"))
    path = tmp_path / "clipped.png"
    result = fit_capture(path, profile=profile)
    assert result, result.message
    report = build_report(path, result, profile=profile)
    details, fit_pixels = report.details, result.data["metrics"]
    # measured: 272, 6,931 and 3,584 clipped pixels
    assert details["pixels_clipped"] == fit_pixels["pixels_saturated"] > 250
    assert (
        details["pixels_compared"]
        + details["pixels_clipped"]
        + details["object_pixels_not_covered"]
        == fit_pixels["pixels_used"] + fit_pixels["pixels_excluded"]
    )
    assert details["rerender_clipped_at_full_scale"] is not calibrated
    m = report.metrics
    assert m["phong"]["psnr_db"] > m["gouraud"]["psnr_db"] > m["flat"]["psnr_db"]
    assert m["gouraud"]["psnr_db"] >= 38.5 and m["phong"]["psnr_db"] >= 39.0
    page = report.html()
    assert f"{details['pixels_clipped']:,} clipped pixels" in page
    if name != "exposure 1":  # the highlight window is all clipped: no RMSE to give there
        assert details["highlight_window"]["pixels_compared"] == 0
        assert all(np.isnan(values["highlight_rmse"]) for values in m.values())
        assert "Every pixel of the highlight window is clipped" in page


# ---- what the report reads of a fit ---------------------------------------------------------


def _changed(data, path, value):
    """A deep copy of a fit's data with the field at the dotted ``path`` set to ``value``
    (deleted for ``...``)."""
    data = json.loads(json.dumps(data))
    *parents, key = path.split(".")
    block = data
    for parent in parents:
        block = block[parent]
    if value is ...:
        del block[key]
    else:
        block[key] = value
    return data


#: dotted field -> (bad value, words of the one-line error after the file's name).
BAD_FIELDS = {
    "light.direction": ([0, 0, 0], "light.direction: expected a unit vector (|L| = 0"),
    "light": ({"direction": [0.0, 0.0, 1.01]}, "light.direction: expected a unit vector"),
    "light.cone95_deg": ("wide", "light.cone95_deg: expected a number or null"),
    "shininess.value": (-5, "shininess.value: expected a shininess n from 1 to 1000"),
    "shininess": ({"value": 1e4}, "shininess.value: expected a shininess n from 1 to 1000"),
    "shininess.ci95": ([1.0], "shininess.ci95: expected a pair of numbers"),
    "diffuse_rgb.value": ([0.5, None, 0.1], "diffuse_rgb.value: expected 3 finite numbers"),
    "ambient_rgb.ci95": ([[0.0, 0.1]], "ambient_rgb.ci95: expected 3 pairs of numbers"),
    "specular_rgb": ([0.4, 0.4, 0.4], "specular_rgb: expected a JSON object"),
    "coefficients.kd": ("0.6", "coefficients.kd: expected a finite number"),
    "coefficients.surface_colour": (
        ...,
        "coefficients.surface_colour: expected 3 finite numbers (missing)",
    ),
    "metrics.residual_rmse": ([0.01], "metrics.residual_rmse: expected a number or null"),
    "model_selection": ("lowest BIC", "model_selection: expected a JSON object"),
    "model": (3, "model: expected a string"),
    "assumed.saturation": (95, "assumed.saturation: expected a level in (0, 1] or null"),
    "capture": (
        {"image": "glossy.png", "detected_sphere_px": {"u": 80, "v": 80}},
        "capture.detected_sphere_px.radius: expected a number > 0 (missing)",
    ),
}


@pytest.mark.parametrize("field", list(BAD_FIELDS))
def test_every_field_the_page_reads_is_checked(capture, fitted, field):
    value, expected = BAD_FIELDS[field]
    with pytest.raises(PhotofitError, match="^" + re.escape(f"fit: {expected}")):
        build_report(capture, _changed(fitted.to_dict(), field, value), subdivisions=1)
    with pytest.raises(PhotofitError, match="^" + re.escape(f"fit.json: {expected}")):
        check_fit_data(_changed(fitted.to_dict(), field, value), where="fit.json")


def test_optional_blocks_may_be_left_out(capture, fitted, tmp_path, capsys):
    """Without any ci95, the light's uncertainty, coefficients, metrics or model selection
    (a hand-written fit, say) the page is made, with "—" for what is not known; a light
    direction rounded to 4 decimals (|L| within 1e-3 of 1) is accepted."""
    data = fitted.to_dict()
    for path in (
        "diffuse_rgb.ci95",
        "ambient_rgb.ci95",
        "specular_rgb.ci95",
        "shininess.ci95",
        "light.angle_std_deg",
        "light.cone95_deg",
        "coefficients",
        "metrics",
        "model_selection",
        "message",
    ):
        data = _changed(data, path, ...)
    data["light"]["direction"] = [round(v, 4) for v in data["light"]["direction"]]
    data["diffuse_rgb"]["ci95"] = [[None, None]] * 3  # JSON's null: the fit could not bound it
    fit_json = tmp_path / "fit.json"
    fit_json.write_text(json.dumps(data))
    out_page = tmp_path / "page.html"
    status, out, err = run(capsys, "report", capture, fit_json, "-o", out_page)
    assert status == 0, err
    text = out_page.read_text(encoding="utf-8")
    assert "— to —; — to —; — to —" in text and "± —° (1 s.d.), 95% cone —°" in text
    assert "the notes' coefficients" not in text and "fit residual" not in text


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


def test_fit_command_writes_the_report_unless_told_not_to(capture, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    status, out, err = run(capsys, "fit", capture, "--no-report")
    assert status == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["glossy_fit.json"]
    (tmp_path / "results").mkdir()
    status, out, err = run(capsys, "fit", capture, "-o", "results/g.json")
    assert status == 0, err
    # the report is named after the result, beside it (issue 16: not after the capture)
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == ["g.json", "g_report.html"]
    assert "wrote results/g_report.html" in out
    status, out, err = run(capsys, "fit", capture, "--force")
    assert status == 0 and "wrote glossy_report.html" in out, err
    status, out, err = run(capsys, "fit", capture, "-o", "h.json", "--report", "mine.html")
    assert status == 0 and (tmp_path / "mine.html").exists(), err


def test_fit_command_writes_nothing_when_its_report_cannot_be_made(
    capture, tmp_path, capsys, monkeypatch
):
    """The report is made before anything is written: a report error is one line, exit 2, and
    neither the fit nor the page (exit status and files agree); --no-report writes the fit."""
    import photofit.report

    def refuse(capture_path, fit_data, subdivisions=3, profile=None, jobs=None):
        raise PhotofitError(
            f"{capture_path}: the re-rendered object covers only 3 of the capture's object pixels"
        )

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(photofit.report, "build_report", refuse)
    status, out, err = run(capsys, "fit", capture)
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1, err
    assert "covers only 3" in lines[0] and "--no-report" in lines[0]
    assert list(tmp_path.iterdir()) == [] and out == ""
    status, out, err = run(capsys, "fit", capture, "-o", "same.html", "--report", "same.html")
    assert status == 2 and "--report same.html: is the result file too" in err
    assert list(tmp_path.iterdir()) == []
    status, out, err = run(capsys, "fit", capture, "--no-report")
    assert status == 0 and [p.name for p in tmp_path.iterdir()] == ["glossy_fit.json"], err


def _bad_inputs(root, capture, fitted):
    """name -> (arguments, words expected in the one-line error)."""
    good = root / "good_fit.json"
    good.write_text(json.dumps(fitted.to_dict()))
    failed = root / "failed_fit.json"
    failed.write_text(
        json.dumps(
            {
                "schema": "photofit.fit",
                "schema_version": 1,
                "success": False,
                "message": "nothing is lit",
            }
        )
    )
    sidecar = capture.with_suffix(".json")
    notjson = root / "broken.json"
    notjson.write_text("{broken")
    for name in ("small", "other"):
        write_capture(
            synthesize(sphere_scene(MATERIAL, LIGHT, 96, 96), SENSOR, "scanline"), str(root / name)
        )
    data = json.loads((root / "small.json").read_text())
    data["camera"]["width"] = 50
    (root / "small.json").write_text(json.dumps(data))
    cases = {}
    for field, (value, expected) in BAD_FIELDS.items():
        bad = root / f"bad_{field}.json"
        bad.write_text(json.dumps(_changed(fitted.to_dict(), field, value)))
        cases[f"fit with a bad {field}"] = ([capture, bad], f"{bad}: {expected}")
    return cases | {
        "a capture sidecar given as the fit": ([capture, sidecar], "not a photofit fit"),
        "fit file not JSON": ([capture, notjson], "not valid JSON"),
        "fit file missing": ([capture, root / "nothing.json"], "no such file"),
        "a failed fit": ([capture, failed], "the fit failed (nothing is lit)"),
        "capture of another size than its camera": ([root / "small.png", good], "small.json"),
        "another capture than the fitted one": (
            [root / "other.png", good],
            "made from 'glossy.png'",
        ),
    }


def test_bad_input_gets_one_line_and_no_page(capture, fitted, tmp_path, capsys):
    cases = _bad_inputs(tmp_path, capture, fitted)
    assert len(cases) == 6 + len(BAD_FIELDS)
    for name, (args, expected) in cases.items():
        out_page = tmp_path / "page.html"
        status, _, err = run(capsys, "report", *args, "-o", out_page)
        lines = err.strip().splitlines()
        assert status == 2 and len(lines) == 1 and expected in lines[0], (name, err)
        assert lines[0].startswith("photofit: error: ")
        assert not out_page.exists(), name


def test_delta_e_2000_matches_colour_science_without_importing_it():
    import subprocess
    import sys

    import colour

    from photofit.calibrate.colour import delta_e_2000

    rng = np.random.default_rng(1234)
    a = rng.uniform(0, 1, (500, 3))
    b = np.clip(a + rng.normal(0, 0.05, a.shape), 0, 1)
    d65 = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]

    def lab(rgb):
        return colour.XYZ_to_Lab(colour.sRGB_to_XYZ(rgb, apply_cctf_decoding=False), d65)

    reference = colour.delta_E(lab(a), lab(b), method="CIE 2000")
    np.testing.assert_allclose(delta_e_2000(a, b), reference, rtol=0, atol=1e-9)
    probe = (
        "import sys, numpy as np; from photofit.calibrate.colour import delta_e_2000; "
        "delta_e_2000(np.ones(3), np.zeros(3)); "
        "print([m in sys.modules for m in ('colour', 'skimage.color', 'scipy.linalg')])"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[False, False, False]"


def test_photofit_s_ciede2000_is_scikit_image_s_to_the_bit():
    from skimage.color import deltaE_ciede2000

    from photofit.ciede2000 import delta_e_ciede2000

    rng = np.random.default_rng(7)
    a = rng.uniform([0, -128, -128], [100, 128, 128], (4000, 3))
    b = a + rng.normal(0, 5, a.shape)
    b[:100] = a[:100]  # no difference
    a[100:200, 1:] = 0  # no chroma: no hue
    b[200:300] = a[200:300] * [1, -1, -1]  # opposite hues: the wrap of the mean hue
    assert np.array_equal(delta_e_ciede2000(a, b), deltaE_ciede2000(a, b))
    assert np.array_equal(
        delta_e_ciede2000(a[:6].reshape(2, 3, 3), b[:6].reshape(2, 3, 3)),
        deltaE_ciede2000(a[:6].reshape(2, 3, 3), b[:6].reshape(2, 3, 3)),
    )
    assert delta_e_ciede2000(a[400], b[400]) == deltaE_ciede2000(a[400], b[400])


def test_figures_are_drawn_without_matplotlib(tmp_path):
    import subprocess
    import sys

    probe = (
        "import sys; from photofit_cli.main import main; "
        f"main(['fit', {str(SAMPLES / 'glossy-sphere.png')!r}, '-o', "
        f"{str(tmp_path / 'g.json')!r}]); "
        "print(sorted(m for m in ('matplotlib', 'colour', 'trimesh', 'scipy.ndimage') "
        "if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert done.stdout.strip().splitlines()[-1] == "[]"
    assert (tmp_path / "g_report.html").stat().st_size > 10_000


def test_ssim_map_is_scikit_images():
    from skimage.metrics import structural_similarity

    from photofit.report.metrics import ssim_map

    rng = np.random.default_rng(1234)
    a = rng.uniform(0, 1, (40, 56, 3))
    b = np.clip(a + rng.normal(0, 0.1, a.shape), 0, 1)
    _, reference = structural_similarity(
        a,
        b,
        channel_axis=2,
        data_range=1.0,
        gaussian_weights=True,
        sigma=1.5,
        use_sample_covariance=False,
        full=True,
    )
    np.testing.assert_allclose(ssim_map(a, b), reference, rtol=0, atol=1e-9)
