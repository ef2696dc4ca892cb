r"""Blinn-Phong's half-vector lobe, :math:`s = \max(N\cdot H, 0)^n`, :math:`H = (L+V)/|L+V|`.

The value is :func:`photofit.model.blinn_scalar` (zero where :math:`L\cdot N \le 0`). With
:math:`|L + V| = \sqrt{2 + 2 V\cdot L}` and the light moved by tangent angles,

.. math::

    \frac{\partial (N\cdot H)}{\partial e_i} = \frac{tn_i - (N\cdot H)\, vt_i / |L+V|}{|L+V|},
    \qquad \frac{\partial s}{\partial e_i} = \frac{n s}{N\cdot H}
        \frac{\partial (N\cdot H)}{\partial e_i}, \qquad
    \frac{\partial s}{\partial \log n} = n s \ln (N\cdot H).

n in [1, 1000] on a log scale. Energy: at normal incidence the lobe reflects exactly what it
receives with :math:`k_{sp} = (n+2)(n+4)/(8\pi(2^{-n/2} + n))`. Like the notes' Phong it has
no :math:`N\cdot L` factor, so at grazing incidence no fixed :math:`k_{sp}` conserves energy.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..model import blinn_scalar
from .registry import Lobe, Parameter

__all__ = ["LOBE", "value_and_derivatives", "half_cosine"]


@njit(cache=True, inline="always")
def half_cosine(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2):
    """``(N.H, d(N.H)/de1, d(N.H)/de2, |L + V|)``, shared with the microfacet lobes."""
    length = np.sqrt(max(2.0 + 2.0 * (vx * lx + vy * ly + vz * lz), 1e-300))
    c = ((nx * lx + ny * ly + nz * lz) + (nx * vx + ny * vy + nz * vz)) / length
    return c, (tn1 - c * vt1 / length) / length, (tn2 - c * vt2 / length) / length, length


@njit(cache=True, inline="always")
def value_and_derivatives(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, n):
    """``(s, ds/de1, ds/de2, ds/dlog n)``."""
    s = blinn_scalar(lx, ly, lz, nx, ny, nz, vx, vy, vz, n)
    if s > 0.0:
        c, dc1, dc2, _ = half_cosine(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2)
        factor = n * s / c
        return s, factor * dc1, factor * dc2, n * s * np.log(c)
    return s, 0.0, 0.0, 0.0


LOBE = Lobe(
    "blinn",
    "specular",
    2,
    (Parameter("n", (1.0, 1000.0), "log", 1.0),),
    brdf_scale=lambda n: (n + 2.0) * (n + 4.0) / (8.0 * np.pi * (2.0 ** (-n / 2.0) + n)),
    summary="Blinn-Phong: max(N.H, 0)^n",
    diffuse="lambert",
)
