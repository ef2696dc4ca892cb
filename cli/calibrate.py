"""``photofit calibrate``: a calibration profile from calibration frames; ``photofit linearize``:
apply one to many images."""

from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING

from photofit.errors import PhotofitError

from .arguments import add_output_arguments, finite_float, float_list, number

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    import argparse


def add_parser(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser(
        "calibrate",
        help="make a photometric calibration profile of a camera",
        description="Estimate the camera's tone curve (given, a gamma from a bracket, or a "
        "response curve by Debevec or Robertson), black and saturation levels, "
        "vignetting (flat field), colour (ColorChecker: white balance and a 3x3 "
        "matrix, with ΔE2000 on the chart) and the light (the chart's white patches "
        "and a calibration sphere), and write them as a JSON profile for "
        "`photofit fit --calib` and `photofit linearize`. Every stage is optional.",
        epilog="example: photofit calibrate --bracket capture.json --tone-curve response "
        "--flat capture_flat.jpg --chart capture.jpg -o camera.json",
    )
    tone = p.add_argument_group("tone curve")
    tone.add_argument(
        "--tone-curve",
        choices=("srgb", "gamma", "linear", "response"),
        help="srgb, gamma (--gamma, or estimated from --bracket), linear, or "
        "response (measured from --bracket); default: response with "
        "--bracket, else srgb for 8-bit frames and linear for 16-bit, float "
        "and RAW ones",
    )
    tone.add_argument("--gamma", type=finite_float, help="a known gamma for --tone-curve gamma")
    tone.add_argument(
        "--bracket",
        nargs="+",
        metavar="FILE",
        help="frames of one scene at increasing exposure times (8-bit), or a "
        "capture's sidecar that lists its bracket",
    )
    tone.add_argument(
        "--exposure-times",
        type=float_list(low=1e-9, high=1e5, longest=64),
        metavar="T,...",
        help="exposure time of each bracket frame, in seconds (default: from "
        "the sidecar or the files' EXIF)",
    )
    tone.add_argument(
        "--response-method",
        choices=("robertson", "debevec"),
        default="robertson",
        help="OpenCV's response calibration (default robertson: on synthetic "
        "brackets it was the more accurate and stable of the two)",
    )
    levels = p.add_argument_group("levels")
    levels.add_argument("--dark", metavar="FILE", help="a frame with no light (black level)")
    levels.add_argument(
        "--black-level",
        type=finite_float,
        metavar="B",
        help="a known black level, fraction of the range",
    )
    levels.add_argument(
        "--saturation-level",
        type=number(0, 1, low_open=True),
        metavar="S",
        help="stored value (fraction of the range) from which pixels count as "
        "clipped (default: from the bracket, else 0.95)",
    )
    frames = p.add_argument_group("flat field, chart and light")
    frames.add_argument("--flat", metavar="FILE", help="a uniformly lit white frame (vignetting)")
    frames.add_argument("--chart", metavar="FILE", help="a frame showing a 24-patch ColorChecker")
    frames.add_argument(
        "--light-sphere",
        metavar="CAPTURE",
        help="a capture (image + sidecar) of a calibration sphere: the light's direction",
    )
    frames.add_argument(
        "--chrome", action="store_true", help="the light sphere is a mirror (default: matte)"
    )
    frames.add_argument(
        "--sphere-albedo",
        type=float_list(longest=3),
        metavar="A[,A,A]",
        help="the matte light sphere's known diffuse albedo (e.g. 0.9 for a "
        "white reference): the light's and the ambient's intensities "
        "from it, exactly (without it: from the chart, ambient counted in)",
    )
    add_output_arguments(p, "PROFILE", "the profile (JSON)", "replace an existing profile")
    p.set_defaults(run=run)

    q = commands.add_parser(
        "linearize",
        help="apply a calibration profile to images or folders of them",
        description="Correct every image with one calibration profile (no re-estimation): "
        "write NAME.exr (linear radiance), NAME_clipped.png (the clipped pixels) and, "
        "for a capture, NAME.json (its sidecar, now saying the image is linear).",
        epilog="example: photofit linearize --calib camera.json shots/ -o linear/",
    )
    q.add_argument("inputs", nargs="+", metavar="IMAGE_OR_FOLDER")
    q.add_argument("--calib", required=True, metavar="PROFILE", help="the calibration profile")
    add_output_arguments(
        q,
        "FOLDER",
        "the folder for the linear images (created if missing; not the inputs' folder)",
        "replace existing files there",
    )
    q.set_defaults(run=run_linearize)


def _summary(profile):
    lines = [
        f"tone curve: {profile.tone['curve']}"
        + (f" (gamma {profile.tone['gamma']:.4f})" if profile.tone["curve"] == "gamma" else "")
        + f", {profile.tone.get('source', 'given')}",
        "black level "
        + ", ".join(f"{b:.4f}" for b in profile.black_level)
        + (
            ""
            if profile.saturation_level is None
            else f"; saturation level {profile.saturation_level:.4f}"
        ),
    ]
    quality = profile.quality
    stability = quality.get("response_stability", {})
    if stability.get("checked") is False:
        lines.append(f"response curve stability: not checked ({stability['reason']})")
    elif stability:
        lines.append(
            "response curve over subsets of the bracket: "
            + ("stable" if stability.get("stable") else "NOT stable")
            + f" (max deviation {stability.get('max_deviation', float('nan')):.4f})"
        )
    if profile.vignetting is not None:
        lines.append(
            f"vignetting: centre {profile.vignetting.centre_px[0]:.1f}, "
            f"{profile.vignetting.centre_px[1]:.1f} px; residual "
            f"{100 * profile.vignetting.residual_rms:.2f}%"
        )
    if "chart_delta_e2000" in quality:
        delta = quality["chart_delta_e2000"]
        lines.append(
            f"colour: ΔE2000 on the chart mean {delta['mean']:.2f}, max {delta['max']:.2f}"
        )
    light = profile.light or {}
    if "direction" in light:
        lines.append("light direction " + ", ".join(f"{v:.4f}" for v in light["direction"]))
    if "intensity" in light:
        lines.append("light intensity " + ", ".join(f"{v:.4f}" for v in light["intensity"]))
    if "ambient" in light:
        lines.append("ambient intensity " + ", ".join(f"{v:.4f}" for v in light["ambient"]))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    # start-up cost: NumPy loads when the command runs, not for --help
    from photofit.calibrate.estimate import make_profile
    from photofit.fit.lights import light_from_sphere
    from photofit.io.files import check_output_path
    from photofit.io.profile import read_bracket, read_frame, write_profile

    if args.gamma is not None and args.tone_curve not in (None, "gamma"):
        raise PhotofitError(f"--gamma: only with --tone-curve gamma (not {args.tone_curve})")
    if args.exposure_times and not args.bracket:
        raise PhotofitError("--exposure-times: needs --bracket")
    if args.chrome and not args.light_sphere:
        raise PhotofitError("--chrome: needs --light-sphere")
    if args.sphere_albedo is not None and not args.light_sphere:
        raise PhotofitError("--sphere-albedo: needs --light-sphere")
    if args.sphere_albedo is not None and len(args.sphere_albedo) not in (1, 3):
        raise PhotofitError("--sphere-albedo: one value or three (R,G,B)")
    inputs: dict[str, object] = {}
    bracket = times = None
    bit_depths = []
    if args.bracket:
        bracket, times, paths = read_bracket(args.bracket, args.exposure_times)
        inputs["bracket"] = [os.path.basename(p) for p in paths]
        inputs["exposure_times"] = times
        bit_depths.append(8)
    frames, labels = {}, {}
    for name, path in (("dark", args.dark), ("flat", args.flat), ("chart", args.chart)):
        if path:
            labels[name] = f"--{name} {path}"
            frames[name], depth = read_frame(path, f"--{name}")
            inputs[name] = os.path.basename(path)
            bit_depths.append(depth)
    if len(set(bit_depths)) > 1:
        raise PhotofitError(
            "calibration frames: of different bit depths "
            f"({', '.join(map(str, sorted(set(bit_depths))))}); use one camera "
            "setting for all"
        )
    bit_depth = bit_depths[0] if bit_depths else 8
    check_output_path(args.output, args.force)  # after the frames are read: their errors first
    tone = args.tone_curve or (
        "gamma"
        if args.gamma is not None
        else "response"
        if bracket
        else "srgb"
        if bit_depth == 8
        else "linear"
    )
    profile = make_profile(
        tone,
        args.gamma,
        bracket,
        times,
        args.response_method,
        dark=frames.get("dark"),
        black_level=args.black_level,
        saturation_level=args.saturation_level,
        flat=frames.get("flat"),
        chart=frames.get("chart"),
        bit_depth=bit_depth,
        inputs=inputs,
        labels=labels,
    )
    if args.light_sphere:
        # start-up cost: the numba kernels load when the command runs, not for --help
        from photofit.geometry import sphere_surface
        from photofit.pipeline.capture import capture_scene

        image, _, _, camera, geometry, image_path, _ = capture_scene(args.light_sphere)
        if geometry["kind"] != "sphere":
            raise PhotofitError(
                f"--light-sphere: {args.light_sphere}: the capture's geometry is "
                f"a {geometry['kind']}, not a sphere"
            )
        surface = sphere_surface(camera, geometry["centre_camera"], geometry["radius"])
        profile = light_from_sphere(
            profile, image, surface, chrome=args.chrome, albedo=args.sphere_albedo
        )
        profile = profile.with_stage(
            inputs=dict(profile.inputs, light_sphere=os.path.basename(image_path))
        )
    write_profile(args.output, profile, args.force)
    print(_summary(profile))
    print(f"wrote {args.output}")
    return 0


def run_linearize(args: argparse.Namespace) -> int:
    # start-up cost: the numba kernels load when the command runs, not for --help
    from photofit.io.profile import linearize_files, read_profile

    profile = read_profile(args.calib)
    interactive = sys.stderr.isatty()

    def progress(done, total):
        if interactive:
            print(
                f"\rlinearized {done}/{total}",
                end="" if done < total else "\n",
                file=sys.stderr,
                flush=True,
            )

    written = linearize_files(profile, args.inputs, args.output, args.force, progress)
    print(f"wrote {len(written)} linear images to {args.output} (profile {args.calib})")
    return 0
