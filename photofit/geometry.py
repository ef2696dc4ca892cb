"""The object in the image: its mask, and per pixel the unit normal N and view vector V.

* a **sphere** given by its centre and radius (camera space, e.g. from a sidecar), or found in the
  image (:func:`detect_sphere`: a robust circle fit to the silhouette's edge); N and V come from
  the exact ray-sphere intersection at each pixel centre, for orthographic and perspective
  cameras alike;
* a **mesh** at a pose, through the scanline shader's G-buffer (:func:`mesh_surface`).

Everything is in camera space (x right, y up, z toward the viewer).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import PhotofitError
from .model import normalize

__all__ = ["Surface", "sphere_surface", "mesh_surface", "object_mask", "detect_sphere",
           "sphere_from_circle", "Circle"]


@dataclass(frozen=True)
class Surface:
    """Per-pixel geometry of the visible object.

    Attributes
    ----------
    pixels : (P,) int64
        Flat (row-major) indices of the object's pixels.
    normals : (P, 3) float64
        Unit normals N.
    view : (P, 3) float64
        Unit view vectors V (toward the camera).
    shape : (int, int)
        Image ``(H, W)``.
    """

    pixels: np.ndarray
    normals: np.ndarray
    view: np.ndarray
    shape: tuple

    @property
    def mask(self):
        """The object's pixels, ``(H, W)`` bool."""
        from .raster.shading import mask_from_pixels

        return mask_from_pixels(self.pixels, self.shape)

    def select(self, keep):
        """The surface restricted to ``keep`` (a (P,) bool array)."""
        return Surface(self.pixels[keep], self.normals[keep], self.view[keep], self.shape)

    def values(self, image):
        """The image's (P, C) values at the surface's pixels."""
        image = np.asarray(image)
        return image.reshape(self.shape[0] * self.shape[1], -1)[self.pixels]


def sphere_surface(camera, centre, radius, mask=None, edge_margin_px=1.0):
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
            raise PhotofitError(f"mask: shape {mask.shape} differs from the image's "
                                f"{camera.shape}")
        inside &= mask
    pixels = np.flatnonzero(inside.ravel())
    if len(pixels) == 0:
        raise PhotofitError("sphere: it covers no pixel of the image")
    t = -b.ravel()[pixels] - np.sqrt(disc.ravel()[pixels])
    rays_o = origins.reshape(-1, 3)[pixels]
    rays_d = directions.reshape(-1, 3)[pixels]
    points = rays_o + t[:, None] * rays_d
    normals = (points - centre) / radius
    view = np.ascontiguousarray(np.broadcast_to(-rays_d, points.shape))
    return Surface(pixels, normalize(normals), view, camera.shape)


def mesh_surface(mesh, camera, mask=None):
    """Normals and view vectors of a mesh at a pose, from the scanline shader's G-buffer."""
    from .raster import gbuffer, project_mesh, rasterize

    screen = project_mesh(mesh, camera)
    geometry = gbuffer(rasterize(screen, camera), screen)
    pixels = geometry.pixels
    normals = geometry.normal.astype(np.float64)
    view = np.ascontiguousarray(np.broadcast_to(
        camera.view_dirs(geometry.position.astype(np.float64)), normals.shape))
    keep = np.ones(len(pixels), bool)
    if mask is not None:
        keep &= np.asarray(mask, bool).ravel()[pixels]
    if not keep.any():
        raise PhotofitError(f"{mesh.name}: the mesh covers no pixel of the image at its pose")
    return Surface(pixels, normals, view, camera.shape).select(keep)


def object_mask(image, threshold=None):
    """The object against its background: a threshold, the largest blob, holes filled.

    Parameters
    ----------
    image : (H, W, 3) float array
        Linear or encoded values; only their order matters.
    threshold : float, optional
        Brightness threshold (default: Otsu's, on the log of the brightness so that dark
        shading and a dark background separate).
    """
    import cv2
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
        raise PhotofitError(f"mask: {int(np.sum(ranked >= 0.25 * ranked[0]))} objects of "
                            "similar size stand out from the background (give a mask of the "
                            "one to fit)")
    largest = labels == (1 + int(np.argmax(sizes)))
    return ndimage.binary_fill_holes(largest)


@dataclass(frozen=True)
class Circle:
    """A circle in image coordinates (pixels): centre ``(u, v)`` and radius."""

    u: float
    v: float
    radius: float
    inliers: int


def _fit_circle_algebraic(points):
    """Kasa's least-squares circle: u^2 + v^2 + D u + E v + F = 0."""
    u, v = points[:, 0], points[:, 1]
    design = np.column_stack([u, v, np.ones_like(u)])
    (d, e, f), *_ = np.linalg.lstsq(design, -(u**2 + v**2), rcond=None)
    cu, cv = -d / 2.0, -e / 2.0
    return cu, cv, np.sqrt(max(cu**2 + cv**2 - f, 0.0))


def detect_sphere(mask, seed=0, iterations=300, tolerance_px=1.0):
    """Find the sphere's silhouette in a mask: RANSAC on its edge, then a geometric fit.

    Edge points on the image border are left out, so a sphere cut off by the border is still
    found from the part that is visible.

    Returns
    -------
    Circle
    """
    import cv2
    from scipy.optimize import least_squares

    mask = np.asarray(mask, bool)
    height, width = mask.shape
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise PhotofitError("sphere: not found (the mask is empty)")
    points = np.vstack([c[:, 0, :] for c in contours]).astype(float)
    on_border = ((points[:, 0] <= 0) | (points[:, 1] <= 0) | (points[:, 0] >= width - 1)
                 | (points[:, 1] >= height - 1))
    points = points[~on_border] + 0.5  # contour pixels -> pixel centres
    if len(points) < 12:
        raise PhotofitError("sphere: not found (too little of its edge is visible)")
    rng = np.random.default_rng(seed)
    best, best_count = None, -1
    for _ in range(iterations):
        sample = points[rng.choice(len(points), 3, replace=False)]
        cu, cv, r = _fit_circle_algebraic(sample)
        if not np.isfinite(r) or r <= 2:
            continue
        count = int(np.sum(np.abs(np.hypot(points[:, 0] - cu, points[:, 1] - cv) - r)
                           < tolerance_px * 2))
        if count > best_count:
            best, best_count = (cu, cv, r), count
    if best is None:
        raise PhotofitError("sphere: not found (no circle fits the silhouette)")
    cu, cv, r = best
    inliers = np.abs(np.hypot(points[:, 0] - cu, points[:, 1] - cv) - r) < tolerance_px * 2
    if inliers.sum() < 0.8 * len(points):
        raise PhotofitError("sphere: not found (the silhouette is not a circle)")
    pts = points[inliers]

    def residuals(p):
        return np.hypot(pts[:, 0] - p[0], pts[:, 1] - p[1]) - p[2]

    solution = least_squares(residuals, np.array(best), loss="soft_l1", f_scale=0.5).x
    # the contour runs through boundary pixel centres: the true edge lies half a pixel outside
    circle = Circle(float(solution[0]), float(solution[1]), float(solution[2]) + 0.5,
                    int(inliers.sum()))
    rows, cols = np.mgrid[0:height, 0:width]
    disc = (cols + 0.5 - circle.u) ** 2 + (rows + 0.5 - circle.v) ** 2 < circle.radius**2
    overlap = np.sum(disc & mask) / max(np.sum(disc | mask), 1)
    if overlap < 0.95:
        raise PhotofitError(f"sphere: not found (the silhouette fills only {overlap:.0%} of the "
                            "best circle)")
    return circle


def sphere_from_circle(camera, circle, radius=1.0):
    """The sphere (centre in camera space, radius) whose silhouette is ``circle``.

    Orthographic: the centre is at depth ``3 * radius`` (depth does not change N or V).
    Perspective: the silhouette is the cone tangent to the sphere; its axis passes through the
    circle's centre and its half-angle gives ``radius / distance``.
    """
    from .camera import plane_from_image

    a, b = plane_from_image(circle.u, circle.v, camera.fx, camera.fy, camera.cx, camera.cy)
    if not camera.is_perspective:
        world_radius = circle.radius / camera.fy
        return np.array([a, b, -3.0 * world_radius]), world_radius
    axis = normalize(np.array([a, b, -1.0]))
    half_angle = np.arctan(circle.radius / camera.fy)
    distance = radius / np.sin(half_angle)
    return axis * distance, radius
