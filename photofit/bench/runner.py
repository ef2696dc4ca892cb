"""Running a benchmark: the cases not yet done, on local processes or a Dask cluster.

* **Resume.** The results file (:class:`photofit.bench.results.ResultsFile`) says which case
  ids are done; only the others run, and each row is appended and synced as it arrives.
* **Chunks.** Cases that share a render (same renderer, geometry, material and light) are
  grouped, and the groups cut into chunks of at most ``chunk_size`` cases; a chunk is one task.
  A worker renders a group once and reuses it for its sensors, noise levels and seeds, and the
  per-task cost of sending work to a process is paid once per chunk.
* **Local processes** (the default, one per core): a ``spawn`` process pool; each process loads
  the numba kernels and opens OpenGL once (:func:`photofit.bench.case.warm_up`) and sends every
  row back as soon as its case finishes. BLAS libraries are limited to one thread per process.
  One worker runs in this process.
* **Dask** (``scheduler`` an address like ``tcp://host:8786``, or a ``distributed.Client``):
  one task per chunk; the rows of a chunk arrive when it finishes. Results are the same as
  local ones: every case is seeded from its parameters. The workers need photofit installed,
  and a mesh geometry's file at the path this machine found it at (a shared file system or the
  same checkout).

The :class:`RunReport` says how fast it went and where the time went.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing
import os
import queue as queue_module
import shutil
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from ..errors import PhotofitError
from .matrix import Case, Definition  # loaded with the runner anyway (its cases are these)
from .results import ResultsFile
from .summary import write_summaries

__all__ = ["RunReport", "plan_chunks", "run_benchmark", "format_report"]

_ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def plan_chunks(
    cases: Sequence[Case], workers: int, chunk_size: int | None = None
) -> list[list[Case]]:
    """Group cases by render key and cut the groups into chunks (lists of cases).

    The default chunk size keeps about four chunks per worker when there are few cases, and
    never splits a render group needlessly.
    """
    groups: dict[Any, list[Case]] = {}
    for case in cases:
        groups.setdefault(case.render_key, []).append(case)
    if chunk_size is None:
        chunk_size = max(1, math.ceil(len(cases) / (4 * max(1, workers))))
    chunks = []
    for group in groups.values():
        pieces = math.ceil(len(group) / chunk_size)
        size = math.ceil(len(group) / pieces)
        chunks += [group[i : i + size] for i in range(0, len(group), size)]
    return chunks


@dataclass
class RunReport:
    """What a run did, and where its time went (seconds)."""

    benchmark: str
    mode: str
    workers: int
    cases_total: int
    cases_before: int
    cases_run: int = 0
    failed: int = 0
    wall_s: float = 0.0
    stages: dict = field(
        default_factory=lambda: dict.fromkeys(
            ("render", "sensor", "calibrate", "fit", "score"), 0.0
        )
    )
    case_s: float = 0.0
    renders: int = 0
    startup_s: list = field(default_factory=list)
    spawn_s: list = field(default_factory=list)
    write_s: float = 0.0
    by_renderer: dict = field(default_factory=dict)

    def add(self, row: dict[str, Any]) -> None:
        timing = row["timing"]
        self.cases_run += 1
        self.failed += not row["success"]
        render = 0.0 if timing["render_cached"] else timing["render_s"]
        self.renders += not timing["render_cached"]
        self.stages["render"] += render
        self.stages["sensor"] += timing["synthesise_s"] - timing["render_s"]
        self.stages["calibrate"] += timing["calibrate_s"]
        self.stages["fit"] += timing["fit_s"]
        self.stages["score"] += timing["score_s"]
        self.case_s += timing["case_s"]
        totals = self.by_renderer.setdefault(row["case"]["renderer"], [0, 0.0])
        totals[0] += 1
        totals[1] += timing["case_s"]

    @property
    def cases_per_s(self) -> float:
        return self.cases_run / self.wall_s if self.wall_s > 0 else 0.0


def format_report(report: RunReport) -> str:
    """Throughput and the breakdown of worker time, as printed after a run."""
    r = report
    lines = [
        f"{r.benchmark}: {r.cases_run} cases run in {r.wall_s:.1f} s on {r.workers} "
        f"{r.mode}: {r.cases_per_s:.2f} cases/s ({r.cases_before + r.cases_run} of "
        f"{r.cases_total} done, {r.failed} fits failed)"
    ]
    if not r.cases_run:
        return lines[0]
    capacity = r.wall_s * r.workers
    startup = sum(r.startup_s) + sum(r.spawn_s)
    other = capacity - r.case_s - startup
    lines.append(f"where the worker time went ({r.workers} x {r.wall_s:.1f} s = {capacity:.1f} s):")
    notes = {
        "render": f"{r.renders} renders, {1000 * r.stages['render'] / max(r.renders, 1):.0f}"
        f" ms each; {r.cases_run - r.renders} cases reused one",
        "fit": f"{1000 * r.stages['fit'] / r.cases_run:.0f} ms per case",
    }
    for name, seconds in r.stages.items():
        note = f"  ({notes[name]})" if name in notes else ""
        lines.append(f"  {name:<18}{seconds:8.1f} s {100 * seconds / capacity:5.1f}%{note}")
    in_case = r.case_s - sum(r.stages.values())
    lines.append(f"  {'case bookkeeping':<18}{in_case:8.1f} s {100 * in_case / capacity:5.1f}%")
    if r.startup_s or r.spawn_s:
        spawn = f"spawn + import {sum(r.spawn_s):.1f} s, " if r.spawn_s else ""
        lines.append(
            f"  {'process start-up':<18}{startup:8.1f} s {100 * startup / capacity:5.1f}%"
            f"  ({spawn}warm-up {sum(r.startup_s):.1f} s, over "
            f"{max(len(r.startup_s), 1)} processes)"
        )
    lines.append(
        f"  {'other':<18}{other:8.1f} s {100 * other / capacity:5.1f}%  (scheduling, "
        f"idle workers at the end, results IO: {r.write_s:.2f} s of writes + fsync)"
    )
    per_renderer = ", ".join(
        f"{name} {1000 * total / count:.0f}"
        for name, (count, total) in sorted(r.by_renderer.items())
    )
    lines.append(f"per-case ms by renderer: {per_renderer}")
    return "\n".join(lines)


# ---- workers ---------------------------------------------------------------------------------

_QUEUE = None
_WARM: dict[int, bool] = {}


def _init_worker(queue, renderers, submitted_at):
    """Local pool initializer: warm up once, report the start-up. Ctrl-C reaches the whole
    process group: the workers ignore it and the parent ends them (one line on stderr, not a
    traceback per worker)."""
    # start-up cost: the fitter and renderers load only when cases run
    from .case import warm_up

    signal.signal(signal.SIGINT, signal.SIG_IGN)

    global _QUEUE
    _QUEUE = queue
    started = time.time()
    seconds = warm_up(renderers)
    _WARM[os.getpid()] = True
    queue.put(("startup", os.getpid(), started - submitted_at, seconds))


def _run_chunk(chunk, benchmark):
    # start-up cost: the fitter and renderers load only when cases run
    from .case import run_case

    rows = []
    for case in chunk:
        row = run_case(case, benchmark)
        rows.append(row)
        if _QUEUE is not None:
            _QUEUE.put(("row", row))
    return rows


def _run_chunk_dask(chunk, benchmark, renderers):
    """A Dask task: warm this worker process up on its first task, then run the chunk."""
    # start-up cost: the fitter and renderers load only when cases run
    from .case import warm_up

    startup = None
    if not _WARM.get(os.getpid()):
        startup = warm_up(renderers)
        _WARM[os.getpid()] = True
    return startup, _run_chunk(chunk, benchmark)


# ---- drivers ---------------------------------------------------------------------------------


def _run_serial(chunks, definition, write, report):
    # start-up cost: the fitter and renderers load only when cases run
    from .case import warm_up

    if not _WARM.get(os.getpid()):
        report.startup_s.append(warm_up(definition.renderers))
        _WARM[os.getpid()] = True
    # start-up cost: the fitter and renderers load only when cases run
    from .case import run_case

    for chunk in chunks:
        for case in chunk:
            write(run_case(case, definition.name))


def _run_local(chunks, definition, write, report, workers):
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    saved = {k: os.environ.get(k) for k in _ONE_THREAD}
    os.environ.update(_ONE_THREAD)  # the spawned processes inherit it
    executor = cf.ProcessPoolExecutor(
        workers,
        mp_context=context,
        initializer=_init_worker,
        initargs=(queue, definition.renderers, time.time()),
    )
    try:
        pending = {executor.submit(_run_chunk, chunk, definition.name) for chunk in chunks}
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        while pending:
            try:
                message = queue.get(timeout=0.1)
            except queue_module.Empty:
                message = None
            if message and message[0] == "row":
                write(message[1])
            elif message:
                report.spawn_s.append(message[2])
                report.startup_s.append(message[3])
            finished = {f for f in pending if f.done()}
            for future in finished:
                for row in future.result():  # raises the worker's exception, if any
                    write(row)
            pending -= finished
    except BaseException as exc:
        if isinstance(exc, KeyboardInterrupt):  # the workers ignore SIGINT: end them quietly
            for process in list(getattr(executor, "_processes", {}).values()):
                process.terminate()
        executor.shutdown(wait=True, cancel_futures=True)
        raise
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    executor.shutdown(wait=True)
    _drain(queue, report)


def _drain(queue, report):
    while True:
        try:
            message = queue.get(timeout=0.05)
        except (queue_module.Empty, OSError, ValueError):
            return
        if message[0] == "startup":
            report.spawn_s.append(message[2])
            report.startup_s.append(message[3])


def _dask_client(scheduler):
    try:
        import distributed  # optional dependency (the dask extra)
    except ImportError:
        raise PhotofitError(
            "scheduler: Dask is not installed (pip install 'dask[distributed]')"
        ) from None
    if isinstance(scheduler, distributed.Client):
        return scheduler, False
    try:
        return distributed.Client(scheduler, timeout=10), True
    except (OSError, TimeoutError, ValueError) as exc:
        raise PhotofitError(
            f"scheduler: cannot reach the Dask scheduler at {scheduler} "
            f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
        ) from None


def _dask_workers(client):
    return max(
        1,
        sum(w.get("nthreads", 1) for w in client.scheduler_info(n_workers=-1)["workers"].values()),
    )


def _run_dask(chunks, definition, write, report, client):
    import distributed  # optional dependency (the dask extra)

    futures = [
        client.submit(_run_chunk_dask, chunk, definition.name, definition.renderers, pure=False)
        for chunk in chunks
    ]
    try:
        for future in distributed.as_completed(futures):
            startup, rows = future.result()
            if startup is not None:
                report.startup_s.append(startup)
            for row in rows:
                write(row)
    except BaseException:
        client.cancel(futures)
        raise


def _progress(total, initial, name, quiet):
    from tqdm import tqdm  # start-up cost: tqdm loads only with a progress bar

    return tqdm(
        total=total,
        initial=initial,
        desc=name,
        unit="case",
        file=sys.stderr,
        disable=quiet or not sys.stderr.isatty(),
        dynamic_ncols=True,
        smoothing=0.05,
    )


def _has_rows(path):
    """Whether a results file holds a case row (a run that made its folder and failed before
    one removes the folder: nothing half-written)."""
    try:
        with open(path, "rb") as handle:
            return b'"record":"case"' in handle.read()
    except OSError:
        return False


def run_benchmark(
    definition: Definition,
    out_dir: str | os.PathLike[str],
    workers: int | None = None,
    scheduler: Any = None,
    chunk_size: int | None = None,
    limit: int | None = None,
    quiet: bool = False,
    summary: bool = True,
) -> RunReport:
    """Run the cases of ``definition`` not yet in ``out_dir/results.jsonl``.

    Parameters
    ----------
    definition : photofit.bench.matrix.Definition
    out_dir : str or os.PathLike
        The benchmark's folder (made if missing; its parent must exist): ``results.jsonl``,
        and the summaries of :func:`photofit.bench.summary.write_summaries`.
    workers : int, optional
        Local processes (default: every core this process may use). 1 runs in this process.
    scheduler : str or distributed.Client, optional
        Run on this Dask cluster instead.
    chunk_size : int, optional
        Most cases per task (see :func:`plan_chunks`).
    limit : int, optional
        Only the first ``limit`` cases of the definition.
    quiet : bool
        No progress bar (there is none either when stderr is not a terminal).
    summary : bool
        Write the summaries when done.

    Returns
    -------
    RunReport
    """
    out_dir = os.fspath(out_dir)
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise PhotofitError(f"{out_dir}: is a file, not a benchmark folder")
    parent = os.path.dirname(os.path.abspath(out_dir))
    if not os.path.isdir(parent):
        raise PhotofitError(f"{out_dir}: the folder {parent} does not exist")
    if workers is not None and workers < 1:
        raise PhotofitError(f"workers: must be at least 1, got {workers}")
    if chunk_size is not None and chunk_size < 1:
        raise PhotofitError(f"chunk_size: must be at least 1, got {chunk_size}")
    if limit is not None and limit < 1:
        raise PhotofitError(f"limit: must be at least 1, got {limit}")
    client, own_client = _dask_client(scheduler) if scheduler is not None else (None, False)
    made = not os.path.exists(out_dir)
    try:
        os.makedirs(out_dir, exist_ok=True)
        cases = definition.cases[:limit] if limit else definition.cases
        with ResultsFile(os.path.join(out_dir, "results.jsonl"), definition) as results:
            todo = [c for c in cases if c.case_id not in results.done]
            if client is not None:
                workers, mode = _dask_workers(client), "Dask worker threads"
            else:
                workers = workers or (
                    len(os.sched_getaffinity(0))
                    if hasattr(os, "sched_getaffinity")
                    else os.cpu_count() or 1
                )
                workers = max(1, min(workers, len(todo)))
                mode = "local processes" if workers > 1 else "process (this one)"
            report = RunReport(definition.name, mode, workers, len(cases), len(cases) - len(todo))
            chunks = plan_chunks(todo, workers, chunk_size)
            bar = _progress(len(cases), len(cases) - len(todo), definition.name, quiet)

            def write(row):
                if row["case_id"] in results.done:
                    return
                start = time.perf_counter()
                results.append(row)
                report.write_s += time.perf_counter() - start
                report.add(row)
                bar.update(1)

            start = time.perf_counter()
            try:
                if not todo:
                    pass
                elif client is not None:
                    _run_dask(chunks, definition, write, report, client)
                elif workers == 1:
                    _run_serial(chunks, definition, write, report)
                else:
                    _run_local(chunks, definition, write, report, workers)
            finally:
                bar.close()
            report.wall_s = time.perf_counter() - start
    except BaseException:
        if made and not _has_rows(os.path.join(out_dir, "results.jsonl")):
            shutil.rmtree(out_dir, ignore_errors=True)  # nothing of this run is kept: no folder
        raise
    finally:
        if own_client and client is not None:
            client.close()
    if summary:
        write_summaries(out_dir, title=f"{definition.name} benchmark")
    return report
