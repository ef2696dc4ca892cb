"""A light set on disk to the joint fit and back: calibrate its lights, or fit it with known ones.

:func:`calibrate_light_set` (``photofit lights``) and :func:`fit_light_set` (``photofit fit
DIR``) decide the tone curve, read the set's geometry and sampled sphere pixels
(:mod:`photofit.pipeline.set_samples`), run the joint fit (:func:`photofit.fit.lightset.fit_set`)
and return what :mod:`photofit.pipeline.lightset_output` writes (re-exported here).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import PhotofitError
from ..fit import fit_surface
from ..fit.chrome import chrome_blob
from ..fit.joint import fit_known_lights
from ..fit.lights import angle_errors_deg
from ..fit.lightset import fit_set
from ..fit.lightset_solve import load_kernels, model_names
from ..fit.result import FitResult
from ..fit.sphere_refine import SphereModel
from ..fit.tone_choice import ToneChoice, apply_tone_curve, decide_tone_curve, set_tone
from ..io.diligent import read_light_set
from ..stereo.material import material_with_jackknife
from .lightset_output import lights_json, set_sidecar, sphere_mask
from .set_samples import SATURATION, SetSamples, read_set_samples, set_geometry, sidecar_image

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from ..calibrate.profile import CalibrationProfile

__all__ = [
    "set_geometry",
    "read_set_samples",
    "SetSamples",
    "calibrate_light_set",
    "fit_light_set",
    "lights_json",
    "set_sidecar",
    "sphere_mask",
    "SATURATION",
]


def calibrate_light_set(
    folder: str,
    chrome: bool = False,
    tone_curve: str | None = None,
    model: str = "auto",
    mask_path: str | None = None,
    detect: bool = False,
    list_path: str | None = None,
    jobs: int | None = None,
    progress: Callable[[int, int], object] | None = None,
    max_pixels: int = 20000,
    gamma: float | None = None,
    compare: bool = False,
    profile: CalibrationProfile | None = None,
) -> dict[str, Any]:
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
    light_set = read_light_set(
        folder, list_path=list_path, mask_path=mask_path, require_lights=False
    )
    if len(light_set.filenames) < 2:
        raise PhotofitError(
            f"{folder}: a set of {len(light_set.filenames)} image; calibrating "
            "lights jointly needs at least 2"
        )
    if compare and (chrome or light_set.directions is None):
        raise PhotofitError(
            f"compare: needs the set's own lights ({folder} has no light_directions.txt)"
            if not chrome
            else "compare: a chrome sphere has no single-image fit to compare with"
        )
    geometry = set_geometry(light_set, detect=detect, jobs=jobs)
    choice = _choice(tone_curve, geometry, gamma, profile)
    with contextlib.nullcontext() if chrome else _kernels_beside(model):
        samples = read_set_samples(
            light_set, geometry, None if chrome else max_pixels, jobs, progress, profile
        )
    if not chrome:
        choice = set_tone(
            choice,
            samples.values,
            ~samples.clipped,
            samples.surface.normals,
            samples.surface.view,
            jobs,
        )
    result: dict[str, Any] = {
        "filenames": list(light_set.filenames),
        "geometry": geometry,
        "light_set": light_set,
        "bit_depth": samples.bit_depth,
        "pixels": int(samples.values.shape[1]),
    }
    if chrome:
        if choice.estimated:  # the highlight's centre does not depend on a monotone curve
            choice = ToneChoice(
                "linear",
                None,
                "assumed (a mirror's highlight gives no curve; "
                "the directions do not depend on it, the intensities do)",
            )
        linear = apply_tone_curve(samples.values, choice)
        directions, found, measured = [], [], []
        for k in range(len(light_set.filenames)):
            try:
                direction, intensity, _ = chrome_blob(
                    linear[k], samples.surface.normals, samples.surface.view, samples.clipped[k]
                )
            except PhotofitError as exc:
                raise PhotofitError(f"{light_set.image_path(k)}: {exc}") from None
            directions.append(direction)
            measured.append(intensity is not None)
            found.append(intensity if intensity is not None else np.full(3, np.nan))
        intensities = np.array(found)
        result.update(
            directions=np.array(directions),
            intensity_measured=np.array(measured),
            angle_std_deg=None,
            fit=None,
            tone={"choice": choice},
        )
    else:
        linear = apply_tone_curve(samples.values, choice)
        fit = fit_set(
            linear,
            ~samples.clipped,
            samples.surface.normals,
            samples.surface.view,
            model=model,
            fit_gamma=choice.estimated,
            jobs=jobs,
            sphere=_sphere_model(geometry, samples),
        )
        result["geometry"] = _refined(geometry, fit)
        intensities = np.asarray(fit["intensities"], float)
        result.update(
            directions=fit["lights"],
            angle_std_deg=fit["angle_std_deg"],
            fit=fit,
            intensity_measured=np.ones(len(intensities), bool),
            tone={"choice": choice, **_gamma_block(fit, choice)},
        )
    top = np.nanmax(intensities) if np.any(np.isfinite(intensities)) else 1.0
    result["intensities"] = intensities / top
    if light_set.directions is not None:
        result["angle_errors_deg"] = angle_errors_deg(result["directions"], light_set.directions)
        result["listed_directions"] = light_set.directions
        if compare and not chrome:
            result["alone_errors_deg"] = angle_errors_deg(
                _each_alone(samples, choice, result["fit"]), light_set.directions
            )
    return result


@contextlib.contextmanager
def _kernels_beside(model):
    """Load the joint fit's numba kernels (:func:`photofit.fit.lightset_solve.load_kernels`) in
    a thread while the block runs (the images are decoded): on the 96-image 612x512 set of
    ``photofit bench lights`` their 0.4-0.6 CPU-s otherwise come after the reading, on one core.
    The thread is joined however the block ends, so no kernel runs beside the next fit."""

    def load():
        try:
            load_kernels(model_names(model))
        except Exception:  # the fit itself reports what is wrong (a bad model, say)
            pass

    thread = threading.Thread(target=load, name="photofit-kernels", daemon=True)
    thread.start()
    try:
        yield
    finally:
        thread.join()


def _sphere_model(geometry, samples):
    """The sphere to refine in the joint fit: one found in the images, not a sidecar's."""
    if geometry.source == "photofit.json":
        return None
    return SphereModel(geometry.camera, geometry.centre, geometry.radius, samples.surface.pixels)


def _refined(geometry, fit):
    """The set's geometry with the sphere the joint fit refined (as it was without one)."""
    sphere = fit.get("sphere")
    if sphere is None:
        if fit.get("sphere_refused_px") is None:
            return geometry
        du, dv, dr = fit["sphere_refused_px"]
        return dataclasses.replace(
            geometry,
            source=f"{geometry.source}; kept as found: the set's "
            f"shading would move it ({du:+.2f}, {dv:+.2f}, {dr:+.2f} px), "
            "more than the limb allows (the model misses the shading)",
        )
    u, v, radius = sphere["circle_px"]
    du, dv, dr = sphere["offset_px"]
    return dataclasses.replace(
        geometry,
        centre=np.asarray(sphere["centre_camera"], float),
        radius=float(sphere["radius"]),
        source=f"{geometry.source}; refined on the set's shading: centre ({u:.2f}, {v:.2f}) px, "
        f"radius {radius:.2f} px (moved {du:+.3f}, {dv:+.3f}, {dr:+.3f} px)",
    )


def _each_alone(samples, choice, fit):
    """Each image's light by the single-image fitter, on the same pixels and tone curve."""
    values = apply_tone_curve(samples.values, choice).astype(np.float64)  # a named curve too
    if choice.estimated:
        values = np.power(np.clip(values, 0, None), fit["gamma"])
    directions = []
    for k in range(len(values)):
        alone = fit_surface(
            values[k], samples.surface.normals, samples.surface.view, ~samples.clipped[k]
        )
        directions.append(alone.data["light"]["direction"] if alone else [np.nan] * 3)
    return np.array(directions)


def fit_light_set(
    folder: str,
    tone_curve: str | None = None,
    model: str = "auto",
    mask_path: str | None = None,
    list_path: str | None = None,
    jobs: int | None = None,
    progress: Callable[[int, int], object] | None = None,
    max_pixels: int = 20000,
    gamma: float | None = None,
    profile: CalibrationProfile | None = None,
    normals: str | None = None,
) -> FitResult:
    """:func:`photofit.fit.joint.fit_known_lights` on a light-set folder with its listed lights.

    The tone curve follows :func:`photofit.fit.tone_choice.decide_tone_curve` (the sidecar's,
    else one gamma estimated from the set). The geometry is the set's sphere, or the object
    of the normal map ``normals`` (:func:`photofit.pipeline.mapset.map_geometry`); a sphere
    found by its mask or limb (not a sidecar's) is refined with the material, as ``photofit
    lights`` does, and ``assumed.sphere`` says so.

    Returns
    -------
    photofit.fit.FitResult
        As a single image's fit returns (its :meth:`~photofit.fit.FitResult.to_dict` is the
        ``photofit.fit`` JSON ``photofit fit DIR`` writes); ``data`` holds the joint fit's
        blocks (:func:`photofit.fit.joint.fit_known_lights`), with ``light`` None (one per
        image: the folder's), ``metrics``, ``assumed`` and ``tone_curve``.
    """
    light_set = read_light_set(
        folder, list_path=list_path, mask_path=mask_path, require_lights=False
    )
    if light_set.directions is None:
        raise PhotofitError(
            f"{os.path.join(os.fspath(folder), 'light_directions.txt')}: no "
            "such file (a joint fit with known lights needs them; photofit "
            "lights estimates them)"
        )
    surface = None
    if normals is None:
        geometry = set_geometry(light_set, jobs=jobs)
    else:
        # import cycle: pipeline.mapset imports SetGeometry from here
        from .mapset import map_geometry

        geometry, surface = map_geometry(light_set, normals)
    choice = _choice(tone_curve, geometry, gamma, profile)
    with _kernels_beside(model):
        samples = read_set_samples(
            light_set, geometry, max_pixels, jobs, progress, profile, surface
        )
    used = ~samples.clipped
    if used.sum() < 50:
        raise PhotofitError(
            f"{folder}: fewer than 50 {'sphere' if normals is None else 'object'}"
            " pixels are unsaturated"
        )
    choice = set_tone(
        choice, samples.values, used, samples.surface.normals, samples.surface.view, jobs
    )
    linear = apply_tone_curve(samples.values, choice)
    estimator: Callable[..., dict[str, Any]] = fit_known_lights
    if normals is not None:  # a map may be estimated: the jackknife counts its errors
        estimator = material_with_jackknife
    extra = {}
    if normals is None:  # a sphere found by its mask or limb is refined with the material
        extra["sphere"] = _sphere_model(geometry, samples)
    joint = estimator(
        linear,
        samples.surface.normals,
        samples.surface.view,
        light_set.directions,
        light_set.intensities,
        model,
        used,
        fit_gamma=choice.estimated,
        jobs=jobs,
        **extra,
    )
    if extra.get("sphere") is not None:
        geometry = _refined(
            geometry,
            {"sphere": joint.pop("sphere"), "sphere_refused_px": joint.pop("sphere_refused_px")},
        )
    tone: dict[str, Any] = {
        "curve": "gamma" if choice.estimated else choice.curve,
        "source": choice.source,
    }
    if choice.estimated:
        tone.update(gamma=joint["gamma"]["value"], gamma_ci95=joint["gamma"]["ci95"])
    elif choice.gamma:
        tone["gamma"] = choice.gamma
    data = {
        **joint,
        "light": None,
        "metrics": {
            "pixels_used": int(used.sum()),
            "residual_rmse": joint["residual_rmse"],
            "fit_time_s": joint["fit_time_s"],
            "images": joint["images"],
        },
        "assumed": {
            "tone_curve": tone,
            ("sphere" if normals is None else "normals"): geometry.source,
            "lights": "the folder's light_directions.txt and light_intensities.txt (fixed)",
            "clipped_pixels_left_out": int(samples.clipped.sum()),
        },
        "tone_curve": tone,
    }
    return FitResult(True, f"joint fit over {joint['images']} images with known lights", data)


def _choice(tone_curve, geometry, gamma, profile):
    """The tone curve to undo: the shared rule, or none left after a calibration profile."""
    if profile is None:
        return decide_tone_curve(tone_curve, sidecar_image(geometry), gamma)
    if tone_curve is not None:
        raise PhotofitError("tone_curve: the calibration profile undoes the tone curve already")
    return ToneChoice("linear", None, "undone by the calibration profile")


def _gamma_block(fit, choice):
    if not choice.estimated:
        return {}
    half = 1.959964 * fit["gamma_std"]
    return {
        "gamma": fit["gamma"],
        "gamma_std": fit["gamma_std"],
        "gamma_ci95": [fit["gamma"] - half, fit["gamma"] + half],
    }
