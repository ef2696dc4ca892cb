"""Scenes for synthetic captures: a sphere or a posed mesh, a material, a light and a camera."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..camera import framing_camera
from ..errors import PhotofitError
from ..mesh import TriangleMesh, icosphere, load_mesh

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from ..model import Light, Material
    from ..raster.fragments import ImageCamera

__all__ = ["Scene", "sphere_scene", "mesh_scene", "pose_matrix"]

#: Icosphere tessellation used for spheres (81,920 faces: the scanline and GLSL renderers then
#: agree with the exact sphere to far below one 16-bit code).
SPHERE_SUBDIVISIONS = 6


def pose_matrix(
    rotate_deg: Sequence[float] = (0.0, 0.0, 0.0), translate: Sequence[float] = (0.0, 0.0, 0.0)
) -> np.ndarray:
    """Object-to-world 4x4: rotations about x, then y, then z (degrees), then a translation.

    :math:`R = R_z(\\gamma) R_y(\\beta) R_x(\\alpha)` about the fixed axes (scipy's
    ``Rotation.from_euler("xyz", ...)``, written out: importing scipy.spatial costs a third of
    a second at start-up).
    """
    ax, ay, az = np.radians(np.asarray(rotate_deg, dtype=float))
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    pose = np.eye(4)
    pose[:3, :3] = rz @ ry @ rx
    pose[:3, 3] = translate
    return pose


@dataclass(frozen=True)
class Scene:
    """Everything a renderer needs, and the geometry description for the sidecar.

    Attributes
    ----------
    mesh : photofit.mesh.TriangleMesh
        In world coordinates (already posed).
    geometry : dict
        JSON-ready description: ``{"kind": "sphere", ...}`` or ``{"kind": "mesh", ...}``.
    camera : photofit.camera.Camera
    material : photofit.model.Material
    light : photofit.model.Light
        In camera space.
    """

    mesh: TriangleMesh
    geometry: dict[str, Any]
    camera: ImageCamera
    material: Material
    light: Light

    def with_light(self, light: Light) -> Scene:
        """The same scene under another light."""
        return Scene(self.mesh, self.geometry, self.camera, self.material, light)

    def with_material(self, material: Material) -> Scene:
        """The same scene with another material."""
        return Scene(self.mesh, self.geometry, self.camera, material, self.light)


def _sphere_geometry(camera, centre, radius):
    centre_cam = camera.world_to_camera(np.asarray(centre, float))
    u, v, depth = camera.project(centre_cam)
    if camera.is_perspective:
        if depth <= radius:
            raise PhotofitError("sphere: the camera is inside or too close to the sphere")
        radius_px = camera.fy * radius / np.sqrt(depth**2 - radius**2)
    else:
        radius_px = camera.fy * radius
    return {
        "kind": "sphere",
        "radius": float(radius),
        "centre_world": [float(c) for c in centre],
        "centre_camera": [float(c) for c in centre_cam],
        "centre_image": [float(u), float(v)],
        "radius_image_px": float(radius_px),
    }


def sphere_scene(
    material: Material,
    light: Light,
    width: int,
    height: int,
    radius: float = 1.0,
    centre: ArrayLike = (0.0, 0.0, 0.0),
    projection: str = "orthographic",
    fov_y_deg: float = 30.0,
    margin: float = 1.1,
    subdivisions: int = SPHERE_SUBDIVISIONS,
) -> Scene:
    """A sphere framed by a camera on its +z side (see :func:`photofit.camera.framing_camera`)."""
    camera = framing_camera(width, height, centre, radius, projection, fov_y_deg, margin)
    mesh = icosphere(subdivisions, radius, centre)
    return Scene(mesh, _sphere_geometry(camera, centre, radius), camera, material, light)


def mesh_scene(
    path: str | os.PathLike[str],
    material: Material,
    light: Light,
    width: int,
    height: int,
    pose: ArrayLike | None = None,
    projection: str = "orthographic",
    fov_y_deg: float = 30.0,
    margin: float = 1.1,
) -> Scene:
    """A mesh file at a pose (object-to-world 4x4), framed by a camera on its +z side."""
    pose = np.eye(4) if pose is None else np.asarray(pose, float)
    mesh = load_mesh(path).transformed(pose)
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    centre = (lo + hi) / 2.0
    radius = float(np.max(np.linalg.norm(mesh.vertices - centre, axis=1)))
    if not radius > 0:
        raise PhotofitError(f"{path}: the mesh has no extent (all vertices coincide)")
    camera = framing_camera(width, height, centre, radius, projection, fov_y_deg, margin)
    geometry = {
        "kind": "mesh",
        "path": os.fspath(path),
        "pose": [[float(v) for v in row] for row in pose],
    }
    return Scene(mesh, geometry, camera, material, light)
