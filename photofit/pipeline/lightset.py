"""A light set on disk to the joint fit and back: geometry, sampled pixels, tone curve.

The sphere comes from photofit's sidecar (``photofit.json``: camera, centre, radius), else from
a mask (a circle fitted to its outline), else it is detected once on the whole set
(:func:`photofit.geometry.detect_sphere_in_images`: the per-pixel maximum lights every visible
part of the disc). Each image is read once, in a thread pool (the decoders release the GIL, and
the order of the results is that of the files, so any number of threads gives the same bytes),
and only an even sample of at most ``max_pixels`` sphere pixels is kept: a 96-image set of
612x512 frames then takes tens of megabytes, not gigabytes.
"""

from __future__ import annotations

import dataclasses
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .. import __version__
from ..camera import OrthographicCamera, camera_from_dict
from ..errors import PhotofitError
from ..fit import fit_surface
from ..fit.chrome import chrome_blob
from ..fit.joint import fit_known_lights
from ..fit.lights import angle_errors_deg
from ..fit.lightset import fit_set
from ..fit.sphere_refine import SphereModel
from ..fit.tone_choice import ToneChoice, apply_tone_curve, decide_tone_curve, set_tone
from ..geometry import detect_sphere, detect_sphere_in_images, sphere_from_circle, sphere_surface
from ..io.diligent import read_light_set
from ..io.files import check_number, read_json_object
from ..io.images import _limits, read_image, read_mask
from ..stereo.material import material_with_jackknife
from . import read_set_images

__all__ = ["set_geometry", "read_set_samples", "SetSamples", "calibrate_light_set",
           "fit_light_set", "lights_json", "set_sidecar", "sphere_mask", "SATURATION"]

#: Stored values at or above this fraction of the range are clipped (censored, left out).
SATURATION = 0.99


@dataclass(frozen=True)
class SetGeometry:
    camera: object
    centre: np.ndarray
    radius: float
    source: str
    mask: np.ndarray | None
    sidecar: dict | None


@dataclass(frozen=True)
class SetSamples:
    """The sampled sphere pixels of every image: stored values (K, P, 3), clipped (K, P)."""

    values: np.ndarray
    clipped: np.ndarray
    surface: object
    bit_depth: int


def _read(path):
    return read_image(path)


def set_geometry(light_set, detect=False, jobs=None):
    """The camera and the sphere of a light set (see the module docstring)."""
    mask = read_mask(light_set.mask_path) if light_set.mask_path else None
    sidecar_path = os.path.join(light_set.folder, "photofit.json")
    if os.path.exists(sidecar_path) and not detect:
        sidecar = read_json_object(sidecar_path)
        try:
            camera = camera_from_dict(sidecar["camera"], where=f"{sidecar_path}: camera")
            centre = np.asarray(sidecar["geometry"]["centre_camera"], float)
            radius = float(sidecar["geometry"]["radius"])
        except (KeyError, TypeError, ValueError) as exc:
            raise PhotofitError(f"{sidecar_path}: not a photofit light-set sidecar ({exc})") \
                from None

        if centre.shape != (3,) or not np.all(np.isfinite(centre)):
            raise PhotofitError(f"{sidecar_path}: geometry.centre_camera: expected 3 finite "
                                f"numbers, got {sidecar['geometry']['centre_camera']!r:.60}")
        check_number(f"{sidecar_path}: geometry.radius", radius, 0, 1e6, low_open=True)
        if camera.width * camera.height > _limits["max_pixels"]:
            raise PhotofitError(f"{sidecar_path}: camera: {camera.width}x{camera.height} is more "
                                f"than the limit of {_limits['max_pixels']:,} pixels (max_pixels)")
        if mask is not None and mask.shape != camera.shape:
            raise PhotofitError(f"{light_set.mask_path}: mask is {mask.shape[1]}x"
                                f"{mask.shape[0]}, the images {camera.width}x{camera.height}")
        return SetGeometry(camera, centre, radius, "photofit.json", mask, sidecar)
    first, _ = _read(light_set.image_path(0))
    height, width = first.shape[:2]
    if mask is not None and mask.shape != (height, width):
        raise PhotofitError(f"{light_set.mask_path}: mask is {mask.shape[1]}x{mask.shape[0]}, "
                            f"the images {width}x{height}")
    if mask is not None and not detect:
        circle, source = detect_sphere(mask), f"circle fitted to {light_set.mask_path}"
    else:
        paths = [light_set.image_path(k) for k in range(len(light_set.filenames))]
        with ThreadPoolExecutor(max_workers=jobs or 2) as pool:
            images = (image for image, _ in pool.map(_read, paths))
            circle = detect_sphere_in_images(images, mask=mask)
        source = "detected on the set"
    camera = OrthographicCamera(width, height, 1.0, 1.0)
    centre, radius = sphere_from_circle(camera, circle)
    # a sphere detected in spite of a sidecar: its image block (the encoding) still holds
    image = read_json_object(sidecar_path).get("image") if os.path.exists(sidecar_path) \
        else None
    return SetGeometry(camera, np.asarray(centre, float), float(radius),
                       f"{source}: centre ({circle.u:.2f}, {circle.v:.2f}) px, radius "
                       f"{circle.radius:.2f} px", mask,
                       {"image": image} if isinstance(image, dict) else None)


def read_set_samples(light_set, geometry, max_pixels=20000, jobs=None, progress=None,
                     profile=None, surface=None):
    """Read every image once and keep its values at an even sample of the sphere's pixels.

    ``max_pixels=None`` keeps every sphere pixel (the chrome fit needs the highlight's
    neighbourhood at full resolution). With a calibration ``profile`` the values are its
    linear ones (tone curve, black level, colour, vignetting undone) and its clipped mask.
    A ``surface`` (e.g. a normal map's, :mod:`photofit.pipeline.mapset`) replaces the sphere.
    """
    camera = geometry.camera
    if surface is None:
        surface = sphere_surface(camera, geometry.centre, geometry.radius, geometry.mask,
                                 edge_margin_px=1.5)
    if max_pixels is not None and len(surface.pixels) > max_pixels:
        step = int(np.ceil(len(surface.pixels) / max_pixels))
        keep = np.zeros(len(surface.pixels), bool)
        keep[::step] = True
        surface = surface.select(keep)
    count = len(light_set.filenames)
    values = np.empty((count, len(surface.pixels), 3), np.float32)
    clipped = np.empty((count, len(surface.pixels)), bool)
    depths = set()

    def one(path, image, bit_depth):
        if profile is not None:
            linear, clipped_image = profile.apply(image, where=path)
            return (surface.values(linear).astype(np.float32),
                    surface.values(clipped_image[..., None])[:, 0]), bit_depth
        return (image, None), bit_depth  # the kept pixels only: surface.values(frame)

    # without a profile only the kept pixels are converted to float (the same values)
    images = read_set_images(light_set, camera.shape, "the set's", one, jobs or 2,
                             pixels=None if profile is not None else surface.pixels)
    for index, ((picked, flags), bit_depth) in enumerate(images):
        values[index] = picked
        if flags is not None:
            clipped[index] = flags
        else:
            clipped[index] = (np.any(picked >= SATURATION, axis=1) if bit_depth != 32
                              else np.zeros(len(picked), bool))
        depths.add(bit_depth)
        if progress is not None:
            progress(index + 1, count)
    return SetSamples(values, clipped, surface, max(depths))


def _sidecar_image(geometry):
    return (geometry.sidecar or {}).get("image") if geometry.sidecar else None


def calibrate_light_set(folder, chrome=False, tone_curve=None, model="auto", mask_path=None,
                        detect=False, list_path=None, jobs=None, progress=None,
                        max_pixels=20000, gamma=None, compare=False, profile=None):
    """Estimate every image's light of a set, jointly (or from each highlight, ``chrome``).

    Returns
    -------
    dict
        ``filenames``, ``directions`` (K, 3), ``intensities`` (K, 3) scaled to a largest value
        of 1 (relative to the sphere's albedo), ``intensity_measured`` (K,) bool,
        ``angle_std_deg`` (K,), ``tone`` (the :class:`ToneChoice` and what was estimated),
        ``fit`` (the engine's result, matte/glossy), ``geometry``, and when the folder lists
        its own lights ``angle_errors_deg`` (K,).
    """
    light_set = read_light_set(folder, list_path=list_path, mask_path=mask_path,
                               require_lights=False)
    if len(light_set.filenames) < 2:
        raise PhotofitError(f"{folder}: a set of {len(light_set.filenames)} image; calibrating "
                            "lights jointly needs at least 2")
    if compare and (chrome or light_set.directions is None):
        raise PhotofitError(f"compare: needs the set's own lights "
                            f"({folder} has no light_directions.txt)" if not chrome else
                            "compare: a chrome sphere has no single-image fit to compare with")
    geometry = set_geometry(light_set, detect=detect, jobs=jobs)
    choice = _choice(tone_curve, geometry, gamma, profile)
    samples = read_set_samples(light_set, geometry, None if chrome else max_pixels, jobs,
                               progress, profile)
    if not chrome:
        choice = set_tone(choice, samples.values, ~samples.clipped, samples.surface.normals,
                          samples.surface.view, jobs)
    result = {"filenames": list(light_set.filenames), "geometry": geometry,
              "light_set": light_set,
              "bit_depth": samples.bit_depth, "pixels": int(samples.values.shape[1])}
    if chrome:
        if choice.estimated:  # the highlight's centre does not depend on a monotone curve

            choice = ToneChoice("linear", None, "assumed (a mirror's highlight gives no curve; "
                                "the directions do not depend on it, the intensities do)")
        linear = apply_tone_curve(samples.values, choice)
        directions, intensities, measured = [], [], []
        for k in range(len(light_set.filenames)):
            try:
                direction, intensity, _ = chrome_blob(linear[k], samples.surface.normals,
                                                      samples.surface.view, samples.clipped[k])
            except PhotofitError as exc:
                raise PhotofitError(f"{light_set.image_path(k)}: {exc}") from None
            directions.append(direction)
            measured.append(intensity is not None)
            intensities.append(intensity if intensity is not None else np.full(3, np.nan))
        intensities = np.array(intensities)
        result.update(directions=np.array(directions), intensity_measured=np.array(measured),
                      angle_std_deg=None, fit=None, tone={"choice": choice})
    else:
        linear = apply_tone_curve(samples.values, choice)
        fit = fit_set(linear, ~samples.clipped, samples.surface.normals, samples.surface.view,
                      model=model, fit_gamma=choice.estimated, jobs=jobs,
                      sphere=_sphere_model(geometry, samples))
        result["geometry"] = _refined(geometry, fit)
        intensities = np.asarray(fit["intensities"], float)
        result.update(directions=fit["lights"], angle_std_deg=fit["angle_std_deg"], fit=fit,
                      intensity_measured=np.ones(len(intensities), bool),
                      tone={"choice": choice, **_gamma_block(fit, choice)})
    top = np.nanmax(intensities) if np.any(np.isfinite(intensities)) else 1.0
    result["intensities"] = intensities / top
    if light_set.directions is not None:
        result["angle_errors_deg"] = angle_errors_deg(result["directions"],
                                                      light_set.directions)
        result["listed_directions"] = light_set.directions
        if compare and not chrome:
            result["alone_errors_deg"] = angle_errors_deg(
                _each_alone(samples, choice, result["fit"]), light_set.directions)
    return result


def _sphere_model(geometry, samples):
    """The sphere to refine in the joint fit: one found in the images, not a sidecar's."""
    if geometry.source == "photofit.json":
        return None
    return SphereModel(geometry.camera, geometry.centre, geometry.radius,
                       samples.surface.pixels)


def _refined(geometry, fit):
    """The set's geometry with the sphere the joint fit refined (as it was without one)."""
    sphere = fit.get("sphere")
    if sphere is None:
        if fit.get("sphere_refused_px") is None:
            return geometry
        du, dv, dr = fit["sphere_refused_px"]
        return dataclasses.replace(geometry, source=f"{geometry.source}; kept as found: the set's "
                                   f"shading would move it ({du:+.2f}, {dv:+.2f}, {dr:+.2f} px), "
                                   "more than the limb allows (the model misses the shading)")
    u, v, radius = sphere["circle_px"]
    du, dv, dr = sphere["offset_px"]
    return dataclasses.replace(
        geometry, centre=np.asarray(sphere["centre_camera"], float),
        radius=float(sphere["radius"]),
        source=f"{geometry.source}; refined on the set's shading: centre ({u:.2f}, {v:.2f}) px, "
               f"radius {radius:.2f} px (moved {du:+.3f}, {dv:+.3f}, {dr:+.3f} px)")


def _each_alone(samples, choice, fit):
    """Each image's light by the single-image fitter, on the same pixels and tone curve."""
    values = apply_tone_curve(samples.values, choice).astype(np.float64)  # a named curve too
    if choice.estimated:
        values = np.power(np.clip(values, 0, None), fit["gamma"])
    directions = []
    for k in range(len(values)):
        alone = fit_surface(values[k], samples.surface.normals, samples.surface.view,
                            ~samples.clipped[k])
        directions.append(alone.data["light"]["direction"] if alone else [np.nan] * 3)
    return np.array(directions)


def fit_light_set(folder, tone_curve=None, model="auto", mask_path=None, list_path=None,
                  jobs=None, progress=None, max_pixels=20000, gamma=None, profile=None,
                  normals=None):
    """:func:`photofit.fit.joint.fit_known_lights` on a light-set folder with its listed lights.

    The tone curve follows :func:`photofit.fit.tone_choice.decide_tone_curve` (the sidecar's,
    else one gamma estimated from the set). The geometry is the set's sphere, or the object
    of the normal map ``normals`` (:func:`photofit.pipeline.mapset.map_geometry`); a sphere
    found by its mask or limb (not a sidecar's) is refined with the material, as ``photofit
    lights`` does, and ``assumed.sphere`` says so. Returns the ``photofit.fit`` JSON data.
    """
    light_set = read_light_set(folder, list_path=list_path, mask_path=mask_path,
                               require_lights=False)
    if light_set.directions is None:
        raise PhotofitError(f"{os.path.join(os.fspath(folder), 'light_directions.txt')}: no "
                            "such file (a joint fit with known lights needs them; photofit "
                            "lights estimates them)")
    surface = None
    if normals is None:
        geometry = set_geometry(light_set, jobs=jobs)
    else:
        # import cycle: pipeline.mapset imports SetGeometry from here
        from .mapset import map_geometry

        geometry, surface = map_geometry(light_set, normals)
    choice = _choice(tone_curve, geometry, gamma, profile)
    samples = read_set_samples(light_set, geometry, max_pixels, jobs, progress, profile,
                               surface)
    used = ~samples.clipped
    if used.sum() < 50:
        raise PhotofitError(f"{folder}: fewer than 50 {'sphere' if normals is None else 'object'}"
                            " pixels are unsaturated")
    choice = set_tone(choice, samples.values, used, samples.surface.normals,
                      samples.surface.view, jobs)
    linear = apply_tone_curve(samples.values, choice)
    estimator = fit_known_lights
    if normals is not None:  # a map may be estimated: the jackknife counts its errors
        estimator = material_with_jackknife
    extra = {}
    if normals is None:  # a sphere found by its mask or limb is refined with the material
        extra["sphere"] = _sphere_model(geometry, samples)
    joint = estimator(linear, samples.surface.normals, samples.surface.view,
                      light_set.directions, light_set.intensities, model, used,
                      fit_gamma=choice.estimated, jobs=jobs, **extra)
    if extra.get("sphere") is not None:
        geometry = _refined(geometry, {"sphere": joint.pop("sphere"),
                                       "sphere_refused_px": joint.pop("sphere_refused_px")})
    tone = {"curve": "gamma" if choice.estimated else choice.curve, "source": choice.source}
    if choice.estimated:
        tone.update(gamma=joint["gamma"]["value"], gamma_ci95=joint["gamma"]["ci95"])
    elif choice.gamma:
        tone["gamma"] = choice.gamma
    return {"schema": "photofit.fit", "schema_version": 1, "success": True,
            "message": f"joint fit over {joint['images']} images with known lights",
            **joint, "light": None,
            "metrics": {"pixels_used": int(used.sum()), "residual_rmse": joint["residual_rmse"],
                        "fit_time_s": joint["fit_time_s"], "images": joint["images"]},
            "assumed": {"tone_curve": tone,
                        ("sphere" if normals is None else "normals"): geometry.source,
                        "lights": "the folder's light_directions.txt and "
                                  "light_intensities.txt (fixed)",
                        "clipped_pixels_left_out": int(samples.clipped.sum())},
            "tone_curve": tone}


def lights_json(result):
    """The JSON result of a calibration (``schema`` ``photofit.lights``)."""
    def vec(v):
        return [float(x) for x in v]

    fit, tone = result["fit"], result["tone"]
    images = []
    for k, name in enumerate(result["filenames"]):
        entry = {"file": name, "direction": vec(result["directions"][k]),
                 "intensity": vec(result["intensities"][k]) if result["intensity_measured"][k]
                 else None, "intensity_measured": bool(result["intensity_measured"][k])}
        if fit is not None:
            entry.update(angle_std_deg=float(fit["angle_std_deg"][k]),
                         cone95_deg=float(fit["cone95_deg"][k]))
        if "angle_errors_deg" in result:
            entry["angle_error_deg"] = float(result["angle_errors_deg"][k])
        images.append(entry)
    data = {"schema": "photofit.lights", "schema_version": 1, "images": images,
            "intensity_scale": "relative: the products I_i kd C_s over their largest value "
                               "(one image fixes only products with the sphere's albedo)",
            "tone_curve": {"curve": "gamma" if tone["choice"].estimated else
                           tone["choice"].curve, "source": tone["choice"].source,
                           **({"gamma": tone["gamma"], "gamma_std": tone["gamma_std"],
                               "gamma_ci95": tone["gamma_ci95"]} if "gamma" in tone else
                              ({"gamma": tone["choice"].gamma} if tone["choice"].gamma
                               else {}))},
            "sphere": {"source": result["geometry"].source,
                       "centre_camera": vec(result["geometry"].centre),
                       "radius": float(result["geometry"].radius)},
            "metrics": {"images": len(images), "pixels_per_image": result["pixels"]}}
    if fit is not None:
        data["model"] = fit["model"]
        data["model_selection"] = fit["model_selection"]
        data["material"] = {"specular_over_diffuse": vec(fit["sigma"]),
                            "specular_over_diffuse_std": vec(fit["sigma_std"]),
                            "shininess": {"value": fit["shininess"],
                                          "std": fit["shininess_std"]},
                            "ambient": vec(fit["alpha"]), "ambient_std": vec(fit["alpha_std"])}
        if fit.get("roughness") is not None:  # a microfacet lobe: shininess holds 1/alpha
            data["material"]["roughness"] = {"alpha": fit["roughness"],
                                             "std": fit["roughness_std"],
                                             "note": "shininess holds the slot 1/alpha"}
        data["metrics"].update(residual_rmse=fit["residual_rmse"],
                               fit_time_s=fit["fit_time_s"])
    else:
        data["model"] = "chrome"
    if "angle_errors_deg" in result:
        errors = result["angle_errors_deg"]
        data["against_listed"] = {"median_deg": float(np.median(errors)),
                                  "max_deg": float(np.max(errors))}
        if "alone_errors_deg" in result:
            alone = result["alone_errors_deg"]
            data["against_listed"].update(alone_median_deg=float(np.nanmedian(alone)),
                                          alone_max_deg=float(np.nanmax(alone)))
    return data


def set_sidecar(result):
    """``photofit.json`` of the calibrated set: camera, sphere, and the tone curve found."""
    geometry, tone = result["geometry"], result["tone"]
    image = {"bit_depth": int(result["bit_depth"])}
    if "gamma" in tone:
        image.update(encoding="gamma", gamma=float(tone["gamma"]))
    else:
        image["encoding"] = tone["choice"].curve
        if tone["choice"].gamma:
            image["gamma"] = float(tone["choice"].gamma)
    return {"schema": "photofit.lightset", "schema_version": 1,
            "camera": geometry.camera.to_dict(),
            "geometry": {"type": "sphere", "centre_camera": [float(c) for c in geometry.centre],
                         "radius": float(geometry.radius)},
            "image": image, "made_by": f"photofit {__version__} lights"}


def sphere_mask(result):
    """The (H, W) bool disc of the sphere (within the given mask), for ``mask.png``."""
    geometry = result["geometry"]
    return sphere_surface(geometry.camera, geometry.centre, geometry.radius, geometry.mask,
                          edge_margin_px=0.0).mask


def _choice(tone_curve, geometry, gamma, profile):
    """The tone curve to undo: the shared rule, or none left after a calibration profile."""
    if profile is None:
        return decide_tone_curve(tone_curve, _sidecar_image(geometry), gamma)
    if tone_curve is not None:
        raise PhotofitError("tone_curve: the calibration profile undoes the tone curve already")
    return ToneChoice("linear", None, "undone by the calibration profile")


def _gamma_block(fit, choice):
    if not choice.estimated:
        return {}
    half = 1.959964 * fit["gamma_std"]
    return {"gamma": fit["gamma"], "gamma_std": fit["gamma_std"],
            "gamma_ci95": [fit["gamma"] - half, fit["gamma"] + half]}
