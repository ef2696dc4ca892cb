r"""Beckmann microfacet lobe with Smith masking-shadowing (Cook-Torrance).

.. math::

    D(c) = \frac{\exp(-(1 - c^2)/(c^2\alpha^2))}{\pi \alpha^2 c^4}, \qquad
    G_1(c) = \begin{cases} \dfrac{3.535 b + 2.181 b^2}{1 + 2.276 b + 2.577 b^2} & b < 1.6 \\
        1 & b \ge 1.6 \end{cases}, \quad b = \frac{c}{\alpha\sqrt{1 - c^2}}

(Walter et al.'s rational approximation of Beckmann's Smith G1, which Mitsuba 3 uses),
assembled by :mod:`photofit.lobes.cook_torrance` (divided by its peak). Derivatives:
:math:`\partial \ln D/\partial c = 2/(c^3\alpha^2) - 4/c`,
:math:`\partial \ln D/\partial\alpha = 2(1-c^2)/(c^2\alpha^3) - 2/\alpha`,
:math:`\partial b/\partial c = 1/(\alpha (1-c^2)^{3/2})`, :math:`\partial b/\partial\alpha =
-b/\alpha`. alpha in [0.001, 1], searched on a log scale (the fitter's slot is 1/alpha).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .cook_torrance import combine, peak
from .registry import Lobe, Parameter

__all__ = ["LOBE", "distribution", "smith_g1", "value_and_derivatives"]


@njit(cache=True, inline="always")
def distribution(c, alpha):
    """``(D, dD/dc, dD/dalpha)``."""
    c2, a2 = c * c, alpha * alpha
    d = np.exp(-(1.0 - c2) / (c2 * a2)) / (np.pi * a2 * c2 * c2)
    return (
        d,
        d * (2.0 / (c2 * c * a2) - 4.0 / c),
        d * (2.0 * (1.0 - c2) / (c2 * a2 * alpha) - 2.0 / alpha),
    )


@njit(cache=True, inline="always")
def smith_g1(c, alpha):
    """``(G1, dG1/dc, dG1/dalpha)`` for 0 < c <= 1."""
    sin2 = 1.0 - c * c
    if sin2 <= 0.0:
        return 1.0, 0.0, 0.0
    b = c / (alpha * np.sqrt(sin2))
    if b >= 1.6:
        return 1.0, 0.0, 0.0
    num = 3.535 * b + 2.181 * b * b
    den = 1.0 + 2.276 * b + 2.577 * b * b
    dg_db = ((3.535 + 4.362 * b) * den - num * (2.276 + 5.154 * b)) / (den * den)
    return num / den, dg_db / (alpha * sin2 * np.sqrt(sin2)), -dg_db * b / alpha


@njit(cache=True, inline="always")
def value_and_derivatives(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, sharpness, eta):
    """``(s, ds/de1, ds/de2, ds/dlog(1/alpha))``, F the dielectric at relative index eta (the
    coating's, :mod:`photofit.coating`)."""
    return combine(
        distribution,
        smith_g1,
        lx,
        ly,
        lz,
        nx,
        ny,
        nz,
        vx,
        vy,
        vz,
        tn1,
        tn2,
        vt1,
        vt2,
        sharpness,
        -1.0,
        eta,
    )


LOBE = Lobe(
    "beckmann",
    "specular",
    4,
    (Parameter("alpha", (0.001, 1.0), "log", -1.0),),
    brdf_scale=peak,
    summary="Cook-Torrance, Beckmann D, Smith G (Walter's G1), dielectric Fresnel",
    diffuse="coated",
)
