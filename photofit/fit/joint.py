r"""Joint material fit over several images of one object under known lights.

Image k has the known light direction :math:`L_k` and intensity :math:`I_{k,c}`; the material
is shared. Per pixel and channel

.. math::

    I_{k,c} = I_{k,c}^{light} \left(\rho_c\, d_k + \sigma_c\, s_k(n)\right) + \alpha_c,

with :math:`d_k = \max(L_k\cdot N, 0)` and :math:`s_k` the Phong lobe (from
:mod:`photofit.model`), :math:`\rho_c = k_d C_{s,c}`, :math:`\sigma_c = k_{sp}`-per-channel and
:math:`\alpha_c` the ambient term. For a fixed n it is linear in (rho, sigma, alpha), so n is
found by a bounded 1-D search over log n (a grid, then Brent's method) with the linear problem
solved inside; the covariance of the linear coefficients is the classical one at that n, and
n's standard error comes from the curvature of the profiled residual.
"""

from __future__ import annotations

import numpy as np

from ..errors import PhotofitError
from ..model import SHININESS_RANGE, diffuse_factor, specular_factor

__all__ = ["fit_known_lights"]


def _design(normals, view, directions, intensities, shininess, channel):
    columns = []
    for direction, intensity in zip(directions, intensities, strict=True):
        d = diffuse_factor(direction, normals) * intensity[channel]
        s = specular_factor(direction, normals, view, shininess) * intensity[channel]
        columns.append(np.column_stack([d, s, np.ones_like(d)]))
    return np.vstack(columns)


def _solve(stack, normals, view, directions, intensities, shininess):
    coefficients, rss = np.zeros((3, 3)), 0.0
    for c in range(3):
        design = _design(normals, view, directions, intensities, shininess, c)
        solution, residual, rank, _ = np.linalg.lstsq(design, stack[:, c], rcond=None)
        if rank < 3:
            raise PhotofitError("the images do not separate diffuse, specular and ambient")
        coefficients[:, c] = solution
        rss += float(residual[0]) if len(residual) else 0.0
    return coefficients, rss


def fit_known_lights(values, normals, view, directions, intensities=None):
    """Fit kd*C_s, ks, n and the ambient term to K images under known lights.

    Parameters
    ----------
    values : (K, P, 3) array
        Linear values of the same P object pixels in each image.
    normals, view : (P, 3) arrays
    directions : (K, 3) unit light directions
    intensities : (K, 3) light intensities (default: all ones)

    Returns
    -------
    dict
        JSON-ready: ``diffuse_rgb``, ``specular_rgb``, ``ambient_rgb`` (value, std), and
        ``shininess`` (value, std), ``images``, ``pixels``, ``residual_rmse``.
    """
    from scipy.optimize import minimize_scalar

    values = np.asarray(values, np.float64)
    if values.ndim != 3 or values.shape[2] != 3:
        raise PhotofitError(f"values: expected shape (K, P, 3), got {values.shape}")
    count = values.shape[0]
    directions = np.asarray(directions, np.float64)
    intensities = np.ones((count, 3)) if intensities is None else np.asarray(intensities, float)
    if len(directions) != count or len(intensities) != count:
        raise PhotofitError("directions and intensities: one per image is needed")
    stack = values.reshape(-1, 3)

    def profile(log_n):
        return _solve(stack, normals, view, directions, intensities, float(np.exp(log_n)))[1]

    lo, hi = np.log(SHININESS_RANGE[0]), np.log(SHININESS_RANGE[1])
    grid = np.linspace(lo, hi, 16)
    best = grid[int(np.argmin([profile(g) for g in grid]))]
    step = grid[1] - grid[0]
    result = minimize_scalar(profile, bounds=(max(lo, best - step), min(hi, best + step)),
                             method="bounded", options={"xatol": 1e-6})
    log_n = float(result.x)
    shininess = float(np.exp(log_n))
    coefficients, rss = _solve(stack, normals, view, directions, intensities, shininess)
    observations = stack.size
    variance = rss / max(observations - 10, 1)
    stds = np.zeros((3, 3))
    for c in range(3):
        design = _design(normals, view, directions, intensities, shininess, c)
        stds[:, c] = np.sqrt(np.diag(np.linalg.inv(design.T @ design)) * variance)
    h = 1e-3
    curvature = (profile(log_n + h) - 2 * profile(log_n) + profile(log_n - h)) / h**2
    log_n_std = float(np.sqrt(2 * variance / curvature)) if curvature > 0 else float("inf")
    return {
        "diffuse_rgb": {"value": coefficients[0].tolist(), "std": stds[0].tolist()},
        "specular_rgb": {"value": coefficients[1].tolist(), "std": stds[1].tolist()},
        "ambient_rgb": {"value": coefficients[2].tolist(), "std": stds[2].tolist()},
        "shininess": {"value": shininess, "std": shininess * log_n_std},
        "images": int(count), "pixels": int(values.shape[1]),
        "residual_rmse": float(np.sqrt(rss / observations)),
    }


def fit_light_set(folder, tone_curve="linear", saturation=0.99):
    """:func:`fit_known_lights` on a DiLiGenT-layout folder, with its listed lights."""
    from ..io.diligent import read_light_set
    from .lights import _set_geometry, light_set_values

    light_set = read_light_set(folder)
    camera, surface = _set_geometry(light_set)
    stack = []
    valid = np.ones(len(surface.pixels), bool)
    for _, values, unclipped in light_set_values(light_set, camera, surface, tone_curve,
                                                 saturation):
        valid &= unclipped
        stack.append(values)
    if valid.sum() < 50:
        raise PhotofitError(f"{folder}: fewer than 50 pixels are unsaturated in every image")
    values = np.stack(stack)[:, valid]
    result = fit_known_lights(values, surface.normals[valid], surface.view[valid],
                              light_set.directions, light_set.intensities)
    result["pixels_saturated_somewhere"] = int((~valid).sum())
    return result
