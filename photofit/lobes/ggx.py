r"""GGX (Trowbridge-Reitz) microfacet lobe with Smith masking-shadowing (Cook-Torrance).

.. math::

    D(c) = \frac{\alpha^2}{\pi\,(c^2(\alpha^2 - 1) + 1)^2}, \qquad
    G_1(c) = \frac{2}{1 + \sqrt{1 + \alpha^2 (1 - c^2)/c^2}},

assembled by :mod:`photofit.lobes.cook_torrance` (s = D G1(N.V) G1(N.L) F / (4 N.V),
divided by its peak F0/(4 pi alpha^2)). With
:math:`k = c^2(\alpha^2-1)+1` and :math:`q = \sqrt{1 + \alpha^2(1-c^2)/c^2}`:
:math:`\partial D/\partial c = -4\alpha^2 c(\alpha^2-1)/(\pi k^3)`,
:math:`\partial D/\partial\alpha = 2\alpha (k - 2\alpha^2 c^2)/(\pi k^3)`,
:math:`\partial G_1/\partial c = 2\alpha^2 / ((1+q)^2 q c^3)`,
:math:`\partial G_1/\partial\alpha = -2\alpha (1-c^2) / ((1+q)^2 q c^2)`.
These are Mitsuba 3's ``microfacet`` conventions for ``distribution="ggx"`` (pinned against
its renders in tests/test_mitsuba.py). alpha in [0.001, 1], searched on a log scale (the
fitter's slot is 1/alpha).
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
    a2 = alpha * alpha
    k = c * c * (a2 - 1.0) + 1.0
    k3 = k * k * k
    return (
        a2 / (np.pi * k * k),
        -4.0 * a2 * c * (a2 - 1.0) / (np.pi * k3),
        2.0 * alpha * (k - 2.0 * a2 * c * c) / (np.pi * k3),
    )


@njit(cache=True, inline="always")
def smith_g1(c, alpha):
    """``(G1, dG1/dc, dG1/dalpha)`` for 0 < c <= 1."""
    tan2 = (1.0 - c * c) / (c * c)
    q = np.sqrt(1.0 + alpha * alpha * tan2)
    w = 2.0 / ((1.0 + q) * (1.0 + q) * q)
    return 2.0 / (1.0 + q), w * alpha * alpha / (c * c * c), -w * alpha * tan2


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
    "ggx",
    "specular",
    3,
    (Parameter("alpha", (0.001, 1.0), "log", -1.0),),
    brdf_scale=peak,
    summary="Cook-Torrance, GGX D, Smith G, dielectric Fresnel (Mitsuba roughplastic)",
    diffuse="coated",
)
