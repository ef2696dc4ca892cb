r"""The notes' Phong lobe, :math:`s = \max(R\cdot V, 0)^n`, :math:`R = 2(N\cdot L)N - L`.

The value is :func:`photofit.model.specular_scalar` (zero where :math:`L\cdot N \le 0`). With
the light moved by tangent angles, :math:`L' = L + t_1 e_1 + t_2 e_2` (:math:`tn_i = N\cdot t_i`,
:math:`vt_i = V\cdot t_i`):

.. math::

    \frac{\partial (R\cdot V)}{\partial e_i} = 2\, tn_i (N\cdot V) - vt_i, \qquad
    \frac{\partial s}{\partial e_i} = \frac{n s}{R\cdot V}
        \frac{\partial (R\cdot V)}{\partial e_i}, \qquad
    \frac{\partial s}{\partial \log n} = n s \ln (R\cdot V).

n in [1, 1000] on a log scale (the fitter's slot itself). Energy: at normal incidence the lobe
reflects exactly what it receives with :math:`k_{sp} = (n + 2)/(2\pi)`; the notes' lobe has no
:math:`N\cdot L` factor, so at grazing incidence no fixed :math:`k_{sp}` conserves energy (with
that k_sp: 1.22 at 60 degrees for n = 1, 1.12 at 85 degrees for n = 100).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..model import specular_scalar
from .registry import Lobe, Parameter

__all__ = ["LOBE", "value_and_derivatives"]


@njit(cache=True, inline="always")
def value_and_derivatives(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, n):
    """``(s, ds/de1, ds/de2, ds/dlog n)``."""
    s = specular_scalar(lx, ly, lz, nx, ny, nz, vx, vy, vz, n)
    if s > 0.0:
        n_dot_v = nx * vx + ny * vy + nz * vz
        cos_beta = 2.0 * (nx * lx + ny * ly + nz * lz) * n_dot_v - (vx * lx + vy * ly + vz * lz)
        factor = n * s / cos_beta
        return (
            s,
            factor * (2.0 * tn1 * n_dot_v - vt1),
            factor * (2.0 * tn2 * n_dot_v - vt2),
            n * s * np.log(cos_beta),
        )
    return s, 0.0, 0.0, 0.0


LOBE = Lobe(
    "phong",
    "specular",
    1,
    (Parameter("n", (1.0, 1000.0), "log", 1.0),),
    brdf_scale=lambda n: (n + 2.0) / (2.0 * np.pi),
    summary="Phong: max(R.V, 0)^n (the notes)",
    diffuse="lambert",
)
