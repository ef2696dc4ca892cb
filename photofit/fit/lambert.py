r"""Lambert fit: the light direction and the diffuse and ambient products from pixel values.

On lit pixels the notes' Lambert model is linear in the normal, per channel c:

.. math::

    I_c = \rho_c\,(N \cdot L) + \alpha_c = b_c \cdot N + \alpha_c, \qquad b_c = \rho_c L,

with :math:`\rho_c = I_{i,c} k_d C_{s,c}` and :math:`\alpha_c = I_{a,c} k_a C_{s,c}` (the
identifiable products). So: linear least squares of :math:`I_c` on :math:`[N, 1]` per channel,
then :math:`L` is the common direction of the three :math:`b_c` (the leading right singular
vector of the 3x3 matrix of them), and :math:`\rho_c, \alpha_c` follow by least squares with that
:math:`L`. The refinement repeats this on the pixels that are lit by the current estimate
(:math:`N \cdot L > 0.05`, dropping the attached shadow where the clamp max(., 0) bends the
model) and whose residual is not an outlier (specular highlights, clipped pixels).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import PhotofitError
from ..model import dot
from .kernels import cosine_gram, normal_gram, select_lit_inliers

__all__ = ["LambertEstimate", "fit_lambert"]

#: Pixels with N.L at or below this are treated as being in attached shadow.
LIT_THRESHOLD = 0.05


@dataclass(frozen=True)
class LambertEstimate:
    """Closed-form Lambert estimate.

    Attributes
    ----------
    light_direction : (3,) unit vector L
    diffuse : (3,) rho_c = I_i k_d C_s per channel
    ambient : (3,) alpha_c = I_a k_a C_s per channel
    used : (P,) bool
        The pixels the final solve used (lit, not outliers).
    rss : float
        Residual sum of squares on the used pixels.
    """

    light_direction: np.ndarray
    diffuse: np.ndarray
    ambient: np.ndarray
    used: np.ndarray
    rss: float


def _solve_gram(gram, unknowns):
    """Least-squares coefficients (unknowns, 3) and the RSS from a Gram matrix of [X, I]."""
    coefficients = np.linalg.solve(gram[:unknowns, :unknowns], gram[:unknowns, unknowns:])
    rss = np.trace(gram[unknowns:, unknowns:]) - np.sum(coefficients * gram[:unknowns, unknowns:])
    return coefficients, float(max(rss, 0.0))


def _solve_given_light(values, normals, used, light):
    """(rho, alpha) per channel by least squares of I_c on [N.L, 1] over the used pixels."""
    coefficients, rss = _solve_gram(cosine_gram(normals, values, used, light), 2)
    return coefficients[0], coefficients[1], rss


def _closed_form(values, normals, used):
    """L from the per-channel linear fits on the used pixels (see the module docstring)."""
    try:
        coefficients, _ = _solve_gram(normal_gram(normals, values, used), 4)
    except np.linalg.LinAlgError:
        raise PhotofitError("no shading variation to fix the light direction") from None
    b = coefficients[:3].T  # (3 channels, 3 components): b_c = rho_c L
    _, singular, vt = np.linalg.svd(b)
    if not singular[0] > 0:
        raise PhotofitError("no shading variation to fix the light direction")
    return vt[0] * np.sign(vt[0] @ b.sum(axis=0))


def _select(values, normals, valid, light, used, outlier_sigmas, step):
    """Pixels lit by ``light`` whose residual is not an outlier (scale from a subsample)."""
    rho, alpha, _ = _solve_given_light(values, normals, used, light)
    sample = np.flatnonzero(used)[::step]
    residual = values[sample] - (dot(normals[sample], light)[:, None] * rho + alpha)
    # the band is centred on the residuals' median: a few gross outliers (shadowed pixels) shift
    # the least-squares fit by more than the inliers' spread on exact data
    centre = np.median(residual, axis=0)
    scale = 1.4826 * np.median(np.abs(residual - centre), axis=0)
    tolerance = outlier_sigmas * np.maximum(scale, 1e-12) + 1e-9 * np.abs(values).max()
    selected = np.empty(len(values), bool)
    select_lit_inliers(
        normals, values, valid, light, rho, alpha + centre, tolerance, LIT_THRESHOLD, selected
    )
    return selected


def fit_lambert(
    values: np.ndarray,
    normals: np.ndarray,
    valid: np.ndarray | None = None,
    iterations: int = 3,
    outlier_sigmas: float = 3.5,
    sample_pixels: int = 4096,
) -> LambertEstimate:
    """Estimate L, rho and alpha from (P, 3) pixel values and (P, 3) unit normals.

    The refinement rounds run on an even subsample of about ``sample_pixels`` pixels; the final
    selection of lit inliers and the final solve use every pixel.

    Parameters
    ----------
    values : (P, 3) array
        Linear pixel values.
    normals : (P, 3) array
        Unit normals at those pixels.
    valid : (P,) bool array, optional
        Pixels that may be used (e.g. not saturated).
    iterations : int
        Refinement rounds.
    outlier_sigmas : float
        Residuals beyond this many robust standard deviations (1.4826 MAD) are dropped.
    """
    values = np.ascontiguousarray(values, np.float64)
    normals = np.ascontiguousarray(normals, np.float64)
    valid = np.ones(len(values), bool) if valid is None else np.ascontiguousarray(valid, bool)
    if valid.sum() < 10:
        raise PhotofitError("too few object pixels to fit (fewer than 10 usable)")
    step = max(1, len(values) // sample_pixels)
    sub_values = np.ascontiguousarray(values[::step])
    sub_normals = np.ascontiguousarray(normals[::step])
    sub_valid = np.ascontiguousarray(valid[::step])
    if sub_valid.sum() < 10:
        sub_values, sub_normals, sub_valid, step = values, normals, valid, 1
    brightness = sub_values.sum(axis=1)
    # first guess of the lit pixels: brighter than the dimmest quarter of the object
    used = sub_valid & (brightness > np.percentile(brightness[sub_valid], 25))
    for _ in range(max(1, iterations)):
        if used.sum() < 10:
            raise PhotofitError("too few lit pixels to fit the light")
        light = _closed_form(sub_values, sub_normals, used)
        used = _select(sub_values, sub_normals, sub_valid, light, used, outlier_sigmas, 1)
    if used.sum() < 10:
        raise PhotofitError("too few lit pixels to fit the light")
    lit = valid & (dot(normals, light) > LIT_THRESHOLD)
    used = _select(values, normals, valid, light, lit, outlier_sigmas, step)
    light = _closed_form(values, normals, used)
    rho, alpha, rss = _solve_given_light(values, normals, used, light)
    if np.all(rho <= 0):
        raise PhotofitError("nothing is lit: the diffuse term is not positive")
    return LambertEstimate(light, rho, alpha, used, rss)
