r"""Mitsuba 3 as an independent, physically based renderer of photofit's scenes.

Mitsuba (BSD licence, ``pip install mitsuba``) is imported only when this renderer is used, in
its ``scalar_rgb`` variant (CPU, no GPU, no LLVM). It renders the same sphere or posed mesh,
seen by the same camera, as the other renderers, with Mitsuba's **own** BSDFs
(:data:`BSDF_TYPES`): nobody here wrote them, so they are the honest model-mismatch case.

Conventions (checked by ``tests/test_mitsuba.py``):

* **camera**: photofit's camera-to-world pose is used as is; Mitsuba's camera frame (x to the
  left, y up, looking along +z) is photofit's turned half a turn about y. An orthographic
  camera's film spans :math:`W / f_x` by :math:`H / f_y` world units about the principal point;
  a perspective one has the vertical field of view :math:`2\arctan(H / 2 f_y)` (square pixels)
  and Mitsuba's principal-point offsets. Pixel ``(row, col)`` covers
  :math:`[col, col+1) \times [row, row+1)` in both.
* **sampling**: with ``spp=1`` every pixel is sampled once, at its centre (a stratified sampler
  without jitter), like the scanline shader and :func:`photofit.geometry.sphere_surface`. The
  directional part of the image is then exact and noise-free: the light is a delta and the
  ``direct`` integrator evaluates the BSDF once per pixel. ``spp > 1`` averages ``spp``
  random samples over each pixel's area (box filter: anti-aliased silhouettes; a fit at pixel
  centres then sees a small bias, 0.014 deg on a 128 px diffuse sphere at 4 spp).
* **meshes** are Mitsuba triangle meshes with photofit's vertex normals; Mitsuba shadows a few
  pixels at the terminator where the interpolated normal faces the light and the triangle does
  not (0.4% of a 96 px capsule's pixels), as any ray tracer does.
* **light**: Mitsuba's ``directional`` emitter with irradiance :math:`E` (RGB, on a plane
  facing the light) arriving from photofit's L (the emitter's ``direction`` is
  :math:`-L` in world space). A Lambertian surface of reflectance :math:`\rho` then has radiance
  :math:`L_o = \rho\,E\,\max(N\cdot L, 0)/\pi`: the notes' Lambert model with
  :math:`I_i k_d C_s = \rho E / \pi`. The default :math:`E = \pi` makes the fitted
  :math:`k_d C_s` (with :math:`I_i = 1`) equal Mitsuba's reflectance.
* **ambient** (optional): Mitsuba's ``constant`` environment emitter of radiance
  :math:`L_e`. A convex Lambertian object reflects :math:`\rho L_e` everywhere, the notes'
  ambient term with :math:`I_a k_a C_s = \rho L_e`. It is rendered apart, by sampling the
  BSDF (:func:`render_mitsuba`): exact for a Lambertian object, Monte Carlo noise for the
  glossy BSDFs.

The truth block of a capture is in Mitsuba's own terms (BSDF type and parameters, irradiance,
light direction, environment radiance), with the notes-model equivalent where one exists (the
``diffuse`` BSDF).
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError
from .mitsuba_bsdf import BSDF_PARAMETERS, BSDF_TYPES, DISTRIBUTIONS, check_bsdf, mitsuba_bsdf

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from .scene import Scene

__all__ = [
    "BSDF_TYPES",
    "BSDF_PARAMETERS",
    "DISTRIBUTIONS",
    "check_bsdf",
    "render_mitsuba",
    "mitsuba_truth",
]


@functools.cache
def _mitsuba():
    """Mitsuba in its ``scalar_rgb`` variant, or a one-line error saying how to install it."""
    try:
        import mitsuba as mi  # optional dependency: Mitsuba 3 (pip install photofit[mitsuba])
    except ImportError:
        raise PhotofitError(
            "renderer mitsuba: Mitsuba 3 is not installed (pip install "
            "'photofit[mitsuba]' or pip install mitsuba)"
        ) from None
    mi.set_variant("scalar_rgb")
    return mi


def _rgb(value, name):
    array = np.broadcast_to(np.asarray(value, float), (3,))
    if not np.all(np.isfinite(array)) or np.any(array < 0):
        raise PhotofitError(
            f"{name}: must be a number or an RGB triple, finite and >= 0, got {value!r}"
        )
    return [float(v) for v in array]


def _sensor(camera, spp, seed):
    """Mitsuba's sensor for a photofit camera (see the module docstring)."""
    mi = _mitsuba()
    transform = mi.ScalarTransform4f
    # Mitsuba's camera frame is photofit's turned half a turn about y: x left, z forward
    flip = np.diag([-1.0, 1.0, -1.0, 1.0])
    width, height = camera.shape[1], camera.shape[0]
    film = {
        "type": "hdrfilm",
        "width": width,
        "height": height,
        "rfilter": {"type": "box"},
        "pixel_format": "rgba",
        "component_format": "float32",
    }
    if spp == 1:
        sampler = {"type": "stratified", "sample_count": 1, "jitter": False}
    else:
        sampler = {"type": "independent", "sample_count": int(spp), "seed": int(seed)}
    if camera.is_perspective:
        if abs(camera.fx - camera.fy) > 1e-9 * camera.fy:
            raise PhotofitError(
                "camera: Mitsuba's perspective camera has square pixels "
                f"(fx = fy), got fx={camera.fx}, fy={camera.fy}"
            )
        fov = float(np.degrees(2.0 * np.arctan(height / (2.0 * camera.fy))))
        to_world = camera.pose @ flip
        # Mitsuba's offsets move the optical axis to (W/2 - x W, H/2 - y H) in the image
        return {
            "type": "perspective",
            "fov": fov,
            "fov_axis": "y",
            "principal_point_offset_x": float((width / 2.0 - camera.cx) / width),
            "principal_point_offset_y": float((height / 2.0 - camera.cy) / height),
            "near_clip": float(camera.znear),
            "far_clip": 1e7,
            "to_world": transform(to_world),
            "film": film,
            "sampler": sampler,
        }
    # Mitsuba's orthographic film spans [-1, 1] along x and [-H/W, H/W] along y before
    # to_world; scale both to photofit's W/fx and H/fy, and shift to the principal point
    shift = np.eye(4)
    shift[0, 3] = -(camera.cx - width / 2.0) / camera.fx
    shift[1, 3] = (camera.cy - height / 2.0) / camera.fy
    scale = np.diag([width / (2.0 * camera.fx), width / (2.0 * camera.fy), 1.0, 1.0])
    to_world = camera.pose @ shift @ flip @ scale
    return {
        "type": "orthographic",
        "near_clip": 1e-4,
        "far_clip": 1e7,
        "to_world": transform(to_world),
        "film": film,
        "sampler": sampler,
    }


def _shape(scene, bsdf):
    """The scene's object: Mitsuba's exact ``sphere``, or the posed mesh with its normals."""
    mi = _mitsuba()
    geometry = scene.geometry
    if geometry.get("kind") == "sphere":
        return {
            "type": "sphere",
            "center": [float(c) for c in geometry["centre_world"]],
            "radius": float(geometry["radius"]),
            "bsdf": bsdf,
        }
    import drjit as dr  # optional dependency: Dr.Jit, installed with Mitsuba 3

    mesh = scene.mesh
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(bsdf)
    shape = mi.Mesh(
        mesh.name,
        len(mesh.vertices),
        len(mesh.faces),
        props=props,
        has_vertex_normals=True,
        has_vertex_texcoords=False,
    )
    params = mi.traverse(shape)
    params["vertex_positions"] = dr.scalar.ArrayXf(mesh.vertices.astype(np.float32).ravel())
    params["vertex_normals"] = dr.scalar.ArrayXf(mesh.vertex_normals.astype(np.float32).ravel())
    params["faces"] = dr.scalar.ArrayXu(mesh.faces.astype(np.uint32).ravel())
    params.update()
    return shape


def _load(mi, description):
    try:
        return mi.load_dict(description)
    except RuntimeError as exc:  # Mitsuba's own check of a parameter value
        message = str(exc).strip().splitlines()[-1] if str(exc).strip() else repr(exc)
        raise PhotofitError(f"bsdf: Mitsuba refused the scene ({message})") from None


def render_mitsuba(
    scene: Scene,
    bsdf: dict[str, Any] | str,
    irradiance: ArrayLike = np.pi,
    ambient: ArrayLike | None = None,
    spp: int = 1,
    seed: int = 0,
    ambient_spp: int = 16,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Render a photofit scene's geometry and camera with a Mitsuba BSDF.

    The scene's light direction (camera space, toward the light) is used; its colours and the
    scene's notes-model material are not (Mitsuba's BSDF and irradiance stand for them).

    The directional light and the ambient environment are rendered apart and added (light adds
    up): the directional part as ``spp`` says; the ambient part with ``ambient_spp`` random
    samples per pixel drawn from the BSDF alone (for a convex Lambertian object every such
    sample carries exactly :math:`\rho L_e`: no noise), then divided by its own coverage and
    kept on the pixels the directional render covers, so both parts have the same silhouette.

    Parameters
    ----------
    scene : photofit.synth.scene.Scene
    bsdf : dict or str
        See :func:`check_bsdf`.
    irradiance : float or (3,) array_like
        :math:`E` of the directional light; radiance of a Lambertian surface is
        :math:`\rho E \max(N \cdot L, 0)/\pi`.
    ambient : float or (3,) array_like, optional
        Radiance :math:`L_e` of a ``constant`` environment emitter (None: no ambient light).
    spp : int
        Samples per pixel of the directional light: 1 samples each pixel centre once (exact);
        more average over the pixel (anti-aliased).
    seed : int
        Seeds the samplers.
    ambient_spp : int
        Samples per pixel of the ambient part.

    Returns
    -------
    radiance : (H, W, 3) float32
        Linear radiance.
    coverage : (H, W) float32
        Fraction of each pixel covered by the object (0 or 1 with ``spp=1``).
    """
    for name, value in (("spp", spp), ("ambient_spp", ambient_spp)):
        if int(value) != value or value < 1:
            raise PhotofitError(f"{name}: must be a whole number >= 1, got {value!r}")
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise PhotofitError(f"seed: must be a whole number >= 0, got {seed!r}")
    spec = check_bsdf(bsdf)
    irradiance = _rgb(irradiance, "irradiance")
    ambient = None if ambient is None else _rgb(ambient, "ambient")
    mi = _mitsuba()
    camera = scene.camera
    light_world = camera.pose[:3, :3] @ np.asarray(scene.light.direction, float)
    entry = mitsuba_bsdf(spec)
    try:
        shape = _shape(scene, entry)
    except RuntimeError:
        _load(mi, entry)  # Mitsuba's message about the BSDF
        raise
    loaded = _load(
        mi,
        {
            "type": "scene",
            "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
            "sensor": _sensor(camera, int(spp), int(seed)),
            "object": shape,
            "sun": {
                "type": "directional",
                "direction": [float(-c) for c in light_world],
                "irradiance": {"type": "rgb", "value": irradiance},
            },
        },
    )
    rgba = np.array(mi.render(loaded, seed=int(seed)), np.float32)
    radiance: np.ndarray = rgba[..., :3]  # float32 here, float64 with the ambient added
    coverage = rgba[..., 3]
    if ambient is not None:
        sky = _load(
            mi,
            {
                "type": "scene",
                "integrator": {"type": "direct", "emitter_samples": 0, "bsdf_samples": 1},
                "sensor": _sensor(camera, max(int(ambient_spp), 2), int(seed) + 1),
                "object": _shape(scene, entry),
                "sky": {"type": "constant", "radiance": {"type": "rgb", "value": ambient}},
            },
        )
        glow = np.array(mi.render(sky, seed=int(seed) + 1), np.float32)
        covered = glow[..., 3:] > 0
        part = np.where(covered, glow[..., :3] / np.where(covered, glow[..., 3:], 1), 0)
        radiance = radiance + part * coverage[..., None]
    return np.ascontiguousarray(radiance, np.float32), np.ascontiguousarray(coverage)


def notes_equivalent(
    spec: dict[str, Any], irradiance: ArrayLike, ambient: ArrayLike | None
) -> dict[str, Any] | None:
    """The notes-model products a Lambert fit should find, where the BSDF is Lambertian."""
    if spec["type"] != "diffuse":
        return None
    rho = np.broadcast_to(np.asarray(spec["reflectance"], float), (3,))
    ambient = np.zeros(3) if ambient is None else np.asarray(ambient, float)
    return {
        "model": "lambert",
        "rho": [float(v) for v in rho * np.asarray(irradiance) / np.pi],
        "alpha": [float(v) for v in rho * ambient],
        "note": "rho_c = I_i kd C_s = reflectance * irradiance / pi; alpha_c = I_a ka C_s "
        "= reflectance * environment radiance (convex object)",
    }


def mitsuba_truth(
    scene: Scene,
    bsdf: dict[str, Any] | str,
    irradiance: ArrayLike = np.pi,
    ambient: ArrayLike | None = None,
    spp: int = 1,
    ambient_spp: int = 16,
) -> dict[str, Any]:
    """The truth block of a Mitsuba capture, in Mitsuba's own terms (JSON-ready)."""
    mi = _mitsuba()
    spec = check_bsdf(bsdf)
    irradiance = _rgb(irradiance, "irradiance")
    ambient = None if ambient is None else _rgb(ambient, "ambient")
    return {
        "renderer": "mitsuba",
        "shading": None,
        "mitsuba": {
            "version": mi.__version__,
            "variant": "scalar_rgb",
            "integrator": "direct",
            "spp": int(spp),
            "sampling": "pixel centres" if spp == 1 else "random over each pixel (box filter)",
            "object": "sphere (exact)"
            if scene.geometry.get("kind") == "sphere"
            else "triangle mesh with vertex normals",
        },
        "bsdf": spec,
        "light": {
            "emitter": "directional",
            "direction": [float(c) for c in scene.light.direction],
            "irradiance": irradiance,
        },
        "ambient": None
        if ambient is None
        else {
            "emitter": "constant",
            "radiance": ambient,
            "spp": int(ambient_spp),
            "sampling": "the BSDF's, rendered apart",
        },
        "notes_model_equivalent": notes_equivalent(spec, irradiance, ambient),
    }


#: Rendered spheres and light sets, in :mod:`photofit.synth.mitsuba_sphere` (this module's size).
_SPHERE_NAMES = ("MitsubaSphere", "render_mitsuba_sphere", "render_mitsuba_light_set")


def __getattr__(name: str) -> Any:
    """:data:`_SPHERE_NAMES` from :mod:`photofit.synth.mitsuba_sphere` (loaded when first asked:
    it imports this module)."""
    if name in _SPHERE_NAMES:
        from . import mitsuba_sphere  # it imports this module: loaded on first use

        return getattr(mitsuba_sphere, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
