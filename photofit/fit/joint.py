r"""Joint material fit over the images of a light set whose lights are known.

The same engine as the calibration (:func:`photofit.fit.lightset.fit_set`), with every image's
light direction :math:`L_k` and intensity :math:`I_{k,c}` held fixed: per pixel and channel

.. math::

    I_{k,c} = I_{k,c}^{light} \left(\rho_c\, d_k + \sigma_c\, s_k(n)\right) + \alpha_c,

with :math:`d_k = \max(L_k\cdot N, 0)`, :math:`s_k` the Phong (or Blinn) lobe,
:math:`\rho_c = k_d C_{s,c}`, :math:`\sigma_c` the specular colour times :math:`k_{sp}` and
:math:`\alpha_c` the ambient term; Lambert, Phong (and Blinn) compared by BIC over the set.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import PhotofitError
from .lightset import fit_set
from .microfacet import roughness_block

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from numpy.typing import ArrayLike

    from .sphere_refine import SphereModel

__all__ = ["fit_known_lights"]

Z95 = 1.959964


def _block(values, stds):
    values, stds = np.asarray(values, float), np.asarray(stds, float)
    return {
        "value": values.tolist(),
        "std": stds.tolist(),
        "ci95": [(values - Z95 * stds).tolist(), (values + Z95 * stds).tolist()],
    }


def _scalar(value, std):
    return {
        "value": float(value),
        "std": float(std),
        "ci95": [float(value - Z95 * std), float(value + Z95 * std)],
    }


def fit_known_lights(
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    directions: ArrayLike,
    intensities: ArrayLike | None = None,
    model: str = "auto",
    used: np.ndarray | None = None,
    fit_gamma: bool = False,
    jobs: int | None = None,
    sphere: SphereModel | None = None,
) -> dict[str, Any]:
    """Fit kd*C_s, ks, n and the ambient term to K images under known lights.

    Parameters
    ----------
    values : (K, P, 3) array
        Linear values of the same P object pixels in each image (tone-encoded with
        ``fit_gamma``).
    normals, view : (P, 3) arrays
    directions : (K, 3) unit light directions
    intensities : (K, 3) light intensities (default: all ones)
    model : {"auto", "lambert", "phong", "blinn", "auto-all"}
    used : (K, P) bool array, optional
        Pixels to use (default: all).
    sphere : photofit.fit.sphere_refine.SphereModel, optional
        The sphere of these pixels, to refine with the material (one found in the images, by
        its mask or its limb; not one known exactly): :func:`~photofit.fit.lightset.fit_set`'s
        ``sphere``.

    Returns
    -------
    dict
        JSON-ready: ``model``, ``diffuse_rgb``, ``specular_rgb``, ``ambient_rgb`` (value, std,
        ci95), ``shininess`` (value, std, ci95), ``model_selection``, ``images``, ``pixels``,
        ``residual_rmse``, ``fit_time_s`` (and ``gamma`` when fitted); with ``sphere`` also
        ``sphere`` (the refined one, or None when it was kept as found) and
        ``sphere_refused_px``, as :func:`~photofit.fit.lightset.fit_set` gives them.
    """
    values = np.asarray(values, np.float32)
    if values.ndim != 3 or values.shape[2] != 3:
        raise PhotofitError(f"values: expected shape (K, P, 3), got {values.shape}")
    count = values.shape[0]
    intensities = np.ones((count, 3)) if intensities is None else np.asarray(intensities, float)
    directions = np.asarray(directions, float)
    if len(directions) != count or len(intensities) != count:
        raise PhotofitError("directions and intensities: one per image is needed")
    used = np.ones(values.shape[:2], bool) if used is None else used
    fit = fit_set(
        values,
        used,
        normals,
        view,
        model=model,
        lights=directions,
        intensities=intensities,
        fit_gamma=fit_gamma,
        jobs=jobs,
        sphere=sphere,
    )
    specular = fit["model"] != "lambert"
    result = {
        "model": fit["model"],
        "diffuse_rgb": _block(fit["rho"], fit["rho_std"]),
        "specular_rgb": _block(fit["sigma"], fit["sigma_std"]) if specular else None,
        "ambient_rgb": _block(fit["alpha"], fit["alpha_std"]),
        "shininess": _scalar(fit["shininess"], fit["shininess_std"]) if specular else None,
        "model_selection": fit["model_selection"],
        "images": int(count),
        "pixels": int(values.shape[1]),
        "residual_rmse": fit["residual_rmse"],
        "fit_time_s": fit["fit_time_s"],
    }
    roughness_block(result, fit["model"])  # alpha of a microfacet lobe (shininess: 1/alpha)
    if fit_gamma:
        result["gamma"] = _scalar(fit["gamma"], fit["gamma_std"])
    if sphere is not None:
        refined, refused = fit.get("sphere"), fit["sphere_refused_px"]
        result["sphere"] = (
            None
            if refined is None
            else {
                "circle_px": [float(x) for x in refined["circle_px"]],
                "offset_px": [float(x) for x in refined["offset_px"]],
                "offset_std_px": [float(x) for x in refined["offset_std_px"]],
                "at_bound": bool(refined["at_bound"]),
                "centre_camera": [float(x) for x in refined["centre_camera"]],
                "radius": float(refined["radius"]),
            }
        )
        result["sphere_refused_px"] = None if refused is None else [float(x) for x in refused]
    return result
