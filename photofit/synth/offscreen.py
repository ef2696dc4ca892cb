"""Headless pyrender: choosing the OpenGL platform, and renderers that are always released.

pyrender reads ``PYOPENGL_PLATFORM`` when it is first imported. :func:`select_gl_platform`
sets it, unless the user already did, to ``egl`` when an EGL library is installed (Mesa's
software renderer works through it without a display) and to ``osmesa`` otherwise.
"""

from __future__ import annotations

import contextlib
import ctypes.util
import os
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from ..mesh import TriangleMesh
    from ..model import Light
    from ..raster.fragments import ImageCamera

__all__ = ["select_gl_platform", "offscreen_renderer", "pyrender_scene"]


def select_gl_platform() -> str:
    """Set and return ``PYOPENGL_PLATFORM`` (``egl``, else ``osmesa``; a user's choice stays)."""
    platform = os.environ.get("PYOPENGL_PLATFORM")
    if not platform:
        if ctypes.util.find_library("EGL"):
            platform = "egl"
        elif ctypes.util.find_library("OSMesa"):
            platform = "osmesa"
        else:
            raise PhotofitError(
                "pyrender: neither EGL nor OSMesa is installed "
                "(run 'make setup' or install libegl1 and libgl1-mesa-dri)"
            )
        os.environ["PYOPENGL_PLATFORM"] = platform
    return platform


@contextlib.contextmanager
def offscreen_renderer(width: int, height: int) -> Iterator[Any]:
    """A ``pyrender.OffscreenRenderer`` that is deleted (its GL context freed) on exit."""
    select_gl_platform()
    import pyrender  # start-up cost: pyrender and OpenGL load only to render

    renderer = pyrender.OffscreenRenderer(int(width), int(height))
    try:
        yield renderer
    finally:
        renderer.delete()


def pyrender_scene(
    mesh: TriangleMesh,
    camera: ImageCamera,
    light: Light,
    material: Any = None,
    ambient: ArrayLike | None = None,
) -> Any:
    """A pyrender scene of a :class:`~photofit.mesh.TriangleMesh` seen by a photofit camera.

    Parameters
    ----------
    mesh : photofit.mesh.TriangleMesh
        Drawn with its vertex normals (smooth).
    camera : photofit.camera.Camera
    light : photofit.model.Light
        A pyrender directional light along ``light.direction`` (camera space), of colour
        ``light.colour`` and intensity pi (so that a Lambertian base colour c gives
        c max(L.N, 0), as in the notes).
    material : pyrender.Material, optional
        pyrender's default material when not given.
    ambient : (3,) array_like, optional
        pyrender's ambient light (default: none).
    """
    select_gl_platform()
    import pyrender  # start-up cost: pyrender and OpenGL load only to render
    import trimesh  # start-up cost: pyrender and OpenGL load only to render

    surface = trimesh.Trimesh(
        mesh.vertices, mesh.faces, vertex_normals=mesh.vertex_normals, process=False
    )
    ambient = np.zeros(3) if ambient is None else np.asarray(ambient, float)
    scene = pyrender.Scene(ambient_light=ambient, bg_color=np.zeros(4))
    scene.add(pyrender.Mesh.from_trimesh(surface, material=material, smooth=True))
    from ..camera import PerspectiveCamera  # start-up cost: photofit.camera loads photofit.model

    if isinstance(camera, PerspectiveCamera):  # the cameras with is_perspective
        gl_camera = pyrender.IntrinsicsCamera(
            camera.fx, camera.fy, camera.cx, camera.cy, znear=camera.znear
        )
    else:
        gl_camera = pyrender.OrthographicCamera(
            xmag=camera.width / (2 * camera.fx),
            ymag=camera.height / (2 * camera.fy),
            znear=0.01,
            zfar=1000.0,
        )
    scene.add(gl_camera, pose=camera.pose)
    # a pyrender directional light shines along its own -z axis: make +z point at the light
    to_light = camera.pose[:3, :3] @ light.direction
    helper_up = np.array([0.0, 1.0, 0.0]) if abs(to_light[1]) < 0.9 else np.array([1.0, 0, 0])
    x_axis = np.cross(helper_up, to_light)
    x_axis /= np.linalg.norm(x_axis)
    light_pose = np.eye(4)
    light_pose[:3, 0] = x_axis
    light_pose[:3, 1] = np.cross(to_light, x_axis)
    light_pose[:3, 2] = to_light
    scene.add(
        pyrender.DirectionalLight(color=np.clip(light.colour, 0, None), intensity=np.pi),
        pose=light_pose,
    )
    return scene
