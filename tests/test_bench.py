"""The benchmark matrix (``photofit bench run``): definitions, cases, the results file and its
resumption after a kill, local processes against Dask, the loader, the summaries, the command."""

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from photofit.bench.matrix import load_definition, parse_definition
from photofit.bench.results import ResultsFile, metric_view, read_rows
from photofit.bench.runner import plan_chunks, run_benchmark
from photofit.errors import PhotofitError
from tests.conftest import PHOTOFIT

#: 2 renderers x 2 materials x 2 noise levels x 3 seeds = 24 cases in 4 render groups, 64 px
#: (the resumption, the kill, Dask and the summaries each run it whole: 6 seeds cost twice as
#: much and check nothing more).
SMALL = {
    "name": "small",
    "settings": {"size": 64},
    "axes": {
        "renderer": ["scanline", "pyrender-phong"],
        "material": [{"name": "matte", "ks": 0.0}, {"name": "glossy"}],
        "noise": [{"name": "none"}, {"name": "high", "full_well": 2000, "read_noise": 8}],
        "seed": [0, 1, 2],
    },
}
SMALL_CASES = 24


def _write_definition(folder, data, name="def.json"):
    path = Path(folder) / name
    path.write_text(json.dumps(data))
    return path


def _metric_rows(folder):
    _, rows = read_rows(Path(folder) / "results.jsonl")
    return rows


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The small definition's file, and an uninterrupted run of it in this process."""
    folder = tmp_path_factory.mktemp("bench")
    path = _write_definition(folder, SMALL)
    report = run_benchmark(load_definition(path), folder / "reference", workers=1, quiet=True)
    assert report.cases_run == SMALL_CASES and report.failed == 0
    return path, folder / "reference"


@pytest.fixture(scope="module")
def started(tmp_path_factory):
    """The small definition's file, and a run of its first case only: a results folder of that
    definition, all a refusal of another definition's rows needs (``small`` costs about 6 CPU-s)."""
    folder = tmp_path_factory.mktemp("bench_one")
    path = _write_definition(folder, SMALL)
    report = run_benchmark(
        load_definition(path), folder / "one", workers=1, quiet=True, limit=1, summary=False
    )
    assert report.cases_run == 1 and report.failed == 0
    return path, folder / "one"


def test_matrix_cases_ids_and_seeds():
    definition = parse_definition(SMALL, "small.json")
    again = parse_definition(json.loads(json.dumps(SMALL)), "elsewhere/small.json")
    assert len(definition.cases) == SMALL_CASES
    ids = [c.case_id for c in definition.cases]
    assert len(set(ids)) == SMALL_CASES and ids == [c.case_id for c in again.cases]
    assert definition.definition_id == again.definition_id
    assert len({c.seed for c in definition.cases}) == SMALL_CASES
    changed = parse_definition({**SMALL, "settings": {"size": 65}}, "small.json")
    assert not set(ids) & {c.case_id for c in changed.cases}
    chunks = plan_chunks(definition.cases, workers=2)
    assert sorted(c.case_id for chunk in chunks for c in chunk) == sorted(ids)
    assert all(len({c.render_key for c in chunk}) == 1 for chunk in chunks)
    assert len({c.render_key for c in definition.cases}) == 4


def test_in_memory_capture_is_synthesize_and_truth_products_are_recovered():
    """The benchmark's capture equals photofit.synth.capture.synthesize's, byte for byte; on an
    exact capture through a sensor with exposure, gains and a colour matrix, the scored errors
    are those of an exact fit (so the truth products are formed right)."""
    from photofit.bench.case import run_case, synthesise_case
    from photofit.synth.capture import synthesize

    sensor = {
        "name": "mixing",
        "exposure": 0.8,
        "gains": [1.1, 1.0, 0.9],
        "colour_matrix": [[0.9, 0.1, 0.0], [0.05, 0.9, 0.05], [0.0, 0.1, 0.9]],
    }
    definition = parse_definition(
        {
            "name": "exact",
            "settings": {"size": 96},
            "axes": {"sensor": [sensor], "material": [{"name": "glossy", "ka": 0.1, "ks": 0.4}]},
        },
        "exact",
    )
    case = definition.cases[0]
    synthetic = synthesise_case(case)
    reference = synthesize(synthetic.scene, synthetic.sensor, "scanline", "phong", seed=case.seed)
    assert np.array_equal(synthetic.pixels, reference.pixels)
    row = run_case(case, "exact")
    assert row["success"], row["message"]
    metrics = row["metrics"]
    assert metrics["model"] == "phong" and metrics["model_correct"]
    assert metrics["angle_error_deg"] < 0.01
    for key in ("diffuse_max", "ambient_max", "specular_max", "shininess"):
        assert abs(metrics["rel_error"][key]) < 2e-3, (key, metrics["rel_error"])
    assert metrics["rerender_psnr_db"] > 60


def _fake_definition(name="fake"):
    return parse_definition({"name": name, "settings": {"size": 64}}, f"{name}.json")


def test_results_file_cuts_a_torn_last_line_and_refuses_what_is_not_its_own(tmp_path):
    path = tmp_path / "results.jsonl"
    definition = _fake_definition()
    with ResultsFile(path, definition) as results:
        for index in range(3):
            results.append({"record": "case", "case_id": f"c{index}", "success": True})
    good = path.read_bytes()
    with open(path, "ab") as handle:
        handle.write(b'{"record":"case","case_id":"c3","succ')  # killed mid-write
    with ResultsFile(path, definition) as results:
        assert results.done == {"c0", "c1", "c2"}
        assert path.read_bytes() == good
        results.append({"record": "case", "case_id": "c3", "success": False})
    assert [r["case_id"] for r in read_rows(path)[1]] == ["c0", "c1", "c2", "c3"]

    with pytest.raises(PhotofitError, match="another benchmark definition"):
        ResultsFile(path, _fake_definition("other")).__enter__()
    lines = path.read_bytes().split(b"\n")
    broken = tmp_path / "broken.jsonl"
    broken.write_bytes(b"\n".join([lines[0], b"not json", *lines[1:]]))
    with pytest.raises(PhotofitError, match="line 2 is not JSON"):
        ResultsFile(broken, definition).__enter__()
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes\n")
    with pytest.raises(PhotofitError, match="not a photofit benchmark results file"):
        ResultsFile(notes, definition).__enter__()
    assert notes.read_text() == "my notes\n"


def test_a_row_with_values_that_are_not_finite_is_written_with_nulls(tmp_path):
    """A degenerate case (a light's cone95_deg of inf, a NaN error) is a row with nulls, not a
    ValueError that ends the run."""
    from photofit.bench.results import json_line

    row = {
        "record": "case",
        "case_id": "c0",
        "success": True,
        "metrics": {
            "light_cone95_deg": float("inf"),
            "angle_error_deg": 0.5,
            "rel_error": {
                "shininess": float("nan"),
                "diffuse_r": -float("inf"),
                "diffuse_g": np.float64("nan"),
                "diffuse_b": 0.25,
            },
            "intervals": [[1.0, float("inf")], (float("nan"), 2)],
        },
    }
    assert json.loads(json_line(row))["metrics"] == {
        "light_cone95_deg": None,
        "angle_error_deg": 0.5,
        "rel_error": {"shininess": None, "diffuse_r": None, "diffuse_g": None, "diffuse_b": 0.25},
        "intervals": [[1.0, None], [None, 2]],
    }
    path = tmp_path / "results.jsonl"
    with ResultsFile(path, _fake_definition()) as results:
        results.append(row)
    assert read_rows(path)[1][0]["metrics"]["light_cone95_deg"] is None
    assert metric_view(row) == json_line(row)


@pytest.mark.slow  # 12.4 CPU-s measured, small's run included: the 24 cases run again
def test_resume_after_a_torn_line_gives_the_uninterrupted_rows(small, tmp_path):
    path, reference = small
    definition = load_definition(path)
    out = tmp_path / "resumed"
    first = run_benchmark(definition, out, workers=1, limit=10, quiet=True, summary=False)
    assert first.cases_run == 10
    with open(out / "results.jsonl", "ab") as handle:
        handle.write(b'{"benchmark":"small","case_id":')
    second = run_benchmark(definition, out, workers=1, quiet=True, summary=False)
    assert second.cases_before == 10 and second.cases_run == SMALL_CASES - 10
    rows = _metric_rows(out)
    assert len(rows) == SMALL_CASES and len({r["case_id"] for r in rows}) == SMALL_CASES
    assert {metric_view(r) for r in rows} == {metric_view(r) for r in _metric_rows(reference)}


@pytest.mark.slow
def test_sigkill_midway_then_rerun_gives_the_uninterrupted_rows(small, tmp_path):
    """The real command on two local processes, killed (SIGKILL, with its workers) after a few
    rows, then run again: the same rows as the uninterrupted run, none twice."""
    path, reference = small
    out = tmp_path / "killed"
    results = out / "results.jsonl"
    command = [
        PHOTOFIT,
        "bench",
        "run",
        str(path),
        "-o",
        str(out),
        "--workers",
        "2",
        "--no-summary",
    ]
    # `with`: the stderr pipe is closed even when an assertion fails (left open, it surfaces as
    # a ResourceWarning, an error under filterwarnings, in whichever test collects it next)
    with subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    ) as process:
        deadline = time.monotonic() + 120
        rows_at_kill = 0
        while time.monotonic() < deadline and process.poll() is None:
            if results.exists():
                rows_at_kill = results.read_bytes().count(b"\n") - 1
                if rows_at_kill >= 3:
                    os.killpg(process.pid, signal.SIGKILL)
                    break
            time.sleep(0.005)
        process.wait(timeout=60)
        assert process.returncode == -signal.SIGKILL, process.stderr.read().decode()
    assert 3 <= rows_at_kill < SMALL_CASES
    again = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "cases/s" in again.stdout and "fit" in again.stdout
    rows = _metric_rows(out)
    assert len(rows) == SMALL_CASES and len({r["case_id"] for r in rows}) == SMALL_CASES
    assert {metric_view(r) for r in rows} == {metric_view(r) for r in _metric_rows(reference)}
    assert len({r["timing"]["worker"] for r in rows}) >= 2  # it did run on the pool


@pytest.mark.slow  # 4.2 CPU-s measured: the 24-case benchmark run again on a dask cluster
def test_dask_local_cluster_gives_the_same_metrics(small, tmp_path):
    distributed = pytest.importorskip("distributed")
    path, reference = small
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        report = run_benchmark(
            load_definition(path),
            tmp_path / "dask",
            scheduler=cluster.scheduler_address,
            quiet=True,
            summary=False,
        )
    assert report.mode == "Dask worker threads" and report.cases_run == SMALL_CASES
    rows = _metric_rows(tmp_path / "dask")
    assert {metric_view(r) for r in rows} == {metric_view(r) for r in _metric_rows(reference)}


@pytest.mark.slow  # the 24-case run (small): about 6 CPU-s measured
def test_load_results_gives_a_flat_data_frame(small):
    from photofit.bench import load_results

    frame = load_results(small[1])
    assert len(frame) == SMALL_CASES
    expected = {
        "case_id",
        "benchmark",
        "success",
        "message",
        "case.renderer",
        "case.material",
        "case.noise_level",
        "case.light_angle_deg",
        "case.shininess",
        "case.seed",
        "metrics.angle_error_deg",
        "metrics.model",
        "metrics.rel_error.diffuse_r",
        "metrics.rel_error.diffuse_max",
        "metrics.rel_error.ambient_max",
        "metrics.rel_error.shininess",
        "metrics.rerender_psnr_db",
        "timing.fit_s",
        "timing.render_s",
        "timing.case_s",
    }
    assert expected <= set(frame.columns)
    assert frame["success"].all()
    exact = frame[frame["case.noise"] == "none"]
    assert exact["metrics.angle_error_deg"].max() < 0.1
    noisy = frame[frame["case.noise"] == "high"]
    assert noisy["metrics.angle_error_deg"].median() > exact["metrics.angle_error_deg"].median()
    glossy = frame[frame["case.material"] == "glossy"]
    assert glossy["metrics.rel_error.specular_max"].notna().all()
    assert frame[frame["case.material"] == "matte"]["metrics.rel_error.specular_max"].isna().all()


@pytest.mark.slow  # the 24-case run (small): about 6 CPU-s measured
def test_summaries_are_written(small):
    import cv2
    import pandas as pd

    folder = small[1]
    table = pd.read_csv(folder / "summary.csv")
    assert set(table["axis"]) == {
        "all",
        "renderer",
        "geometry",
        "material",
        "light",
        "sensor",
        "noise",
    }
    renderers = table[table["axis"] == "renderer"]
    assert sorted(renderers["value"]) == ["pyrender-phong", "scanline"]
    assert (renderers["cases"] == SMALL_CASES // 2).all()
    assert (renderers["angle_error_deg_p95"] >= renderers["angle_error_deg_median"]).all()
    markdown = (folder / "summary.md").read_text()
    assert "## by renderer" in markdown and "## by noise" in markdown
    assert "## by geometry" not in markdown  # one value: the same as all cases
    for name in ("error_vs_noise", "error_vs_light_angle", "error_vs_shininess"):
        image = cv2.imread(str(folder / "plots" / f"{name}.png"))
        assert image is not None and image.shape[0] > 100 and image.shape[1] > 100


def _main(*args):
    from photofit_cli.main import main

    return main([str(a) for a in args])


def test_command_help_and_bad_input(started, tmp_path, capsys):
    result = subprocess.run(
        [PHOTOFIT, "bench", "run", "--help"], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0 and "--scheduler" in result.stdout

    def error_of(*args):
        capsys.readouterr()
        assert _main("bench", "run", *args, "--quiet") == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("photofit: error: "), err
        return err

    assert "nothing.json: no such definition file" in error_of(tmp_path / "nothing.json")
    bad = {
        "axis": ({**SMALL, "axes": {"shape": ["cube"]}}, "axes.shape: unknown axis"),
        "renderer": (
            {**SMALL, "axes": {"renderer": ["raytracer"]}},
            "axes.renderer[0]: unknown renderer 'raytracer'",
        ),
        "geometry": (
            {**SMALL, "axes": {"geometry": ["teapot"]}},
            "axes.geometry[0]: unknown geometry 'teapot'",
        ),
        "material": (
            {**SMALL, "axes": {"material": [{"name": "m", "roughness": 1}]}},
            "axes.material[0]: unknown field 'roughness'",
        ),
        "size": ({**SMALL, "settings": {"size": 8}}, "settings.size"),
        "notmesh": (
            {**SMALL, "axes": {"geometry": ["/etc/passwd"]}},
            "axes.geometry[0]: /etc/passwd: not a mesh file photofit reads",
        ),
    }
    for name, (data, message) in bad.items():
        path = _write_definition(tmp_path, data, f"{name}.json")
        err = error_of(path, "-o", tmp_path / name)
        assert f"{name}.json: {message}" in err, err
        assert not (tmp_path / name).exists()
    other = _write_definition(
        tmp_path, {**SMALL, "axes": {**SMALL["axes"], "seed": [9]}}, "other.json"
    )
    before = (started[1] / "results.jsonl").read_bytes()
    err = error_of(other, "-o", started[1])
    assert "holds rows of another benchmark definition ('small'" in err
    assert (started[1] / "results.jsonl").read_bytes() == before


def test_a_geometry_file_that_is_not_a_mesh_is_refused_with_the_definition(tmp_path):
    """A path that exists but is not a mesh photofit reads (a system file, reached by '..' or
    absolutely; a text file named .obj; an OBJ that references a file outside its folder) is
    refused when the definition is parsed, in one line naming the item and the file."""
    folder = tmp_path / "defs"
    folder.mkdir()
    (folder / "notes.obj").write_text("these are my notes\n")
    (folder / "escape.obj").write_text(
        "mtllib ../../secret.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
    )
    up = "../" * (len(folder.parts) - 1) + "etc/passwd"
    assert (folder / up).resolve() == Path("/etc/passwd")
    for geometry, message in (
        (up, "not a mesh file photofit reads"),
        ("/etc/passwd", "not a mesh file photofit reads"),
        ("notes.obj", "notes.obj: the mesh has no faces"),
        ({"name": "escape", "mesh": "escape.obj"}, "escape.obj: "),
    ):
        data = {**SMALL, "axes": {"geometry": ["sphere", geometry]}}
        with pytest.raises(PhotofitError) as caught:
            load_definition(_write_definition(folder, data))
        text = str(caught.value)
        assert "def.json: axes.geometry[1]: " in text and message in text, text
        assert "\n" not in text


def test_the_standard_definition_ships_and_parses():
    """It parses, and its capsule mesh ships beside it (a wheel has no samples/ folder)."""
    from photofit.bench.matrix import SHIPPED_FOLDER

    definition = load_definition("standard")
    assert definition.name == "standard" and len(definition.cases) >= 1000
    axes = definition.data["axes"]
    assert set(axes["renderer"]) == {"pyrender-phong", "pyrender-pbr", "scanline"}
    assert {g["kind"] for g in axes["geometry"]} == {"sphere", "icosphere", "mesh"}
    assert definition.data["settings"]["size"] == 256
    meshes = {case.mesh_path for case in definition.cases} - {None}
    assert meshes == {str(SHIPPED_FOLDER / "capsule.obj")}
    sample = Path(__file__).resolve().parents[1] / "samples" / "meshes" / "capsule.obj"
    assert Path(meshes.pop()).read_bytes() == sample.read_bytes()


# ---- the profile calibration -----------------------------------------------------------------

#: A camera with a colour matrix whose green row does not sum to 1 (so the truth's scale
#: e g_G (M 1)_G differs from e g_G), white-balance gains, vignetting, a black level and sRGB,
#: stored in 16 bits: the profile measured on its frames should invert it almost exactly.
MIXING_SRGB16 = {
    "name": "mixing-srgb16",
    "exposure": 0.8,
    "gains": [1.1, 1.0, 0.9],
    "colour_matrix": [[0.85, 0.1, 0.0], [0.05, 0.9, 0.1], [0.0, 0.1, 0.9]],
    "vignetting": 0.2,
    "black_level": 0.01,
    "tone_curve": "srgb",
    "bit_depth": 16,
}


def _profile_case(noise, calibration="profile", size=96):
    definition = parse_definition(
        {
            "name": "profiled",
            "settings": {"size": size, "calibration": calibration},
            "axes": {
                "sensor": [MIXING_SRGB16],
                "noise": [noise],
                "material": [{"name": "glossy", "ka": 0.1, "ks": 0.4}],
            },
        },
        "profiled",
    )
    return definition.cases[0]


def test_the_measured_profile_inverts_the_camera_and_is_made_once():
    """The profile of a 96 px case: black level and vignetting from 96 px frames, the colour
    from a chart frame of CHART_FRAME_MIN_SIZE (the chart's patches at 96 px are 4 px); the
    colour correction times the camera is s * identity, s = e g_G (M 1)_G."""
    from photofit.bench import calibration
    from photofit.synth.sensor import Sensor

    sensor = Sensor.from_dict({k: v for k, v in MIXING_SRGB16.items() if k != "name"})
    profile = calibration.measured_profile(sensor, (96, 96, 3))
    assert profile is calibration.measured_profile(sensor, (96, 96, 3))  # cached
    assert profile.image_size == (96, 96)
    size = calibration.CHART_FRAME_MIN_SIZE
    assert profile.quality["chart_frame_px"] == [size, size]
    assert np.allclose(profile.black_level, 0.01, atol=1e-4)
    truth_gain = 1.0 - 0.2 * np.array([0.0, 1.0])  # 1 - v r^2 at the centre and the corners
    gain = profile.vignetting.gain((96, 96))
    assert gain[48, 48] == pytest.approx(truth_gain[0], abs=2e-3)
    assert gain[0, 0] == pytest.approx(truth_gain[1], rel=0.02)
    camera = sensor.exposure * np.diag(sensor.gains) @ np.asarray(sensor.colour_matrix)
    scale = sensor.exposure * sensor.gains[1] * np.sum(sensor.colour_matrix[1])
    corrected = (profile.colour.matrix * profile.colour.gains) @ camera
    assert np.abs(corrected / scale - np.eye(3)).max() < 1e-3
    assert calibration.camera_scale("profile", sensor)[0] == pytest.approx([scale] * 3)
    # seeded from the parameters: made again (another process), the same profile
    key = calibration._cached_profile.cache_info().currsize
    calibration._cached_profile.cache_clear()
    again = calibration.measured_profile(sensor, (96, 96, 3))
    assert key >= 1 and again is not profile and again.to_dict() == profile.to_dict()


def test_a_profile_calibrated_case_scores_small_errors():
    """Exact and low-noise 16-bit captures, calibrated by the measured profile, score the errors
    of an exact fit against the profile's truth products (s I_i k_d C_s, ...); against the
    known-sensor truth (e g ⊙ M ...) the same fit would be off by the camera's colour."""
    from photofit.bench.case import run_case

    rows = {}
    for name, noise in (
        ("none", {"name": "none"}),
        ("low", {"name": "low", "full_well": 20000, "read_noise": 2}),
    ):
        row = run_case(_profile_case(noise), "profiled")
        assert row["success"], row["message"]
        rows[name] = row["metrics"]
    exact, low = rows["none"], rows["low"]
    assert exact["model"] == "phong" and exact["angle_error_deg"] < 0.01
    for key in ("diffuse_max", "ambient_max", "specular_max", "shininess"):
        assert abs(exact["rel_error"][key]) < 2e-3, (key, exact["rel_error"])
    assert exact["rerender_psnr_db"] > 60 and exact["rerender_clean_psnr_db"] > 60
    assert low["model"] == "phong" and low["angle_error_deg"] < 0.1
    for key in ("diffuse_max", "ambient_max", "specular_max", "shininess"):
        assert abs(low["rel_error"][key]) < 0.01, (key, low["rel_error"])
    known = run_case(_profile_case({"name": "none"}, "known-sensor"), "profiled")["metrics"]
    assert abs(known["rel_error"]["diffuse_max"]) < 2e-3  # its own truth, the known sensor's
    assert known["rel_error"] != exact["rel_error"]


def test_clipped_regions_are_grown_once_in_either_calibration(monkeypatch):
    """A 16-bit capture whose highlight clips (stored >= 0.95): the fit leaves out the clipped
    pixels grown by CLIP_MARGIN_PX = 2 once, in either calibration (the profile's mask comes
    grown; the fit must not grow it again), and the renderer's clamp is grown alike."""
    from photofit.bench import calibration as bench_calibration
    from photofit.bench import case as bench_case
    from photofit.calibrate import grow_mask
    from photofit.geometry import sphere_surface

    bright = {"name": "bright-srgb16", "exposure": 1.3, "tone_curve": "srgb", "bit_depth": 16}
    rows = {}
    for calibration in ("profile", "known-sensor"):
        case = parse_definition(
            {
                "name": "clipped",
                "settings": {"size": 96, "calibration": calibration},
                "axes": {
                    "sensor": [bright],
                    "material": [{"name": "glossy", "ka": 0.1, "ks": 0.4}],
                },
            },
            "clipped",
        ).cases[0]
        synthetic = bench_case.synthesise_case(case)
        stored = bench_calibration.capture_values(synthetic.pixels, synthetic.sensor)
        raw = np.any(stored >= 0.95, axis=2)
        geometry = synthetic.scene.geometry
        pixels = sphere_surface(
            synthetic.scene.camera, geometry["centre_camera"], geometry["radius"]
        ).pixels
        grown = grow_mask(raw, 2)
        assert raw.ravel()[pixels].sum() > 100  # the highlight does clip
        row = bench_case.run_case(case, "clipped")
        assert row["success"], row["message"]
        rows[calibration] = row["metrics"]
        assert row["metrics"]["pixels_saturated"] == grown.ravel()[pixels].sum(), calibration
        # the renderer's clamp (pyrender-pbr) is grown by the same margin, once
        calibrate = bench_calibration.CALIBRATIONS[calibration]
        clamped = bench_calibration._renderer_clamped(
            synthetic.sensor.linearize(stored)[0], synthetic.sensor
        )
        fake = clamped | np.roll(raw, 20, axis=1)  # a clamped region apart from the clip
        with monkeypatch.context() as patch:
            patch.setattr(
                bench_calibration, "_renderer_clamped", lambda linear, sensor, fake=fake: fake
            )
            _, mask = calibrate(stored, synthetic.sensor, clamp_radiance=True)
        assert np.array_equal(mask, grow_mask(raw | fake, 2))
    # one fit: the same pixels left out, the same specular error (13.9% when grown twice)
    assert rows["profile"]["pixels_used"] == rows["known-sensor"]["pixels_used"]
    for metrics in rows.values():
        assert abs(metrics["rel_error"]["specular_max"]) < 0.03, metrics["rel_error"]


def test_the_profile_finds_the_chart_at_the_standard_size():
    """The standard benchmark's JPEG sensor at 256 px, high noise: the chart (patches about
    11 px) is found in the frame itself, ΔE2000 on the chart within the calibration's targets
    (mean 1.0, max 3.0), and the standard materials' colours corrected within 5% (worst
    channel; 3.9% at these parameters' seed, from shiny's weak red; over 8 other seeds median
    1.5%, max 2.9%; noise free 1.4%, the JPEG's floor: 0.5% for an 8-bit PNG, 0 at 16 bits)."""
    from photofit.bench.calibration import measured_profile
    from photofit.bench.matrix import load_definition
    from photofit.synth.sensor import Sensor

    standard = load_definition("standard").data["axes"]
    fields = {k: v for k, v in standard["sensor"][1].items() if k != "name"}
    high = {k: v for k, v in standard["noise"][2].items() if k != "name"}
    sensor = Sensor.from_dict({**fields, **high})
    profile = measured_profile(sensor, (256, 256, 3))
    assert "chart_frame_px" not in profile.quality and profile.image_size == (256, 256)
    delta_e = profile.quality["chart_delta_e2000"]
    assert delta_e["mean"] < 1.0 and delta_e["max"] < 3.0, delta_e
    assert np.allclose(profile.black_level, sensor.black_level, atol=1e-3)
    camera = sensor.exposure * np.diag(sensor.gains) @ np.asarray(sensor.colour_matrix)
    corrected = (profile.colour.matrix * profile.colour.gains) @ camera
    corrected /= sensor.exposure * sensor.gains[1] * np.sum(sensor.colour_matrix[1])
    colours = np.array([m["surface_colour"] for m in standard["material"]])
    assert np.abs(colours @ corrected.T / colours - 1).max() < 0.05


def test_standard_with_the_profile_calibration():
    definition = load_definition("standard")
    profiled = definition.with_settings(calibration="profile")
    assert profiled.data["settings"]["calibration"] == "profile"
    assert len(profiled.cases) == len(definition.cases)
    assert profiled.definition_id != definition.definition_id
    assert not {c.case_id for c in profiled.cases} & {c.case_id for c in definition.cases}
    assert (
        profiled.with_settings(calibration="known-sensor").definition_id == definition.definition_id
    )
    response = {
        **SMALL,
        "settings": {"size": 64, "calibration": "profile"},
        "axes": {"sensor": [{"name": "curved", "tone_curve": "response", "bit_depth": 8}]},
    }
    with pytest.raises(PhotofitError, match=r"axes.sensor\[0\]: the 'response' tone curve"):
        parse_definition(response, "response.json")


def test_the_header_records_the_version_and_a_file_of_another_version_is_not_resumed(tmp_path):
    import photofit

    definition = _fake_definition()
    path = tmp_path / "results.jsonl"
    with ResultsFile(path, definition) as results:
        results.append({"record": "case", "case_id": "c0", "success": True})
    header, rows = read_rows(path)
    assert header["photofit_version"] == photofit.__version__
    assert header["calibration"] == {"name": "known-sensor"}
    lines = path.read_text().splitlines(keepends=True)
    for version, message in (
        ("0.0.1", "written by photofit 0.0.1, not by this photofit"),
        (None, "written by a photofit that recorded no version"),
    ):
        old = dict(header, photofit_version=version)
        if version is None:
            old.pop("photofit_version")
        stale = tmp_path / f"stale-{version}.jsonl"
        stale.write_text(json.dumps(old) + "\n" + "".join(lines[1:]))
        before = stale.read_bytes()
        with pytest.raises(PhotofitError, match=message) as caught:
            ResultsFile(stale, definition).__enter__()
        assert "\n" not in str(caught.value) and "use another output folder" in str(caught.value)
        assert stale.read_bytes() == before
    with ResultsFile(path, definition) as results:  # its own version resumes
        assert results.done == {"c0"}


def test_command_runs_the_profile_calibration(tmp_path, capsys):
    path = _write_definition(tmp_path, {**SMALL, "axes": {**SMALL["axes"], "seed": [0]}})
    out = tmp_path / "profiled"
    assert (
        _main(
            "bench",
            "run",
            path,
            "-o",
            out,
            "--calibration",
            "profile",
            "--workers",
            "1",
            "--limit",
            "3",
            "--quiet",
            "--no-summary",
        )
        == 0
    )
    assert "cases/s" in capsys.readouterr().out
    header, rows = read_rows(out / "results.jsonl")
    assert header["calibration"]["name"] == "profile"
    assert header["definition"]["settings"]["calibration"] == "profile"
    assert len(rows) == 3 and all(r["success"] for r in rows)


def test_a_pyrender_pbr_case_counts_the_gltf_family_as_the_right_model():
    """pyrender-pbr shades with pyrender's own glTF metallic-roughness shader whatever the
    notes' lobes of the case's material, so the family that made the image is ``gltf``
    (photofit/lobes/gltf.py); a fit choosing it is the right model (before, only Phong was)."""
    from photofit.bench.case import run_case

    definition = parse_definition(
        {
            "name": "pbr",
            "settings": {"size": 128},
            "axes": {
                "renderer": ["pyrender-pbr"],
                "sensor": [{"name": "ideal"}],
                "material": [{"name": "glossy", "ka": 0.05, "ks": 0.5, "shininess": 60}],
            },
        },
        "pbr",
    )
    row = run_case(definition.cases[0], "pbr")
    assert row["success"], row["message"]
    metrics = row["metrics"]
    assert metrics["model"] == "gltf", metrics["model"]
    assert metrics["model_correct"]
    assert metrics["angle_error_deg"] < 0.1
