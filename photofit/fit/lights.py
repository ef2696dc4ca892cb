"""Light calibration from a sphere in each image of a photo set.

* **matte** (or glossy) sphere: the fit of the notes' model to each image
  (:func:`photofit.fit.fit_surface`: Lambert or Phong by BIC, robust) gives L and, through rho,
  the light's relative intensity;
* **chrome** sphere: the light is seen as a highlight; at the highlight's normal N the mirror
  direction of the view vector is the light, :math:`L = 2(N\\cdot V)N - V` (the notes' R with
  the roles of L and V swapped), not N itself.

Relative intensities are scaled so that their largest value is 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import PhotofitError
from ..model import normalize, reflect

__all__ = ["LightEstimate", "matte_light", "chrome_light", "angle_errors_deg",
           "light_from_sphere"]


@dataclass(frozen=True)
class LightEstimate:
    """One image's light: unit direction and RGB intensity (relative, unscaled)."""

    direction: np.ndarray
    intensity: np.ndarray


def matte_light(values, surface, valid=None):
    """Light of one image of a matte (or glossy) sphere, from the fit of the notes' model."""
    from . import fit_surface

    result = fit_surface(values, surface.normals, surface.view, valid)
    if not result:
        raise PhotofitError(result.message)
    return LightEstimate(np.array(result.data["light"]["direction"]),
                         np.array(result.data["diffuse_rgb"]["value"]))


def chrome_light(values, surface, valid=None, top_fraction=0.5):
    """Light of one image of a chrome (mirror) sphere, from its highlight.

    The highlight is the set of pixels brighter than ``top_fraction`` of the brightest; its
    brightness-weighted mean normal (renormalised) is the mirror normal N, and
    :math:`L = 2(N\\cdot V)N - V`.
    """
    brightness = np.asarray(values, float).sum(axis=1)
    if valid is not None:
        brightness = np.where(valid, brightness, 0.0)
    peak = brightness.max()
    if not peak > 0:
        raise PhotofitError("no highlight on the chrome sphere (the image is black)")
    spot = brightness >= top_fraction * peak
    weights = brightness[spot]
    normal = normalize(np.sum(surface.normals[spot] * weights[:, None], axis=0))
    view = normalize(np.sum(surface.view[spot] * weights[:, None], axis=0))
    direction = reflect(view, normal)  # mirror of V about N: 2(N.V)N - V
    intensity = np.asarray(values, float)[spot].max(axis=0)
    return LightEstimate(normalize(direction), intensity)


def angle_errors_deg(estimated, truth):
    """Angles between rows of two (K, 3) arrays of directions, in degrees."""
    a = normalize(np.asarray(estimated, float))
    b = normalize(np.asarray(truth, float))
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0)))


def _set_geometry(light_set):
    """Camera and sphere surface of a DiLiGenT-layout folder.

    From photofit's own ``photofit.json`` when the folder has one; otherwise the sphere is found
    in ``mask.png`` (a circle fit) and seen by an orthographic camera of one unit per pixel.
    """
    import os

    from ..camera import OrthographicCamera, camera_from_dict
    from ..geometry import Circle, detect_sphere, sphere_from_circle, sphere_surface
    from ..io.files import read_json_object
    from ..io.images import read_mask

    sidecar_path = os.path.join(light_set.folder, "photofit.json")
    mask = None
    if light_set.mask_path:
        mask = read_mask(light_set.mask_path)
    if os.path.exists(sidecar_path):
        sidecar = read_json_object(sidecar_path)
        try:
            geometry = sidecar["geometry"]
            camera = camera_from_dict(sidecar["camera"], where=f"{sidecar_path}: camera")
            centre, radius = geometry["centre_camera"], geometry["radius"]
        except (KeyError, TypeError) as exc:
            raise PhotofitError(f"{sidecar_path}: not a photofit light-set sidecar ({exc})") \
                from None
    else:
        if mask is None:
            raise PhotofitError(f"{light_set.folder}: needs mask.png (or photofit.json) to find "
                                "the sphere")
        circle = detect_sphere(mask)
        camera = OrthographicCamera(mask.shape[1], mask.shape[0], 1.0, 1.0)
        centre, radius = sphere_from_circle(camera, Circle(circle.u, circle.v, circle.radius,
                                                           circle.inliers))
    return camera, sphere_surface(camera, centre, radius, mask, edge_margin_px=1.5)


def light_set_values(light_set, camera, surface, tone_curve="linear", saturation=0.99):
    """Yield (path, linear values (P, 3), unclipped (P,) bool) for each image of the set."""
    from ..calibrate.tone import decode
    from ..io.images import read_image

    for index in range(len(light_set.filenames)):
        path = light_set.image_path(index)
        image, _ = read_image(path)
        if image.shape[:2] != camera.shape:
            raise PhotofitError(f"{path}: image is {image.shape[1]}x{image.shape[0]}, the mask "
                                f"{camera.width}x{camera.height}")
        stored = surface.values(image)
        valid = ~np.any(stored >= saturation, axis=1)
        yield path, (decode(stored, tone_curve) if tone_curve != "linear" else stored), valid


def calibrate_light_set(folder, chrome=False, tone_curve="linear", saturation=0.99,
                        progress=None):
    """Estimate every image's light in a DiLiGenT-layout folder.

    Returns
    -------
    dict
        ``directions`` (K, 3), ``intensities`` (K, 3) scaled to a largest value of 1, and,
        when the folder lists its own lights, ``angle_errors_deg`` (K,).
    """
    from ..io.diligent import read_light_set

    light_set = read_light_set(folder)
    camera, surface = _set_geometry(light_set)
    directions, intensities = [], []
    images = light_set_values(light_set, camera, surface, tone_curve, saturation)
    for index, (path, values, valid) in enumerate(images):
        try:
            estimate = (chrome_light if chrome else matte_light)(values, surface, valid)
        except PhotofitError as exc:
            raise PhotofitError(f"{path}: {exc}") from None
        directions.append(estimate.direction)
        intensities.append(estimate.intensity)
        if progress is not None:
            progress(index + 1, len(light_set.filenames))
    intensities = np.array(intensities)
    result = {"filenames": light_set.filenames, "directions": np.array(directions),
              "intensities": intensities / intensities.max()}
    listed = np.asarray(light_set.directions, float)
    if np.all(np.isfinite(listed)) and np.all(np.linalg.norm(listed, axis=1) > 0):
        result["angle_errors_deg"] = angle_errors_deg(result["directions"], listed)
    return result


def light_from_sphere(profile, stored, surface, chrome=False, albedo=None):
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
    from . import fit_surface

    if chrome and albedo is not None:
        raise PhotofitError("--sphere-albedo: a chrome sphere has no diffuse albedo")
    if albedo is not None:
        albedo = np.broadcast_to(np.asarray(albedo, float), 3)
        if not np.all(np.isfinite(albedo) & (albedo > 0) & (albedo <= 1)):
            raise PhotofitError(f"--sphere-albedo: must be in (0, 1], got {albedo.tolist()}")
    linear, clipped = profile.apply(stored, where="light sphere")
    values = surface.values(linear)
    valid = ~clipped.ravel()[surface.pixels]
    light = dict(profile.light or {})
    if chrome:
        estimate = chrome_light(values, surface, valid)
        light.update(direction=[float(v) for v in estimate.direction],
                     direction_source="highlight of a chrome sphere")
    else:
        result = fit_surface(values, surface.normals, surface.view, valid)
        if not result:
            raise PhotofitError(f"light sphere: the fit failed ({result.message})")
        light.update(direction=[float(v) for v in result.data["light"]["direction"]],
                     direction_std_deg=float(result.data["light"]["angle_std_deg"]),
                     direction_source="fit of the notes' model to a matte sphere")
    if albedo is not None:
        light["intensity"] = [float(v) for v in
                              np.asarray(result.data["diffuse_rgb"]["value"]) / albedo]
        light["ambient"] = [float(v) for v in
                            np.asarray(result.data["ambient_rgb"]["value"]) / albedo]
        light["intensity_note"] = ("the sphere's fitted products over its known albedo: "
                                   "I_i = rho / albedo, I_a = alpha / albedo (ka C_s = albedo)")
    elif "irradiance" in light:
        cosine = max(float(light["direction"][2]), 0.05)
        light["intensity"] = [float(e) / cosine for e in light["irradiance"]]
        light["intensity_note"] = ("irradiance on the chart / cos(angle between the light and "
                                   "the chart's normal); ambient light on the chart counted in")
    return profile.with_stage(light=light)
