r"""Diffuse substrate under a smooth dielectric coating (a plastic), Fresnel-weighted Lambert.

.. math::

    d = (1 - F(N\cdot L))\,(1 - F(N\cdot V))\, \max(N\cdot L, 0),

F the exact dielectric reflectance at the coating's relative index :math:`\eta` (a run-time
argument, :mod:`photofit.coating`; default :data:`~photofit.lobes._fresnel.MITSUBA_ETA`,
:mod:`photofit.lobes._fresnel`). Light enters through the coating, scatters in the substrate
and leaves through it; the constant :math:`1/(\eta^2 (1 - F_{dr}))` of Mitsuba's ``plastic``
is absorbed by the diffuse coefficient. Mitsuba's ``roughplastic`` replaces :math:`1 - F` by
a rough interface's transmittance, tabulated per alpha: equal at small alpha, slightly
different at alpha 0.4 (the limit of this lobe on those spheres). Derivatives:
:math:`\partial d/\partial e_i = [N\cdot L > 0]\,(1 - F(N\cdot V))\,
((1 - F(N\cdot L)) - F'(N\cdot L)\, N\cdot L)\, tn_i`. No nonlinear parameters.
"""

from __future__ import annotations

from numba import njit

from ._fresnel import dielectric_fresnel
from .registry import Lobe

__all__ = ["LOBE", "value_and_derivatives"]


@njit(cache=True, inline="always")
def value_and_derivatives(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, eta):
    """``(d, dd/de1, dd/de2)`` at relative index ``eta``."""
    nl = nx * lx + ny * ly + nz * lz
    if not nl > 0.0:
        return 0.0, 0.0, 0.0
    fv, _ = dielectric_fresnel(nx * vx + ny * vy + nz * vz, eta)
    fl, dfl = dielectric_fresnel(nl, eta)
    slope = (1.0 - fv) * ((1.0 - fl) - dfl * nl)
    return (1.0 - fv) * (1.0 - fl) * nl, slope * tn1, slope * tn2


LOBE = Lobe(
    "coated",
    "diffuse",
    1,
    (),
    brdf_scale=1.0 / 3.141592653589793,
    summary="coated plastic: Fresnel-weighted Lambert (1 - F_l)(1 - F_v) max(L.N, 0)",
)
