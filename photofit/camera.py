r"""Cameras: projections, pixel rays, and the one place where image and camera frames meet.

Conventions (shared with OpenGL, pyrender and DiLiGenT):

* camera space is right-handed, x to the right, y up, z toward the viewer; the camera looks
  down :math:`-z` and the depth of a point is :math:`d = -z`;
* image coordinates are continuous pixel units ``(u, v)``, u to the right, v **down**; pixel
  ``(row, col)`` covers :math:`[col, col+1) \times [row, row+1)` and its centre is
  :math:`(col + \tfrac12, row + \tfrac12)`;
* a pose is the 4x4 camera-to-world matrix (pyrender's ``pose``).

The flip between "y up" and "rows down" happens in :func:`image_from_plane` and
:func:`plane_from_image` and nowhere else.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .errors import PhotofitError, check_choice
from .model import normalize
from .validate import LARGEST_SIDE, check_number

__all__ = [
    "LARGEST_SIDE",
    "image_from_plane",
    "plane_from_image",
    "look_at",
    "Camera",
    "OrthographicCamera",
    "PerspectiveCamera",
    "PROJECTIONS",
    "camera_from_dict",
    "framing_camera",
]


def image_from_plane(a: Any, b: Any, fx: float, fy: float, cx: float, cy: float) -> tuple[Any, Any]:
    """Image coordinates of a point of the camera's image plane.

    :math:`u = c_x + f_x a, \\quad v = c_y - f_y b` where ``(a, b)`` is ``(x, y)`` for an
    orthographic camera and ``(x/d, y/d)`` for a perspective one (y up, v down).
    """
    return cx + fx * a, cy - fy * b


def plane_from_image(
    u: ArrayLike, v: ArrayLike, fx: float, fy: float, cx: float, cy: float
) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`image_from_plane`: :math:`a = (u - c_x)/f_x, \\ b = -(v - c_y)/f_y`."""
    return (np.asarray(u) - cx) / fx, -(np.asarray(v) - cy) / fy


def look_at(
    eye: ArrayLike, target: ArrayLike = (0.0, 0.0, 0.0), up: ArrayLike = (0.0, 1.0, 0.0)
) -> np.ndarray:
    """Camera-to-world pose of a camera at ``eye`` looking at ``target``.

    Returns
    -------
    (4, 4) ndarray
        Columns are the camera's x, y, z axes and its position in world coordinates.
    """
    eye = np.asarray(eye, dtype=float)
    z_axis = normalize(eye - np.asarray(target, dtype=float))
    x_axis = normalize(np.cross(np.asarray(up, dtype=float), z_axis))
    if not np.all(np.isfinite(x_axis)) or not np.all(np.isfinite(z_axis)):
        raise PhotofitError("look_at: eye, target and up must not be collinear")
    pose = np.eye(4)
    pose[:3, 0] = x_axis
    pose[:3, 1] = np.cross(z_axis, x_axis)
    pose[:3, 2] = z_axis
    pose[:3, 3] = eye
    return pose


@dataclass(frozen=True)
class Camera:
    """Common part of the cameras: image size and pose.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    fx, fy : float
        Pixels per unit of the image plane (focal lengths in pixels for a perspective camera,
        pixels per world unit for an orthographic one).
    cx, cy : float
        Principal point in image coordinates (default: the image centre).
    pose : (4, 4) array_like
        Camera-to-world transform (default: identity, camera at the origin looking down -z).
    """

    width: int
    height: int
    fx: float
    fy: float
    # None: the image centre, filled in by __post_init__ (a float from then on)
    cx: float = None  # type: ignore[assignment]
    cy: float = None  # type: ignore[assignment]
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))

    is_perspective = False

    def __post_init__(self) -> None:
        if self.cx is None:
            object.__setattr__(self, "cx", self.width / 2.0)
        if self.cy is None:
            object.__setattr__(self, "cy", self.height / 2.0)
        object.__setattr__(self, "pose", np.asarray(self.pose, dtype=float))
        self.validate()

    def validate(self) -> Camera:
        """Raise :class:`PhotofitError` for a zero-size image or a bad intrinsic or pose.

        Every field goes through :func:`photofit.validate.check_number` (finite, not a bool,
        in range): ``width``/``height`` whole, 1..:data:`LARGEST_SIDE`; ``fx``/``fy`` in
        :math:`(10^{-6}, 10^9]`; ``|cx|, |cy| <= 10^9``; ``pose`` a rigid 4x4 transform
        (rotation R with :math:`R^T R = I`, det R = 1 to 1e-4; translation at most
        1e9; last row 0 0 0 1).
        """
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.integer):
                raise PhotofitError(f"camera {name}: expected a number, got {value!r:.40}")
            if not np.isfinite(value) or int(value) != value or value < 1:
                raise PhotofitError(
                    f"camera {name}: must be a whole number of pixels >= 1, got {value}"
                )
            check_number(f"camera {name}", value, 1, LARGEST_SIDE, integer=True)
        for name in ("fx", "fy", "cx", "cy"):
            value = getattr(self, name)
            if not isinstance(value, bool) and isinstance(value, int | float | np.number):
                if not np.isfinite(value) or (name in ("fx", "fy") and value <= 0):
                    raise PhotofitError(
                        f"camera {name}: must be finite (and > 0 for fx, fy), got {value}"
                    )
            if name in ("fx", "fy"):
                check_number(f"camera {name}", value, 1e-6, 1e9)
            else:
                check_number(f"camera {name}", value, -1e9, 1e9)
        pose = self.pose
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise PhotofitError("camera pose: must be a finite 4x4 matrix")
        rotation = pose[:3, :3]
        if (
            np.abs(rotation.T @ rotation - np.eye(3)).max() > 1e-4
            or abs(np.linalg.det(rotation) - 1.0) > 1e-4
            or np.abs(pose[3] - (0.0, 0.0, 0.0, 1.0)).max() > 1e-9
            or np.abs(pose[:3, 3]).max() > 1e9
        ):
            raise PhotofitError(
                "camera pose: must be a rigid transform (a rotation, a translation of at most "
                "1e9, and a last row 0 0 0 1)"
            )
        return self

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)`` of the image."""
        return (int(self.height), int(self.width))

    def world_to_camera(self, points: ArrayLike) -> np.ndarray:
        """Camera-space coordinates of world points, ``(..., 3) -> (..., 3)``."""
        world_from_camera = self.pose
        rotation = world_from_camera[:3, :3]
        return (np.asarray(points) - world_from_camera[:3, 3]) @ rotation

    def directions_to_camera(self, directions: ArrayLike) -> np.ndarray:
        """Camera-space components of world directions (normals, light vectors)."""
        return np.asarray(directions) @ self.pose[:3, :3]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description; :func:`camera_from_dict` reads it back."""
        data: dict[str, Any] = {
            "projection": "perspective" if self.is_perspective else "orthographic",
            "width": int(self.width),
            "height": int(self.height),
            "fx": float(self.fx),
            "fy": float(self.fy),
            "cx": float(self.cx),
            "cy": float(self.cy),
            "pose": [[float(v) for v in row] for row in self.pose],
        }
        return data

    def pixel_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Image coordinates of every pixel centre, two ``(H, W)`` arrays ``u, v``."""
        rows, cols = np.mgrid[0 : self.height, 0 : self.width]
        return cols + 0.5, rows + 0.5


@dataclass(frozen=True)
class OrthographicCamera(Camera):
    """Parallel projection along -z: :math:`u = c_x + f_x x,\\ v = c_y - f_y y`.

    The view vector is the same everywhere, :math:`V = (0, 0, 1)`.
    """

    @classmethod
    def fit_extent(
        cls, width: int, height: int, half_extent: float, pose: ArrayLike | None = None
    ) -> OrthographicCamera:
        """A camera whose image spans ``[-half_extent, half_extent]`` along its shorter side."""
        scale = min(width, height) / (2.0 * half_extent)
        return cls(
            width,
            height,
            scale,
            scale,
            pose=np.eye(4) if pose is None else np.asarray(pose, dtype=float),
        )

    def project(self, points: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Image coordinates and depth of camera-space points: ``(u, v, d)`` with d = -z."""
        points = np.asarray(points)
        u, v = image_from_plane(points[..., 0], points[..., 1], self.fx, self.fy, self.cx, self.cy)
        return u, v, -points[..., 2]

    def view_dirs(self, points: ArrayLike) -> np.ndarray:
        """Unit vectors from the points toward the camera, here all ``(0, 0, 1)``."""
        return np.broadcast_to(np.array([0.0, 0.0, 1.0]), np.shape(points))

    def pixel_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Ray origins on the z = 0 plane and the common direction (0, 0, -1), per pixel."""
        a, b = plane_from_image(*self.pixel_centres(), self.fx, self.fy, self.cx, self.cy)
        origins = np.stack([a, b, np.zeros_like(a)], axis=-1)
        return origins, np.broadcast_to(np.array([0.0, 0.0, -1.0]), origins.shape)


@dataclass(frozen=True)
class PerspectiveCamera(Camera):
    """Pinhole projection: :math:`u = c_x + f_x x/d,\\ v = c_y - f_y y/d`, d = -z.

    The view vector of a point p is :math:`V = -p/|p|`.
    """

    znear: float = 1e-3

    is_perspective = True

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (with ``znear``); :func:`camera_from_dict` reads it back."""
        data = super().to_dict()
        data["znear"] = float(self.znear)
        return data

    @classmethod
    def from_fov(
        cls, width: int, height: int, fov_y_deg: float, pose: ArrayLike | None = None
    ) -> PerspectiveCamera:
        """A camera with the given vertical field of view, principal point at the centre."""
        if not 0 < fov_y_deg < 180:
            raise PhotofitError(f"fov: must be in (0, 180) degrees, got {fov_y_deg}")
        focal = (height / 2.0) / np.tan(np.radians(fov_y_deg) / 2.0)
        return cls(
            width,
            height,
            focal,
            focal,
            pose=np.eye(4) if pose is None else np.asarray(pose, dtype=float),
        )

    def project(self, points: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Image coordinates and depth of camera-space points: ``(u, v, d)`` with d = -z."""
        points = np.asarray(points)
        depth = -points[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            a, b = points[..., 0] / depth, points[..., 1] / depth
        u, v = image_from_plane(a, b, self.fx, self.fy, self.cx, self.cy)
        return u, v, depth

    def view_dirs(self, points: ArrayLike) -> np.ndarray:
        """Unit vectors from camera-space points toward the camera centre, ``-p / |p|``."""
        return normalize(-np.asarray(points))

    def pixel_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Ray origins (the camera centre) and unit directions through each pixel centre."""
        a, b = plane_from_image(*self.pixel_centres(), self.fx, self.fy, self.cx, self.cy)
        directions = normalize(np.stack([a, b, -np.ones_like(a)], axis=-1))
        return np.zeros_like(directions), directions


PROJECTIONS = ("orthographic", "perspective")


def camera_from_dict(data: Any, where: str = "camera") -> OrthographicCamera | PerspectiveCamera:
    """A camera from :meth:`Camera.to_dict`'s description; errors name ``where`` and the field."""
    if not isinstance(data, dict):
        raise PhotofitError(f"{where}: expected an object")
    projection = check_choice(f"{where}.projection", data.get("projection"), PROJECTIONS)
    fields = ["width", "height", "fx", "fy", "cx", "cy", "pose"]
    missing = [f for f in fields if f not in data]
    if missing:
        raise PhotofitError(f"{where}: missing field {missing[0]!r}")
    try:
        kwargs = {f: data[f] for f in fields}
        kwargs["pose"] = np.asarray(kwargs["pose"], dtype=float)
        if projection == "perspective":
            return PerspectiveCamera(**kwargs, znear=float(data.get("znear", 1e-3)))
        return OrthographicCamera(**kwargs)
    except PhotofitError as exc:
        raise PhotofitError(f"{where}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise PhotofitError(f"{where}: bad value ({exc})") from None


def framing_camera(
    width: int,
    height: int,
    centre: ArrayLike,
    radius: float,
    projection: str = "orthographic",
    fov_y_deg: float = 30.0,
    margin: float = 1.1,
) -> OrthographicCamera | PerspectiveCamera:
    """A camera on the +z side of an object, looking at it, that fits it in the image.

    Parameters
    ----------
    width, height : int
    centre : (3,) array_like
        Centre of the object's bounding sphere (world coordinates).
    radius : float
        Radius of the bounding sphere.
    projection : {"orthographic", "perspective"}
    fov_y_deg : float
        Vertical field of view of a perspective camera.
    margin : float
        The bounding sphere fills ``1 / margin`` of the shorter image side.
    """
    check_choice("projection", projection, PROJECTIONS)
    centre = np.asarray(centre, dtype=float)
    if not np.isfinite(radius) or radius <= 0:
        raise PhotofitError(f"object radius: must be a finite number > 0, got {radius}")
    if projection == "orthographic":
        pose = look_at(centre + [0.0, 0.0, 3.0 * radius], centre)
        return OrthographicCamera.fit_extent(width, height, margin * radius, pose=pose)
    camera = PerspectiveCamera.from_fov(width, height, fov_y_deg)
    half_angle = np.arctan((min(width, height) / 2.0) / camera.fy)
    distance = margin * radius / np.sin(half_angle)
    pose = look_at(centre + [0.0, 0.0, distance], centre)
    return PerspectiveCamera(
        width, height, camera.fx, camera.fy, pose=pose, znear=max(1e-3, 1e-3 * distance)
    )
