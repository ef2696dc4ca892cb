r"""The microfacet families in the single-image fitter: Cook-Torrance GGX and Beckmann, and
glTF (pyrender's metallic-roughness GGX, :mod:`photofit.lobes.gltf`, beside Lambert).

They are fitted by the same separable machinery as the notes' Phong
(:mod:`photofit.fit.refine`): per channel the model is

.. math::

    m_c = \rho_c\, d + \alpha_c + \sigma_c\, \tilde s, \qquad
    d = T(N\cdot L)\, T(N\cdot V) \max(N\cdot L, 0) \ \text{(rough-coated; or Lambert)},

:math:`\tilde s` the peak-normalised Cook-Torrance lobe (:mod:`photofit.lobes.cook_torrance`)
and T the rough coating's transmittance at the same alpha (:mod:`photofit.lobes.rough_coated`:
Mitsuba's rough plastic), linear in :math:`\rho, \alpha, \sigma` (solved in closed form,
bounded at 0) and nonlinear in L and the roughness, refined by Levenberg-Marquardt with the
registry's analytic Jacobian (:func:`photofit.fit.kernels.lobe_with_derivatives`; the diffuse
lobe's alpha derivative is the basis' ninth column). The fitter's shape slot is the sharpness
:math:`q = 1/\alpha` on a log scale (so :math:`\alpha \in [0.001, 1]`); the JSON's
``shininess`` block holds q, and :func:`roughness_block` adds the ``roughness`` block in
alpha. The physical specular reflectance is :math:`k_s = \sigma / s_0` with the lobe's
peak :math:`s_0` (``brdf_scale``: :math:`F_0/(4\pi\alpha^2)` for Cook-Torrance;
``ks_physical``, relative to the light's radiance scale). F, F0 and the rough-coated diffuse's
transmittance are those of the coating's given index of refraction (:mod:`photofit.coating`; the
block's ``ior``, the GGX and Beckmann families only: glTF's Fresnel is Schlick's with F0 0.04).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

from ..coating import current_ior
from ..lobes import FAMILIES, family_lobe

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from ..lobes.registry import Lobe, Parameter

__all__ = ["MICROFACET_FAMILIES", "is_microfacet", "roughness_block"]

#: Fitter families with a microfacet lobe.
MICROFACET_FAMILIES = tuple(
    name for name, (specular, _) in FAMILIES.items() if specular in ("ggx", "beckmann", "gltf")
)


def is_microfacet(family: str) -> bool:
    return family in MICROFACET_FAMILIES


def roughness_block(data: dict[str, Any], family: str) -> dict[str, Any]:
    """Add ``roughness`` (alpha, its std and 95% interval, the diffuse lobe) to a fit's data
    whose ``shininess`` block holds the slot 1/alpha; a no-op for other families."""
    if not is_microfacet(family) or "shininess" not in data:
        return data
    lobe = cast("Lobe", family_lobe(family))  # a microfacet family: a specular lobe
    shape = cast("Parameter", lobe.shape)  # with its roughness slot
    block = data["shininess"]
    alpha = float(shape.from_slot(block["value"]))
    low, high = (float(shape.from_slot(v)) for v in block["ci95"])
    relative = None if block.get("std") is None else block["std"] / block["value"]
    roughness = {
        "alpha": alpha,
        "std": None if relative is None else alpha * relative,
        "ci95": [min(low, high), max(low, high)],
        "distribution": lobe.name,
        "diffuse": FAMILIES[family][1],
        "note": "shininess holds the fitter's slot 1/alpha",
    }
    if lobe.name in ("ggx", "beckmann"):  # the dielectric Fresnel's, as given
        roughness["ior"] = current_ior()
    if "at_bound" in block:
        roughness["at_bound"] = {"lower": "upper", "upper": "lower"}[block["at_bound"]]
    specular = data.get("specular_rgb", {}).get("value")
    if specular is not None:
        peak = lobe.scale_at(alpha)
        roughness["ks_physical_rgb"] = [float(v) / peak for v in specular]
    data["roughness"] = roughness
    return data
