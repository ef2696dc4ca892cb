"""Rasterize a mesh seen by a camera into a fragments record, and interpolate vertex values.

The record (:class:`Fragments`) is what shading reads: which face is visible at each pixel, its
perspective-correct barycentric coordinates and its depth. It is immutable: its arrays are
read-only. The buffers it is made from may be passed in by the caller (:class:`FrameBuffers`) and
reused between frames; the record then views them, so it shows the latest frame rasterized into
those buffers: keep an earlier frame with :meth:`Fragments.copy`. Without buffers, each record
owns its arrays.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..camera import PerspectiveCamera
from ..errors import check_choice
from ..jit import readonly
from .scanline import CULL_MODES, interpolate_kernel, rasterize_kernel

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from ..camera import OrthographicCamera
    from ..mesh import TriangleMesh

    #: A camera that projects (the base class :class:`~photofit.camera.Camera` does not).
    ImageCamera = OrthographicCamera | PerspectiveCamera

__all__ = ["FrameBuffers", "Fragments", "ScreenMesh", "project_mesh", "rasterize", "interpolate"]


@dataclass
class FrameBuffers:
    """Caller-owned buffers for :func:`rasterize` (allocate once, reuse for many frames).

    Parameters
    ----------
    height, width : int
    count_coverage : bool
        Also count every fragment generated per pixel, before the depth test (for tests of the
        fill rule).
    """

    height: int
    width: int
    count_coverage: bool = False

    def __post_init__(self) -> None:
        self.face_index = np.empty((self.height, self.width), np.int32)
        self.barycentric = np.empty((self.height, self.width, 3), np.float32)
        self.zbuffer = np.empty((self.height, self.width), np.float64)
        shape = (self.height, self.width) if self.count_coverage else (0, 0)
        self.coverage = np.empty(shape, np.int32)

    def clear(self) -> None:
        """Reset to an empty frame: no face, infinite depth, zero coverage."""
        self.face_index.fill(-1)
        self.barycentric.fill(0.0)
        self.zbuffer.fill(np.inf)
        self.coverage.fill(0)


@dataclass(frozen=True)
class ScreenMesh:
    """A mesh in camera space and projected to the image: the per-vertex part of rendering.

    Attributes
    ----------
    vertices, vertex_normals : (V, 3) float64
        Camera-space positions and unit normals.
    faces : (F, 3) int32
    face_normals, face_centroids : (F, 3) float64
        Camera-space face normals (from the winding) and centroids.
    u, v, depth, weight : (V,) float64
        Image coordinates, depth d = -z, and perspective weight q (1/d or 1).
    """

    vertices: np.ndarray
    vertex_normals: np.ndarray
    faces: np.ndarray
    face_normals: np.ndarray
    face_centroids: np.ndarray
    u: np.ndarray
    v: np.ndarray
    depth: np.ndarray
    weight: np.ndarray


def project_mesh(mesh: TriangleMesh, camera: ImageCamera) -> ScreenMesh:
    """Transform a :class:`~photofit.mesh.TriangleMesh` into the camera and project it."""
    assert mesh.vertex_normals is not None  # TriangleMesh computes them when not given
    vertices = camera.world_to_camera(mesh.vertices)
    u, v, depth = camera.project(vertices)
    weight = 1.0 / depth if camera.is_perspective else np.ones_like(depth)
    return ScreenMesh(
        vertices=vertices,
        vertex_normals=camera.directions_to_camera(mesh.vertex_normals),
        faces=mesh.faces,
        face_normals=camera.directions_to_camera(mesh.face_normals),
        face_centroids=camera.world_to_camera(mesh.face_centroids),
        u=np.ascontiguousarray(u, np.float64),
        v=np.ascontiguousarray(v, np.float64),
        depth=np.ascontiguousarray(depth, np.float64),
        weight=np.ascontiguousarray(weight, np.float64),
    )


@dataclass(frozen=True)
class Fragments:
    """What the rasterizer saw at each pixel (a G-buffer without shading).

    Attributes
    ----------
    face_index : (H, W) int32
        Index of the visible face, -1 for background.
    barycentric : (H, W, 3) float32
        Perspective-correct barycentric coordinates of the pixel centre in that face.
    depth : (H, W) float64
        Camera depth d = -z of the visible surface, +inf for background.
    coverage : (H, W) int32 or None
        Fragments generated per pixel before the depth test, when counted.
    """

    face_index: np.ndarray
    barycentric: np.ndarray
    depth: np.ndarray
    coverage: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("face_index", "barycentric", "depth", "coverage"):
            array = getattr(self, name)
            if array is not None:
                view = array.view()
                view.setflags(write=False)  # the record never changes through its own arrays
                object.__setattr__(self, name, view)

    def copy(self) -> Fragments:
        """A record that owns its arrays (unchanged by later frames in the same buffers)."""
        return Fragments(
            self.face_index.copy(),
            self.barycentric.copy(),
            self.depth.copy(),
            None if self.coverage is None else self.coverage.copy(),
        )

    @property
    def mask(self) -> np.ndarray:
        """Pixels covered by the mesh, ``(H, W)`` bool."""
        return self.face_index >= 0

    @property
    def pixels(self) -> np.ndarray:
        """Flat indices of the covered pixels, in row-major order."""
        return np.flatnonzero(self.face_index.ravel() >= 0)


def rasterize(
    screen_mesh: ScreenMesh,
    camera: ImageCamera,
    cull: str = "back",
    buffers: FrameBuffers | None = None,
) -> Fragments:
    """Scanline-rasterize a projected mesh (see :mod:`photofit.raster.scanline`).

    Parameters
    ----------
    screen_mesh : ScreenMesh
        From :func:`project_mesh`.
    camera : photofit.camera.Camera
    cull : {"back", "front", "none"}
    buffers : FrameBuffers, optional
        Reused when given (they must match the camera's size); the returned record views them
        read-only, and shows the next frame rasterized into them (see :meth:`Fragments.copy`).

    Returns
    -------
    Fragments
    """
    check_choice("cull", cull, CULL_MODES)
    height, width = camera.shape
    if buffers is None:
        buffers = FrameBuffers(height, width)
    elif (buffers.height, buffers.width) != (height, width):
        raise ValueError("buffers: size differs from the camera's image size")
    buffers.clear()
    min_depth = camera.znear if isinstance(camera, PerspectiveCamera) else -np.inf
    rasterize_kernel(  # the inputs read-only (one numba signature: photofit.jit)
        readonly(screen_mesh.u),
        readonly(screen_mesh.v),
        readonly(screen_mesh.depth),
        readonly(screen_mesh.weight),
        readonly(screen_mesh.faces),
        CULL_MODES[cull],
        float(min_depth),
        buffers.face_index,
        buffers.barycentric,
        buffers.zbuffer,
        buffers.coverage,
    )
    return Fragments(
        buffers.face_index,
        buffers.barycentric,
        buffers.zbuffer,
        buffers.coverage if buffers.count_coverage else None,
    )


def interpolate(
    fragments: Fragments,
    faces: np.ndarray,
    vertex_values: np.ndarray,
    pixels: np.ndarray | None = None,
) -> np.ndarray:
    """Vertex values interpolated at the covered pixels.

    Parameters
    ----------
    fragments : Fragments
    faces : (F, 3) int array
    vertex_values : (V, C) array
    pixels : (P,) int array, optional
        Flat pixel indices (default: :attr:`Fragments.pixels`).

    Returns
    -------
    (P, C) ndarray
        :math:`\\sum_k b_k\\, x_{face_k}`, in the dtype of ``vertex_values``.
    """
    if pixels is None:
        pixels = fragments.pixels
    values = np.ascontiguousarray(vertex_values)
    out = np.empty((len(pixels), values.shape[1]), values.dtype)
    height, width = fragments.face_index.shape
    interpolate_kernel(  # the inputs read-only (one numba signature: photofit.jit)
        readonly(pixels),
        readonly(fragments.face_index.reshape(-1)),
        readonly(fragments.barycentric.reshape(height * width, 3)),
        readonly(faces),
        readonly(values),
        out,
    )
    return out
