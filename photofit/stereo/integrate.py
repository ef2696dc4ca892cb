r"""Depth from a normal map, and the depth map as a triangle mesh.

A surface :math:`z(x, y)` seen along -z has the normal :math:`N \propto (-z_x, -z_y, 1)`, so
the normals give the gradients :math:`p = z_x = -n_x/n_z`, :math:`q = z_y = -n_y/n_z` (camera
space, y up: the image's rows run toward -y). Two integrators:

* ``"poisson"`` (default): least squares over the mask only,
  :math:`\min_z \sum (z_{i,j+1} - z_{i,j} - \bar p\,\Delta x)^2 + (z_{i,j} - z_{i+1,j} -
  \bar q\,\Delta y)^2` over neighbouring object pixels (:math:`\bar p, \bar q` the pair's mean),
  a sparse system solved by scipy (its null space, a constant per connected region, fixed by a
  tiny pull toward 0);
* ``"fft"``: Frankot and Chellappa's projection onto integrable surfaces over the whole
  rectangle by the FFT (gradients zero off the object), :math:`\hat z = -i(\omega_x \hat p +
  \omega_y \hat q)/(\omega_x^2 + \omega_y^2)`.

Orthographic cameras are exact; for a perspective camera the depth is the orthographic
approximation (the object's depth range small against its distance).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError, check_choice

if TYPE_CHECKING:  # for the hints only (photofit.mesh loads the numba kernels)
    from ..camera import Camera
    from ..mesh import TriangleMesh

__all__ = ["INTEGRATORS", "integrate_normals", "depth_mesh", "normal_map_mesh"]

INTEGRATORS = ("poisson", "fft")
#: Normals closer than this to the image plane give gradients that are clipped (|n_z| floor).
MIN_NZ = 0.05


def _gradients(normals, mask):
    nz = np.maximum(normals[..., 2], MIN_NZ)
    p = np.where(mask, -normals[..., 0] / nz, 0.0)
    q = np.where(mask, -normals[..., 1] / nz, 0.0)
    return p, q


def integrate_normals(
    normals: ArrayLike,
    mask: ArrayLike,
    pixel_size: tuple[float, float] = (1.0, 1.0),
    method: str = "poisson",
) -> np.ndarray:
    """Depth map (H, W) from unit normals (H, W, 3) over ``mask``; NaN off the object.

    Parameters
    ----------
    normals : (H, W, 3) array
    mask : (H, W) bool array
    pixel_size : (float, float)
        Width and height of a pixel in scene units (``1/fx, 1/fy`` of an orthographic camera).
    method : {"poisson", "fft"}
    """
    check_choice("method", method, INTEGRATORS)
    normals = np.asarray(normals, np.float64)
    mask = np.asarray(mask, bool)
    if normals.shape[:2] != mask.shape:
        raise PhotofitError(
            f"normals: shape {normals.shape[:2]} differs from the mask's {mask.shape}"
        )
    dx, dy = (float(s) for s in pixel_size)
    p, q = _gradients(normals, mask)
    if method == "fft":
        depth = _frankot_chellappa(p * dx, q * dy)
    else:
        depth = _poisson(p * dx, q * dy, mask)
    depth = np.where(mask, depth, np.nan)
    return depth - np.nanmean(depth)


def _poisson(p, q, mask):
    # start-up cost: SciPy's sparse solver, only for this method
    from scipy.sparse import coo_matrix, identity
    from scipy.sparse.linalg import spsolve

    index = np.full(mask.shape, -1, np.int64)
    index[mask] = np.arange(int(mask.sum()))
    rows, cols, values, targets = [], [], [], []
    count = 0
    # horizontal pairs: z[i, j+1] - z[i, j] = (p[i, j] + p[i, j+1]) / 2
    both = mask[:, :-1] & mask[:, 1:]
    a, b = index[:, :-1][both], index[:, 1:][both]
    targets.append(((p[:, :-1] + p[:, 1:]) / 2)[both])
    # vertical pairs (row i+1 is lower, y smaller): z[i, j] - z[i+1, j] = (q[i, j] + q[i+1, j])/2
    down = mask[:-1, :] & mask[1:, :]
    c, d = index[1:, :][down], index[:-1, :][down]
    targets.append(((q[:-1, :] + q[1:, :]) / 2)[down])
    for plus, minus in ((b, a), (d, c)):
        equations = np.arange(count, count + len(plus))
        rows += [equations, equations]
        cols += [plus, minus]
        values += [np.ones(len(plus)), -np.ones(len(plus))]
        count += len(plus)
    unknowns = int(mask.sum())
    system = coo_matrix(
        (np.concatenate(values), (np.concatenate(rows), np.concatenate(cols))),
        shape=(count, unknowns),
    ).tocsr()
    normal = (system.T @ system + 1e-9 * identity(unknowns)).tocsc()
    solution = spsolve(normal, system.T @ np.concatenate(targets))
    depth = np.zeros(mask.shape)
    depth[mask] = solution
    return depth


def _frankot_chellappa(p, q):
    from scipy import fft  # start-up cost: SciPy's FFT, only for this method

    height, width = p.shape
    wx = 2 * np.pi * fft.fftfreq(width)[None, :]
    wy = 2 * np.pi * fft.fftfreq(height)[:, None]
    # image rows grow downward: the gradient along the row index is -q
    p_hat, q_hat = fft.fft2(p), fft.fft2(-q)
    denominator = wx**2 + wy**2
    denominator[0, 0] = 1.0
    z_hat = (-1j * wx * p_hat - 1j * wy * q_hat) / denominator
    z_hat[0, 0] = 0.0
    return np.real(fft.ifft2(z_hat))


def depth_mesh(depth: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh (vertices (V, 3), faces (F, 3)) of a depth map in camera space.

    One vertex per object pixel at its centre, two triangles per 2x2 block of object pixels,
    wound counter-clockwise as seen by the camera (their normals face it).
    """
    mask = np.isfinite(depth)
    index = np.full(depth.shape, -1, np.int64)
    index[mask] = np.arange(int(mask.sum()))
    rows, cols = np.nonzero(mask)
    x = (cols + 0.5 - camera.cx) / camera.fx
    y = (camera.cy - (rows + 0.5)) / camera.fy
    vertices = np.column_stack([x, y, depth[mask]])
    block = mask[:-1, :-1] & mask[:-1, 1:] & mask[1:, :-1] & mask[1:, 1:]
    a, b = index[:-1, :-1][block], index[:-1, 1:][block]  # top-left, top-right
    c, d = index[1:, :-1][block], index[1:, 1:][block]  # bottom-left, bottom-right
    faces = np.concatenate([np.column_stack([a, c, d]), np.column_stack([a, d, b])])
    return vertices, faces


def normal_map_mesh(
    normals: ArrayLike, mask: ArrayLike, camera: Camera, depth: np.ndarray | None = None
) -> TriangleMesh:
    """A normal map as a mesh the scanline shader can render at ``camera``'s pose.

    The surface is the depth integrated from the normals (or ``depth``), placed in front of the
    camera (for a perspective camera, a plane at unit depth), with the map's normals as its
    vertex normals: Phong shading then evaluates the model with the map's normal at every
    pixel centre (the G-buffer is the map's).

    Returns
    -------
    photofit.mesh.TriangleMesh
        In world coordinates.
    """
    from ..mesh import TriangleMesh  # start-up cost: photofit.mesh loads the numba kernels

    normals = np.asarray(normals, np.float64)
    mask = np.asarray(mask, bool)
    if depth is None:
        depth = integrate_normals(normals, mask, (1.0 / camera.fx, 1.0 / camera.fy))
    vertices, faces = depth_mesh(depth, camera)
    if len(faces) == 0:
        raise PhotofitError("normals: the map has no 2x2 block of object pixels to mesh")
    inside = np.isfinite(depth)
    if camera.is_perspective:
        # x, y are per unit depth: the surface on the plane z = -1 (the relief is not known in
        # the same units); each vertex's view vector is still its pixel's ray
        vertices[:, 2] = -1.0
    else:
        vertices[:, 2] -= np.nanmax(depth) + 1.0  # in front of the camera plane z = 0
    rotation, origin = camera.pose[:3, :3], camera.pose[:3, 3]
    return TriangleMesh(
        vertices @ rotation.T + origin,
        faces,
        vertex_normals=normals[inside] @ rotation.T,
        name="normal map",
    )
