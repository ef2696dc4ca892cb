r"""Mitsuba BSDFs standing in for a notes material (the benchmark matrix's ``mitsuba`` renderer).

The matrix describes materials in the notes' terms (:class:`photofit.model.Material`); Mitsuba
renders them with its own BSDFs:

* :math:`k_{sp} = 0`: ``diffuse`` with reflectance :math:`\rho = k_d C_s` under irradiance
  :math:`E = \pi I_i`, in a constant environment :math:`L_e = I_a k_a / k_d`: exactly the notes'
  Lambert, :math:`I_i k_d C_s \max(N\cdot L, 0) + I_a k_a C_s`, rendered by another renderer;
* :math:`k_{sp} > 0`: ``roughplastic`` (GGX, interior IOR the material's ``ior``, default 1.49,
  as ``int_ior``) with diffuse reflectance
  :math:`k_d C_s` and :math:`\alpha = \sqrt{2 / (n + 2)}` (the usual correspondence of a Phong
  exponent and a microfacet slope, as for pyrender-pbr); a material with a GGX or Beckmann lobe
  gives its own distribution and alpha. The highlight's strength is the
  dielectric's Fresnel reflectance, not :math:`k_{sp}`, and the substrate is seen through the
  coating, so the notes-model truth of these cases is only nominal: the model-mismatch case.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import PhotofitError
from .mitsuba_render import DISTRIBUTIONS, render_mitsuba

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from ..model import Light, Material
    from .scene import Scene

__all__ = ["notes_bsdf", "notes_environment", "render_mitsuba_notes"]


def notes_bsdf(material: Material) -> dict[str, Any]:
    """The Mitsuba BSDF description standing in for a notes material."""
    reflectance = [float(v) for v in np.clip(material.surface_colour * material.kd, 0.0, 1.0)]
    if material.ks == 0:
        return {"type": "diffuse", "reflectance": reflectance}
    alpha = material.parameter("alpha")  # a microfacet lobe's own roughness and distribution
    distribution = material.specular_lobe if material.specular_lobe in DISTRIBUTIONS else "ggx"
    alpha = float(np.sqrt(2.0 / (material.shininess + 2.0)) if alpha is None else alpha)
    return {
        "type": "roughplastic",
        "distribution": distribution,
        "alpha": alpha,
        "diffuse_reflectance": reflectance,
        "int_ior": float(material.ior),
    }


def notes_environment(material: Material, light: Light) -> list[float] | None:
    """Radiance :math:`L_e = I_a k_a / k_d` of the environment, or None without ambient."""
    ambient = np.asarray(light.ambient, float) * material.ka
    if not np.any(ambient > 0):
        return None
    if material.kd <= 0:
        raise PhotofitError(
            "material: with kd = 0 the mitsuba renderer has no diffuse surface "
            "to reflect the ambient light (ka > 0)"
        )
    return [float(v) for v in ambient / material.kd]


def render_mitsuba_notes(
    scene: Scene, ambient_spp: int = 16, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Radiance (H, W, 3) float32 and coverage (H, W) of a scene, by Mitsuba (see above)."""
    material, light = scene.material.validate(), scene.light.validate()
    return render_mitsuba(
        scene,
        notes_bsdf(material),
        np.pi * np.asarray(light.colour, float),
        notes_environment(material, light),
        spp=1,
        seed=seed,
        ambient_spp=ambient_spp,
    )
