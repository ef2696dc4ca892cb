"""``photofit render``: draw a mesh or a sphere with the notes' model to an image file."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from .choices import CULL_MODES, IMAGE_WRITE_SUFFIXES, SHADING_MODES, TONE_CURVES
from .scene_args import add_scene_arguments, scene_from_args
from .startup import collector_paused, numba_without_yaml

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    import argparse


def add_parser(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser(
        "render",
        help="render a mesh or sphere with a material and a light",
        description="Render a mesh or a sphere with the lecture notes' Lambert/Phong model (or "
        "any lobe of the registry: --diffuse-lobe, --specular-lobe, --alpha, or a "
        "version-2 --material file) using photofit's scanline shader. The camera "
        "looks at the object along -z and frames it; the light direction is given "
        "in camera space (x right, y up, z toward the viewer).",
        epilog="example: photofit render --sphere --subdivisions 5 --ks 0.4 --shininess 40 "
        "--light-dir 0.3,0.5,0.8 --shading phong -o sphere.png",
    )
    add_scene_arguments(p, default_subdivisions=5)
    shading = p.add_argument_group("shading")
    shading.add_argument(
        "--shading",
        choices=list(SHADING_MODES),
        default="phong",
        help="flat (per face), gouraud (per vertex) or phong (per pixel, default)",
    )
    shading.add_argument(
        "--cull", choices=list(CULL_MODES), default="back", help="faces to skip (default back)"
    )
    shading.add_argument(
        "--shadows",
        action="store_true",
        help="cast shadows by shadow mapping: pixels that something nearer the "
        "light covers get only the ambient term",
    )
    out = p.add_argument_group("output")
    out.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="FILE",
        help=f"image file ({', '.join(IMAGE_WRITE_SUFFIXES)})",
    )
    out.add_argument("--bit-depth", type=int, choices=(8, 16), help="PNG bit depth (default 8)")
    out.add_argument(
        "--encoding",
        choices=TONE_CURVES,
        help="tone curve of the file (default: srgb for 8-bit, linear for 16-bit and EXR)",
    )
    out.add_argument("--force", action="store_true", help="replace an existing output file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> None:
    with collector_paused("photofit.raster"), numba_without_yaml():  # cli.startup
        # start-up cost: the numba kernels load when the command runs, not for --help
        from photofit.io import check_output_path, write_image
        from photofit.raster import render

    scene = scene_from_args(args)  # the input's errors first, then the output's
    check_output_path(args.output, args.force)  # before the render
    start = time.perf_counter()
    shadowed = ""
    if args.shadows:
        # start-up cost: the numba kernels load when the command runs, not for --help
        from photofit.raster.shadows import render_with_shadows

        rendering, shadow = render_with_shadows(
            scene.mesh, scene.camera, scene.material, scene.light, args.shading, cull=args.cull
        )
        shadowed = f" ({int(shadow.sum()):,} in cast shadow)"
    else:
        rendering = render(
            scene.mesh, scene.camera, scene.material, scene.light, args.shading, args.cull
        )
    seconds = time.perf_counter() - start
    write_image(
        args.output,
        rendering.image,
        bit_depth=args.bit_depth,
        encoding=args.encoding,
        force=args.force,
    )
    width, height = args.size
    lobes = (
        ""
        if scene.material.lobes == ("lambert", "phong")
        else (f", {' + '.join(scene.material.lobes)} lobes")
    )
    print(
        f"wrote {args.output}: {width}x{height}, {args.shading} shading{lobes}, "
        f"{len(scene.mesh.faces):,} faces, {int(rendering.mask.sum()):,} object pixels"
        f"{shadowed}, rendered in {seconds * 1e3:.0f} ms"
    )
