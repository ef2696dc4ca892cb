"""``photofit bench cli``: whole-process times of the everyday commands, against a floor.

Each command runs as a new process (the way a user runs it), ``repeats`` times after one
untimed run, and the median wall time is reported beside the median of
``python -c "import numpy"``: the floor any numpy program pays on this machine. The ratio to
the floor survives a busy machine better than the seconds do, and the CPU seconds (user +
system, from the children's resource usage) better still: on a machine shared with other jobs
the wall time measures the queue. The fits and renders write into a temporary folder that is
removed afterwards; the 512² capture is synthesised there first (not timed). One row times
numba's own start-up (:mod:`photofit.bench.numba_start`), the part of every fit, render and
report that photofit's code does not set.

The processes use compiled bytecode as an installed package does, also where the environment
says not to write it (``PYTHONDONTWRITEBYTECODE`` is left out of theirs, so the untimed run
writes photofit's ``.pyc`` files into ``__pycache__``, where numba's cache is too): without
them each command compiled photofit's ~90 modules from source, 0.18 s of CPU of a fit that a
user does not pay.
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from ..samples import sample_path

__all__ = [
    "CliTiming",
    "bytecode_env",
    "cli_commands",
    "time_command",
    "run_cli_benchmark",
    "format_cli_table",
    "TARGETS_S",
    "NUMBA_START",
]

#: The row of numba's fixed start-up (:mod:`photofit.bench.numba_start`): paid once by every
#: command that calls a numba kernel (fit, render, report), whatever photofit's code does.
NUMBA_START = "numba start-up (import, first cached kernel)"

#: The issue's targets, whole process, seconds (None: no target).
TARGETS_S = {
    "--help": 0.3,
    "SUBCOMMAND --help (slowest)": 0.3,
    "fit sample, with report": 1.0,
    "fit sample --no-report": None,
    "fit 512² capture, with report": 1.5,
    "render demo mesh": 0.8,
    "report sample": None,
}


@dataclass(frozen=True)
class CliTiming:
    """One command's whole-process wall times."""

    name: str
    command: str
    seconds: tuple
    error: str | None = None
    cpu_seconds: tuple = ()

    @property
    def median_s(self) -> float:
        return statistics.median(self.seconds)

    @property
    def median_cpu_s(self) -> float:
        """User + system CPU seconds of the process (median): what a busy machine's other jobs
        change least."""
        return statistics.median(self.cpu_seconds) if self.cpu_seconds else float("nan")


def _photofit():
    """The ``photofit`` command as an argv prefix (this interpreter, so the same install)."""
    return [sys.executable, "-m", "photofit_cli.main"]


def _children_cpu():
    import resource  # POSIX only: the children's CPU time

    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def bytecode_env() -> dict[str, str]:
    """The environment of the timed processes: this one's, with bytecode written and used
    (module docstring)."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def time_command(
    argv: Sequence[str],
    cwd: str,
    repeats: int,
    expect: Sequence[int] = (0,),
    warm_up: bool = True,
    cpu: list[float] | None = None,
    env: dict[str, str] | None = None,
) -> tuple[float, ...]:
    """Wall seconds of ``repeats`` runs of ``argv`` (each a new process; output discarded),
    after one untimed run (``warm_up``: numba's on-disk cache and the OS's file cache filled).
    ``cpu``, a list, receives each timed run's CPU seconds (user + system); ``env``: the
    processes' environment (None: this one's).

    Raises
    ------
    RuntimeError
        When a run exits with a status outside ``expect`` (its stderr's last line said).
    """
    seconds = []
    for _ in range(repeats + bool(warm_up)):
        start, start_cpu = time.perf_counter(), _children_cpu()
        done = subprocess.run(
            argv,
            cwd=cwd,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            check=False,
        )
        seconds.append(time.perf_counter() - start)
        if cpu is not None and len(seconds) > bool(warm_up):
            cpu.append(_children_cpu() - start_cpu)
        if done.returncode not in expect:
            last = (done.stderr.strip().splitlines() or ["no message"])[-1]
            raise RuntimeError(f"{' '.join(argv[2:])}: exit {done.returncode}: {last}")
    return tuple(seconds[bool(warm_up) :])


def cli_commands(work: str) -> list[tuple[str, list[str], list[str]]]:
    """(name, argv, files to remove before each run) of the commands timed, in ``work``."""
    pf = _photofit()
    glossy = str(sample_path("glossy-sphere.png"))
    mesh = str(sample_path("meshes/sphere-320.obj"))
    big = os.path.join(work, "big.png")
    subcommands = ["fit", "render", "report", "synth", "lights", "calibrate", "bench"]
    return [
        ("--help", pf + ["--help"], []),
        *[(f"{sub} --help", pf + [sub, "--help"], []) for sub in subcommands],
        (NUMBA_START, [sys.executable, "-m", "photofit.bench.numba_start"], []),
        ("fit sample, with report", pf + ["fit", glossy, "-o", "g.json", "--force"], []),
        (
            "fit sample --no-report",
            pf + ["fit", glossy, "-o", "n.json", "--no-report", "--force"],
            [],
        ),
        ("fit 512² capture, with report", pf + ["fit", big, "-o", "b.json", "--force"], []),
        (
            "render demo mesh",
            pf + ["render", "--mesh", mesh, "--size", "384", "-o", "r.png", "--force"],
            [],
        ),
        ("report sample", pf + ["report", glossy, "g.json", "-o", "page.html", "--force"], []),
    ]


def _make_big_capture(work, env=None):
    argv = _photofit() + [
        "synth",
        "--renderer",
        "scanline",
        "--size",
        "512",
        "--ks",
        "0.4",
        "--shininess",
        "40",
        "--colour",
        "0.9,0.6,0.3",
        "--seed",
        "1",
        "-o",
        os.path.join(work, "big.png"),
    ]
    time_command(argv, work, 1, warm_up=False, env=env)


def run_cli_benchmark(
    repeats: int = 3,
    only: Callable[[str], bool] | None = None,
    on_row: Callable[[CliTiming], Any] | None = None,
) -> tuple[CliTiming, list[CliTiming]]:
    """Time every command of :func:`cli_commands` and the floor.

    Parameters
    ----------
    repeats : int
        Runs per command (the median is reported).
    only : callable, optional
        ``only(name) -> bool``: which commands to time (all by default).
    on_row : callable, optional
        Called with each :class:`CliTiming` as it is measured.

    Returns
    -------
    floor : CliTiming
        ``python -c "import numpy"``.
    rows : list of CliTiming
    """
    if repeats < 1:
        raise ValueError(f"repeats: must be at least 1, got {repeats}")
    work = tempfile.mkdtemp(prefix="photofit-bench-cli-")
    env = bytecode_env()
    try:
        floor_argv = [sys.executable, "-c", "import numpy"]
        cpu: list[float] = []
        floor = CliTiming(
            "python -c 'import numpy' (floor)",
            " ".join(floor_argv[1:]),
            time_command(floor_argv, work, repeats, cpu=cpu, env=env),
            None,
            tuple(cpu),
        )
        if on_row:
            on_row(floor)
        commands = [c for c in cli_commands(work) if only is None or only(c[0])]
        if any("512" in name for name, _, _ in commands):
            try:
                _make_big_capture(work, env)
            except RuntimeError:  # its row says it failed
                pass
        rows = []
        for name, argv, _ in commands:
            shown = " ".join(
                ["photofit"] + argv[3:] if argv[:3] == _photofit() else ["python"] + argv[1:]
            )
            try:
                cpu = []
                row = CliTiming(
                    name,
                    shown,
                    time_command(argv, work, repeats, cpu=cpu, env=env),
                    None,
                    tuple(cpu),
                )
            except RuntimeError as exc:  # reported in the table; the other rows still run
                row = CliTiming(name, shown, (float("nan"),), str(exc))
            rows.append(row)
            if on_row:
                on_row(row)
        return floor, rows
    finally:
        shutil.rmtree(work, ignore_errors=True)


def format_cli_table(floor: CliTiming, rows: Sequence[CliTiming]) -> str:
    """A Markdown table: command, median s, ratio to the floor, target."""
    lines = [
        f"whole process, median of {len(floor.seconds)} runs, bytecode cached; floor = "
        f'`python -c "import numpy"` {floor.median_s:.3f} s wall, '
        f"{floor.median_cpu_s:.3f} s CPU",
        "",
        "| command | median s | × floor | CPU s | CPU × floor | target s |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    helps = [r for r in rows if r.name.endswith("--help") and r.name != "--help"]
    for row in rows:
        key = "SUBCOMMAND --help (slowest)" if row in helps else row.name
        target = TARGETS_S.get(key)
        if row.error:
            lines.append(f"| `{row.name}` | failed | | | | {row.error} |")
            continue
        lines.append(
            f"| `{row.name}` | {row.median_s:.3f} | {row.median_s / floor.median_s:.1f} "
            f"| {row.median_cpu_s:.3f} | {row.median_cpu_s / floor.median_cpu_s:.1f} "
            f"| {'' if target is None else f'{target:g}'} |"
        )
    numba = next((r for r in rows if r.name == NUMBA_START and not r.error), None)
    if numba is not None:
        lines += [
            "",
            f"numba's start-up is {numba.median_s - floor.median_s:.3f} s wall, "
            f"{numba.median_cpu_s - floor.median_cpu_s:.3f} s CPU above the floor: "
            "every fit, render and report pays it once (photofit.bench.numba_start)",
        ]
    return "\n".join(lines)
