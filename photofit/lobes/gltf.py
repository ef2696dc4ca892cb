r"""The glTF metallic-roughness dielectric's specular lobe, as pyrender's shader evaluates it.

pyrender's ``mesh.frag`` (the glTF 2.0 sample viewer's conventions, Karis' Unreal Engine 4
remapping of Smith's G for analytic lights) shades a directional light with perceptual
roughness :math:`r` as

.. math::

    s = \frac{F(V\cdot H)\, G(n_l, n_v)\, D(N\cdot H)\, n_l}{4\, n_l n_v + 0.001}, \qquad
    D(c) = \frac{\alpha^2}{\pi\,(c^2(\alpha^2 - 1) + 1)^2},\quad \alpha = r^2,

    G = g(n_l)\, g(n_v),\quad g(x) = \frac{x}{x(1-k) + k},\quad k = \frac{(r + 1)^2}{8},
    \qquad F(c) = F_0 + (1 - F_0)(1 - c)^5,\ F_0 = 0.04,

with :math:`n_l = \mathrm{clamp}(N\cdot L, 0.001, 1)` and
:math:`n_v = \mathrm{clamp}(|N\cdot V|, 0.001, 1)` (so the lobe is not exactly 0 in attached
shadow: the shader's clamp, kept). Its diffuse term is :math:`(1 - F(V\cdot H))\, c_{diff}
\, n_l/\pi`: with an orthographic camera :math:`V\cdot H` is one number per image, so it is
the Lambert lobe up to a constant the diffuse coefficient absorbs (the family is fitted with
Lambert). The specular's clamps are kept; the diffuse's are not: pyrender's diffuse keeps
:math:`0.001\,c_{diff}/\pi` in attached shadow, a step at the terminator that Lambert and one
constant ambient cannot follow. On noise-free pyrender-pbr captures it tilts the fitted light by
about 0.03° (0.0001° with that clamp taken out of pyrender's shader; session 10's D2 study); no
real surface has it, so the fitter does not model it. The value is divided by its peak
:math:`s_0 = F_0/(4.001\,\pi\alpha^2)` (at
:math:`N = H = V = L`), so the coefficient is the highlight's height. The fitter's shape slot
is :math:`q = 1/\alpha` (:math:`\alpha` = pyrender's ``roughnessFactor`` squared).

Derivatives. With :math:`Q = n_l/(4 n_l n_v + \epsilon)`,
:math:`\partial Q/\partial n_l = \epsilon/(4 n_l n_v + \epsilon)^2`,
:math:`\partial g/\partial x = k/(x(1-k)+k)^2`, :math:`\partial g/\partial k =
-x(1-x)/(x(1-k)+k)^2`, :math:`dk/d\alpha = (r+1)/(8r)`; :math:`n_l` moves with the light as
:math:`tn_i` (0 where clamped), :math:`N\cdot H` as in :func:`photofit.lobes.blinn.half_cosine`
and :math:`V\cdot H = |L+V|/2` as :math:`vt_i/(2|L+V|)`. Then
:math:`\partial s/\partial\log q = -\alpha\,\partial s/\partial\alpha - 2 s` (the peak's
:math:`\alpha^{-2}`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._fresnel import schlick_fresnel
from .blinn import half_cosine
from .ggx import distribution
from .registry import Lobe, Parameter

__all__ = ["LOBE", "F0", "EPSILON", "peak", "value_and_derivatives"]

#: pyrender's dielectric normal-incidence reflectance (its ``min_roughness``, 0.04).
F0 = 0.04
#: The shader's guard in the denominator, 4 n_l n_v + 0.001.
EPSILON = 0.001
#: The shader's floor of n_l and n_v.
FLOOR = 0.001


@njit(cache=True)
def peak(alpha):
    """The raw lobe's peak s0 = F0 / ((4 + EPSILON) pi alpha^2), the registry value's unit."""
    return F0 / ((4.0 + EPSILON) * np.pi * alpha * alpha)


@njit(cache=True, inline="always")
def _masking(x, k):
    """``(g, dg/dx, dg/dk)`` of g(x) = x / (x (1 - k) + k)."""
    den = x * (1.0 - k) + k
    return x / den, k / (den * den), -x * (1.0 - x) / (den * den)


@njit(cache=True, inline="always")
def value_and_derivatives(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, sharpness):
    """``(s, ds/de1, ds/de2, ds/dlog(1/alpha))`` (see the module)."""
    raw_nl = nx * lx + ny * ly + nz * lz
    nl = min(max(raw_nl, FLOOR), 1.0)
    moves = 1.0 if FLOOR < raw_nl < 1.0 else 0.0
    nv = min(max(abs(nx * vx + ny * vy + nz * vz), FLOOR), 1.0)
    alpha = 1.0 / sharpness
    r = np.sqrt(alpha)
    k = (r + 1.0) * (r + 1.0) / 8.0
    dk_da = (r + 1.0) / (8.0 * r)
    raw_c, dc1, dc2, length = half_cosine(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2)
    c = min(max(raw_c, 0.0), 1.0)
    c_moves = 1.0 if 0.0 < raw_c < 1.0 else 0.0
    d, d_dc, d_da = distribution(c, alpha)
    f, f_dc = schlick_fresnel(0.5 * length, F0)
    gl, gl_dx, gl_dk = _masking(nl, k)
    gv, _, gv_dk = _masking(nv, k)
    den = 4.0 * nl * nv + EPSILON
    q = nl / den
    q_dx = EPSILON / (den * den)
    unit = 1.0 / peak(alpha)
    s = f * gl * gv * d * q * unit
    # d/dn_l of gl * q, and what moves with the light (n_l, N.H, V.H)
    dnl = moves * (gl_dx * q + gl * q_dx) * f * gv * d
    dc = c_moves * f * gl * gv * d_dc * q
    dvh = f_dc * gl * gv * d * q
    ds1 = unit * (dnl * tn1 + dc * dc1 + dvh * vt1 / (2.0 * length))
    ds2 = unit * (dnl * tn2 + dc * dc2 + dvh * vt2 / (2.0 * length))
    ds_da = unit * f * q * (gl * gv * d_da + (gl_dk * gv + gl * gv_dk) * dk_da * d)
    return s, ds1, ds2, -alpha * ds_da - 2.0 * s


LOBE = Lobe(
    "gltf",
    "specular",
    5,
    (Parameter("alpha", (0.001, 1.0), "log", -1.0),),
    brdf_scale=peak,
    summary="glTF metallic-roughness dielectric as pyrender shades it: GGX D "
    "(alpha = roughness^2), Schlick-Smith G (k = (roughness + 1)^2 / 8), "
    "Schlick F (F0 0.04)",
    diffuse="lambert",
)
