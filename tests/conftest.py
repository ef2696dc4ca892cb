"""Shared helpers for the tests: analytic reference scenes and small metrics."""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

#: One tolerance for comparisons against values worked by hand.
HAND_TOLERANCE = 1e-12

#: The installed ``photofit`` command beside this interpreter (the real entry point, as a user
#: runs it): the one definition every CLI test uses (``from tests.conftest import PHOTOFIT``, or
#: the :func:`photofit_cli` fixture).
PHOTOFIT = str(Path(sys.executable).with_name("photofit"))


def run_photofit(*args, cwd=None, timeout=600, **options):
    """Run ``photofit ARGS...`` (each argument ``str``-ed), capturing its text output."""
    return subprocess.run(
        [PHOTOFIT, *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
        **options,
    )


@pytest.fixture(scope="session")
def photofit_cli():
    """:func:`run_photofit`: ``photofit_cli("fit", path, "-o", out).returncode``."""
    return run_photofit


def psnr(reference, test, peak=1.0):
    """Peak signal-to-noise ratio in dB of ``test`` against ``reference``."""
    mse = float(np.mean((np.asarray(reference, float) - np.asarray(test, float)) ** 2))
    return float("inf") if mse == 0 else 10.0 * np.log10(peak**2 / mse)


def analytic_sphere(camera, centre, radius):
    """Exact ray-sphere intersection at every pixel centre of a photofit camera.

    Returns
    -------
    hit : (H, W) bool
    normal, point : (H, W, 3) camera-space unit normals and surface points (NaN where missed)
    margin_px : (H, W) float
        Distance in pixels (approximately) of each pixel centre from the silhouette.
    """
    centre_cam = camera.world_to_camera(np.asarray(centre, float))
    origins, directions = camera.pixel_rays()
    oc = origins - centre_cam
    b = np.sum(oc * directions, axis=-1)
    c = np.sum(oc * oc, axis=-1) - radius**2
    disc = b * b - c
    hit = disc > 0
    with np.errstate(invalid="ignore"):
        t = -b - np.sqrt(disc)
    point = origins + t[..., None] * directions
    normal = (point - centre_cam) / radius
    # distance of the ray from the centre, compared with the radius, in pixels
    closest = np.sqrt(np.maximum(c - b * b + radius**2, 0.0))
    depth = np.maximum(-centre_cam[2], 1e-9)
    pixels_per_unit = camera.fy / depth if camera.is_perspective else camera.fy
    margin_px = np.abs(closest - radius) * pixels_per_unit
    return hit, normal, point, margin_px


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


# ---- pytest-xdist (make test, make test-fast: -n logical --dist loadgroup) -------------------

#: Test modules whose module-scoped fixtures are costly (a benchmark run, renders at 256-512 px,
#: a fitted capture): under ``--dist loadgroup`` each is one xdist group, so its tests run on
#: one worker and the fixture is built once, not once per worker.
GROUPED_MODULES = frozenset(
    {
        "test_bench",  # small: the 48-case benchmark, run in-process
        "test_bench_summary",  # lobed: a benchmark run and its plots
        "test_calibration_e2e",  # calibrated: 512 px pyrender captures, calibrated
        "test_calibrate_colour",  # chart_capture: a chart rendered, detected, corrected
        "test_calibrate_colour_detection",  # clipped_chart (4 cases), reported (256 px)
        "test_report",  # capture, fitted: a rendered capture, fitted, its report
    }
)


@pytest.hookimpl(trylast=True)  # after pytest's own reordering by fixture scope
def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist: group :data:`GROUPED_MODULES`, and start the tests marked slow first.

    The slow tests go first (longest-first is the classic rule for balancing work over
    workers): left to collection order, one that starts near the end keeps one worker busy
    after the other has run out of tests. Slow tests of a grouped module stay with their group
    (moved apart, the module's fixture would be built again); xdist sends the groups first.
    """
    if not hasattr(config, "workerinput"):  # not an xdist worker: a plain run keeps its order
        return
    grouped = []
    for item in items:
        module = item.path.stem if item.path.parent.name == "tests" else None
        if module in GROUPED_MODULES:
            item.add_marker(pytest.mark.xdist_group(module))
        grouped.append(module in GROUPED_MODULES)
    first = [
        i for i, g in zip(items, grouped, strict=True) if not g and i.get_closest_marker("slow")
    ]
    chosen = set(map(id, first))
    items[:] = first + [item for item in items if id(item) not in chosen]


# ---- per-test CPU (PHOTOFIT_TEST_CPU=DIR: where the suite's time goes) -----------------------


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """With ``PHOTOFIT_TEST_CPU=DIR``: one JSON line per test in ``DIR/<worker>.jsonl``.

    A test's CPU seconds (user + sys of this process, and of the subprocesses it waited for:
    the CLI tests) over its setup, call and teardown (a module fixture counts in its first
    test), and the part of them numba spent compiling (its ``numba:compile`` events, outermost
    only; a subprocess's compiles are in its CPU, not in that part). CPU, not wall: the machine
    is shared, and each worker's CPU is its own.
    """
    directory = os.environ.get("PHOTOFIT_TEST_CPU")
    if not directory:
        yield
        return
    _install_compile_listener()
    before, compile_before, wall = _cpu(), _COMPILE_CPU[0], time.perf_counter()
    yield
    after = _cpu()
    record = {
        "test": item.nodeid,
        "worker": _worker(item.config),
        "cpu": round(after[0] - before[0], 3),
        "children": round(after[1] - before[1], 3),
        "compile": round(_COMPILE_CPU[0] - compile_before, 3),
        "wall": round(time.perf_counter() - wall, 3),
    }
    with open(Path(directory) / f"{record['worker']}.jsonl", "a") as log:
        log.write(json.dumps(record) + "\n")


def pytest_collection_finish(session):
    """With ``PHOTOFIT_TEST_CPU``: this process's CPU up to the end of collection (imports)."""
    directory = os.environ.get("PHOTOFIT_TEST_CPU")
    if directory:
        worker = _worker(session.config)
        record = {"test": "<start+collection>", "worker": worker, "cpu": round(_cpu()[0], 3)}
        with open(Path(directory) / f"{worker}.jsonl", "a") as log:
            log.write(json.dumps(record) + "\n")


_COMPILE_CPU = [0.0]
_LISTENING = []


def _install_compile_listener():
    if _LISTENING:
        return
    from numba.core import event  # only when measuring (numba's import is not free)

    class CompileCPU(event.Listener):
        depth = 0

        def on_start(self, event):
            CompileCPU.depth += 1
            if CompileCPU.depth == 1:
                self.start = time.process_time()

        def on_end(self, event):
            CompileCPU.depth -= 1
            if CompileCPU.depth == 0:
                _COMPILE_CPU[0] += time.process_time() - self.start

    event.register("numba:compile", CompileCPU())
    _LISTENING.append(True)


def _cpu():
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, children.ru_utime + children.ru_stime


def _worker(config):
    return getattr(config, "workerinput", {}).get("workerid", "main")
