"""``photofit``: the command-line front end. Thin: it parses, calls the library, prints.

Every problem with the user's input ends in one line on stderr, ``photofit: error: ...``, and
exit status 2; nothing here prints a traceback for such errors. The library's messages name
Python arguments; :func:`cli.messages.to_cli` turns them into flags. Library noise (numpy's
RuntimeWarnings, OpenCV's log) stays off stderr; SIGTERM ends a command as Ctrl-C does, so its
staged outputs are removed; a closed pipe (``photofit ... | head``) ends it quietly.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import warnings
from collections.abc import Iterator

from photofit import __version__
from photofit.errors import PhotofitError

from . import bench as bench_command
from . import calibrate as calibrate_command
from . import fit as fit_command
from . import lights as lights_command
from . import normals as normals_command
from . import render as render_command
from . import report as report_command
from . import synth as synth_command
from .arguments import positive_int
from .messages import to_cli
from .startup import collector_paused

__all__ = ["main", "build_parser"]

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors on one line."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="photofit",
        description="Photometric calibration and Lambert/Phong shading fitter, "
        "with a CPU scanline shader.",
    )
    parser.add_argument("--version", action="version", version=f"photofit {__version__}")
    parser.add_argument(
        "--max-pixels",
        type=positive_int,
        default=None,
        metavar="N",
        help="refuse images that claim more than N pixels, before decoding them "
        "(default 100,000,000)",
    )
    parser.add_argument(
        "--max-json-bytes",
        type=positive_int,
        default=None,
        metavar="N",
        help="refuse JSON files (sidecars, profiles, fits, definitions) larger "
        "than N bytes (default 33,554,432)",
    )
    parser.add_argument(
        "--max-list-lines",
        type=positive_int,
        default=None,
        metavar="N",
        help="refuse lists (a set's filenames.txt, light lists) longer than N "
        "lines (default 10,000)",
    )
    parser.add_argument(
        "--max-cases",
        type=positive_int,
        default=None,
        metavar="N",
        help="refuse benchmark definitions of more than N cases (default 100,000)",
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    commands.required = True
    calibrate_command.add_parser(commands)
    fit_command.add_parser(commands)
    lights_command.add_parser(commands)
    normals_command.add_parser(commands)
    render_command.add_parser(commands)
    report_command.add_parser(commands)
    synth_command.add_parser(commands)
    bench_command.add_parser(commands)
    return parser


def _error(message):
    """One line on stderr, in the command line's words."""
    sys.stdout.flush()
    if sys.stderr.isatty():
        sys.stderr.write("\r\033[K")  # past a progress bar's unfinished line
    print(f"photofit: error: {to_cli(message)}", file=sys.stderr, flush=True)


def _terminate(signum, frame):
    """SIGTERM (and Ctrl-C) as KeyboardInterrupt: finally blocks run, staged outputs are
    removed. Python can lose it: an exception raised inside a finalizer (``__del__``), a
    weakref callback (importlib's module locks) or a ctypes callback (llvmlite's object cache)
    is swallowed with an "Exception ignored" line, and a compiled module's start-up (numpy's
    random generators registering with ``abc``) clears it. So until the command has caught
    it, a watchdog (SIGALRM every 50 ms, :func:`_raise_again`) raises it again."""
    global _interrupted
    _interrupted = True
    signal.signal(signal.SIGALRM, _raise_again)
    signal.setitimer(signal.ITIMER_REAL, 0.05, 0.05)
    raise KeyboardInterrupt


def _raise_again(signum, frame):
    """The watchdog of :func:`_terminate`: the interrupt again, unless it is on its way up
    (a finally block, an ``except`` that cleans up and re-raises: Python's handled
    exception, or one it led to, is a KeyboardInterrupt) or the command has caught it."""
    if not _interrupted:
        signal.setitimer(signal.ITIMER_REAL, 0)
        return
    handled = sys.exc_info()[1]
    while handled is not None:
        if isinstance(handled, KeyboardInterrupt):
            return
        handled = handled.__context__
    raise KeyboardInterrupt


def _interrupt_caught():
    """The command has caught the interrupt: the watchdog stops."""
    global _interrupted
    _interrupted = False
    signal.setitimer(signal.ITIMER_REAL, 0)


def _unraisable(unraisable):
    """``sys.unraisablehook``: an interrupt Python swallowed is said nowhere (the watchdog
    raises it again in ordinary code); any other such exception goes to Python's own hook."""
    if _interrupted and issubclass(unraisable.exc_type, KeyboardInterrupt):
        return
    sys.__unraisablehook__(unraisable)


_interrupted = False


@contextlib.contextmanager
def interrupts_end_the_command() -> Iterator[None]:
    """SIGTERM, and Ctrl-C unless it is ignored (``nohup``), raise KeyboardInterrupt in
    ordinary code, never only inside a finalizer or callback (:func:`_unraisable`); restored
    on leaving, with no second interrupt pending (``_interrupted`` is False outside it)."""
    previous = {signal.SIGALRM: signal.getsignal(signal.SIGALRM)}  # the watchdog's
    previous[signal.SIGTERM] = signal.signal(signal.SIGTERM, _terminate)
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        previous[signal.SIGINT] = signal.signal(signal.SIGINT, _terminate)
    previous_hook, sys.unraisablehook = sys.unraisablehook, _unraisable
    try:
        yield
    finally:
        _interrupt_caught()
        for name, handler in previous.items():
            signal.signal(name, handler)
        sys.unraisablehook = previous_hook


def _quiet_libraries():
    """Python warnings (numpy's RuntimeWarnings, matplotlib's UserWarnings) and OpenCV's log
    lines stay off stderr (photofit checks the values it computes and says what matters in its
    own output; a warning line would be a second line on stderr)."""
    os.environ.setdefault("OPENCV_LOG_LEVEL", "OFF")
    warnings.simplefilter("ignore")  # matplotlib's UserWarnings too; photofit warns in its output


def _apply_limits(args):
    with collector_paused("photofit.io"):  # NumPy's import too (cli.startup): 5 ms less
        # start-up cost: the numba kernels load when the command runs, not for --help
        from photofit.io.files import set_limit
        from photofit.io.images import set_max_pixels

    if args.max_pixels is not None:
        set_max_pixels(args.max_pixels)

    for name, value in (
        ("json_bytes", args.max_json_bytes),
        ("list_lines", args.max_list_lines),
        ("cases", args.max_cases),
    ):
        if value is not None:
            set_limit(name, value)


def _threads_sleep_when_idle():
    """numba's OpenMP threads (the joint set fit's ``prange`` loops) block between parallel
    regions instead of spinning (GNU OpenMP's default): on a 2-core machine shared with other
    jobs a spinning worker takes the core the main thread or another process needs. Measured on
    the joint calibration of the 96-image set at load 9: CPU 6.5 -> 5.0 s, wall 19.7 -> 15.8 s;
    a parallel call on 10^5 values 20 ms -> 0.15 ms. Results do not depend on it (the work is
    split the same way). A value the user set is kept; set before numba loads libgomp."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    _threads_sleep_when_idle()

    parser = build_parser()
    with interrupts_end_the_command():
        return _run(parser, argv)


def _run(parser, argv):
    """:func:`main`'s body: the command, and the error each failure ends in."""
    try:
        args = parser.parse_args(argv)  # inside: --help into a closed pipe ends quietly too
        _quiet_libraries()
        _apply_limits(args)
        status = args.run(args) or 0
        sys.stdout.flush()  # a closed pipe is found here, not at exit
        return status
    except PhotofitError as exc:
        _error(exc)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # photofit ... | head: the reader has gone; say nothing
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())  # no second error when Python flushes
        except (OSError, ValueError):
            pass
        return 0
    except OSError as exc:
        # start-up cost: the numba kernels load when the command runs, not for --help
        from photofit.io.files import display_name

        where = f"{display_name(exc.filename)}: " if getattr(exc, "filename", None) else ""
        _error(f"{where}{exc.strerror or exc}")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return _interrupted_status()
    except Exception as exc:
        if not (_interrupted or _follows_an_interrupt(exc)):
            raise
        # a library caught the interrupt (``except BaseException``) and failed on in a state it
        # left half made (a module half imported): the interrupt is what ended the command
        return _interrupted_status()


def _follows_an_interrupt(exc):
    """Whether ``exc`` was raised while a KeyboardInterrupt was being handled."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__context__ or exc.__cause__
    return False


def _interrupted_status():
    """The end of an interrupted command: one line, exit 130."""
    _interrupt_caught()
    sys.stdout.flush()
    print("photofit: interrupted", file=sys.stderr)
    return 130


if __name__ == "__main__":
    sys.exit(main())
