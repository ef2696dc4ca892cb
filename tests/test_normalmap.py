"""Normal maps: files in four formats, their checks, and a normal map as the fitter's geometry."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from photofit import PhotofitError
from photofit.camera import OrthographicCamera
from photofit.geometry_normals import normal_map_surface
from photofit.io.normalmap import read_normal_map, write_normal_map

SAMPLES = Path(__file__).resolve().parents[1] / "samples"


def sphere_map(size=40):
    rows, cols = np.mgrid[0:size, 0:size]
    x, y = (cols + 0.5 - size / 2) / (0.45 * size), (size / 2 - rows - 0.5) / (0.45 * size)
    inside = x**2 + y**2 < 1
    z = np.sqrt(np.clip(1 - x**2 - y**2, 0, None))
    return np.where(inside[..., None], np.dstack([x, y, z]), 0.0), inside


@pytest.mark.parametrize(
    ("suffix", "tolerance_deg"), [(".png", 0.005), (".exr", 1e-4), (".npy", 1e-12), (".mat", 1e-12)]
)
def test_round_trip(tmp_path, suffix, tolerance_deg):
    normals, inside = sphere_map()
    path = write_normal_map(tmp_path / f"n{suffix}", normals, inside)
    read, mask = read_normal_map(path, shape=inside.shape)
    np.testing.assert_array_equal(mask, inside)
    cosine = np.clip(np.sum(read[inside] * normals[inside], axis=1), -1, 1)
    assert np.degrees(np.arccos(cosine)).max() <= tolerance_deg
    with pytest.raises(PhotofitError, match="already exists"):
        write_normal_map(path, normals, inside)


def test_diligent_mat_variable_and_png_with_a_black_background(tmp_path):
    from scipy.io import savemat

    normals, inside = sphere_map()
    savemat(tmp_path / "Normal_gt.mat", {"Normal_gt": normals})
    read, mask = read_normal_map(tmp_path / "Normal_gt.mat")
    np.testing.assert_array_equal(mask, inside)
    import cv2

    codes = np.where(inside[..., None], np.rint((normals + 1) / 2 * 65535), 0).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "black.png"), codes[..., ::-1])
    _, mask = read_normal_map(tmp_path / "black.png")
    np.testing.assert_array_equal(mask, inside)


def _one_line_error(call, match):
    with pytest.raises(PhotofitError, match=match) as caught:
        call()
    assert "\n" not in str(caught.value)


def test_bad_maps_get_one_line_errors(tmp_path):
    normals, inside = sphere_map()
    np.save(tmp_path / "ok.npy", normals)
    _one_line_error(
        lambda: read_normal_map(tmp_path / "ok.npy", shape=(30, 40)),
        r"the map is 40x40 but the image is 40x30",
    )
    long = normals * 1.2
    np.save(tmp_path / "long.npy", long)
    _one_line_error(lambda: read_normal_map(tmp_path / "long.npy"), "not unit vectors")
    nan = normals.copy()
    nan[20, 20] = np.nan
    np.save(tmp_path / "nan.npy", nan)
    _one_line_error(lambda: read_normal_map(tmp_path / "nan.npy"), "NaN .* row 20, column 20")
    codes = np.where(inside[..., None], (normals + 1) / 2, 0.0)
    np.save(tmp_path / "codes.npy", codes)
    _one_line_error(lambda: read_normal_map(tmp_path / "codes.npy"), r"\(n \+ 1\) / 2 codes")
    from photofit.io.images import _write_exr

    _write_exr(str(tmp_path / "raw.exr"), normals.astype(np.float32))  # not encoded: n < 0
    _one_line_error(lambda: read_normal_map(tmp_path / "raw.exr"), r"outside \[0, 1\]")
    (tmp_path / "n.txt").write_text("0 0 1\n")
    _one_line_error(lambda: read_normal_map(tmp_path / "n.txt"), "not a normal map file")
    (tmp_path / "junk.mat").write_bytes(b"not matlab")
    _one_line_error(lambda: read_normal_map(tmp_path / "junk.mat"), "not a readable MATLAB")
    camera = OrthographicCamera(30, 40, 1.0, 1.0)
    _one_line_error(
        lambda: normal_map_surface(normals, camera), "the map is 40x40 but the camera is 30x40"
    )
    _one_line_error(lambda: normal_map_surface(nan, OrthographicCamera(40, 40, 1.0, 1.0)), "NaN")


@pytest.mark.slow  # 14.8 CPU-s measured (three fits, one through the command)
def test_a_sphere_given_as_its_exact_normal_map_fits_like_the_sphere(tmp_path):
    from photofit.fit import fit
    from photofit.geometry import sphere_surface
    from photofit.pipeline.capture import capture_scene, fit_capture

    image, _, sidecar, camera, geometry, _, _ = capture_scene(SAMPLES / "glossy-sphere.png")
    surface = sphere_surface(camera, geometry["centre_camera"], geometry["radius"])
    normals = np.zeros(camera.shape + (3,))
    normals.reshape(-1, 3)[surface.pixels] = surface.normals
    write_normal_map(tmp_path / "capture_normals.npy", normals)
    on_sphere = fit(image, camera, geometry, tone_curve="srgb")
    shutil.copy(SAMPLES / "glossy-sphere.png", tmp_path / "capture.png")
    sidecar = dict(sidecar, geometry={"kind": "normals", "path": "capture_normals.npy"})
    (tmp_path / "capture.json").write_text(json.dumps(sidecar))
    on_map = fit_capture(tmp_path / "capture.png", tone_curve="srgb")
    assert on_sphere and on_map, (on_sphere.message, on_map.message)
    a, b = on_sphere.data, on_map.data
    assert a["model"] == b["model"] and a["metrics"]["pixels_used"] == b["metrics"]["pixels_used"]
    np.testing.assert_allclose(b["light"]["direction"], a["light"]["direction"], atol=1e-6)
    for block in ("diffuse_rgb", "ambient_rgb", "specular_rgb"):
        np.testing.assert_allclose(b[block]["value"], a[block]["value"], atol=1e-6)
    assert b["shininess"]["value"] == pytest.approx(a["shininess"]["value"], abs=1e-6)
    # the report re-renders the map's own mesh (its normals are the G-buffer's)
    from photofit.report import build_report

    on_mesh = build_report(SAMPLES / "glossy-sphere.png", on_sphere).metrics["phong"]["psnr_db"]
    report = build_report(tmp_path / "capture.png", on_map)
    assert report.metrics["phong"]["psnr_db"] > on_mesh - 1.0  # measured 35.66 and 35.80 dB


def test_fit_normals_on_the_command_line(tmp_path, capsys):
    from photofit_cli.main import main

    from photofit.geometry import sphere_surface
    from photofit.pipeline.capture import capture_scene

    _, _, _, camera, geometry, _, _ = capture_scene(SAMPLES / "glossy-sphere.png")
    surface = sphere_surface(camera, geometry["centre_camera"], geometry["radius"])
    normals = np.zeros(camera.shape + (3,))
    normals.reshape(-1, 3)[surface.pixels] = surface.normals
    write_normal_map(tmp_path / "n.png", normals)  # 16-bit codes: close, not exact
    out = tmp_path / "fit.json"
    assert (
        main(
            [
                "fit",
                str(SAMPLES / "glossy-sphere.png"),
                "--normals",
                str(tmp_path / "n.png"),
                "-o",
                str(out),
            ]
        )
        == 0
    )
    data = json.loads(out.read_text())
    np.testing.assert_allclose(
        data["light"]["direction"],
        np.array([0.303, 0.505, 0.808]) / np.linalg.norm([0.303, 0.505, 0.808]),
        atol=2e-4,
    )
    assert data["shininess"]["value"] == pytest.approx(40, rel=0.01)
    assert data["capture"]["normals"] == "n.png"
    # its report, as the sphere fit's: the map's own mesh re-rendered in the three modes
    printed = capsys.readouterr().out
    page = (tmp_path / "fit_report.html").read_text()
    assert f"wrote {tmp_path / 'fit_report.html'}" in printed
    assert page.count("data:image/png;base64,") >= 3 and "normals" in page
    assert (
        main(
            [
                "report",
                str(SAMPLES / "glossy-sphere.png"),
                str(out),
                "--normals",
                str(tmp_path / "n.png"),
                "-o",
                str(tmp_path / "again.html"),
            ]
        )
        == 0
    )
    phong = [line for line in capsys.readouterr().out.splitlines() if "phong" in line]
    assert phong and float(phong[0].split("PSNR")[1].split("dB")[0]) > 30, phong
    assert (
        main(
            [
                "report",
                str(SAMPLES / "glossy-sphere.png"),
                str(out),
                "-o",
                str(tmp_path / "no.html"),
            ]
        )
        == 2
    )  # the map is needed: not the sidecar's sphere
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "normal map 'n.png'" in err, err
    assert not (tmp_path / "no.html").exists()
    small = tmp_path / "small.npy"
    np.save(small, normals[:100, :100])
    assert (
        main(
            [
                "fit",
                str(SAMPLES / "glossy-sphere.png"),
                "--normals",
                str(small),
                "-o",
                str(tmp_path / "x.json"),
            ]
        )
        == 2
    )
    assert "the map is 100x100 but the image is 256x256" in capsys.readouterr().err


def test_the_summary_says_when_the_light_interval_is_the_misfit_term_and_when_it_means_nothing():
    """fit IMAGE --normals on an estimated map (photofit normals samples/lights12, noise-free
    16-bit files): measured, residual RMS 15x the image's noise floor, the 95% cone 6.7 deg
    (the lack-of-fit term, which grows with that ratio) while the light is 0.9 deg off and the
    noise alone gives 0.44 deg; a smoother map gives a larger ratio and cone (760 deg reported
    in #11, not reproduced here)."""
    from photofit_cli.fit import CONE_MEANINGFUL_DEG, _light_interval

    measured = {"angle_std_deg": 3.82, "cone95_deg": 6.70, "cone95_noise_deg": 0.441}
    text = _light_interval(measured)
    assert text.startswith("± 3.8°, 95% cone 6.7°") and "noise alone: 0.44°" in text
    wide = _light_interval({**measured, "angle_std_deg": 430.0, "cone95_deg": 760.0})
    assert "not a meaningful interval" in wide and "760" not in wide
    assert "noise alone: 0.44°" in wide
    for cone in (float("inf"), float("nan"), CONE_MEANINGFUL_DEG + 1):
        assert "not a meaningful" in _light_interval({**measured, "cone95_deg": cone})
    plain = _light_interval({"angle_std_deg": 0.1, "cone95_deg": 0.2, "cone95_noise_deg": 0.15})
    assert plain == "± 0.1°, 95% cone 0.2°"
    assert _light_interval({"angle_std_deg": 0.1, "cone95_deg": 0.2}) == "± 0.1°, 95% cone 0.2°"
