r"""The light's uncertainty from a sphere whose circle was found in the image, not given.

A fit takes its normals from the sphere's centre :math:`(u, v)` and radius :math:`R`; its
intervals (:mod:`photofit.fit.covariance`, :mod:`photofit.fit.misfit`) hold them exact. Found
by :func:`photofit.detect.detect_sphere_in_image` they are not: on 8-bit captures at 320x320
(Mitsuba's rough plastic, GGX 0.15 and Beckmann 0.3, and photofit's own Phong; exposures 0.6
and 2.5; three lights 21-69 degrees from the view) the detected radius is 0.10-0.17 px short and
the centre 0.003-0.05 px off, and the light moves by about 0.26 degrees per pixel of radius.
On the Mitsuba GGX 0.15 photograph with the light 69 degrees from the view the light is then
0.022-0.031 degrees off whether 0%, 32% or 100% of the highlight's core is clipped, against a
cone of 0.010-0.012 degrees; with the true circle it is 0.001-0.003 degrees off, inside a cone
of 0.005-0.011. So the detected circle's error, not the censored highlight, is what the cone
left out. That radius error is the renders' point sampling (spp 1: each pixel the value at its
centre) against the box-filtered pixel :mod:`photofit.limb` models: rendered with 16 samples
over each pixel the same photograph's detected radius is 0.02 px off, the centre 0.02 px, and
the light 0.007 degrees (the fit's own cone 0.008). The standard errors below cover both; on
box-filtered pixels (a real sensor's) the cone is then about 15 times the error.

The term added: the light's sensitivity to each of the circle's numbers, taken by refitting at
the circle moved by its standard error :math:`\sigma_k` (:data:`DETECTED_SIGMA_PX`, the
detector's measured error above rounded up), :math:`\Delta_k = T^T (L_k - L)`, :math:`T` the
tangent basis at :math:`L`, and

.. math::

    C_\text{geometry} = \sum_k \Delta_k \Delta_k^T, \qquad
    C_\text{light} = \tfrac{1}{2}\sigma_\text{fit}^2 I + C_\text{geometry},

the fit's own part taken round (:math:`\sigma_\text{fit}` its ``angle_std``: the fit's result
keeps the angle's standard error, not its 2x2 covariance). The cone is that of
:math:`C_\text{light}` (:func:`photofit.fit.describe._cone`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .describe import _angle_std, _cone
from .normal_equations import tangent_basis

__all__ = ["DETECTED_SIGMA_PX", "geometry_covariance", "widen_light"]

#: Standard errors (pixels) taken for a detected circle's centre u, v and radius (module
#: docstring: measured radius errors -0.10 to -0.17 px, centre errors up to 0.05 px).
DETECTED_SIGMA_PX = (0.05, 0.05, 0.15)


def geometry_covariance(light: Sequence[float], moved: Sequence[Sequence[float]]) -> np.ndarray:
    r""":math:`C_\text{geometry}` (module docstring), (2, 2) in radians squared.

    Parameters
    ----------
    light : (3,) array
        The fitted light.
    moved : (k, 3) array
        The light refitted with each of the circle's numbers moved by its standard error.
    """
    direction = np.asarray(light, float)
    direction = direction / np.linalg.norm(direction)
    basis = np.column_stack(tangent_basis(direction))
    deltas = (np.asarray(moved, float) - direction) @ basis
    return deltas.T @ deltas


def widen_light(light_block: dict, geometry: np.ndarray) -> dict:
    """The result's ``light`` block with the circle's part added (module docstring): new
    ``angle_std_deg`` and ``cone95_deg``, and ``cone95_geometry_deg`` (the circle's part
    alone); the noise part's numbers stay."""
    fit_std = np.radians(float(light_block["angle_std_deg"]))
    total = 0.5 * fit_std**2 * np.eye(2) + geometry
    out = dict(light_block)
    out["angle_std_deg"] = max(_angle_std(total), float(light_block["angle_std_deg"]))
    out["cone95_deg"] = max(_cone(total), float(light_block["cone95_deg"]))
    out["cone95_geometry_deg"] = _cone(geometry)
    return out
