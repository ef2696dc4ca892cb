"""A capture on disk to the single-image fit: read the files, hand arrays to :mod:`photofit.fit`.

* :func:`capture_scene` — an image and its sidecar (:mod:`photofit.io.capture`) with the camera
  and the posed geometry (a mesh file, a normal map) read;
* :func:`clipped_beside` — the clipped-pixel mask a sidecar lists beside a linear image;
* :func:`fit_capture` — ``photofit fit CAPTURE``: the tone curve from the sidecar (or estimated
  from a sphere, :mod:`photofit.fit.tone_choice`) or a calibration profile, then
  :func:`photofit.fit.fit`;
* :func:`fit_detected_sphere` — ``photofit fit --detect-sphere``: no sidecar, the sphere found
  in the image, an orthographic camera.

Each returns (or feeds) a :class:`photofit.fit.FitResult`, with a ``capture`` block naming the
files.
"""

from __future__ import annotations

import os
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..calibrate.tone import decode
from ..camera import OrthographicCamera, camera_from_dict
from ..clip import DEFAULT_CLIP, ClipPolicy
from ..errors import PhotofitError
from ..fit import fit
from ..fit.geometry_term import DETECTED_SIGMA_PX, geometry_covariance, widen_light
from ..fit.tone_choice import decide_tone_curve, sphere_tone
from ..geometry import detect_sphere, detect_sphere_in_image, sphere_from_circle
from ..io.capture import load_capture
from ..io.images import read_image
from ..io.normalmap import read_normal_map
from ..mesh import load_mesh

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from numpy.typing import ArrayLike

    from ..calibrate.profile import CalibrationProfile
    from ..fit.result import FitResult
    from ..raster.fragments import ImageCamera

__all__ = ["capture_scene", "clipped_beside", "fit_capture", "fit_detected_sphere"]

#: Circles at least this large (px) take the light's changes on a quarter of the pixels.
SPARSE_RADIUS_PX = 64.0


def fit_detected_sphere(
    path: str,
    model: str = "auto",
    tone_curve: str | None = None,
    mask: ArrayLike | None = None,
    light_colour: ArrayLike | None = None,
    ambient_colour: ArrayLike | None = None,
    robust: bool = True,
    profile: CalibrationProfile | None = None,
) -> FitResult:
    """Fit an image without a sidecar: the sphere is found in it, the camera is orthographic.

    The sphere is the circle fitted to its limb in the image (:func:`photofit.detect.
    detect_sphere_in_image`, on values decoded with the assumed tone curve), or, with a
    ``mask``, to the mask's outline (:func:`photofit.detect.detect_sphere`); the fit uses the
    disc (and the mask). A stand in front of the sphere is left to the robust fit; a mask
    leaves it out exactly. Without ``tone_curve`` (or with ``"auto"``) the curve is decided as
    for a light set (:func:`photofit.fit.tone_choice.decide_tone_curve`): sRGB or a gamma
    estimated from the sphere's shading, whichever explains the stored values better
    (:func:`~photofit.fit.tone_choice.sphere_tone`, the light sets' rule), stated in
    ``assumed`` with the test's numbers and the gamma's interval (sRGB, said to be assumed,
    when the shading cannot fix one); float files are linear. A calibration ``profile``
    replaces it (as in :func:`fit_capture`).
    """
    image, bit_depth = read_image(path)
    height, width = image.shape[:2]
    if mask is not None and np.asarray(mask).shape != (height, width):
        raise PhotofitError(
            f"mask: shape {np.asarray(mask).shape} differs from the image's {(height, width)}"
        )
    silhouette = None if mask is None else np.asarray(mask, bool)
    try:
        if silhouette is not None:
            circle = detect_sphere(silhouette)
        else:  # the limb's profile is that of linear values
            srgb = profile is None and bit_depth == 8 and tone_curve in (None, "auto", "srgb")
            circle = detect_sphere_in_image(decode(image, "srgb") if srgb else image)
    except PhotofitError as exc:
        raise PhotofitError(f"{path}: {exc}") from None
    camera = OrthographicCamera(width, height, 1.0, 1.0)
    centre, radius = sphere_from_circle(camera, circle)
    geometry = {"kind": "sphere", "centre_camera": centre, "radius": radius}
    if profile is not None:

        def run(geometry, model, mask=silhouette):
            return _fit_profiled(
                image,
                path,
                camera,
                geometry,
                profile,
                tone_curve,
                mask=mask,
                model=model,
                light_colour=light_colour,
                ambient_colour=ambient_colour,
                robust=robust,
            )

        result = run(geometry, model)
    else:  # the one rule of photofit lights too: named, else estimated from the sphere
        choice = decide_tone_curve("linear" if bit_depth == 32 else tone_curve)
        curve, gamma, estimate = sphere_tone(choice, image, camera, centre, radius, silhouette)

        def run(geometry, model, mask=silhouette):
            return fit(
                image,
                camera,
                geometry,
                mask=mask,
                model=model,
                tone_curve=curve,
                gamma=gamma,
                clip=ClipPolicy.for_bit_depth(bit_depth),
                light_colour=light_colour,
                ambient_colour=ambient_colour,
                robust=robust,
                tone_curve_known=tone_curve not in (None, "auto") or bit_depth == 32,
            )

        result = run(geometry, model)
        _state_tone(result, choice, estimate)
    _add_circle_term(result, circle, camera, run, silhouette)
    result.data["capture"] = {
        "image": os.path.basename(path),
        "sidecar": None,
        "detected_sphere_px": {
            "u": circle.u,
            "v": circle.v,
            "radius": circle.radius,
            "rim_fraction": circle.rim_fraction,
        },
    }
    return result


def _add_circle_term(result, circle, camera, run, silhouette):
    """Widen the light's cone by the detected circle's error (:mod:`photofit.fit.
    geometry_term`): the chosen model refitted with the circle's centre and radius each moved
    by its standard error. On a circle of :data:`SPARSE_RADIUS_PX` or more the light's changes
    are taken on every other row and column (a quarter of the pixels, the unmoved circle
    refitted there too): on the session-7 Mitsuba photograph (radius 145 px) they are within
    5% (radius) and 0.003 deg of the full refits' and cost 1.8 against 3.4 CPU-s."""
    if not result or not np.isfinite(result.data["light"]["cone95_deg"]):
        return
    model = result.data["model"]
    numbers = [circle.u, circle.v, circle.radius]

    def lights(mask, base):  # the light at the circle (unless given) and moved by each step
        def at(u, v, radius):
            centre, r = sphere_from_circle(camera, replace(circle, u=u, v=v, radius=radius))
            try:
                again = run({"kind": "sphere", "centre_camera": centre, "radius": r}, model, mask)
            except PhotofitError:  # too little left to fit: no term rather than no result
                return None
            return again.light_direction if again else None

        found = [base if base is not None else at(*numbers)]
        for k, step in enumerate(DETECTED_SIGMA_PX):
            shifted = list(numbers)
            shifted[k] += step
            found.append(at(*shifted))
        return None if any(light is None for light in found) else found

    found = None
    if circle.radius >= SPARSE_RADIUS_PX:
        rows, cols = np.indices(camera.shape)
        lattice = (rows % 2 == 0) & (cols % 2 == 0)
        found = lights(lattice if silhouette is None else lattice & silhouette, None)
    if found is None:  # a small circle, or a sparse refit that failed: every pixel
        found = lights(silhouette, result.light_direction)
    if found is None:  # said, not hidden: the cone holds the fit's part alone
        result.data["uncertainty"] = result.data.get("uncertainty", "") + (
            "; not the detected circle's (its refits failed)"
        )
        return
    base, moved = found[0], found[1:]
    term = geometry_covariance(base, moved)
    result.data["light"] = widen_light(result.data["light"], term)
    result.data["uncertainty"] = result.data.get("uncertainty", "") + (
        "; plus the detected circle's (centre and radius to {:.2g}, {:.2g} and {:.2g} px, "
        "photofit.fit.geometry_term)".format(*DETECTED_SIGMA_PX)
    )


def _fit_profiled(image, where, camera, geometry, profile, tone_curve, **options):
    """:func:`photofit.fit.fit` on ``image`` corrected by a calibration ``profile``: its
    clipped mask (already grown) left out, its light and ambient intensities unless given."""
    if tone_curve is not None:
        raise PhotofitError("tone_curve: not with a calibration profile (it has its own)")
    linear, clipped = profile.apply(image, where=where)
    if options["light_colour"] is None:
        options["light_colour"] = profile.light_intensity()
    if options["ambient_colour"] is None:
        options["ambient_colour"] = profile.ambient_intensity()
    return fit(
        linear,
        camera,
        geometry,
        tone_curve="linear",
        clipped=clipped,
        clip=DEFAULT_CLIP.known_mask(),
        **options,
    )


def capture_scene(
    path: str | os.PathLike[str],
) -> tuple[np.ndarray, int, dict[str, Any], ImageCamera, dict[str, Any], str, str]:
    """A capture on disk with its camera and posed geometry, ready for :func:`fit`.

    Returns
    -------
    image : (H, W, 3) float32, as stored
    bit_depth : int
    sidecar : dict
    camera : photofit.camera.Camera
    geometry : dict
        The sidecar's geometry; for a mesh with the posed ``TriangleMesh`` under ``"mesh"``.
    image_path, sidecar_path : str
    """
    image, bit_depth, sidecar, image_path, sidecar_path = load_capture(path)
    camera = camera_from_dict(sidecar["camera"], where=f"{sidecar_path}: camera")
    geometry = dict(sidecar["geometry"])
    if geometry["kind"] == "mesh":
        mesh_path = os.path.join(os.path.dirname(sidecar_path), geometry["path"])
        pose = np.asarray(geometry["pose"], float)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise PhotofitError(f"{sidecar_path}: geometry.pose: expected a finite 4x4 matrix")
        geometry["mesh"] = load_mesh(mesh_path).transformed(pose)
    if geometry["kind"] == "normals":
        map_path = os.path.join(os.path.dirname(sidecar_path), geometry["path"])
        geometry["normals"], geometry["mask"] = read_normal_map(map_path, shape=camera.shape)
    return image, bit_depth, sidecar, camera, geometry, image_path, sidecar_path


def clipped_beside(sidecar: dict[str, Any], sidecar_path: str) -> np.ndarray | None:
    """The clipped-pixel mask a sidecar lists under ``files.clipped`` (``photofit linearize``
    writes one beside each linear image), or None."""
    name = sidecar.get("files", {}).get("clipped")
    if not isinstance(name, str):
        return None
    mask, _ = read_image(os.path.join(os.path.dirname(sidecar_path), name))
    if mask.shape[:2] != (sidecar["camera"]["height"], sidecar["camera"]["width"]):
        raise PhotofitError(f"{sidecar_path}: files.clipped: {name} is not the image's size")
    return mask.max(axis=2) > 0.5


def _state_tone(result, choice, estimate):
    """Say in ``result`` how the tone curve was decided, and the gamma estimated if any.

    ``estimate`` is :func:`~photofit.fit.tone_choice.sphere_tone`'s: ``assumed.tone_curve_rule``
    gives its rule (with the residuals or the gammas that decided), ``assumed.tone_curve_test``
    the numbers (sRGB's BIC less the power law's, the power law's gamma and family).
    """
    if not result:
        return
    assumed = result.data["assumed"]
    assumed["tone_curve_rule"] = (
        choice.source
        if not choice.estimated
        else "sRGB assumed (the sphere's shading could not fix a curve)"
        if estimate is None
        else estimate["rule"]
    )
    if estimate is None:
        return
    assumed["tone_curve_test"] = {
        "srgb_bic_minus_power_law": estimate["bic_excess"],
        "power_law_gamma": estimate["gamma"],
        "power_law_gamma_ci95": estimate["gamma_ci95"],
        "power_law_model": estimate["model"],
    }
    if estimate["curve"] == "gamma":
        assumed["gamma"], assumed["gamma_ci95"] = estimate["gamma"], estimate["gamma_ci95"]
        low, high = estimate["gamma_ci95"]
        found = f"gamma {estimate['gamma']:.3f} (95%: {low:.3f} to {high:.3f})"
    elif estimate["assumed"]:
        found = f"sRGB assumed, not decided ({estimate['rule']})"
    else:
        found = f"sRGB (better than a power law, gamma {estimate['gamma']:.3f})"
    for warning in result.data["warnings"]:
        if warning["code"] == "tone_curve_assumed":
            warning["message"] = (
                f"the tone curve was not known: {found}, decided from "
                "the sphere's shading; every value depends on it"
            )


def fit_capture(
    path: str,
    model: str = "auto",
    tone_curve: str | None = None,
    mask: ArrayLike | None = None,
    light_colour: ArrayLike | None = None,
    ambient_colour: ArrayLike | None = None,
    robust: bool = True,
    profile: CalibrationProfile | None = None,
) -> FitResult:
    """Fit a capture on disk (image + sidecar).

    ``tone_curve`` defaults to the sidecar's ``image.encoding``; where it names none (or with
    ``"auto"``), a sphere's gamma is estimated from its shading (as in
    :func:`fit_detected_sphere`); other geometry is then taken as linear. With a calibration
    ``profile`` (:class:`photofit.calibrate.profile.CalibrationProfile`) the image is corrected
    by it instead (tone curve, black level, colour, vignetting, clipped pixels), and its
    calibrated light intensity, if any, makes the coefficients absolute.
    """
    image, bit_depth, sidecar, camera, geometry, image_path, sidecar_path = capture_scene(path)
    image_block = sidecar.get("image", {})
    if profile is not None:
        result = _fit_profiled(
            image,
            image_path,
            camera,
            geometry,
            profile,
            tone_curve,
            mask=mask,
            model=model,
            light_colour=light_colour,
            ambient_colour=ambient_colour,
            robust=robust,
        )
        if result:
            result.data["assumed"]["calibration"] = {
                "saturation_level": profile.saturation_level,
                "tone_curve": profile.tone.get("curve"),
                "stages": [
                    name
                    for name in ("vignetting", "colour", "light")
                    if getattr(profile, name) is not None
                ],
            }
            result.data["assumed"]["saturation"] = profile.saturation_level
    else:
        clipped = clipped_beside(sidecar, sidecar_path)
        curve = tone_curve or image_block.get("encoding", "linear")
        gamma, choice, estimate = float(image_block.get("gamma", 2.2)), None, None
        if (
            geometry.get("kind") == "sphere"
            and bit_depth != 32
            and (tone_curve == "auto" or (tone_curve is None and "encoding" not in image_block))
        ):
            choice = decide_tone_curve("auto")
            curve, gamma, estimate = sphere_tone(
                choice, image, camera, geometry["centre_camera"], geometry["radius"], mask
            )
        elif tone_curve == "auto":
            raise PhotofitError(
                "tone_curve: 'auto' estimates the gamma from a sphere; this "
                "capture's geometry is not one (name the curve instead)"
            )
        if curve not in ("srgb", "gamma", "linear"):
            raise PhotofitError(
                f"{sidecar_path}: image.encoding {curve!r} cannot be undone "
                "without a calibration (profile=...); name the curve: srgb, "
                "gamma or linear (tone_curve=...)"
            )
        clip = ClipPolicy.for_bit_depth(bit_depth)
        result = fit(
            image,
            camera,
            geometry,
            mask=mask,
            model=model,
            tone_curve=curve,
            gamma=gamma,
            light_colour=light_colour,
            ambient_colour=ambient_colour,
            robust=robust,
            clipped=clipped,
            clip=clip if clipped is None else clip.known_mask(),
            tone_curve_known=tone_curve not in (None, "auto") or "encoding" in image_block,
        )
        if choice is not None:
            _state_tone(result, choice, estimate)
    result.data["capture"] = {
        "image": os.path.basename(image_path),
        "sidecar": os.path.basename(sidecar_path),
    }
    return result
