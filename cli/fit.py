"""``photofit fit``: light and material from one capture, written to a JSON result."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from photofit.errors import PhotofitError

from .arguments import (
    add_jobs_argument,
    add_output_arguments,
    intensity_rgb,
    non_negative_rgb,
    number,
)
from .choices import IOR_RANGE, MODELS
from .fit_summary import (  # noqa: F401  # re-exported: the tests import them from here
    CONE_MEANINGFUL_DEG,
    _light_interval,
    _summary,
)
from .startup import collector_paused, numba_without_yaml

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    import argparse


def add_parser(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser(
        "fit",
        help="fit the light and the Lambert/Phong material of a capture",
        description="Fit the light direction and the lecture notes' material (Lambert: kd, ka, "
        "surface colour; Phong: also ks, n, specular colour) to a capture: an image "
        "with its JSON sidecar (camera and geometry). Writes the result with "
        "uncertainties as JSON and prints a summary. Exit status: 0 fitted, 1 the fit "
        "failed on valid input (the reason is printed), 2 bad input.",
        epilog="example: photofit fit samples/glossy-sphere.png -o glossy-fit.json",
    )
    p.add_argument(
        "capture",
        help="the image (with NAME.json beside it) or the sidecar; or a "
        "folder in the DiLiGenT layout, for a joint material fit "
        "over its images with their listed lights",
    )
    p.add_argument(
        "--model",
        choices=MODELS,
        default="auto",
        help="auto (default: the lowest BIC of Lambert, Phong, GGX, Beckmann, glTF and "
        "Oren-Nayar, each fitted where the data can tell it apart), lambert, phong, "
        "blinn (Blinn-Phong), ggx or beckmann (Cook-Torrance with a rough-coated "
        "diffuse, as a plastic), ggx-lambert or beckmann-lambert (with a Lambert "
        "diffuse), gltf (pyrender's metallic-roughness dielectric), oren-nayar "
        "(rough diffuse), or auto-all (all of them)",
    )
    p.add_argument(
        "--tone-curve",
        choices=("auto", "srgb", "gamma", "linear"),
        help="undo this tone curve (default: the sidecar's image.encoding; where "
        "nothing says, auto: a sphere's gamma estimated from its shading, "
        "the rule of photofit lights)",
    )
    p.add_argument(
        "--calib",
        metavar="PROFILE",
        help="correct the image with this calibration profile (photofit calibrate): "
        "tone curve, black level, colour, vignetting, clipped pixels, and the "
        "light's intensity for absolute coefficients",
    )
    p.add_argument("--mask", metavar="FILE", help="only the pixels that are white in this image")
    p.add_argument(
        "--normals",
        metavar="FILE",
        help="fit on this normal map instead of the sidecar's geometry (16-bit PNG or "
        "EXR of (n+1)/2 codes, .npy or .mat, e.g. photofit normals' normal.npy); "
        "the camera is the sidecar's, or orthographic without one; with a "
        "folder, the object's joint material over its images and listed lights",
    )
    p.add_argument(
        "--detect-sphere",
        action="store_true",
        help="no sidecar: find the sphere in the image (orthographic camera assumed; "
        "default tone curve: auto, sRGB where it explains the sphere's shading, "
        "else a gamma estimated from it; EXR is linear)",
    )
    p.add_argument(
        "--light-colour",
        "--light-color",
        type=intensity_rgb,
        metavar="R,G,B",
        help="known light intensity I_i, for absolute kd, ks",
    )
    p.add_argument(
        "--ambient",
        type=non_negative_rgb,
        metavar="R,G,B",
        help="known ambient intensity I_a, for an absolute ka",
    )
    p.add_argument(
        "--ior",
        type=number(*IOR_RANGE),
        metavar="N",
        help="the coating's index of refraction, a given material constant "
        f"({IOR_RANGE[0]:g}..{IOR_RANGE[1]:g}, default 1.49, Mitsuba's plastic; its int_ior): "
        "the dielectric Fresnel and rough-coated diffuse of the ggx and beckmann "
        "families; ks_physical scales as 1/F0 of it. Not fitted: on Mitsuba's rough "
        "plastic the fit's BIC is lowest at the true index, but on a BSDF that is not the "
        "family's (Mitsuba principled; a GGX plastic fitted as beckmann) it is lowest at "
        "the ends of the range, a fitted index absorbing the misfit, so give the "
        "material's (water 1.33, acrylic 1.49, polycarbonate 1.58)",
    )
    p.add_argument(
        "--no-robust", action="store_true", help="plain least squares (no Huber re-weighting)"
    )
    add_output_arguments(
        p,
        "FILE",
        "result file (default: NAME_fit.json in the current folder)",
        "replace an existing result file",
        required=False,
    )
    add_jobs_argument(
        p,
        "a folder: reading its images and the joint fit's loops; an image: its noise "
        "floor's and cluster sums' pieces and its report",
    )
    reporting = p.add_mutually_exclusive_group()
    reporting.add_argument(
        "--report",
        metavar="FILE",
        help="the re-render report, an HTML page (default: named after the "
        "result, beside it: out/a.json gives out/a_report.html, "
        "NAME_fit.json NAME_report.html; see photofit report)",
    )
    reporting.add_argument("--no-report", action="store_true", help="do not write the report")
    p.set_defaults(run=run_with_coating)


def _fit_on_normal_map(args, mask, profile):
    """``fit IMAGE --normals FILE``: the image on a normal map (photofit.geometry_normals)."""
    # start-up cost: the numba kernels load when the command runs, not for --help
    from photofit.camera import OrthographicCamera, camera_from_dict
    from photofit.clip import DEFAULT_CLIP, ClipPolicy
    from photofit.fit import fit
    from photofit.io.capture import find_sidecar, load_sidecar
    from photofit.io.images import read_image
    from photofit.io.normalmap import read_normal_map

    if args.detect_sphere:
        raise PhotofitError("--normals: not with --detect-sphere (the map is the geometry)")
    image, bit_depth = read_image(args.capture)
    sidecar_path = find_sidecar(args.capture)
    sidecar = load_sidecar(sidecar_path) if sidecar_path else {}
    camera = (
        camera_from_dict(sidecar["camera"], where=f"{sidecar_path}: camera")
        if sidecar
        else OrthographicCamera(image.shape[1], image.shape[0], 1.0, 1.0)
    )
    if camera.shape != image.shape[:2]:
        raise PhotofitError(
            f"{args.capture}: image is {image.shape[1]}x{image.shape[0]} but "
            f"{sidecar_path} says camera {camera.width}x{camera.height}"
        )
    normals, inside = read_normal_map(args.normals, shape=image.shape[:2])
    geometry = {"kind": "normals", "normals": normals, "mask": inside}
    options = {"mask": mask, "model": args.model, "robust": not args.no_robust}
    if profile is not None:
        linear, clipped = profile.apply(image, where=args.capture)
        result = fit(
            linear,
            camera,
            geometry,
            light_colour=args.light_colour or profile.light_intensity(),
            ambient_colour=args.ambient or profile.ambient_intensity(),
            clipped=clipped,
            clip=DEFAULT_CLIP.known_mask(),
            **options,
        )
    else:
        curve = (
            args.tone_curve
            or sidecar.get("image", {}).get("encoding")
            or ("srgb" if bit_depth == 8 else "linear")
        )
        result = fit(
            image,
            camera,
            geometry,
            tone_curve="linear" if bit_depth == 32 else curve,
            clip=ClipPolicy.for_bit_depth(bit_depth),
            light_colour=args.light_colour,
            ambient_colour=args.ambient,
            **options,
        )
    result.data["capture"] = {
        "image": os.path.basename(args.capture),
        "sidecar": os.path.basename(sidecar_path) if sidecar_path else None,
        "normals": os.path.basename(args.normals),
    }
    return result, (normals, inside)


def run_with_coating(args: argparse.Namespace) -> int:
    """:func:`run` with the Fresnel lobes at ``--ior`` (every fit and report it makes)."""
    with collector_paused(), numba_without_yaml():  # photofit.fit loads numba (cli.startup)
        # start-up cost: loaded when the command runs
        from photofit.coating import coating
        from photofit.fit.threads import set_fit_threads

    set_fit_threads(args.jobs)  # an image's noise floor and cluster sums (fit.threads)
    try:
        with coating(args.ior, "--ior"):
            return run(args)
    finally:
        set_fit_threads(None)


def run(args: argparse.Namespace) -> int:
    with collector_paused(), numba_without_yaml():  # the imports' objects frozen (cli.startup)
        import numpy as np  # start-up cost: NumPy loads when the command runs, not for --help

        # start-up cost: the numba kernels load when the command runs, not for --help
        from photofit.io.files import display_name, output_transaction, write_json, write_text
        from photofit.pipeline.capture import fit_capture

        if not args.no_report and not os.path.isdir(args.capture):
            # start-up cost: the report's modules (Pillow), only when one is made
            import photofit.report  # noqa: F401

    if not os.path.exists(args.capture):  # before any sidecar or output is looked for
        raise PhotofitError(f"{display_name(args.capture)}: no such image, sidecar or folder")
    stem = os.path.splitext(os.path.basename(os.path.normpath(args.capture)))[0]
    output = args.output or f"{stem}_fit.json"
    report = None
    if not args.no_report and not os.path.isdir(args.capture):
        report = args.report or default_report_path(output)
        if os.path.abspath(report) == os.path.abspath(output):
            raise PhotofitError(f"--report {report}: is the result file too; give another name")
    # where the outputs go is checked now (a folder, a missing or read-only folder); whether
    # they already exist only when the input has been read and fitted: a bad input is
    # reported as such, never hidden behind an existing output
    from photofit.io.files import check_output_path

    for path in [output] + ([report] if report else []):
        check_output_path(path, force=True)
    if os.path.isdir(args.capture):
        # start-up cost: NumPy loads when the command runs, not for --help
        from photofit.pipeline.lightset import fit_light_set

        ignored = [
            flag
            for flag, given in (
                ("--detect-sphere", args.detect_sphere),
                ("--light-colour", args.light_colour),
                ("--ambient", args.ambient),
                ("--report", args.report),
            )
            if given
        ]
        if ignored:
            raise PhotofitError(
                f"{ignored[0]}: not available for a folder (the joint fit uses "
                "the folder's sphere, listed lights and intensities)"
            )
        from tqdm import tqdm  # start-up cost: tqdm loads only with a progress bar

        with tqdm(unit="image", disable=None, leave=False) as bar:

            def progress(done, total):
                bar.total = total
                bar.update(1)

            profile = None
            if args.calib:
                # start-up cost: the numba kernels load when the command runs, not for --help
                from photofit.io.profile import read_profile

                profile = read_profile(args.calib)
            data = fit_light_set(
                args.capture,
                args.tone_curve,
                args.model,
                args.mask,
                jobs=args.jobs,
                progress=progress,
                profile=profile,
                normals=args.normals,
            ).to_dict()  # the photofit.fit JSON, as a single image's
        write_json(output, data, args.force)
        tone = data["tone_curve"]
        print(
            f"tone curve: {tone['curve']}"
            + (f" {tone['gamma']:.3f}" if "gamma" in tone else "")
            + f", {tone['source']}"
        )
        line = (
            f"model {data['model']} (BIC), joint fit over {data['images']} images, "
            f"{data['pixels']:,} pixels each: kd*C_s "
            + ", ".join(f"{v:.4f}" for v in data["diffuse_rgb"]["value"])
        )
        if data["specular_rgb"] is not None:
            line += (
                f"; ks {np.mean(data['specular_rgb']['value']):.4f}; n "
                f"{data['shininess']['value']:.2f} (95%: {data['shininess']['ci95'][0]:.2f}"
                f" to {data['shininess']['ci95'][1]:.2f})"
            )
        print(line)
        print(f"wrote {output}")
        return 0
    mask = None
    if args.mask:
        # start-up cost: the numba kernels load when the command runs, not for --help
        from photofit.io.images import read_mask

        mask = read_mask(args.mask)
    profile = None
    if args.calib:
        # start-up cost: the numba kernels load when the command runs, not for --help
        from photofit.io.profile import read_profile

        profile = read_profile(args.calib)
    normal_map = None
    if args.normals:
        result, normal_map = _fit_on_normal_map(args, mask, profile)
    elif args.detect_sphere:
        # start-up cost: the numba kernels load when the command runs, not for --help
        from photofit.pipeline.capture import fit_detected_sphere

        try:
            result = fit_detected_sphere(
                args.capture,
                args.model,
                args.tone_curve,
                mask,
                args.light_colour,
                args.ambient,
                robust=not args.no_robust,
                profile=profile,
            )
        except PhotofitError as exc:
            if "sphere: not found" not in str(exc):
                raise
            raise PhotofitError(f"{exc} (--mask FILE, or a sidecar NAME.json)") from None
        found = result.data.get("capture", {}).get("detected_sphere_px")
        if found:
            print(
                f"sphere found: centre ({found['u']:.2f}, {found['v']:.2f}) px, radius "
                f"{found['radius']:.2f} px, {found['rim_fraction']:.0%} of the rim used"
            )
    else:
        result = fit_capture(
            args.capture,
            args.model,
            args.tone_curve,
            mask,
            args.light_colour,
            args.ambient,
            robust=not args.no_robust,
            profile=profile,
        )
    page = None
    if result and report:  # built before anything is written: a report error leaves nothing
        # start-up cost: the numba kernels load when the command runs, not for --help
        from photofit.report import build_report

        try:
            extra = {} if normal_map is None else {"normals": normal_map}
            page = build_report(
                args.capture, result, profile=profile, jobs=args.jobs, **extra
            ).html()
        except PhotofitError as exc:
            raise PhotofitError(
                f"{exc} (the report; --no-report writes the fit without it)"
            ) from None
    outputs = [output] + ([report] if page is not None else [])
    with output_transaction(outputs, args.force) as staged:  # both files, or neither
        write_json(staged[output], result.to_dict(), force=True)
        if page is not None:
            write_text(staged[report], page, force=True)  # type: ignore[index]  # page: report set
    if not result:
        print(f"photofit: fit failed: {result.message} (details in {output})")
        return 1
    print(_summary(result))
    print(f"wrote {output}")
    if page is not None:
        print(f"wrote {report}")
    return 0


def default_report_path(output: str) -> str:
    """The report beside the result, named after it: ``out/a.json`` -> ``out/a_report.html``,
    ``NAME_fit.json`` -> ``NAME_report.html``."""
    base = os.path.splitext(os.path.basename(output))[0]
    if base.endswith("_fit"):
        base = base[: -len("_fit")]
    return os.path.join(os.path.dirname(output), f"{base}_report.html")
