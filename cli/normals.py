"""``photofit normals``: per-pixel normals, albedo and depth of an object by photometric stereo."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from photofit.errors import PhotofitError

from .arguments import number
from .lights import check_output_folder

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    import argparse


#: Written out here (not imported) so that ``photofit --help`` imports nothing heavy; the
#: tests check them against photofit.stereo's.
METHODS = ("woodham", "robust", "refined")
INTEGRATORS = ("poisson", "fft")
#: photofit.stereo.refine.LOBES and "auto", mirrored so --help loads no numba (a test checks).
REFINEMENT_LOBES = (
    "phong",
    "blinn",
    "ggx",
    "beckmann",
    "ggx-lambert",
    "beckmann-lambert",
    "gltf",
    "auto",
)


def add_parser(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser(
        "normals",
        help="normals and albedo of an object from a photo set with known lights",
        description="Photometric stereo on a folder in the DiLiGenT layout (filenames.txt, "
        "mask.png, the images, light_directions.txt and light_intensities.txt, or "
        "--lights): per-pixel normals, albedo and their angular standard error, by "
        "Woodham's least squares, a robust version that leaves out shadows and "
        "highlights, or (default) a refinement with a shared Phong/Blinn lobe. "
        "Writes normal.png (16-bit (n+1)/2), normal.npy, albedo.png, "
        "normal_std_deg.npy, depth.npy, depth.ply and stereo.json; when the folder "
        "has Normal_gt.png or Normal_gt.mat, prints the mean and median angular "
        "error over the mask.",
        epilog="example: photofit normals samples/lights12 -o normals12/",
    )
    p.add_argument("folder", help="the photo set")
    p.add_argument(
        "--lights",
        metavar="DIR",
        help="the lights to use (a folder written by photofit lights, or its "
        "light_directions.txt); default: the set's own lists",
    )
    p.add_argument(
        "--method", choices=METHODS, default="refined", help="woodham, robust or refined (default)"
    )
    p.add_argument(
        "--lobe",
        choices=REFINEMENT_LOBES,
        default="phong",
        help="the refinement's shared lobe: phong (default), blinn, a family of the lobe "
        "registry (ggx and beckmann: Mitsuba's rough plastic, with the rough-coated diffuse; "
        "ggx-lambert, beckmann-lambert, gltf), or auto (phong, ggx and beckmann each refined, "
        "the lowest robust loss kept; about 5x phong's time)",
    )
    ambient = p.add_mutually_exclusive_group()
    ambient.add_argument(
        "--ambient",
        action="store_const",
        const=True,
        default="auto",
        help="fit a per-pixel ambient term too (images with ambient light); "
        "default: fitted both ways, kept when most pixels have an "
        "ambient 3 standard errors above 0",
    )
    ambient.add_argument(
        "--no-ambient",
        dest="ambient",
        action="store_const",
        const=False,
        help="fit no ambient term",
    )
    p.add_argument(
        "--tone-curve",
        choices=("srgb", "gamma", "linear"),
        help="undo this tone curve (default: the set's photofit.json "
        "image.encoding, as photofit synth and photofit lights write it, else "
        "the --lights folder's, the curve photofit lights decided for the sphere, "
        "else linear, as DiLiGenT's 16-bit PNGs)",
    )
    p.add_argument(
        "--gamma",
        type=number(0, 10, low_open=True),
        help="the exponent for --tone-curve gamma (2.2)",
    )
    p.add_argument(
        "--integrate",
        choices=INTEGRATORS + ("none",),
        default="poisson",
        help="depth from the normals: poisson (default, sparse least squares over "
        "the mask), fft (Frankot-Chellappa) or none",
    )
    p.add_argument(
        "--material",
        action="store_true",
        help="also fit the material (kd*C_s, ks, n, ambient, with 95%% intervals "
        "that count the normals' errors: a jackknife over pixels, 10 more fits) "
        "jointly to the set on the estimated normals, to material.json "
        "(method refined)",
    )
    p.add_argument(
        "--report",
        action="store_true",
        help="also write report.html: the maps, and the depth mesh re-rendered in "
        "flat, Gouraud and Phong shading beside a capture",
    )
    p.add_argument(
        "-o", "--output", required=True, metavar="DIR", help="the folder to write the results in"
    )
    p.add_argument("--force", action="store_true", help="replace existing files there")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    # start-up cost: NumPy loads when the command runs, not for --help
    from photofit.pipeline.normals import normals_from_folder, output_names, write_outputs

    if os.path.exists(args.output) and not os.path.isdir(args.output):
        raise PhotofitError(f"{args.output}: exists and is not a folder")
    integrate = None if args.integrate == "none" else args.integrate
    if args.report and integrate is None:
        raise PhotofitError("--report: needs the depth (not with --integrate none)")
    check_output_folder(
        args.output, output_names(integrate is not None, args.report, args.material), args.force
    )
    if args.lights is not None and not os.path.exists(args.lights):
        raise PhotofitError(f"--lights {args.lights}: no such file or folder")
    if args.gamma is not None and args.tone_curve != "gamma":
        raise PhotofitError("--gamma: only with --tone-curve gamma")
    if args.gamma is not None and not 0 < args.gamma < float("inf"):
        raise PhotofitError(f"--gamma: must be a finite number > 0, got {args.gamma}")
    if args.material and args.method != "refined":
        raise PhotofitError(f"--material: needs --method refined, not {args.method}")
    try:
        result = normals_from_folder(
            args.folder,
            args.lights,
            args.method,
            args.ambient,
            args.lobe,
            args.tone_curve,
            integrate=integrate,
            material=args.material,
            gamma=args.gamma,
        )
    except PhotofitError as exc:
        if args.lights is None and str(exc).endswith("light_directions.txt: no such file"):
            raise PhotofitError(
                f"{exc} (the lights must be known: --lights DIR, e.g. what "
                "photofit lights wrote from a sphere under them)"
            ) from None
        raise
    write_outputs(result, args.output, args.force, report=args.report)
    summary = result["summary"]
    print(result["tone_curve"].describe())
    std = summary["angle_std_deg"]
    print(
        f"{summary['method']} normals of {summary['pixels']:,} pixels from "
        f"{summary['images']} images; angular standard error median {std['median']:.3g}°, "
        f"90th percentile {std['p90']:.3g}°"
    )
    print(_ambient_line(summary["ambient_choice"]))
    if "material" in summary:
        material = summary["material"]
        shape = (
            f"alpha {material['alpha']:.4f}"
            if "alpha" in material
            else f"n {material['shininess']:.2f}"
        )
        chosen = " (auto: the lowest Tukey loss)" if "candidates" in material else ""
        print(
            f"shared {material['lobe']} lobe{chosen}: specular {material['specular']:.4f}, {shape}"
        )
    fitted = None if result["material"] is None else result["material"].data
    if fitted is not None:
        line = f"material on the estimated normals ({fitted['model']}): kd*C_s " + ", ".join(
            f"{v:.4f}" for v in fitted["diffuse_rgb"]["value"]
        )
        if fitted["specular_rgb"] is not None:
            n = fitted["shininess"]
            line += (
                f"; ks {sum(fitted['specular_rgb']['value']) / 3:.4f}; n {n['value']:.2f} "
                f"(95%: {n['ci95'][0]:.2f} to {n['ci95'][1]:.2f})"
            )
        print(line)
    error = summary.get("angular_error_deg")
    if error is not None:
        print(
            f"angular error against {error['against']} over {error['pixels']:,} pixels: mean "
            f"{error['mean']:.3f}°, median {error['median']:.3f}°"
        )
    names = ", ".join(output_names(integrate is not None, args.report, args.material))
    print(f"wrote {os.path.join(args.output, '')} ({names}) in {summary['time_s']['total']:.1f} s")
    return 0


def _ambient_line(choice):
    """The printed line that says whether the ambient term was fitted, and why."""
    chosen = "fitted" if choice["chosen"] else "not fitted"
    how = "" if choice["asked"] == "auto" else f"--{'' if choice['asked'] else 'no-'}ambient, "
    return f"ambient term {chosen} ({how}{choice['reason']})"
