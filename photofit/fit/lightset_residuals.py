r"""Residuals of a joint light-set fit (:mod:`photofit.fit.lightset`) per image and pixel, and
the pixels they show are not the sphere's.

The model is the set fit's, :math:`m_{kp} = I_k(\rho\, d_{kp} + \sigma\, s_{kp}) + \alpha`
with d and s the fitter family's lobes (:func:`photofit.lobes.family_basis`), encoded as
:math:`m^{1/\gamma}` when the gamma was fitted on encoded values.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..lobes import family_basis
from .lightset_solve import ALPHA as _ALPHA
from .lightset_solve import GAMMA as _GAMMA
from .lightset_solve import LOGN as _LOGN
from .lightset_solve import RHO as _RHO
from .lightset_solve import SHARED as _SHARED
from .lightset_solve import SIGMA as _SIGMA

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from .sphere_refine import SphereModel

#: ``(lights (K, 3), intensities (K, 3), shared)``: a fit's state (:mod:`.lightset_solve`).
State = tuple[np.ndarray, np.ndarray, np.ndarray]

__all__ = ["residual_norms", "set_residuals", "inconsistent_pixels", "grown"]


def residual_norms(
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    name: str,
    state: State,
    encoded: bool,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Per image and pixel, :math:`|r_{kp}|` (RGB norm) and :math:`\max(0, L_k\cdot N_p)`.

    The model is the module's: :math:`m = I_k(\rho\, d + \sigma\, s) + \alpha`, encoded as
    :math:`m^{1/\gamma}` when ``encoded``, d and s the family's lobes at its shape slot.
    """
    lights, intensities, shared = state
    residual = np.empty(values.shape[:2], np.float32)  # image by image, a channel at a time
    d = np.empty(values.shape[:2], np.float32)
    slot = float(np.exp(shared[_LOGN]))
    for k in range(len(lights)):
        d[k] = np.clip(normals @ lights[k], 0, None)
        diffuse, lobe = family_basis(name, lights[k], normals, view, slot)
        # per channel on (P,) arrays: numpy's loops over a last axis of 3 cost 4x more; the
        # same operations in the same order, so the same numbers
        rho, sigma = intensities[k] * shared[_RHO], intensities[k] * shared[_SIGMA]
        total: Any = None  # the sum of the channels so far (an array after the first)
        for c in range(3):
            m = rho[c] * diffuse + shared[_ALPHA][c]
            if lobe is not None:
                m += sigma[c] * lobe
            if encoded:
                m = np.power(np.clip(m, 1e-9, None), 1.0 / shared[_GAMMA])
            square = (values[k, :, c] - m) ** 2
            total = square if total is None else total + square
        residual[k] = np.sqrt(total)
    return residual, d


def set_residuals(
    values: np.ndarray, normals: np.ndarray, view: np.ndarray, fit: dict[str, Any]
) -> np.ndarray:
    """The RGB norm of the residual of a fit (:func:`~photofit.fit.lightset.fit_set`) at each
    image's pixels.

    Parameters
    ----------
    values : (K, P, 3) array
        The values ``fit`` was fitted to (encoded ones when it estimated the gamma).
    normals, view : (P, 3) arrays
    fit : dict
        :func:`~photofit.fit.lightset.fit_set`'s result.

    Returns
    -------
    (K, P) float32 array
    """
    values = np.asarray(values, np.float32)
    if values.ndim == 2:
        values = values[None]
    shared = np.zeros(_SHARED)
    shared[_RHO], shared[_SIGMA], shared[_ALPHA] = fit["rho"], fit["sigma"], fit["alpha"]
    shared[_LOGN], shared[_GAMMA] = np.log(fit["shininess"]), fit["gamma"]
    state = (np.asarray(fit["lights"]), np.asarray(fit["intensities"]), shared)
    return residual_norms(
        values,
        np.asarray(normals, float),
        np.asarray(view, float),
        fit["model"],
        state,
        fit["fit_gamma"],
    )[0]


def inconsistent_pixels(
    values: np.ndarray,
    used: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    name: str,
    state: State,
    encoded: bool,
    limit: float = 4.0,
) -> np.ndarray:
    r"""Pixels the fit misses in most of the images where they are lit.

    Per pixel p, the median over the images that light it (:math:`L_k\cdot N_p > 0.1`) of
    :math:`|r_{kp}| / s`, with :math:`s` = 1.4826 MAD of all lit residuals; above ``limit``
    the pixel is not the sphere's (a highlight misfit or noise moves with the light, an
    occluder does not).
    """
    residual, d = residual_norms(values, normals, view, name, state, encoded)
    lit = used & (d > 0.1)
    if lit.sum() < 100:
        return np.zeros(values.shape[1], bool)
    scale = 1.4826 * np.median(residual[lit]) + 1e-12
    # the median of each pixel's lit scores: sorted with the unlit ones last (np.nanmedian's
    # value, without its masked-array sort)
    ordered = np.sort(np.where(lit, residual / np.float32(scale), np.float32(np.inf)), axis=0)
    lit_count = lit.sum(axis=0)
    columns = np.arange(values.shape[1])
    low = ordered[np.maximum(lit_count - 1, 0) // 2, columns]
    high = ordered[lit_count // 2, columns]
    median = np.where(lit_count >= 2, (low + high) / np.float32(2), 0.0)
    return median > limit


def grown(rejected: np.ndarray, sphere: SphereModel, iterations: int = 2) -> np.ndarray:
    """``rejected`` grown by ``iterations`` pixels in the image: an occluder's edge pixels,
    part covered, are wrong by less than the rejection's limit, and pull a refined sphere."""
    from scipy import ndimage  # start-up cost: SciPy's ndimage, only for rejected pixels

    if not rejected.any():
        return rejected
    rows, cols = np.divmod(sphere.pixels, sphere.camera.width)
    image = np.zeros(sphere.camera.shape, bool)
    image[rows[rejected], cols[rejected]] = True
    return ndimage.binary_dilation(image, iterations=iterations)[rows, cols]
