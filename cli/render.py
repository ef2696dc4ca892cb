"""``photofit render``: draw a mesh or a sphere with the notes' model to an image file."""

from __future__ import annotations

import time

from .arguments import finite_float, image_size, vector3


def add_parser(commands):
    from photofit.calibrate.tone import TONE_CURVES
    from photofit.camera import PROJECTIONS
    from photofit.io.images import IMAGE_WRITE_SUFFIXES
    from photofit.mesh import MESH_SUFFIXES
    from photofit.model import SHININESS_RANGE, SPECULAR_TINTS
    from photofit.raster import CULL_MODES, SHADING_MODES

    p = commands.add_parser(
        "render", help="render a mesh or sphere with a material and a light",
        description="Render a mesh or a sphere with the lecture notes' Lambert/Phong model using "
                    "photofit's scanline shader. The camera looks at the object along -z and "
                    "frames it; the light direction is given in camera space (x right, y up, "
                    "z toward the viewer).",
        epilog="example: photofit render --sphere --subdivisions 5 --ks 0.4 --shininess 40 "
               "--light-dir 0.3,0.5,0.8 --shading phong -o sphere.png")
    geometry = p.add_argument_group("geometry")
    which = geometry.add_mutually_exclusive_group()
    which.add_argument("--sphere", action="store_true",
                       help="a unit icosphere (the default when --mesh is not given)")
    which.add_argument("--mesh", metavar="FILE",
                       help=f"a mesh file ({', '.join(MESH_SUFFIXES)}), loaded with trimesh")
    geometry.add_argument("--subdivisions", type=int, default=5, metavar="N",
                          help="icosphere tessellation: 20*4^N faces (default: 5, 20,480 faces)")
    geometry.add_argument("--rotate", type=vector3, default=[0.0, 0.0, 0.0], metavar="RX,RY,RZ",
                          help="turn the object about the x, then y, then z axis, in degrees")

    material = p.add_argument_group("material (flags override --material)")
    material.add_argument("--material", metavar="FILE",
                          help="JSON file with kd, ka, ks, shininess, surface_colour, "
                               "specular_tint")
    material.add_argument("--kd", type=finite_float, help="diffuse coefficient (default 0.8)")
    material.add_argument("--ka", type=finite_float, help="ambient coefficient (default 0.1)")
    material.add_argument("--ks", type=finite_float,
                          help="specular coefficient (default 0: Lambert)")
    material.add_argument("--shininess", "-n", type=finite_float,
                          help=f"Phong exponent n, {SHININESS_RANGE[0]:g}..{SHININESS_RANGE[1]:g}"
                               " (default 20)")
    material.add_argument("--colour", "--color", type=vector3, dest="surface_colour",
                          metavar="R,G,B", help="linear surface colour (default 1,1,1)")
    material.add_argument("--specular-tint", choices=SPECULAR_TINTS,
                          help="highlight colour: white (notes' Phong formula, default) or "
                               "surface (notes' Gouraud formula)")

    light = p.add_argument_group("light (camera space)")
    light.add_argument("--light-dir", type=vector3, default=[0.3, 0.5, 0.8], metavar="X,Y,Z",
                       help="direction from the surface toward the light (default 0.3,0.5,0.8)")
    light.add_argument("--light-colour", "--light-color", type=vector3, default=[1.0, 1.0, 1.0],
                       metavar="R,G,B", help="directional light intensity (default 1,1,1)")
    light.add_argument("--ambient", type=vector3, default=[1.0, 1.0, 1.0], metavar="R,G,B",
                       help="ambient light intensity I_a (default 1,1,1)")

    view = p.add_argument_group("camera and shading")
    view.add_argument("--size", type=image_size, default=(512, 512), metavar="W[xH]",
                      help="image size in pixels (default 512)")
    view.add_argument("--projection", choices=PROJECTIONS, default="orthographic",
                      help="camera model (default orthographic)")
    view.add_argument("--fov", type=finite_float, default=30.0, metavar="DEG",
                      help="vertical field of view of the perspective camera (default 30)")
    view.add_argument("--shading", choices=list(SHADING_MODES), default="phong",
                      help="flat (per face), gouraud (per vertex) or phong (per pixel, default)")
    view.add_argument("--cull", choices=list(CULL_MODES), default="back",
                      help="faces to skip (default back)")

    out = p.add_argument_group("output")
    out.add_argument("-o", "--output", required=True, metavar="FILE",
                     help=f"image file ({', '.join(IMAGE_WRITE_SUFFIXES)})")
    out.add_argument("--bit-depth", type=int, choices=(8, 16),
                     help="PNG bit depth (default 8)")
    out.add_argument("--encoding", choices=TONE_CURVES,
                     help="tone curve of the file (default: srgb for 8-bit, linear for 16-bit "
                          "and EXR)")
    out.add_argument("--force", action="store_true", help="replace an existing output file")
    p.set_defaults(run=run)


def run(args):
    import numpy as np

    from photofit.camera import framing_camera
    from photofit.io import check_output_path, load_material, write_image
    from photofit.mesh import icosphere, load_mesh
    from photofit.model import Light, Material
    from photofit.raster import render

    check_output_path(args.output, args.force)  # fail before any work
    overrides = {k: getattr(args, k) for k in ("kd", "ka", "ks", "shininess", "surface_colour",
                                               "specular_tint") if getattr(args, k) is not None}
    if args.material:
        material = load_material(args.material, overrides)
    else:
        material = Material(**overrides).validate()
    light = Light(direction=args.light_dir, colour=args.light_colour,
                  ambient=args.ambient).validate()
    mesh = load_mesh(args.mesh) if args.mesh else icosphere(args.subdivisions)
    if any(args.rotate):
        from scipy.spatial.transform import Rotation

        turn = np.eye(4)
        turn[:3, :3] = Rotation.from_euler("xyz", args.rotate, degrees=True).as_matrix()
        mesh = mesh.transformed(turn)
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    centre = (lo + hi) / 2.0
    radius = float(np.max(np.linalg.norm(mesh.vertices - centre, axis=1)))
    if not radius > 0:
        from photofit.errors import PhotofitError
        raise PhotofitError(f"{mesh.name}: the mesh has no extent (all vertices coincide)")
    width, height = args.size
    camera = framing_camera(width, height, centre, radius, args.projection, args.fov)
    start = time.perf_counter()
    rendering = render(mesh, camera, material, light, args.shading, args.cull)
    seconds = time.perf_counter() - start
    write_image(args.output, rendering.image, bit_depth=args.bit_depth, encoding=args.encoding,
                force=args.force)
    print(f"wrote {args.output}: {width}x{height}, {args.shading} shading, "
          f"{len(mesh.faces):,} faces, {int(rendering.mask.sum()):,} object pixels, "
          f"rendered in {seconds * 1e3:.0f} ms")
