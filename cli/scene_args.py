"""Scene arguments shared by ``photofit render`` and ``photofit synth``: geometry, material,
light and camera, and the library objects they describe."""

from __future__ import annotations

from typing import TYPE_CHECKING

from photofit.errors import PhotofitError

from .arguments import (
    direction,
    image_size,
    intensity_rgb,
    non_negative_rgb,
    number,
    vector3,
    whole_number,
)
from .choices import (
    IOR_RANGE,
    LOBE_PARAMETERS,
    MESH_SUFFIXES,
    PROJECTIONS,
    SHININESS_RANGE,
    SPECULAR_TINTS,
)

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    import argparse

    from photofit.model import Light, Material
    from photofit.synth.scene import Scene


def add_scene_arguments(parser: argparse.ArgumentParser, default_subdivisions: int) -> None:
    """Add the geometry, material, light and camera groups to ``parser``."""
    geometry = parser.add_argument_group("geometry")
    which = geometry.add_mutually_exclusive_group()
    which.add_argument(
        "--sphere",
        action="store_true",
        help="a unit sphere (an icosphere; the default when --mesh is not given)",
    )
    which.add_argument(
        "--mesh",
        metavar="FILE",
        help=f"a mesh file ({', '.join(MESH_SUFFIXES)}), loaded with trimesh",
    )
    geometry.add_argument(
        "--subdivisions",
        type=whole_number(0, 8),
        default=default_subdivisions,
        metavar="N",
        help=f"icosphere tessellation: 20*4^N faces (default: {default_subdivisions})",
    )
    geometry.add_argument(
        "--rotate",
        type=vector3,
        default=[0.0, 0.0, 0.0],
        metavar="RX,RY,RZ",
        help="turn the object about the x, then y, then z axis, in degrees",
    )

    material = parser.add_argument_group("material (flags override --material)")
    material.add_argument(
        "--material",
        metavar="FILE",
        help="material file: JSON with kd, ka, ks, shininess, surface_colour, "
        "specular_tint (version 1), or the lobes by name with their "
        "parameters (version 2)",
    )
    material.add_argument("--kd", type=number(0, 100), help="diffuse coefficient (default 0.8)")
    material.add_argument("--ka", type=number(0, 100), help="ambient coefficient (default 0.1)")
    material.add_argument(
        "--ks", type=number(0, 100), help="specular coefficient (default 0: Lambert)"
    )
    material.add_argument(
        "--shininess",
        "-n",
        type=number(*SHININESS_RANGE),
        help=f"Phong exponent n, {SHININESS_RANGE[0]:g}..{SHININESS_RANGE[1]:g} (default 20)",
    )
    material.add_argument(
        "--colour",
        "--color",
        type=non_negative_rgb,
        dest="surface_colour",
        metavar="R,G,B",
        help="linear surface colour (default 1,1,1)",
    )
    material.add_argument(
        "--specular-tint",
        choices=SPECULAR_TINTS,
        help="highlight colour: white (notes' Phong formula, default) or "
        "surface (notes' Gouraud formula)",
    )
    material.add_argument(
        "--diffuse-lobe",
        metavar="LOBE",
        help="diffuse lobe of the registry: lambert (the notes', default), "
        "coated, rough-coated, oren-nayar, ...",
    )
    material.add_argument(
        "--specular-lobe",
        metavar="LOBE",
        help="specular lobe of the registry: phong (the notes', default), "
        "blinn, ggx, beckmann, ... (ks is the highlight's height)",
    )
    for name, low, high in LOBE_PARAMETERS:
        if f"--{name}" not in parser._option_string_actions:  # synth's --alpha is shared
            material.add_argument(
                f"--{name}",
                type=number(),  # the range: Material's check
                help=f"the lobes' parameter {name}, {low:g}..{high:g} (for the lobes that have it)",
            )
    material.add_argument(
        "--ior",
        type=number(*IOR_RANGE),
        metavar="N",
        help="the coating's index of refraction (Mitsuba's int_ior) of the ggx and beckmann "
        "lobes' dielectric Fresnel and the coated and rough-coated diffuse, "
        f"{IOR_RANGE[0]:g}..{IOR_RANGE[1]:g} (default 1.49)",
    )

    light = parser.add_argument_group(
        "light (camera space; write negative values as --light-dir=-0.4,0.6,0.7)"
    )
    light.add_argument(
        "--light-dir",
        type=direction,
        default=[0.3, 0.5, 0.8],
        metavar="X,Y,Z",
        help="direction from the surface toward the light (default 0.3,0.5,0.8)",
    )
    light.add_argument(
        "--light-colour",
        "--light-color",
        type=intensity_rgb,
        default=[1.0, 1.0, 1.0],
        metavar="R,G,B",
        help="directional light intensity (default 1,1,1)",
    )
    light.add_argument(
        "--ambient",
        type=non_negative_rgb,
        default=[1.0, 1.0, 1.0],
        metavar="R,G,B",
        help="ambient light intensity I_a (default 1,1,1)",
    )

    view = parser.add_argument_group("camera")
    view.add_argument(
        "--size",
        type=image_size,
        default=(512, 512),
        metavar="W[xH]",
        help="image size in pixels (default 512)",
    )
    view.add_argument(
        "--projection",
        choices=PROJECTIONS,
        default="orthographic",
        help="camera model (default orthographic)",
    )
    view.add_argument(
        "--fov",
        type=number(0, 179, low_open=True),
        default=30.0,
        metavar="DEG",
        help="vertical field of view of the perspective camera (default 30)",
    )
    view.add_argument(
        "--margin",
        type=number(1, 100),
        default=1.1,
        help="the object fills 1/MARGIN of the shorter image side (default 1.1)",
    )


def material_from_args(args: argparse.Namespace) -> Material:
    # start-up cost: the numba kernels load when the command runs, not for --help
    from photofit.errors import check_choice
    from photofit.io import load_material
    from photofit.material import lobe_names
    from photofit.model import Material

    overrides = {
        k: getattr(args, k)
        for k in ("kd", "ka", "ks", "shininess", "surface_colour", "specular_tint", "ior")
        if getattr(args, k, None) is not None
    }
    for kind in ("diffuse", "specular"):
        name = getattr(args, f"{kind}_lobe")
        if name is not None:
            overrides[f"{kind}_lobe"] = check_choice(f"--{kind}-lobe", name, lobe_names(kind))
    if getattr(args, "renderer", None) != "mitsuba":  # Mitsuba reads --alpha into its BSDF
        parameters = {
            name: getattr(args, name)
            for name, _, _ in LOBE_PARAMETERS
            if getattr(args, name, None) is not None
        }
        if parameters:
            overrides["lobe_parameters"] = parameters
    if args.material:
        return load_material(args.material, overrides)
    return Material(**overrides).validate()


def light_from_args(args: argparse.Namespace) -> Light:
    # start-up cost: the numba kernels load when the command runs, not for --help
    from photofit.model import Light

    return Light(
        direction=args.light_dir, colour=args.light_colour, ambient=args.ambient
    ).validate()


def scene_from_args(args: argparse.Namespace) -> Scene:
    """The :class:`photofit.synth.scene.Scene` the arguments describe."""
    # start-up cost: the numba kernels load when the command runs, not for --help
    from photofit.synth.scene import mesh_scene, pose_matrix, sphere_scene

    material = material_from_args(args)
    light = light_from_args(args)
    # start-up cost: the numba kernels load when the command runs, not for --help
    from photofit.io.images import _limits

    width, height = args.size
    if width * height > _limits["max_pixels"]:
        raise PhotofitError(
            f"--size: {width}x{height} is more than the limit of "
            f"{_limits['max_pixels']:,} pixels (photofit --max-pixels N)"
        )
    if not args.margin >= 1.0:
        raise PhotofitError(f"--margin: must be at least 1, got {args.margin}")
    if args.mesh:
        return mesh_scene(
            args.mesh,
            material,
            light,
            width,
            height,
            pose_matrix(args.rotate),
            args.projection,
            args.fov,
            args.margin,
        )
    if not 0 <= args.subdivisions <= 8:
        raise PhotofitError(f"--subdivisions: must be in 0..8, got {args.subdivisions}")
    return sphere_scene(
        material,
        light,
        width,
        height,
        projection=args.projection,
        fov_y_deg=args.fov,
        margin=args.margin,
        subdivisions=args.subdivisions,
    )
