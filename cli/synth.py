"""``photofit synth``: synthetic real-style captures with known truth."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

from photofit.errors import PhotofitError

from .arguments import LARGEST, float_list, number, positive_rgb, whole_number
from .choices import RENDERERS, SENSOR_TONE_CURVES, SHADING_MODES
from .scene_args import add_scene_arguments, scene_from_args
from .synth_mitsuba import (
    add_mitsuba_arguments,
    check_renderer_flags,
    mitsuba_capture_from_args,
    mitsuba_light_set_options,
)

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    import argparse

    from photofit.synth.sensor import Sensor

#: Sensor presets; explicit sensor flags override them.
PRESETS = {
    "ideal": {},
    "real-style": {
        "exposure": 0.9,
        "gains": (1.12, 1.0, 0.88),
        "vignetting": 0.3,
        "full_well": 4000.0,
        "read_noise": 4.0,
        "black_level": 0.02,
        "tone_curve": "srgb",
        "bit_depth": 8,
        "jpeg_quality": 92,
    },
}
SENSOR_FLAGS = (
    "exposure",
    "gains",
    "colour_matrix",
    "vignetting",
    "full_well",
    "read_noise",
    "black_level",
    "tone_curve",
    "gamma",
    "bit_depth",
    "jpeg_quality",
)


def add_parser(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser(
        "synth",
        help="make a synthetic capture (image + JSON sidecar with the truth)",
        description="Render a sphere or a mesh with a renderer of your choice, pass it through a "
        "simulated camera, and write the image with a JSON sidecar (camera, "
        "geometry, and a separate truth block). The output's suffix picks the file "
        "type: .png (8 or 16 bit), .jpg (8 bit), .exr (linear float) or .dng (camera "
        "RAW: the linear sensor values as an RGGB mosaic). With "
        "--lights N the output is a folder in the DiLiGenT layout.",
        epilog="example: photofit synth --ks 0.4 --shininess 40 --preset real-style --chart "
        "--margin 1.8 -o capture.jpg",
    )
    add_scene_arguments(p, default_subdivisions=6)
    render = p.add_argument_group("renderer")
    render.add_argument(
        "--renderer",
        choices=RENDERERS + ("mitsuba",),
        default="pyrender-phong",
        help="pyrender-phong: pyrender with GLSL shaders of the notes' model "
        "(default; a registry lobe the GLSL lacks, such as ggx, is drawn "
        "by the scanline shader, and the sidecar's truth.shader says so); "
        "pyrender-pbr: pyrender's own metallic-roughness "
        "shading (model mismatch); scanline: photofit's own shader; "
        "mitsuba: Mitsuba 3's physically based BSDFs (--bsdf)",
    )
    render.add_argument(
        "--shading",
        choices=list(SHADING_MODES),
        default="phong",
        help="shading mode for pyrender-phong and scanline (default phong)",
    )

    add_mitsuba_arguments(p)
    sensor = p.add_argument_group("camera sensor (flags override --preset)")
    sensor.add_argument(
        "--preset",
        choices=list(PRESETS),
        default="ideal",
        help="ideal: linear float, no noise (default); real-style: 8-bit sRGB "
        "JPEG with noise, vignetting, black level and a white-balance error",
    )
    sensor.add_argument(
        "--exposure", type=number(0, LARGEST, low_open=True), help="radiance scale (default 1)"
    )
    sensor.add_argument(
        "--gains",
        type=positive_rgb,
        metavar="R,G,B",
        help="per-channel gains, a white-balance error (default 1,1,1)",
    )
    sensor.add_argument(
        "--colour-matrix",
        type=float_list(9),
        metavar="M11,...,M33",
        help="3x3 colour mixing, row by row (default identity)",
    )
    sensor.add_argument(
        "--vignetting", type=number(0, 0.5), help="fall-off at the corners, 0..0.5 (default 0)"
    )
    sensor.add_argument(
        "--full-well",
        type=number(1, LARGEST),
        metavar="ELECTRONS",
        help="electrons at saturation; sets Poisson noise (default: no noise)",
    )
    sensor.add_argument(
        "--read-noise",
        type=number(0, LARGEST),
        metavar="ELECTRONS",
        help="Gaussian read noise, standard deviation in electrons",
    )
    sensor.add_argument(
        "--black-level",
        type=number(0, 0.5),
        help="offset before clipping, fraction of the range (default 0)",
    )
    sensor.add_argument(
        "--tone-curve",
        choices=SENSOR_TONE_CURVES,
        help="srgb, gamma, response (camera-like) or linear",
    )
    sensor.add_argument(
        "--gamma", type=number(0, 10, low_open=True), help="for --tone-curve gamma (2.2)"
    )
    sensor.add_argument(
        "--bit-depth",
        type=int,
        choices=(8, 16),
        help="PNG bit depth (default: 8 for JPEG, 16 for PNG)",
    )
    sensor.add_argument(
        "--jpeg-quality", type=whole_number(1, 100), metavar="Q", help="1..100 (default 92)"
    )

    extra = p.add_argument_group("extras")
    extra.add_argument(
        "--chart",
        action="store_true",
        help="put a ColorChecker (colour-science reflectances) in a free corner",
    )
    extra.add_argument(
        "--bracket",
        type=float_list(),
        metavar="STOPS,...",
        help="also capture these exposures, in stops (e.g. --bracket=-2,-1,1,2)",
    )
    extra.add_argument(
        "--flat-field",
        action="store_true",
        help="also capture a uniformly lit white frame (vignetting)",
    )
    extra.add_argument(
        "--dark-frame", action="store_true", help="also capture a frame with no light (black level)"
    )
    extra.add_argument(
        "--normals", action="store_true", help="also write the exact camera-space normal map (EXR)"
    )
    extra.add_argument(
        "--lights",
        type=whole_number(1, 10**6),
        metavar="N",
        help="write an N-light set in the DiLiGenT layout into the output folder",
    )
    extra.add_argument(
        "--shadows",
        action="store_true",
        help="with --lights and --renderer scanline: cast shadows by shadow "
        "mapping (shadowed pixels get only the ambient term)",
    )

    out = p.add_argument_group("output")
    out.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="PATH",
        help="image file (.png, .jpg, .exr), or a folder with --lights",
    )
    out.add_argument(
        "--seed", type=whole_number(0, 2**63 - 1), default=0, help="noise seed (default 0)"
    )
    out.add_argument("--force", action="store_true", help="replace existing output files")
    p.set_defaults(run=run)


def sensor_from_args(args: argparse.Namespace) -> Sensor:
    # start-up cost: NumPy loads when the command runs, not for --help
    from photofit.synth.sensor import Sensor

    settings = dict(PRESETS[args.preset])
    for name in SENSOR_FLAGS:
        value = getattr(args, name)
        if value is not None:
            settings[name] = value
    if args.lights is not None:
        settings.setdefault("bit_depth", 16)
        settings["jpeg_quality"] = None
        return Sensor(**_tuples(settings)).validate()
    suffix = os.path.splitext(args.output)[1].lower()
    if suffix in (".exr", ".dng"):
        if settings.get("tone_curve", "linear") != "linear":
            raise PhotofitError(
                f"{args.output}: {suffix[1:].upper()} captures are linear (no --tone-curve)"
            )
        settings["bit_depth"] = 32
        settings["jpeg_quality"] = None
    elif suffix in (".jpg", ".jpeg"):
        if settings.get("bit_depth", 8) != 8:
            raise PhotofitError(f"{args.output}: JPEG files are 8-bit")
        settings["bit_depth"] = 8
        settings.setdefault("jpeg_quality", 92)
        settings.setdefault("tone_curve", "srgb")
    elif suffix == ".png":
        settings.setdefault("bit_depth", 16)
        settings["jpeg_quality"] = None
        if settings["bit_depth"] == 8:
            settings.setdefault("tone_curve", "srgb")
    else:
        raise PhotofitError(f"{args.output}: the capture must be .png, .jpg, .exr or .dng")
    return Sensor(**_tuples(settings)).validate()


def _tuples(settings):
    if "gains" in settings:
        settings["gains"] = tuple(settings["gains"])
    if "colour_matrix" in settings:
        m = settings["colour_matrix"]
        settings["colour_matrix"] = tuple(tuple(m[3 * r : 3 * r + 3]) for r in range(3))
    return settings


def run(args: argparse.Namespace) -> int:
    # start-up cost: the numba kernels load when the command runs, not for --help
    from photofit.io import check_output_path
    from photofit.synth.capture import capture_paths, synthesize, write_capture
    from photofit.synth.lightset import spread_lights, write_light_set

    if args.seed < 0:
        raise PhotofitError(f"--seed: must be >= 0, got {args.seed}")
    if args.bracket and max(abs(stops) for stops in args.bracket) > 16:
        raise PhotofitError("--bracket: stops must be within -16..16")

    check_renderer_flags(args)
    sensor = sensor_from_args(args)
    if args.lights is not None:
        if args.lights < 1:
            raise PhotofitError(f"--lights: must be at least 1, got {args.lights}")
        scene = scene_from_args(args)
        directions, intensities = spread_lights(args.lights, args.seed)
        mitsuba: dict[str, Any] = {}  # write_light_set's render and truth
        if args.shadows:  # the scanline shader with shadow mapping
            if args.renderer != "scanline":
                raise PhotofitError(f"--shadows: needs --renderer scanline, not {args.renderer}")
            # start-up cost: the numba kernels load when the command runs, not for --help
            from photofit.raster.shadows import render_with_shadows

            def shadowed(lit):
                frame = render_with_shadows(
                    lit.mesh, lit.camera, lit.material, lit.light, args.shading
                )[0]
                return frame.image, frame.mask.astype("float32")

            mitsuba = {
                "render": shadowed,
                "truth": {
                    "renderer": "scanline",
                    "shading": args.shading,
                    "shadows": "shadow mapping",
                    "material": scene.material.to_dict(),
                    "ambient": [float(a) for a in scene.light.ambient],
                },
            }
        if args.renderer == "mitsuba":
            mitsuba = mitsuba_light_set_options(args, scene)
        write_light_set(
            args.output,
            scene,
            sensor,
            directions,
            intensities,
            args.renderer,
            args.shading,
            args.seed,
            args.force,
            **mitsuba,
        )
        print(
            f"wrote {args.output}/: {args.lights} lights in the DiLiGenT layout "
            f"({args.renderer}, {args.size[0]}x{args.size[1]})"
        )
        return 0
    if args.shadows:
        raise PhotofitError("--shadows: only for a light set (--lights N)")
    stem = os.path.splitext(args.output)[0]
    check_output_path(args.output, args.force)
    check_output_path(stem + ".json", args.force)
    if args.renderer == "mitsuba":
        capture = mitsuba_capture_from_args(args, sensor)
    else:
        capture = synthesize(
            scene_from_args(args),
            sensor,
            args.renderer,
            args.shading,
            args.seed,
            args.chart,
            tuple(args.bracket or ()),
            args.flat_field,
            args.normals,
            args.dark_frame,
        )
    raw = args.output.lower().endswith(".dng")
    sidecar = write_capture(capture, stem, args.force, raw=raw)
    written = list(capture_paths(stem, capture, raw).values())
    shader = capture.sidecar["truth"].get("shader")
    by = f", {shader} shader" if shader not in (None, args.renderer) else ""
    print(
        f"wrote {len(written)} files: {', '.join(os.path.basename(p) for p in written)} "
        f"({args.renderer}{by}, sensor {args.preset}); truth in {os.path.basename(sidecar)}"
    )
    return 0
