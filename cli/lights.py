"""``photofit lights``: the light of every image of a photo set, from a sphere in it."""

from __future__ import annotations

import os
import sys


def add_parser(commands):
    p = commands.add_parser(
        "lights", help="calibrate the lights of a DiLiGenT-layout photo set from its sphere",
        description="Estimate the light direction and relative intensity of every image in a "
                    "folder in the DiLiGenT layout (filenames.txt, mask.png, images), from the "
                    "matte or chrome sphere it shows, and write light_directions.txt and "
                    "light_intensities.txt in the same layout. When the folder has its own "
                    "light_directions.txt, print the angle error of each image.")
    p.add_argument("folder", help="the photo set")
    p.add_argument("--chrome", action="store_true",
                   help="the sphere is a mirror: use its highlight (default: a matte sphere)")
    p.add_argument("--tone-curve", choices=("srgb", "gamma", "linear"), default="linear",
                   help="undo this tone curve (default linear, as DiLiGenT's 16-bit PNGs)")
    p.add_argument("-o", "--output", required=True, metavar="FOLDER",
                   help="where to write filenames.txt, light_directions.txt, "
                        "light_intensities.txt")
    p.add_argument("--force", action="store_true", help="replace existing files there")
    p.set_defaults(run=run)


def run(args):
    import numpy as np

    from photofit.errors import PhotofitError
    from photofit.fit.lights import calibrate_light_set
    from photofit.io.diligent import format_light_list
    from photofit.io.files import check_output_path, write_text

    if os.path.exists(args.output) and not os.path.isdir(args.output):
        raise PhotofitError(f"{args.output}: exists and is not a folder")
    names = ("filenames.txt", "light_directions.txt", "light_intensities.txt")
    if os.path.isdir(args.output):
        for name in names:
            check_output_path(os.path.join(args.output, name), args.force)
    else:
        check_output_path(args.output, args.force)  # its parent must exist and be writable

    def progress(done, total):
        bar = "#" * (30 * done // total)
        print(f"\r[{bar:<30}] {done}/{total} images", end="", file=sys.stderr, flush=True)

    result = calibrate_light_set(args.folder, args.chrome, args.tone_curve, progress=progress)
    print(file=sys.stderr)
    os.makedirs(args.output, exist_ok=True)  # only now that there is something to write
    texts = {"filenames.txt": "".join(f + "\n" for f in result["filenames"]),
             "light_directions.txt": format_light_list(result["directions"]),
             "light_intensities.txt": format_light_list(result["intensities"])}
    for name in names:
        write_text(os.path.join(args.output, name), texts[name], args.force)
    print(f"wrote {len(result['filenames'])} lights to {args.output}/")
    errors = result.get("angle_errors_deg")
    if errors is not None:
        for name, error in zip(result["filenames"], errors, strict=True):
            print(f"  {name}: {error:.3f}°")
        print(f"angle error against the folder's own light_directions.txt: mean "
              f"{np.mean(errors):.3f}°, median {np.median(errors):.3f}°, max "
              f"{np.max(errors):.3f}°")
    return 0
