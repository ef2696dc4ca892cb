r"""A cheap screen of the glTF family after an unstructured Phong fit.

Under ``"auto"`` the microfacet families are fitted only where Phong's residuals are
structured (:mod:`photofit.fit.select`). pyrender's metallic-roughness shader
(:mod:`photofit.lobes.gltf`) differs from Phong by less than the 8x8-block structure test can
see on a noisy capture, yet far more than BIC can: on the standard matrix's 16-bit pyrender-pbr
spheres the glTF family's BIC is below Phong's on 18 of 18, and on the 9 whose Phong residuals
look like noise it was never fitted. The screen asks the pixels directly, at a cost of one
basis evaluation per grid point and no Levenberg-Marquardt: with Phong's fitted light L held,

.. math::

    \mathrm{RSS}_f(q) = \min_{\rho_c, a_c, \sigma_c \ge 0}
    \sum_{p, c} \left(I_{pc} - \rho_c d_p - a_c - \sigma_c s_p(q)\right)^2

for Phong at its fitted exponent and for glTF on a log grid of its slot :math:`q = 1/\alpha`
(:data:`GRID` points over [1, 1000], then :data:`FINE` points between the best one's
neighbours), the linear coefficients in closed form (the fitter's bounded normal equations).
Both models have the same number of parameters, so the lower RSS is the lower BIC; glTF is
fitted in full when its screened RSS is below Phong's, which holds glTF's light at Phong's
(a handicap for glTF: Phong's light is Phong's optimum). At most :data:`MAX_PIXELS` pixels,
evenly strided.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..model import SHININESS_RANGE
from .refine import _basis, _linear_solve

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from .refine import ShadingFit

__all__ = ["SCREENED", "GRID", "FINE", "MAX_PIXELS", "screen", "screened"]

#: The families screened (fitted when they beat Phong's RSS at Phong's light).
SCREENED = ("gltf",)
#: Coarse log grid of the slot over SHININESS_RANGE, then fine points between the neighbours.
GRID = 13
FINE = 7
#: Pixels used (evenly strided).
MAX_PIXELS = 4096


def _rss(values, d, s):
    """The bounded linear solve's RSS (:func:`photofit.fit.refine._linear_solve`), by the
    3x3 normal equations of all channels at once when no coefficient is negative there (the
    bounded optimum is then the unbounded one), else by the bounded solve."""
    rows = np.stack([d, np.ones_like(d), s])
    gram, moments = rows @ rows.T, rows @ values
    try:
        x = np.linalg.solve(gram, moments)
    except np.linalg.LinAlgError:
        x = None
    if x is None or np.any(x < 0):
        return _linear_solve(values, d, s, None, rss_only=True)
    return float(np.sum(values * values) - np.sum(x * moments))


def screen(
    phong: ShadingFit,
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    family: str = "gltf",
) -> dict:
    """Phong's RSS and ``family``'s best RSS at Phong's light (module docstring).

    Parameters
    ----------
    phong : photofit.fit.refine.ShadingFit
        Phong's fit (its light and n are used).
    values, normals, view : (P, 3) arrays
        The fitted pixels.
    family : str
        A registry family with a specular lobe.

    Returns
    -------
    dict
        ``phong_rss``, ``rss``, ``slot`` (the family's best slot on the grid) and ``ratio``
        (``rss / phong_rss``; below 1: the family beats Phong).
    """
    step = max(1, len(values) // MAX_PIXELS)
    v, n, w = values[::step], normals[::step], view[::step]
    light = phong.light_direction
    phong_rss = _rss(v, *_basis(light, n, w, phong.shininess, "phong"))

    def rss(slot):
        return _rss(v, *_basis(light, n, w, float(slot), family))

    coarse = np.geomspace(*SHININESS_RANGE, GRID)
    totals = [rss(q) for q in coarse]
    k = int(np.argmin(totals))
    fine = np.geomspace(coarse[max(k - 1, 0)], coarse[min(k + 1, GRID - 1)], FINE)
    best = min([(rss(q), q) for q in fine] + [(totals[k], coarse[k])])
    ratio = best[0] / phong_rss if phong_rss > 0 else np.inf
    return {
        "phong_rss": float(phong_rss),
        "rss": float(best[0]),
        "slot": float(best[1]),
        "ratio": float(ratio),
    }


def screened(
    not_fitted: dict, phong: ShadingFit, values: np.ndarray, normals: np.ndarray, view: np.ndarray
) -> dict:
    """``not_fitted`` (family -> reason, :func:`photofit.fit.select.families_not_fitted`)
    without the :data:`SCREENED` families that beat Phong in :func:`screen`; those still left
    out have the screen's figure added to their reason."""
    kept = dict(not_fitted)
    for family in SCREENED:
        if family in kept:
            result = screen(phong, values, normals, view, family)
            if result["ratio"] < 1.0:
                del kept[family]
            else:
                kept[family] += (
                    f"; screened at Phong's light: its best RSS {result['ratio']:.4g}x Phong's"
                )
    return kept
