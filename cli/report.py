"""``photofit report``: a fit re-rendered in flat, Gouraud and Phong shading, as an HTML page."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from .arguments import whole_number
from .choices import REPORT_SUBDIVISIONS
from .startup import collector_paused, numba_without_yaml

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    import argparse

    from photofit.report.build import Report


def add_parser(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser(
        "report",
        help="re-render a fit in flat, Gouraud and Phong shading, as an HTML page",
        description="Re-render the fitted light and material of a capture with photofit's "
        "scanline shader in flat, Gouraud and Phong shading, score each against the "
        "capture's linear values on the object (RMSE, PSNR, SSIM, CIEDE2000 mean and "
        "95th percentile), and write one self-contained HTML page with the fit, the "
        "metrics and the figures (capture | re-render | error, values against cos "
        "alpha with the fitted curve, the highlight enlarged). `photofit fit` writes "
        "the same page unless given --no-report.",
        epilog="example: photofit report samples/glossy-sphere.png glossy-sphere_fit.json "
        "-o glossy-report.html",
    )
    p.add_argument("capture", help="the capture that was fitted (the image, or its sidecar)")
    p.add_argument("fit", metavar="FIT_JSON", help="the fit's result (from photofit fit)")
    p.add_argument(
        "-o",
        "--output",
        metavar="FILE",
        help="the HTML page (default: NAME_report.html in the current folder)",
    )
    p.add_argument(
        "--calib",
        metavar="PROFILE",
        help="the calibration profile the fit corrected the capture with (photofit fit --calib)",
    )
    p.add_argument(
        "--normals",
        metavar="FILE",
        help="the normal map the fit was made on (photofit fit --normals)",
    )
    p.add_argument(
        "--subdivisions",
        type=whole_number(0, 8),
        default=REPORT_SUBDIVISIONS,
        metavar="N",
        help="icosphere for a sphere: 20*4^N faces (default "
        f"{REPORT_SUBDIVISIONS}; coarse on purpose, so that the shading modes "
        "differ visibly)",
    )
    p.add_argument("--force", action="store_true", help="replace an existing page")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    with collector_paused("photofit.report"), numba_without_yaml():  # cli.startup
        # start-up cost: the numba kernels load when the command runs, not for --help
        from photofit.io.files import check_output_path, read_json_object
        from photofit.report import build_report, write_report
        from photofit.report.fit_data import check_fit_data

    stem = os.path.splitext(os.path.basename(os.path.normpath(args.capture)))[0]
    output = args.output or f"{stem}_report.html"
    data = check_fit_data(
        read_json_object(args.fit, "a photofit fit (a JSON object)"), where=args.fit
    )
    profile = None
    if args.calib:
        # start-up cost: the numba kernels load when the command runs, not for --help
        from photofit.io.profile import read_profile

        profile = read_profile(args.calib)
    normals = None
    if args.normals:  # its size is checked against the capture's by the report
        # start-up cost: the numba kernels load when the command runs, not for --help
        from photofit.io.normalmap import read_normal_map

        normals = read_normal_map(args.normals)
    report = build_report(
        args.capture, data, subdivisions=args.subdivisions, profile=profile, normals=normals
    )
    check_output_path(output, args.force)  # after the inputs: their errors come first
    write_report(report, output, args.force)
    print(format_metrics(report))
    print(f"wrote {output}")
    return 0


def format_metrics(report: Report) -> str:
    """The metrics of each shading mode, one line each."""
    details = report.details
    lines = [
        f"re-render ({details['mesh']}, {details['faces']:,} faces) against the capture, "
        f"{details['pixels_compared']:,} pixels ({details['pixels_clipped']:,} clipped "
        "left out):"
    ]
    for mode, m in report.metrics.items():
        lines.append(
            f"  {mode:<8} RMSE {m['rmse']:.4f}  PSNR {m['psnr_db']:6.2f} dB  "
            f"SSIM {m['ssim']:.4f}  ΔE2000 mean {m['delta_e2000_mean']:.3f}, "
            f"95% {m['delta_e2000_p95']:.3f}"
        )
    return "\n".join(lines)
