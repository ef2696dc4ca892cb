r"""Lambert's diffuse lobe, the notes' :math:`d = \max(L\cdot N, 0)`.

The value is :func:`photofit.model.diffuse_scalar` (the formula lives there). Moving the light
by tangent angles, :math:`L' = L + t_1 e_1 + t_2 e_2`, gives
:math:`\partial d/\partial e_i = [L\cdot N > 0]\, t_i\cdot N`. No nonlinear parameters.
BRDF :math:`f = \rho/\pi`, so the hemispherical reflectance of :math:`d/\pi` is exactly 1.
"""

from __future__ import annotations

from numba import njit

from ..model import diffuse_scalar
from .registry import Lobe

__all__ = ["LOBE", "value_and_derivatives"]


@njit(cache=True, inline="always")
def value_and_derivatives(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2):
    """``(d, dd/de1, dd/de2)``."""
    d = diffuse_scalar(lx, ly, lz, nx, ny, nz)
    lit = 1.0 if nx * lx + ny * ly + nz * lz > 0.0 else 0.0
    return d, lit * tn1, lit * tn2


LOBE = Lobe(
    "lambert",
    "diffuse",
    0,
    (),
    brdf_scale=1.0 / 3.141592653589793,
    summary="Lambert: d = max(L.N, 0) (the notes)",
)
