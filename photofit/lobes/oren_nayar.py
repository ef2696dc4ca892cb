r"""Oren-Nayar's rough diffuse lobe (the qualitative model), roughness :math:`\sigma` (radians).

.. math::

    d = \max(N\cdot L, 0)\left(A + B\,\frac{\max(0, g)}{\max(N\cdot L, N\cdot V)}\right),
    \quad g = L\cdot V - (N\cdot L)(N\cdot V),

    A = 1 - \frac{0.5\sigma^2}{\sigma^2 + 0.33}, \qquad B = \frac{0.45\sigma^2}{\sigma^2 + 0.09},

the usual form of :math:`\max(0, \cos(\phi_i - \phi_o)) \sin\alpha \tan\beta` (:math:`g` is
:math:`\sin\theta_i \sin\theta_o \cos\Delta\phi`). Derivatives, with :math:`m = \max(N\cdot L,
N\cdot V)`: :math:`\partial g/\partial e_i = vt_i - tn_i (N\cdot V)`,
:math:`\partial m/\partial e_i = tn_i [N\cdot L \ge N\cdot V]`,
:math:`A' = -0.33\sigma/(\sigma^2 + 0.33)^2`, :math:`B' = 0.081\sigma/(\sigma^2 + 0.09)^2`.
This is the *qualitative* model of Oren and Nayar (1994, "Generalization of Lambert's
reflectance model", SIGGRAPH, section 4.4), not the full one: no interreflection term,
and the full model's :math:`C_2` and :math:`C_3` terms replaced by the constant :math:`B`
(the "simplified" form renderers use). Its BRDF is
:math:`(\rho/\pi)(A + B \max(0,\cos\Delta\phi) \sin\alpha \tan\beta)`, so with the
diffuse coefficient :math:`\rho` the registry value is that BRDF times :math:`\pi N\cdot L`
(``brdf_scale`` :math:`1/\pi`).

sigma (radians, the standard deviation of the V-cavities' slope angle) is in [0, 1];
:math:`\sigma = 0` is Lambert. The single-image fitter searches it on a log scale through its
shape slot :math:`q = 1/\sigma` (``slot_power`` -1, as a microfacet alpha), so the fitter's
sigma is in [0.001, 1]; the dispatch (:func:`photofit.lobes.dispatch.diffuse_lobe`) gives the
slot derivative :math:`\partial d/\partial\ln q = -\sigma\,\partial d/\partial\sigma`.
"""

from __future__ import annotations

from numba import njit

from .registry import Lobe, Parameter

__all__ = ["LOBE", "value_and_derivatives"]


@njit(cache=True, inline="always")
def value_and_derivatives(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, sigma):
    """``(d, dd/de1, dd/de2, dd/dsigma)``."""
    nl = nx * lx + ny * ly + nz * lz
    if not nl > 0.0:
        return 0.0, 0.0, 0.0, 0.0
    nv = nx * vx + ny * vy + nz * vz
    s2 = sigma * sigma
    a = 1.0 - 0.5 * s2 / (s2 + 0.33)
    b = 0.45 * s2 / (s2 + 0.09)
    da = -0.33 * sigma / ((s2 + 0.33) * (s2 + 0.33))
    db = 0.081 * sigma / ((s2 + 0.09) * (s2 + 0.09))
    g = (vx * lx + vy * ly + vz * lz) - nl * nv
    m = max(nl, nv)
    if g > 0.0 and m > 0.0:
        ratio = g / m
        light_side = 1.0 if nl >= nv else 0.0
        dr1 = ((vt1 - tn1 * nv) * m - g * tn1 * light_side) / (m * m)
        dr2 = ((vt2 - tn2 * nv) * m - g * tn2 * light_side) / (m * m)
        return (
            nl * (a + b * ratio),
            tn1 * (a + b * ratio) + nl * b * dr1,
            tn2 * (a + b * ratio) + nl * b * dr2,
            nl * (da + db * ratio),
        )
    return nl * a, tn1 * a, tn2 * a, nl * da


LOBE = Lobe(
    "oren-nayar",
    "diffuse",
    2,
    (Parameter("sigma", (0.0, 1.0), "log", -1.0),),
    brdf_scale=1.0 / 3.141592653589793,
    summary="Oren-Nayar (qualitative): rough diffuse with roughness sigma",
)
