"""``photofit``: the command-line front end. Thin: it parses, calls the library, prints.

Every problem with the user's input ends in one line on stderr, ``photofit: error: ...``, and
exit status 2; nothing here prints a traceback for such errors.
"""

from __future__ import annotations

import argparse
import sys

from . import bench as bench_command
from . import calibrate as calibrate_command
from . import fit as fit_command
from . import lights as lights_command
from . import normals as normals_command
from . import render as render_command
from . import report as report_command
from . import synth as synth_command

__all__ = ["main", "build_parser"]

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors on one line."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser():
    from photofit import __version__

    parser = _Parser(prog="photofit",
                     description="Photometric calibration and Lambert/Phong shading fitter, "
                                 "with a CPU scanline shader.")
    parser.add_argument("--version", action="version", version=f"photofit {__version__}")
    parser.add_argument("--max-pixels", type=int, default=None, metavar="N",
                        help="refuse images that claim more than N pixels, before decoding them "
                             "(default 100,000,000)")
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


def main(argv=None):
    """Run the command line; returns the exit status."""
    from photofit.errors import PhotofitError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.max_pixels is not None:
            from photofit.io.images import set_max_pixels

            set_max_pixels(args.max_pixels)
        return args.run(args) or 0
    except PhotofitError as exc:
        print(f"photofit: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"photofit: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("photofit: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
