r"""Lambertian photometric stereo: Woodham's least squares, and a robust version of it.

Each image k of the set has a known unit light direction :math:`L_k` and RGB intensity
:math:`e_{k,c}`. Dividing each channel by its intensity and averaging the channels gives, at a
pixel, the grey observations

.. math::

    J_k = \frac{1}{3}\sum_c \frac{I_{k,c}}{e_{k,c}} = \rho\, \max(L_k\cdot N, 0)\; [+\, a\, u_k]

(the notes' diffuse term, :func:`photofit.model.diffuse_factor`, with :math:`\rho` the mean
albedo; the optional ambient term has :math:`u_k = \frac{1}{3}\sum_c 1/e_{k,c}`, exact for a
grey ambient colour). Where every light is in front of the surface this is linear in
:math:`b = \rho N`: :math:`J = L b`, and Woodham's estimate is :math:`b = L^+ J`, one
pseudo-inverse for every pixel at once, :math:`N = b/|b|`, :math:`\rho = |b|`.

The robust estimate leaves out, per pixel, the observations the linear model does not describe:
attached shadows (:math:`L_k\cdot b \le c\,\sigma_k`: the max() clips there), cast shadows (much
darker than predicted) and highlights (much brighter). It is iteratively reweighted least
squares with Tukey's biweight on residuals scaled by a noise model fitted to the data,
:math:`\sigma_k^2 = s_0^2 + s_1^2 \max(L_k\cdot b, 0)` (read noise plus shot noise, estimated from
the median absolute residuals in bins of the predicted value), so the thresholds follow the
noise level instead of fixed percentages.

Per-pixel confidence: the covariance of :math:`b` is :math:`(M^T W M)^{-1}` with
:math:`W = w_k/\sigma_k^2`; its part across the normal, divided by :math:`|b|^2`, gives the
normal's angular standard error :math:`\sqrt{\operatorname{tr} C_\perp}` (the root mean square
angle error).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from .. import jit  # noqa: F401  (numba reads cached kernels lazily: photofit.jit)
from ..errors import PhotofitError

__all__ = [
    "NormalEstimate",
    "grey_observations",
    "woodham",
    "robust_lambert",
    "NoiseModel",
    "fit_noise_model",
    "angular_std_deg",
    "channel_albedo",
    "TUKEY_C",
    "SHADOW_C",
]

#: Tukey's biweight constant, in noise standard deviations (95% efficiency for Gaussian noise).
TUKEY_C = 4.685
#: An observation is in attached shadow when its predicted diffuse value is below this many
#: noise standard deviations.
SHADOW_C = 3.0
#: Reweighting rounds that re-estimate the noise model (it is fixed afterwards).
NOISE_ROUNDS = 3


@dataclass(frozen=True)
class NoiseModel:
    """Noise of a grey observation: :math:`\\sigma^2 = s_0^2 + s_1^2 x`, x its expected value."""

    s0: float
    s1: float

    def sigma(self, expected: ArrayLike) -> np.ndarray:
        return np.sqrt(self.s0**2 + self.s1**2 * np.maximum(expected, 0.0))


@dataclass(frozen=True)
class NormalEstimate:
    """Per-pixel result of photometric stereo.

    Attributes
    ----------
    normals : (P, 3) float64
        Unit normals.
    albedo : (P,) float64
        Grey albedo :math:`\\rho` (light-intensity units).
    ambient : (P,) float64 or None
    std_deg : (P,) float64
        Angular standard error of each normal, degrees.
    weights : (P, K) float64
        Final weight of each observation (0: left out).
    noise : NoiseModel or None
    method : str
    iterations : int
    material : dict or None
        The shared specular lobe of the non-Lambertian refinement.
    """

    normals: np.ndarray
    albedo: np.ndarray
    ambient: np.ndarray | None
    std_deg: np.ndarray
    weights: np.ndarray
    noise: NoiseModel | None
    method: str
    iterations: int
    material: dict | None = None


def grey_observations(
    values: ArrayLike, intensities: ArrayLike | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(K, P, 3) linear values -> (P, K) grey observations :math:`J` and the ambient column u."""
    values = np.asarray(values)
    if values.ndim != 3 or values.shape[2] != 3:
        raise PhotofitError(f"values: expected shape (K, P, 3), got {values.shape}")
    count = values.shape[0]
    intensities = np.ones((count, 3)) if intensities is None else np.asarray(intensities, float)
    if intensities.shape != (count, 3) or not np.all(intensities > 0):
        raise PhotofitError(
            f"intensities: expected ({count}, 3) positive values, got {intensities.shape}"
        )
    scale = (1.0 / (3.0 * intensities)).astype(np.float32)
    grey = np.einsum("kpc,kc->pk", values.astype(np.float32, copy=False), scale)
    return np.ascontiguousarray(grey, np.float64), scale.sum(axis=1).astype(np.float64)


def _check(grey, directions):
    directions = np.asarray(directions, np.float64)
    if directions.ndim != 2 or directions.shape[1] != 3:
        raise PhotofitError(f"directions: expected shape (K, 3), got {directions.shape}")
    if grey.shape[1] != len(directions):
        raise PhotofitError(f"directions: {len(directions)} lights for {grey.shape[1]} images")
    if len(directions) < 3 or np.linalg.matrix_rank(directions) < 3:
        raise PhotofitError(
            "directions: photometric stereo needs at least 3 lights not in one plane"
        )
    if not np.all(np.isfinite(grey)):
        raise PhotofitError("values: NaN or infinite values on the object")
    return directions / np.linalg.norm(directions, axis=1, keepdims=True)


def angular_std_deg(covariance: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angular standard error (degrees) of N = b/|b| from the (P, 3, 3) covariance of b."""
    length2 = np.einsum("pi,pi->p", b, b)
    n = b / np.sqrt(length2)[:, None]
    across = np.eye(3) - n[:, :, None] * n[:, None, :]
    projected = np.einsum("pij,pjk,plk->pil", across, covariance, across)
    trace = np.trace(projected, axis1=1, axis2=2) / length2
    return np.degrees(np.sqrt(np.maximum(trace, 0.0)))


def woodham(grey: ArrayLike, directions: ArrayLike) -> NormalEstimate:
    """Woodham's least squares: :math:`b = L^+ J` for every pixel, with one pseudo-inverse.

    Parameters
    ----------
    grey : (P, K) array
        Grey observations (:func:`grey_observations`).
    directions : (K, 3) array
        Unit light directions L.

    Returns
    -------
    NormalEstimate

    Examples
    --------
    >>> light = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, 0.6, 0.8]])
    >>> normal = np.array([0.0, 0.6, 0.8])
    >>> estimate = woodham(0.5 * (light @ normal)[None], light)  # one pixel, albedo 0.5
    >>> estimate.normals.round(12).tolist(), estimate.albedo.round(12).tolist()
    ([[0.0, 0.6, 0.8]], [0.5])
    """
    grey = np.asarray(grey, np.float64)
    light = _check(grey, directions)
    b = grey @ np.linalg.pinv(light).T
    albedo = np.linalg.norm(b, axis=1)
    residual = grey - b @ light.T
    variance = np.einsum("pk,pk->p", residual, residual) / max(len(light) - 3, 1)
    covariance = variance[:, None, None] * np.linalg.inv(light.T @ light)[None]
    with np.errstate(invalid="ignore", divide="ignore"):
        normals = b / albedo[:, None]
        std = angular_std_deg(covariance, b)
    return NormalEstimate(normals, albedo, None, std, np.ones_like(grey), None, "woodham", 1)


def fit_noise_model(
    residual: np.ndarray,
    expected: np.ndarray,
    weights: np.ndarray,
    bins: int = 8,
    relative_floor: float = 1e-7,
) -> NoiseModel:
    """:class:`NoiseModel` from residuals of the observations in use (weight > 0.5).

    Per bin of the expected value (quantiles), the robust standard deviation
    :math:`1.4826\\,\\mathrm{median}|r|`; then :math:`\\sigma^2 = s_0^2 + s_1^2 x` by
    non-negative least squares over the bins. :math:`s_0` is at least ``relative_floor`` of
    the largest expected value (float precision of noise-free data, or the model's own).
    """
    from scipy.optimize import nnls  # start-up cost: scipy.optimize, only for the noise model

    flat_r, flat_x, flat_w = residual.ravel(), expected.ravel(), weights.ravel()
    stride = max(1, len(flat_r) // 200_000)  # the medians need no more samples than this
    keep = flat_w[::stride] > 0.5
    r = np.abs(flat_r[::stride][keep])
    x = np.maximum(flat_x[::stride][keep], 0.0)
    if len(r) < 10 * bins:
        scale = 1.4826 * float(np.median(r)) if len(r) else 1e-6
        return NoiseModel(max(scale, 1e-9), 0.0)
    order = np.argsort(x)
    centres, variances = [], []
    for chunk in np.array_split(order, bins):  # bins of equal counts (quantiles of x)
        centres.append(float(np.mean(x[chunk])))
        variances.append((1.4826 * float(np.median(r[chunk]))) ** 2)
    design = np.column_stack([np.ones(len(centres)), centres])
    (v0, v1), _ = nnls(design, np.asarray(variances))
    floor = relative_floor * max(float(np.max(x)), 1e-12)
    return NoiseModel(max(float(np.sqrt(v0)), floor), float(np.sqrt(v1)))


def _solve_weighted(design, grey, weights, previous):
    """Per-pixel weighted least squares, ``(P, m)`` coefficients and ``(P, m, m)`` inverses."""
    m = design.shape[1]
    outer = (design[:, :, None] * design[:, None, :]).reshape(len(design), m * m)
    normal = (weights @ outer).reshape(-1, m, m)
    rhs = (weights * grey) @ design
    return _solve_normal(normal, rhs, previous)


def _solve_normal(normal, rhs, previous):
    """Solve the per-pixel normal equations ``normal c = rhs`` (where well conditioned)."""
    m = normal.shape[1]
    ridge = 1e-12 * np.trace(normal, axis1=1, axis2=2)[:, None, None] * np.eye(m)
    scale = np.trace(normal, axis1=1, axis2=2) / m
    usable = np.linalg.det(normal + ridge) > 1e-10 * scale**m  # well conditioned enough
    coefficients = previous.copy()
    inverse = np.full_like(normal, np.nan)
    if usable.any():
        inverse[usable] = np.linalg.inv(normal[usable] + ridge[usable])
        coefficients[usable] = np.einsum("pij,pj->pi", inverse[usable], rhs[usable])
    return coefficients, inverse, usable


def robust_lambert(
    grey: ArrayLike,
    directions: ArrayLike,
    ambient_column: ArrayLike | None = None,
    observed: ArrayLike | None = None,
    iterations: int = 10,
    tolerance: float = 0.2,
) -> NormalEstimate:
    """Robust Lambertian photometric stereo (see the module docstring).

    Parameters
    ----------
    grey : (P, K) array
        Grey observations.
    directions : (K, 3) array
        Unit light directions.
    ambient_column : (K,) array, optional
        u_k: fit a per-pixel ambient term :math:`a u_k` as well.
    observed : (P, K) bool array, optional
        Observations that may be used at all (e.g. not clipped).
    iterations : int
        Most reweighting rounds.
    tolerance : float
        Stop when 99% of the normals move less than this fraction of the median angular
        standard error between rounds.

    Returns
    -------
    NormalEstimate
    """
    grey = np.asarray(grey, np.float64)
    light = _check(grey, directions)
    design = light if ambient_column is None else np.column_stack([light, ambient_column])
    m = design.shape[1]
    allowed = np.ones(grey.shape, bool) if observed is None else np.asarray(observed, bool)
    # start: the observations well above the pixel's darkest (shadowed) ones
    low, high = grey.min(axis=1, keepdims=True), grey.max(axis=1, keepdims=True)
    weights = (allowed & (grey > low + 0.1 * (high - low))).astype(np.float64)
    coefficients = np.zeros((len(grey), m))
    coefficients, inverse, usable = _solve_weighted(design, grey, weights, coefficients)
    noise = None
    done = 0
    for done in range(1, iterations + 1):
        b = coefficients[:, :3]
        if done <= NOISE_ROUNDS:
            expected = b @ light.T
            residual = grey - coefficients @ design.T
        if done <= NOISE_ROUNDS:  # then fixed, so that the reweighting settles
            noise = fit_noise_model(residual, expected, weights)
        weights, normal, rhs = _reweight(grey, coefficients, design, allowed, noise)
        coefficients_before = coefficients
        coefficients, inverse, usable = _solve_normal(normal, rhs, coefficients)
        b = coefficients[:, :3]
        # a pixel lit in fewer images than unknowns (b = 0) has no direction: NaN, skipped
        with np.errstate(invalid="ignore", divide="ignore"):
            before = coefficients_before[:, :3] / np.linalg.norm(
                coefficients_before[:, :3], axis=1, keepdims=True
            )
            after = b / np.linalg.norm(b, axis=1, keepdims=True)
        moved = np.degrees(np.arccos(np.clip(np.sum(before * after, axis=1), -1.0, 1.0)))
        with np.errstate(invalid="ignore", divide="ignore"):
            typical = np.nanmedian(angular_std_deg(inverse[usable][:, :3, :3], b[usable]))
        # a few pixels can swing between two sets of observations: 99% settled is settled
        if np.nanpercentile(moved, 99) < max(tolerance * typical, 1e-6):
            break
    b = coefficients[:, :3]
    albedo = np.linalg.norm(b, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        std = angular_std_deg(inverse[:, :3, :3], b)
        normals = b / albedo[:, None]
    std[~usable] = np.inf
    return NormalEstimate(
        normals,
        albedo,
        None if ambient_column is None else coefficients[:, 3],
        std,
        weights,
        noise,
        "robust",
        done,
    )


def _reweight(grey, coefficients, design, allowed, noise):
    """Tukey weights w of every observation, and each pixel's normal equations weighted by
    w / sigma^2 (see :func:`_reweight_kernel`): ``weights``, ``normal`` (P, m, m), ``rhs``."""
    m = design.shape[1]
    weights = np.empty_like(grey)
    normal = np.zeros((len(grey), m, m))
    rhs = np.zeros((len(grey), m))
    _reweight_kernel(
        grey,
        np.ascontiguousarray(coefficients),
        np.ascontiguousarray(design),
        np.ascontiguousarray(allowed),
        float(noise.s0),
        float(noise.s1),
        weights,
        normal,
        rhs,
    )
    return weights, normal, rhs


@njit(cache=True)
def _reweight_kernel(grey, coefficients, design, allowed, s0, s1, weights, normal, rhs):
    """Per observation: expected diffuse value e = b.L_k, residual r = J - M_k.c, noise
    sigma^2 = s0^2 + s1^2 max(e, 0), Tukey's weight of r / (c sigma), zero in attached shadow
    (e <= 3 sigma) or where not allowed; a pixel left with too few observations keeps every
    allowed one in front of it (e > 0). Each pixel's normal equations sum
    (w / sigma^2) M_k M_k^T and (w / sigma^2) J_k M_k."""
    count, lights = grey.shape
    m = design.shape[1]
    scaled = np.empty(lights)
    for p in range(count):
        kept = 0
        for k in range(lights):
            e = (
                coefficients[p, 0] * design[k, 0]
                + coefficients[p, 1] * design[k, 1]
                + coefficients[p, 2] * design[k, 2]
            )
            predicted = e
            for j in range(3, m):
                predicted += coefficients[p, j] * design[k, j]
            variance = s0 * s0 + s1 * s1 * max(e, 0.0)
            sigma = variance**0.5
            z = (grey[p, k] - predicted) / (TUKEY_C * sigma)
            w = 0.0
            if allowed[p, k] and e > SHADOW_C * sigma and abs(z) < 1.0:
                w = (1.0 - z * z) ** 2
            weights[p, k] = w
            scaled[k] = w / variance
            if w > 0.1:
                kept += 1
        if kept < m + 1:
            for k in range(lights):
                e = (
                    coefficients[p, 0] * design[k, 0]
                    + coefficients[p, 1] * design[k, 1]
                    + coefficients[p, 2] * design[k, 2]
                )
                variance = s0 * s0 + s1 * s1 * max(e, 0.0)
                w = 1.0 if allowed[p, k] and e > 0.0 else 0.0
                weights[p, k] = w
                scaled[k] = w / variance
        for k in range(lights):
            if scaled[k] != 0.0:
                for i in range(m):
                    rhs[p, i] += scaled[k] * grey[p, k] * design[k, i]
                    for j in range(m):
                        normal[p, i, j] += scaled[k] * design[k, i] * design[k, j]


def channel_albedo(
    values: ArrayLike,
    intensities: ArrayLike,
    shading: np.ndarray,
    weights: np.ndarray,
    offset: np.ndarray | None = None,
) -> np.ndarray:
    """Per-pixel RGB albedo :math:`\\rho_c`, least squares over the images in use.

    ``shading`` is the (P, K) diffuse factor :math:`\\max(L_k\\cdot N, 0)`; ``offset`` an
    optional (P, K) non-diffuse part (specular and ambient, grey units) subtracted first.
    """
    values = np.asarray(values)
    intensities = np.asarray(intensities, float)
    albedo = np.zeros((values.shape[1], 3))
    denominator = np.einsum("pk,pk->p", weights, shading**2)
    # a pixel whose weighted observations barely see the light: all its lit observations
    thin = denominator < 1e-3 * np.median(denominator)
    if thin.any():
        weights = np.where(thin[:, None], (shading > 0).astype(float), weights)
        denominator = np.einsum("pk,pk->p", weights, shading**2)
    denominator = np.maximum(denominator, 1e-300)
    for c in range(3):
        ratio = values[:, :, c].T / intensities[None, :, c]
        if offset is not None:
            ratio = ratio - offset
        albedo[:, c] = np.einsum("pk,pk,pk->p", weights, shading, ratio) / denominator
    return albedo
