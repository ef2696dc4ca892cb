"""Light calibration from a sphere in each image of a photo set.

* **matte** (or glossy) sphere: the fit of the notes' model to each image
  (:func:`photofit.fit.fit_surface`: Lambert or Phong by BIC, robust) gives L and, through rho,
  the light's relative intensity;
* **chrome** sphere: the light is seen as a highlight; at the highlight's normal N the mirror
  direction of the view vector is the light, :math:`L = 2(N\\cdot V)N - V` (the notes' R with
  the roles of L and V swapped), not N itself (:mod:`photofit.fit.chrome`: a fitted blob).

A whole set is calibrated jointly by the engine :func:`photofit.fit.lightset.fit_set`; its
folders are read and written by :mod:`photofit.pipeline.lightset` (``calibrate_light_set``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import PhotofitError
from ..model import normalize
from . import fit_surface
from .chrome import chrome_blob

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from numpy.typing import ArrayLike

    from ..calibrate.profile import CalibrationProfile
    from ..geometry import Surface

__all__ = ["LightEstimate", "matte_light", "chrome_light", "angle_errors_deg", "light_from_sphere"]


@dataclass(frozen=True)
class LightEstimate:
    """One image's light: unit direction and RGB intensity (relative, unscaled)."""

    direction: np.ndarray
    intensity: np.ndarray | None


def matte_light(
    values: np.ndarray, surface: Surface, valid: np.ndarray | None = None
) -> LightEstimate:
    """Light of one image of a matte (or glossy) sphere, from the fit of the notes' model."""
    result = fit_surface(values, surface.normals, surface.view, valid)
    if not result:
        raise PhotofitError(result.message)
    return LightEstimate(
        np.array(result.data["light"]["direction"]), np.array(result.data["diffuse_rgb"]["value"])
    )


def chrome_light(
    values: np.ndarray, surface: Surface, valid: np.ndarray | None = None
) -> LightEstimate:
    """Light of one image of a chrome (mirror) sphere, from a blob fitted to its highlight.

    See :func:`photofit.fit.chrome.chrome_blob`: sub-pixel, in the space of mirror directions
    :math:`L = 2(N\\cdot V)N - V`; ``valid`` False marks clipped pixels. The intensity is None
    when the highlight is clipped.
    """
    clipped = None if valid is None else ~np.asarray(valid, bool)
    direction, intensity, _ = chrome_blob(values, surface.normals, surface.view, clipped)
    return LightEstimate(direction, intensity)


def angle_errors_deg(estimated: ArrayLike, truth: ArrayLike) -> np.ndarray:
    """Angles between rows of two (K, 3) arrays of directions, in degrees."""
    a = normalize(np.asarray(estimated, float))
    b = normalize(np.asarray(truth, float))
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0)))


def light_from_sphere(
    profile: CalibrationProfile,
    stored: np.ndarray,
    surface: Surface,
    chrome: bool = False,
    albedo: ArrayLike | None = None,
) -> CalibrationProfile:
    r"""Calibrate the light on a sphere, in a frame corrected by ``profile``.

    The direction is the fitter's (a matte or glossy sphere) or the mirror direction at a chrome
    sphere's highlight. The intensity, in the profile's corrected units:

    * with the sphere's **albedo** known (a white matte reference sphere, its :math:`k_d C_s` =
      ``albedo`` per channel, and :math:`k_a C_s` taken equal to it): the fitted products give
      :math:`I_i = \rho / \mathrm{albedo}` and :math:`I_a = \alpha / \mathrm{albedo}` exactly;
    * otherwise, from the chart's irradiance :math:`E = I_i L_z + I_a` (the chart faces the
      camera): :math:`I = E / \max(L_z, 0.05)`, with the ambient light on the chart counted in.

    Parameters
    ----------
    profile : photofit.calibrate.profile.CalibrationProfile
    stored : (H, W, 3) array
        The sphere's frame, as stored.
    surface : photofit.geometry.Surface
        The sphere's pixels, normals and view vectors.
    chrome : bool
        A mirror sphere (the light from the highlight) instead of a matte one (the fitter).
    albedo : float or (3,) array_like, optional
        The matte sphere's diffuse albedo, for the light's intensity and the ambient's.

    Returns
    -------
    CalibrationProfile
        ``profile`` with ``light.direction`` and, when the albedo or the chart's irradiance is
        known, ``light.intensity`` (and with the albedo ``light.ambient``).
    """
    if chrome and albedo is not None:
        raise PhotofitError("albedo: a chrome sphere has no diffuse albedo")
    if albedo is not None:
        albedo = np.broadcast_to(np.asarray(albedo, float), 3)
        if not np.all(np.isfinite(albedo) & (albedo > 0) & (albedo <= 1)):
            raise PhotofitError(f"albedo: must be in (0, 1], got {albedo.tolist()}")
    linear, clipped = profile.apply(stored, where="light sphere")
    values = surface.values(linear)
    valid = ~clipped.ravel()[surface.pixels]
    light = dict(profile.light or {})
    if chrome:
        estimate = chrome_light(values, surface, valid)
        light.update(
            direction=[float(v) for v in estimate.direction],
            direction_source="highlight of a chrome sphere",
        )
    else:
        result = fit_surface(values, surface.normals, surface.view, valid)
        if not result:
            raise PhotofitError(f"light sphere: the fit failed ({result.message})")
        light.update(
            direction=[float(v) for v in result.data["light"]["direction"]],
            direction_std_deg=float(result.data["light"]["angle_std_deg"]),
            direction_source="fit of the notes' model to a matte sphere",
        )
    if albedo is not None:
        light["intensity"] = [
            float(v) for v in np.asarray(result.data["diffuse_rgb"]["value"]) / albedo
        ]
        light["ambient"] = [
            float(v) for v in np.asarray(result.data["ambient_rgb"]["value"]) / albedo
        ]
        light["intensity_note"] = (
            "the sphere's fitted products over its known albedo: "
            "I_i = rho / albedo, I_a = alpha / albedo (ka C_s = albedo)"
        )
    elif "irradiance" in light:
        cosine = max(float(light["direction"][2]), 0.05)
        light["intensity"] = [float(e) / cosine for e in light["irradiance"]]
        light["intensity_note"] = (
            "irradiance on the chart / cos(angle between the light and "
            "the chart's normal); ambient light on the chart counted in"
        )
    return profile.with_stage(light=light)
