"""The object in the image: its mask, and per pixel the unit normal N and view vector V.

* a **sphere** given by its centre and radius (camera space, e.g. from a sidecar), or found in the
  image (:mod:`photofit.detect`: a circle fitted to the limb, to a fraction of a pixel, in an
  image, a light set or a silhouette mask); N and V come from
  the exact ray-sphere intersection at each pixel centre, for orthographic and perspective
  cameras alike;
* a **mesh** at a pose, through the scanline shader's G-buffer (:func:`mesh_surface`).

Each is a :class:`photofit.surface.Surface` (the package's one per-pixel surface record, the
G-buffer's too), re-exported here as ``photofit.geometry.Surface``.

Everything is in camera space (x right, y up, z toward the viewer).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .camera import plane_from_image
from .detect import Circle, detect_sphere, detect_sphere_in_image, detect_sphere_in_images
from .errors import PhotofitError
from .model import normalize
from .surface import Surface

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from numpy.typing import ArrayLike

    from .mesh import TriangleMesh
    from .raster.fragments import ImageCamera

__all__ = [
    "Surface",
    "sphere_surface",
    "mesh_surface",
    "object_mask",
    "detect_sphere",
    "detect_sphere_in_image",
    "detect_sphere_in_images",
    "sphere_from_circle",
    "Circle",
    "sphere_normals",
]


def sphere_surface(
    camera: ImageCamera,
    centre: ArrayLike,
    radius: float,
    mask: ArrayLike | None = None,
    edge_margin_px: float = 1.0,
) -> Surface:
    """Exact normals and view vectors of a sphere at every pixel centre it covers.

    Parameters
    ----------
    camera : photofit.camera.Camera
    centre : (3,) array_like
        Sphere centre in **camera** space.
    radius : float
    mask : (H, W) bool array, optional
        Only these pixels (e.g. a user mask, or pixels that are not saturated).
    edge_margin_px : float
        Pixels whose centre is closer than this to the silhouette are left out (they mix object
        and background).
    """
    centre = np.asarray(centre, float)
    origins, directions = camera.pixel_rays()
    oc = origins - centre
    b = np.einsum("...k,...k->...", oc, directions)
    c = np.einsum("...k,...k->...", oc, oc) - radius**2
    disc = b * b - c
    # distance of each ray from the centre, compared with the radius, in pixels
    miss_distance = np.sqrt(np.maximum(c - b * b + radius**2, 0.0)) - radius
    depth = max(-centre[2], 1e-12)
    pixels_per_unit = camera.fy / depth if camera.is_perspective else camera.fy
    inside = (disc > 0) & (-miss_distance * pixels_per_unit >= edge_margin_px)
    if mask is not None:
        mask = np.asarray(mask, bool)
        if mask.shape != camera.shape:
            raise PhotofitError(f"mask: shape {mask.shape} differs from the image's {camera.shape}")
        inside &= mask
    pixels = np.flatnonzero(inside.ravel())
    if len(pixels) == 0:
        raise PhotofitError("sphere: it covers no pixel of the image")
    rays_d = directions.reshape(-1, 3)[pixels]
    normals = sphere_normals(origins.reshape(-1, 3)[pixels], rays_d, centre, radius)
    view = np.ascontiguousarray(np.broadcast_to(-rays_d, normals.shape))
    return Surface(pixels, normals, view, camera.shape)


def sphere_normals(
    origins: np.ndarray, directions: np.ndarray, centre: ArrayLike, radius: float
) -> np.ndarray:
    r"""Unit normals where rays first meet a sphere: :math:`N = (o + t d - C) / r`.

    :math:`t = -b - \sqrt{b^2 - c}` with :math:`b = (o - C)\cdot d`,
    :math:`c = |o - C|^2 - r^2` (unit ``directions``). A ray that misses (``b^2 < c``) gets the
    normal of its closest approach, on the limb (:math:`N\cdot d = 0`); the normals are then a
    smooth function of the sphere, as a refinement of ``centre`` and ``radius`` needs.

    Parameters
    ----------
    origins, directions : (P, 3) arrays
    centre : (3,) array_like
    radius : float
    """
    centre = np.asarray(centre, float)
    oc = origins - centre
    b = np.einsum("...k,...k->...", oc, directions)
    c = np.einsum("...k,...k->...", oc, oc) - radius**2
    t = -b - np.sqrt(np.maximum(b * b - c, 0.0))
    return normalize((origins + t[..., None] * directions - centre) / radius)


def mesh_surface(
    mesh: TriangleMesh,
    camera: ImageCamera,
    mask: np.ndarray | None = None,
    edge_margin_px: int = 1,
) -> Surface:
    """Normals and view vectors of a mesh at a pose, from the scanline shader's G-buffer.

    Parameters
    ----------
    mesh : photofit.mesh.TriangleMesh
    camera : photofit.raster.fragments.ImageCamera
    mask : (H, W) bool array, optional
        Only these pixels.
    edge_margin_px : int
        Pixels within this many steps (8-neighbourhood) of the mesh's outline are left out: a
        pixel is kept when every pixel centre within ``edge_margin_px`` rows and columns of it
        is on the mesh. With 1, no pixel the outline crosses is kept (a straight edge through
        a pixel's square passes within 0.71 px of its centre, and so beyond one of its 8
        neighbours' centres): those pixels mix object and background, as
        :func:`sphere_surface`'s do (on the standard matrix's pyrender-pbr capsule, 176
        partly covered pixels of 23,280 held most of the plain residual sum, and a GGX fit
        with alpha 0.84 modelled them where the truth's alpha is 0.447). Occlusion edges
        inside the outline (a non-convex mesh in front of itself) are not left out.
    """
    # start-up cost (~50 ms): the scanline shader loads only when used
    from .raster import gbuffer, project_mesh, rasterize

    screen = project_mesh(mesh, camera)
    geometry = gbuffer(rasterize(screen, camera), screen, camera)
    pixels = geometry.pixels
    position = np.asarray(geometry.position, np.float64)
    normals = geometry.normals.astype(np.float64)
    # V again in float64 from the float32 positions: the G-buffer's own V is float32
    view = np.ascontiguousarray(np.broadcast_to(camera.view_dirs(position), normals.shape))
    keep = np.ones(len(pixels), bool)
    if edge_margin_px > 0:
        covered = np.zeros(camera.shape, bool)
        covered.ravel()[pixels] = True
        keep &= _eroded(covered, int(edge_margin_px)).ravel()[pixels]
    if mask is not None:
        keep &= np.asarray(mask, bool).ravel()[pixels]
    if not keep.any():
        inside = f" {edge_margin_px} px inside its outline" if len(pixels) and mask is None else ""
        raise PhotofitError(
            f"{mesh.name}: the mesh covers no pixel of the image{inside} at its pose"
        )
    return Surface(pixels, normals, view, camera.shape, position).select(keep)


def _eroded(covered: np.ndarray, steps: int) -> np.ndarray:
    """``covered`` where every pixel within ``steps`` rows and columns is covered too (a
    binary erosion by a square; outside the image counts as not covered)."""
    height, width = covered.shape
    for _ in range(steps):
        padded = np.pad(covered, 1)
        inner = covered.copy()
        for dr in (0, 1, 2):
            for dc in (0, 1, 2):
                inner &= padded[dr : dr + height, dc : dc + width]
        covered = inner
    return covered


def object_mask(image: np.ndarray, threshold: float | None = None) -> np.ndarray:
    """The object against its background: a threshold, the largest blob, holes filled.

    Parameters
    ----------
    image : (H, W, 3) float array
        Linear or encoded values; only their order matters.
    threshold : float, optional
        Brightness threshold (default: Otsu's, on the log of the brightness so that dark
        shading and a dark background separate).
    """
    import cv2  # start-up cost: OpenCV (and SciPy) load only when used
    from scipy import ndimage

    brightness = np.asarray(image, float).max(axis=2)
    if threshold is None:
        logs = np.log(brightness + 1e-4)
        scaled = np.rint((logs - logs.min()) / max(np.ptp(logs), 1e-12) * 255).astype(np.uint8)
        level, _ = cv2.threshold(scaled, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
        threshold = np.exp(logs.min() + level / 255 * np.ptp(logs)) - 1e-4
    binary = brightness > threshold
    labels, count = ndimage.label(binary)
    if count == 0:
        raise PhotofitError("mask: no object stands out from the background")
    sizes = ndimage.sum(binary, labels, index=np.arange(1, count + 1))
    ranked = np.sort(sizes)[::-1]
    if count > 1 and ranked[1] >= 0.25 * ranked[0]:
        raise PhotofitError(
            f"mask: {int(np.sum(ranked >= 0.25 * ranked[0]))} objects of "
            "similar size stand out from the background (give a mask of the "
            "one to fit)"
        )
    largest = labels == (1 + int(np.argmax(sizes)))
    return ndimage.binary_fill_holes(largest)


def sphere_from_circle(
    camera: ImageCamera, circle: Circle, radius: float = 1.0
) -> tuple[np.ndarray, float]:
    """The sphere (centre in camera space, radius) whose silhouette is ``circle``.

    Orthographic: the centre is at depth ``3 * radius`` (depth does not change N or V).
    Perspective: the silhouette is the cone tangent to the sphere; its axis passes through the
    circle's centre and its half-angle gives ``radius / distance``.
    """
    a, b = plane_from_image(circle.u, circle.v, camera.fx, camera.fy, camera.cx, camera.cy)
    if not camera.is_perspective:
        world_radius = circle.radius / camera.fy
        return np.array([a, b, -3.0 * world_radius]), world_radius
    axis = normalize(np.array([a, b, -1.0]))
    half_angle = np.arctan(circle.radius / camera.fy)
    distance = radius / np.sin(half_angle)
    return axis * distance, radius
