"""``photofit synth --renderer mitsuba``: the Mitsuba flags and the capture they describe."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from photofit.errors import PhotofitError

from .arguments import finite_float, vector3, whole_number
from .choices import BSDF_TYPES, DISTRIBUTIONS
from .scene_args import scene_from_args

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    import argparse
    from typing import Any

    from photofit.synth.capture import Capture
    from photofit.synth.scene import Scene
    from photofit.synth.sensor import Sensor

#: Where each material flag goes in each Mitsuba BSDF (Mitsuba's parameter names).
FLAG_PARAMETERS = {
    "reflectance": {
        "diffuse": "reflectance",
        "plastic": "diffuse_reflectance",
        "roughplastic": "diffuse_reflectance",
        "principled": "base_color",
        "roughconductor": "specular_reflectance",
    },
    "alpha": {"roughplastic": "alpha", "roughconductor": "alpha"},
    "distribution": {"roughplastic": "distribution", "roughconductor": "distribution"},
    "int_ior": {"plastic": "int_ior", "roughplastic": "int_ior", "principled": "eta"},
    "conductor": {"roughconductor": "material"},
    "roughness": {"principled": "roughness"},
    "metallic": {"principled": "metallic"},
    "specular": {"principled": "specular"},
}
#: Notes-model flags that the Mitsuba renderer does not read.
NOTES_FLAGS = (
    "material",
    "kd",
    "ka",
    "ks",
    "shininess",
    "surface_colour",
    "specular_tint",
    "diffuse_lobe",
    "specular_lobe",
    "sigma",
    "ior",
)
#: Flags the notes' material shares (a microfacet lobe's alpha): scene_args defines them.
SHARED_FLAGS = ("alpha",)


def add_mitsuba_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``mitsuba renderer`` group of ``photofit synth``."""
    group = parser.add_argument_group(
        "mitsuba renderer (--renderer mitsuba: Mitsuba 3's own BSDFs instead of the notes' "
        "material flags)"
    )
    group.add_argument("--bsdf", choices=BSDF_TYPES, help="Mitsuba BSDF (default diffuse)")
    group.add_argument(
        "--reflectance",
        type=vector3,
        metavar="R,G,B",
        help="diffuse reflectance (plastic substrate, principled base_color, "
        "conductor specular_reflectance); default 0.5",
    )
    if "--alpha" not in parser._option_string_actions:  # scene_args' (a microfacet lobe's)
        group.add_argument(
            "--alpha",
            type=finite_float,
            help="microfacet roughness alpha of roughplastic / roughconductor (default 0.1)",
        )
    group.add_argument(
        "--distribution", choices=DISTRIBUTIONS, help="microfacet distribution (default ggx)"
    )
    group.add_argument(
        "--int-ior",
        type=finite_float,
        metavar="IOR",
        help="interior index of refraction of the plastics (1.49) or principled",
    )
    group.add_argument(
        "--conductor",
        metavar="NAME",
        help="roughconductor material from Mitsuba's table (default Al)",
    )
    group.add_argument("--roughness", type=finite_float, help="principled roughness (0.5)")
    group.add_argument("--metallic", type=finite_float, help="principled metallic (0)")
    group.add_argument("--specular", type=finite_float, help="principled specular (0.5)")
    group.add_argument(
        "--irradiance",
        type=vector3,
        metavar="R,G,B",
        help="directional irradiance E (default pi x --light-colour, so a "
        "Lambert fit's kd*C_s is the reflectance)",
    )
    group.add_argument(
        "--env-radiance",
        type=vector3,
        metavar="R,G,B",
        help="ambient light: a constant environment of this radiance, "
        "rendered by sampling the BSDF (exact for diffuse); default none",
    )
    group.add_argument(
        "--spp",
        type=whole_number(1, 4096),
        default=1,
        metavar="N",
        help="samples per pixel of the directional light: 1 samples each "
        "pixel centre once, exact and noise-free (default); more average "
        "over each pixel (anti-aliased)",
    )


def bsdf_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """The BSDF description the flags give (``check_bsdf`` validates it)."""
    # optional dependency: Mitsuba loads only when it renders, not for --help
    from photofit.synth.mitsuba_render import check_bsdf

    for name in NOTES_FLAGS:
        if getattr(args, name, None) is not None:
            flag = "--colour" if name == "surface_colour" else "--" + name.replace("_", "-")
            raise PhotofitError(
                f"{flag}: not used by --renderer mitsuba (its material is "
                "--bsdf with --reflectance, --alpha, "
                + ("--int-ior" if name == "ior" else "...")
                + ")"
            )
    kind = args.bsdf or "diffuse"
    bsdf = {"type": kind}
    for flag, where in FLAG_PARAMETERS.items():
        value = getattr(args, flag)
        if value is None:
            continue
        if kind not in where:
            raise PhotofitError(
                f"--{flag.replace('_', '-')}: the {kind} BSDF has no such parameter"
            )
        bsdf[where[kind]] = value
    return check_bsdf(bsdf)


def check_renderer_flags(args: argparse.Namespace) -> None:
    """The Mitsuba flags are read only by ``--renderer mitsuba``: elsewhere they are an error."""
    if args.renderer == "mitsuba":
        return
    for name in ("bsdf", *FLAG_PARAMETERS, "irradiance", "env_radiance"):
        if getattr(args, name, None) is not None and name not in SHARED_FLAGS:
            raise PhotofitError(
                f"--{name.replace('_', '-')}: only with --renderer mitsuba (not {args.renderer})"
            )
    if args.spp != 1:
        raise PhotofitError(f"--spp: only with --renderer mitsuba (not {args.renderer})")


def _check(args):
    if list(args.ambient) != [1.0, 1.0, 1.0]:
        raise PhotofitError("--ambient: not used by --renderer mitsuba (use --env-radiance)")
    if not 1 <= args.spp <= 4096:
        raise PhotofitError(f"--spp: must be in 1..4096, got {args.spp}")
    return bsdf_from_args(args)


def mitsuba_light_set_options(args: argparse.Namespace, scene: Scene) -> dict[str, Any]:
    """``render`` and ``truth`` for :func:`photofit.synth.lightset.write_light_set`: each light
    is Mitsuba's directional emitter of irradiance pi x its intensity."""
    # optional dependency: Mitsuba loads only when it renders, not for --help
    from photofit.synth.mitsuba_render import mitsuba_truth, render_mitsuba

    bsdf = _check(args)
    for flag in ("irradiance", "chart"):
        if getattr(args, flag):
            raise PhotofitError(
                f"--{flag}: not used with --lights (each light's irradiance is "
                "pi x its intensity in light_intensities.txt)"
            )
    truth = mitsuba_truth(scene, bsdf, math.pi, args.env_radiance, args.spp)
    truth.pop("notes_model_equivalent")
    truth["light"] = {
        "emitter": "directional",
        "irradiance": "pi x each light's intensity (light_intensities.txt)",
    }

    def render(lit):
        return render_mitsuba(
            lit,
            bsdf,
            [math.pi * c for c in lit.light.colour],
            args.env_radiance,
            args.spp,
            args.seed,
        )

    return {"render": render, "truth": truth}


def mitsuba_capture_from_args(args: argparse.Namespace, sensor: Sensor) -> Capture:
    """The capture ``photofit synth --renderer mitsuba`` writes."""
    # optional dependency: Mitsuba loads only when it renders, not for --help
    from photofit.synth.mitsuba_capture import synthesize_mitsuba

    bsdf = _check(args)
    irradiance = args.irradiance or [math.pi * c for c in args.light_colour]
    return synthesize_mitsuba(
        scene_from_args(args),
        bsdf,
        sensor,
        irradiance,
        args.env_radiance,
        args.spp,
        args.seed,
        tuple(args.bracket or ()),
        args.flat_field,
        args.normals,
        args.dark_frame,
        chart=args.chart,
    )
