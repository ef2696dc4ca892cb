"""The benchmark matrix (``photofit bench run``): definitions, cases, the results file and its
resumption after a kill, local processes against Dask, the loader, the summaries, the command."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from photofit.bench.matrix import load_definition, parse_definition
from photofit.bench.results import ResultsFile, metric_view, read_rows
from photofit.bench.runner import plan_chunks, run_benchmark
from photofit.errors import PhotofitError

PHOTOFIT = str(Path(sys.executable).with_name("photofit"))

#: 2 renderers x 2 materials x 2 noise levels x 6 seeds = 48 cases in 4 render groups, 64 px.
SMALL = {"name": "small", "settings": {"size": 64},
         "axes": {"renderer": ["scanline", "pyrender-phong"],
                  "material": [{"name": "matte", "ks": 0.0}, {"name": "glossy"}],
                  "noise": [{"name": "none"}, {"name": "high", "full_well": 2000,
                                               "read_noise": 8}],
                  "seed": [0, 1, 2, 3, 4, 5]}}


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
    assert report.cases_run == 48 and report.failed == 0
    return path, folder / "reference"


def test_matrix_cases_ids_and_seeds():
    definition = parse_definition(SMALL, "small.json")
    again = parse_definition(json.loads(json.dumps(SMALL)), "elsewhere/small.json")
    assert len(definition.cases) == 48
    ids = [c.case_id for c in definition.cases]
    assert len(set(ids)) == 48 and ids == [c.case_id for c in again.cases]
    assert definition.definition_id == again.definition_id
    assert len({c.seed for c in definition.cases}) == 48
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

    sensor = {"name": "mixing", "exposure": 0.8, "gains": [1.1, 1.0, 0.9],
              "colour_matrix": [[0.9, 0.1, 0.0], [0.05, 0.9, 0.05], [0.0, 0.1, 0.9]]}
    definition = parse_definition({"name": "exact", "settings": {"size": 96}, "axes": {
        "sensor": [sensor], "material": [{"name": "glossy", "ka": 0.1, "ks": 0.4}]}}, "exact")
    case = definition.cases[0]
    synthetic = synthesise_case(case)
    reference = synthesize(synthetic.scene, synthetic.sensor, "scanline", "phong",
                           seed=case.seed)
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


def test_resume_after_a_torn_line_gives_the_uninterrupted_rows(small, tmp_path):
    path, reference = small
    definition = load_definition(path)
    out = tmp_path / "resumed"
    first = run_benchmark(definition, out, workers=1, limit=20, quiet=True, summary=False)
    assert first.cases_run == 20
    with open(out / "results.jsonl", "ab") as handle:
        handle.write(b'{"benchmark":"small","case_id":')
    second = run_benchmark(definition, out, workers=1, quiet=True, summary=False)
    assert second.cases_before == 20 and second.cases_run == 28
    rows = _metric_rows(out)
    assert len(rows) == 48 and len({r["case_id"] for r in rows}) == 48
    assert {metric_view(r) for r in rows} == {metric_view(r) for r in _metric_rows(reference)}


@pytest.mark.slow
def test_sigkill_midway_then_rerun_gives_the_uninterrupted_rows(small, tmp_path):
    """The real command on two local processes, killed (SIGKILL, with its workers) after a few
    rows, then run again: the same rows as the uninterrupted run, none twice."""
    path, reference = small
    out = tmp_path / "killed"
    results = out / "results.jsonl"
    command = [PHOTOFIT, "bench", "run", str(path), "-o", str(out), "--workers", "2",
               "--no-summary"]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               start_new_session=True)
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
    process.stderr.close()
    assert 3 <= rows_at_kill < 48
    again = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "cases/s" in again.stdout and "fit" in again.stdout
    rows = _metric_rows(out)
    assert len(rows) == 48 and len({r["case_id"] for r in rows}) == 48
    assert {metric_view(r) for r in rows} == {metric_view(r) for r in _metric_rows(reference)}
    assert len({r["timing"]["worker"] for r in rows}) >= 2  # it did run on the pool


def test_dask_local_cluster_gives_the_same_metrics(small, tmp_path):
    distributed = pytest.importorskip("distributed")
    path, reference = small
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        report = run_benchmark(load_definition(path), tmp_path / "dask",
                               scheduler=cluster.scheduler_address, quiet=True, summary=False)
    assert report.mode == "Dask worker threads" and report.cases_run == 48
    rows = _metric_rows(tmp_path / "dask")
    assert {metric_view(r) for r in rows} == {metric_view(r) for r in _metric_rows(reference)}


def test_load_results_gives_a_flat_data_frame(small):
    from photofit.bench import load_results

    frame = load_results(small[1])
    assert len(frame) == 48
    expected = {"case_id", "benchmark", "success", "message", "case.renderer", "case.material",
                "case.noise_level", "case.light_angle_deg", "case.shininess", "case.seed",
                "metrics.angle_error_deg", "metrics.model", "metrics.rel_error.diffuse_r",
                "metrics.rel_error.diffuse_max", "metrics.rel_error.ambient_max",
                "metrics.rel_error.shininess", "metrics.rerender_psnr_db", "timing.fit_s",
                "timing.render_s", "timing.case_s"}
    assert expected <= set(frame.columns)
    assert frame["success"].all()
    exact = frame[frame["case.noise"] == "none"]
    assert exact["metrics.angle_error_deg"].max() < 0.1
    noisy = frame[frame["case.noise"] == "high"]
    assert noisy["metrics.angle_error_deg"].median() > exact["metrics.angle_error_deg"].median()
    glossy = frame[frame["case.material"] == "glossy"]
    assert glossy["metrics.rel_error.specular_max"].notna().all()
    assert frame[frame["case.material"] == "matte"]["metrics.rel_error.specular_max"].isna().all()


def test_summaries_are_written(small):
    import cv2
    import pandas as pd

    folder = small[1]
    table = pd.read_csv(folder / "summary.csv")
    assert set(table["axis"]) == {"all", "renderer", "geometry", "material", "light", "sensor",
                                  "noise"}
    renderers = table[table["axis"] == "renderer"]
    assert sorted(renderers["value"]) == ["pyrender-phong", "scanline"]
    assert (renderers["cases"] == 24).all()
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


def test_command_help_and_bad_input(small, tmp_path, capsys):
    result = subprocess.run([PHOTOFIT, "bench", "run", "--help"], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0 and "--scheduler" in result.stdout

    def error_of(*args):
        capsys.readouterr()
        assert _main("bench", "run", *args, "--quiet") == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("photofit: error: "), err
        return err

    assert "nothing.json: no such definition file" in error_of(tmp_path / "nothing.json")
    bad = {"axis": ({**SMALL, "axes": {"shape": ["cube"]}}, "axes.shape: unknown axis"),
           "renderer": ({**SMALL, "axes": {"renderer": ["raytracer"]}},
                        "axes.renderer[0]: unknown renderer 'raytracer'"),
           "geometry": ({**SMALL, "axes": {"geometry": ["teapot"]}},
                        "axes.geometry[0]: unknown geometry 'teapot'"),
           "material": ({**SMALL, "axes": {"material": [{"name": "m", "roughness": 1}]}},
                        "axes.material[0]: unknown field 'roughness'"),
           "size": ({**SMALL, "settings": {"size": 8}}, "settings.size")}
    for name, (data, message) in bad.items():
        path = _write_definition(tmp_path, data, f"{name}.json")
        err = error_of(path, "-o", tmp_path / name)
        assert f"{name}.json: {message}" in err, err
        assert not (tmp_path / name).exists()
    other = _write_definition(tmp_path, {**SMALL, "axes": {**SMALL["axes"], "seed": [9]}},
                              "other.json")
    before = (small[1] / "results.jsonl").read_bytes()
    err = error_of(other, "-o", small[1])
    assert "holds rows of another benchmark definition ('small'" in err
    assert (small[1] / "results.jsonl").read_bytes() == before


def test_the_standard_definition_ships_and_parses():
    definition = load_definition("standard")
    assert definition.name == "standard" and len(definition.cases) >= 1000
    axes = definition.data["axes"]
    assert set(axes["renderer"]) == {"pyrender-phong", "pyrender-pbr", "scanline"}
    assert {g["kind"] for g in axes["geometry"]} == {"sphere", "icosphere", "mesh"}
    assert definition.data["settings"]["size"] == 256
