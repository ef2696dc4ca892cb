"""Fit the light vector and the notes' material to an image whose geometry is known.

``fit_surface`` does the work on per-pixel values, normals and view vectors; ``fit`` takes an
image, a camera and a sphere or mesh; ``fit_capture`` reads a capture (image + sidecar). All
return a :class:`FitResult`, which tests false and carries the reason when the input cannot
determine the answer (too few object pixels, nothing lit, everything saturated, no shading
variation) instead of returning a confident wrong number.

What one image determines (and so what is reported): the light direction L; per channel the
products rho_c = I_i k_d C_s (diffuse), alpha_c = I_a k_a C_s (ambient), sigma_c = I_i k_sp t_c
(specular); and n. With the light's intensity I_i (and the ambient's I_a) given, these become
absolute k_d C_s, k_a and k_sp; without them they are relative to the light (I_i = 1).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import PhotofitError, check_choice
from .lambert import fit_lambert
from .refine import initial_shininess, refine

__all__ = ["FIT_SCHEMA_VERSION", "MODELS", "FitResult", "fit_surface", "fit", "fit_capture",
           "capture_scene", "clipped_beside", "fit_detected_sphere"]

FIT_SCHEMA_VERSION = 1
#: Models the fitter knows; "auto" picks between them by BIC. "blinn" (Blinn-Phong's
#: half-vector lobe) is an extra beyond the notes, and only taken when asked or in "auto-all".
MODELS = ("auto", "lambert", "phong", "blinn", "auto-all")
Z95 = 1.959963984540054
#: Side of the square pixel blocks whose errors may be correlated (JPEG's 8x8 blocks).
CLUSTER_PX = 8


@dataclass
class FitResult:
    """What a fit found, or why it could not.

    ``bool(result)`` is ``result.success``. ``data`` holds the JSON-ready result (see
    :meth:`to_dict` and the README's description of ``fit.json``).
    """

    success: bool
    message: str
    data: dict = field(default_factory=dict)

    def __bool__(self):
        return self.success

    def to_dict(self):
        return {"schema": "photofit.fit", "schema_version": FIT_SCHEMA_VERSION,
                "success": self.success, "message": self.message, **self.data}

    @property
    def light_direction(self):
        return np.array(self.data["light"]["direction"]) if self.success else None


def _interval(value, std):
    return [float(value - Z95 * std), float(value + Z95 * std)]


def _channel_block(values, stds):
    return {"value": [float(v) for v in values], "std": [float(s) for s in stds],
            "ci95": [_interval(v, s) for v, s in zip(values, stds, strict=True)]}


def _bic(rss, observations, parameters):
    return float(observations * np.log(max(rss, 1e-300) / observations)
                 + parameters * np.log(observations))


#: The solver stops where the cost changes by 1e-12 of the signal, which fixes the parameters to
#: about this relative precision: no standard error is reported below it.
PRECISION_FLOOR = 1e-6


def _describe(shading, model, light_colour, ambient_colour):
    cov = shading.covariance
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    values = np.concatenate([[0.0, 0.0], [] if shading.shininess is None else [1.0],
                             np.column_stack([shading.diffuse, shading.ambient] + (
                                 [] if shading.specular is None else [shading.specular])
                                             ).ravel()])
    std = np.maximum(std, PRECISION_FLOOR * np.maximum(np.abs(values), 1e-3))
    specular = shading.specular is not None
    shared = 3 if specular else 2
    per = 3 if specular else 2
    idx = {name: [shared + per * c + k for c in range(3)]
           for k, name in enumerate(["diffuse", "ambient", "specular"][:per])}
    # 95% cone of the light direction: chi-square with 2 degrees of freedom
    eigen = np.linalg.eigvalsh(cov[:2, :2]) if np.all(np.isfinite(cov[:2, :2])) else [np.inf]
    cone = float(np.degrees(np.sqrt(max(max(eigen), PRECISION_FLOOR**2) * 5.991464547107979)))
    result = {
        "model": model,
        "light": {"direction": [float(v) for v in shading.light_direction],
                  "angle_std_deg": max(shading.light_angle_std_deg,
                                       float(np.degrees(PRECISION_FLOOR))),
                  "cone95_deg": cone},
        "diffuse_rgb": _channel_block(shading.diffuse, std[idx["diffuse"]]),
        "ambient_rgb": _channel_block(shading.ambient, std[idx["ambient"]]),
    }
    if specular:
        log_n_std = float(std[2])
        n = shading.shininess
        result["specular_rgb"] = _channel_block(shading.specular, std[idx["specular"]])
        result["shininess"] = {"value": float(n), "std": float(n * log_n_std),
                               "ci95": [float(n * np.exp(-Z95 * log_n_std)),
                                        float(n * np.exp(Z95 * log_n_std))]}
    # the notes' coefficients, when the light's scale is known (else relative to I_i = 1)
    direct = np.ones(3) if light_colour is None else np.asarray(light_colour, float)
    ambient = np.ones(3) if ambient_colour is None else np.asarray(ambient_colour, float)
    albedo = shading.diffuse / direct
    kd = float(np.max(albedo))
    colour = albedo / kd if kd > 0 else albedo
    with np.errstate(divide="ignore", invalid="ignore"):
        ka_per_channel = shading.ambient / ambient / np.where(colour > 0, colour, np.nan)
    derived = {"kd": kd, "surface_colour": [float(c) for c in colour],
               "ka": float(np.nanmean(ka_per_channel)),
               "scale": "absolute" if light_colour is not None else
                        "relative to the light's intensity (unknown: I_i = 1 assumed)",
               "convention": "kd is the largest channel of kd*C_s; surface_colour = kd*C_s / kd"}
    if specular:
        per_channel = shading.specular / direct
        derived["ks"] = float(np.mean(per_channel))
        derived["specular_colour"] = [float(c) for c in per_channel / max(np.max(per_channel),
                                                                            1e-300)]
        derived["shininess"] = float(shading.shininess)
    result["coefficients"] = derived
    return result


_SELECTION_NOTE = ("lowest BIC; Phong only when its highlight is also measurable: peak specular "
                   "term above 0.5% of the brightest pixel and ks's 95% interval above zero")


def _highlight_matters(phong, values):
    specular = phong.specular
    std = np.sqrt(np.clip(np.diag(phong.covariance)[5::3], 0.0, None))
    significant = np.all(specular - Z95 * std > 0)
    return bool(significant and np.max(specular) > 0.005 * np.max(values))


def fit_surface(values, normals, view, valid=None, model="auto", light_colour=None,
                ambient_colour=None, robust=True, clusters=None):
    """Fit the notes' model to pixel values at known normals and view vectors.

    Parameters
    ----------
    values : (P, 3) array
        Linear pixel values.
    normals, view : (P, 3) arrays
        Unit normals and view vectors (camera space).
    valid : (P,) bool array, optional
        Pixels to use (e.g. not saturated).
    model : {"auto", "lambert", "phong", "blinn", "auto-all"}
        "auto" fits Lambert and Phong and keeps the one with the lower BIC; "auto-all" also
        tries Blinn-Phong.
    light_colour, ambient_colour : (3,) array_like, optional
        Known I_i and I_a, for absolute coefficients.
    robust : bool
        Huber re-weighting in the refinement.
    clusters : (P,) int array, optional
        Groups of neighbouring pixels (e.g. 8x8 image blocks). When given, the uncertainties
        are cluster-robust (see :func:`photofit.fit.refine.cluster_robust_covariance`);
        otherwise they assume independent pixels of equal noise.

    Returns
    -------
    FitResult
    """
    check_choice("model", model, MODELS)
    start = time.perf_counter()
    values = np.asarray(values, np.float64)
    valid = np.ones(len(values), bool) if valid is None else np.asarray(valid, bool)
    if len(values) < 50 or valid.sum() < 50:
        return FitResult(False, f"too few object pixels to fit ({int(valid.sum())} usable, "
                                "50 needed)")
    usable = values if valid.all() else values[valid]  # one copy at most
    if not np.all(np.isfinite(usable)):
        return FitResult(False, "the image has NaN or infinite values on the object")
    peak = float(usable.max())
    if peak <= 1e-6:
        return FitResult(False, "nothing is lit: the object is black")
    spread = float(np.max(usable[:: max(1, len(usable) // 16384)].std(axis=0)))
    if spread <= 1e-6 * max(peak, 1e-12):
        return FitResult(False, "no shading variation to fix the light (the object is flat)")
    normals = np.asarray(normals, np.float64)
    view = np.asarray(view, np.float64)
    try:
        lambert = fit_lambert(values, normals, valid)
        candidates = {}
        if not valid.all():  # the pixels to fit, copied once
            values, normals, view = usable, normals[valid], view[valid]
            clusters = None if clusters is None else np.asarray(clusters)[valid]
        comparing = model.startswith("auto")  # plain residuals are needed to compare models
        if model in ("auto", "auto-all", "lambert") and "lambert" not in candidates:
            candidates["lambert"] = refine(values, normals, view, lambert.light_direction,
                                           None, robust, plain_rss=comparing)
        lobes = {"auto": ["phong"], "phong": ["phong"], "blinn": ["blinn"],
                 "auto-all": ["phong", "blinn"]}.get(model, [])
        for lobe in lobes:
            n0 = initial_shininess(values, normals, view, lambert.light_direction, lobe=lobe)
            candidates[lobe] = refine(values, normals, view, lambert.light_direction, n0,
                                      robust, lobe=lobe, plain_rss=comparing)
    except PhotofitError as exc:
        return FitResult(False, str(exc))
    selection = {}
    for name, shading in candidates.items():
        # compare the models on the plain residuals: robust weights differ between models
        rss = shading.plain_rss if np.isfinite(shading.plain_rss) else shading.rss
        selection[name] = {"rss": rss, "parameters": shading.parameters,
                           "bic": _bic(rss, shading.observations, shading.parameters),
                           "converged": shading.converged, "iterations": shading.iterations}
    chosen = min(selection, key=lambda name: selection[name]["bic"])
    if model.startswith("auto") and chosen != "lambert" and not _highlight_matters(
            candidates[chosen], values):
        chosen = "lambert"  # BIC's pick, but a highlight too faint to matter: keep it simple
    selection_note = _SELECTION_NOTE
    shading = candidates[chosen]
    uncertainty = "independent pixels"
    if clusters is not None:
        from dataclasses import replace

        from .refine import cluster_robust_covariance

        lobe = chosen if chosen in ("phong", "blinn") else "phong"
        shading = replace(shading, covariance=cluster_robust_covariance(
            values, normals, view, shading, clusters, lobe))
        uncertainty = "cluster-robust (sandwich), clusters of neighbouring pixels"
    if not np.all(shading.diffuse >= -1e-9) or not np.any(shading.diffuse > 0):
        return FitResult(False, "nothing is lit: the fitted diffuse term is not positive")
    if shading.specular is not None and np.any(shading.specular < -1e-9):
        return FitResult(False, "the fitted specular term is negative: the highlight is not "
                                "the Phong model's (clipped, or another material)")
    data = _describe(shading, chosen, light_colour, ambient_colour)
    data["model_selection"] = {"criterion": "BIC", "chosen": chosen, "candidates": selection,
                               "note": selection_note}
    data["uncertainty"] = uncertainty
    residual_rms = float(np.sqrt(selection[chosen]["rss"] / shading.observations))
    data["metrics"] = {"pixels_used": int(valid.sum()), "pixels_excluded": int((~valid).sum()),
                       "residual_rmse": residual_rms,
                       "psnr_db": float(20 * np.log10(peak / residual_rms)) if residual_rms > 0
                       else float("inf"),
                       "fit_time_s": time.perf_counter() - start}
    return FitResult(True, f"fitted {chosen} model to {int(valid.sum()):,} pixels", data)


def fit(image, camera, geometry, mask=None, model="auto", tone_curve="linear", gamma=2.2,
        saturation=0.95, light_colour=None, ambient_colour=None, robust=True, clipped=None,
        clip_margin_px=2):
    """Fit an image (encoded values in [0, 1]) of a sphere or mesh seen by ``camera``.

    Parameters
    ----------
    image : (H, W, 3) array
        As stored; ``tone_curve`` is undone here.
    camera : photofit.camera.Camera
    geometry : dict
        ``{"kind": "sphere", "centre_camera": [...], "radius": r}`` or
        ``{"kind": "mesh", "mesh": TriangleMesh}`` (already posed, world coordinates).
    mask : (H, W) bool array, optional
    saturation : float or None
        Pixels with any stored channel at or above this are left out (clipped); None for
        float images, which do not clip. Noise lets some pixels just below the clip through;
        they bias the highlight, hence a threshold below 1 and a margin.
    clipped : (H, W) bool array, optional
        Clipped pixels known otherwise (e.g. from the raw values); used instead of
        ``saturation``.
    clip_margin_px : int
        Clipped regions grow by this many pixels before they are left out.
    """
    from ..calibrate.levels import grow_mask
    from ..calibrate.tone import decode
    from ..geometry import mesh_surface, sphere_surface

    image = np.asarray(image, np.float64)
    if image.ndim != 3 or image.shape[2] != 3:
        raise PhotofitError(f"image: expected shape (H, W, 3), got {image.shape}")
    if image.shape[:2] != camera.shape:
        raise PhotofitError(f"image: size {image.shape[1]}x{image.shape[0]} differs from the "
                            f"camera's {camera.width}x{camera.height}")
    if mask is not None and np.asarray(mask).shape != camera.shape:
        raise PhotofitError(f"mask: shape {np.asarray(mask).shape} differs from the image's "
                            f"{camera.shape}")
    if not np.all(np.isfinite(image)):
        raise PhotofitError("image: has NaN or infinite values")
    if geometry.get("kind") == "sphere":
        surface = sphere_surface(camera, geometry["centre_camera"], geometry["radius"], mask)
    else:
        surface = mesh_surface(geometry["mesh"], camera, mask)
    stored = surface.values(image)
    if clipped is None:
        clipped = (np.any(image >= saturation, axis=2) if saturation is not None
                   else np.zeros(camera.shape, bool))
    clipped = grow_mask(clipped, clip_margin_px).ravel()[surface.pixels]
    if clipped.all():
        return FitResult(False, "every object pixel is saturated")
    values = decode(stored, tone_curve, gamma) if tone_curve != "linear" else stored
    rows, cols = np.divmod(surface.pixels, camera.width)
    blocks = (rows // CLUSTER_PX) * (camera.width // CLUSTER_PX + 1) + cols // CLUSTER_PX
    result = fit_surface(values, surface.normals, surface.view, ~clipped, model, light_colour,
                         ambient_colour, robust, clusters=blocks)
    if result:
        result.data["metrics"]["pixels_saturated"] = int(clipped.sum())
        result.data["assumed"] = {"tone_curve": tone_curve, "saturation": saturation,
                                  "geometry": geometry.get("kind"),
                                  "identifiability": "one image fixes L and the products "
                                  "I_i*kd*C_s, I_a*ka*C_s, I_i*ks and n"}
    return result


def fit_detected_sphere(path, model="auto", tone_curve=None, mask=None, light_colour=None,
                        ambient_colour=None, robust=True, profile=None):
    """Fit an image without a sidecar: the sphere is found in it, the camera is orthographic.

    The object mask is ``mask`` or found automatically (:func:`photofit.geometry.object_mask`);
    the sphere is the circle fitted to its edge (:func:`photofit.geometry.detect_sphere`).
    ``tone_curve`` defaults to sRGB for 8-bit files and linear for 16-bit and float ones; a
    calibration ``profile`` replaces it (as in :func:`fit_capture`).
    """
    import os

    from ..camera import OrthographicCamera
    from ..geometry import detect_sphere, object_mask, sphere_from_circle
    from ..io.images import read_image

    image, bit_depth = read_image(path)
    height, width = image.shape[:2]
    if mask is not None and np.asarray(mask).shape != (height, width):
        raise PhotofitError(f"mask: shape {np.asarray(mask).shape} differs from the image's "
                            f"{(height, width)}")
    try:
        silhouette = object_mask(image) if mask is None else np.asarray(mask, bool)
    except PhotofitError as exc:
        raise PhotofitError(f"{path}: {exc}") from None
    try:
        circle = detect_sphere(silhouette)
    except PhotofitError as exc:
        raise PhotofitError(f"{path}: {exc}") from None
    camera = OrthographicCamera(width, height, 1.0, 1.0)
    centre, radius = sphere_from_circle(camera, circle)
    geometry = {"kind": "sphere", "centre_camera": centre, "radius": radius}
    if profile is not None:
        if tone_curve is not None:
            raise PhotofitError("--tone-curve: not with a calibration profile (it has its own)")
        linear, clipped = profile.apply(image, where=path)
        result = fit(linear, camera, geometry, mask=silhouette, model=model,
                     light_colour=profile.light_intensity() if light_colour is None
                     else light_colour, ambient_colour=profile.ambient_intensity()
                     if ambient_colour is None else ambient_colour, robust=robust,
                     clipped=clipped, clip_margin_px=0)
    else:
        if tone_curve is None:
            tone_curve = "srgb" if bit_depth == 8 else "linear"
        result = fit(image, camera, geometry, mask=silhouette, model=model,
                     tone_curve="linear" if bit_depth == 32 else tone_curve,
                     saturation=None if bit_depth == 32 else 0.95, light_colour=light_colour,
                     ambient_colour=ambient_colour, robust=robust)
    result.data["capture"] = {"image": os.path.basename(path), "sidecar": None,
                              "detected_sphere_px": {"u": circle.u, "v": circle.v,
                                                     "radius": circle.radius}}
    return result


def capture_scene(path):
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
    import os

    from ..camera import camera_from_dict
    from ..io.capture import load_capture
    from ..mesh import load_mesh

    image, bit_depth, sidecar, image_path, sidecar_path = load_capture(path)
    camera = camera_from_dict(sidecar["camera"], where=f"{sidecar_path}: camera")
    geometry = dict(sidecar["geometry"])
    if geometry["kind"] == "mesh":
        mesh_path = os.path.join(os.path.dirname(sidecar_path), geometry["path"])
        pose = np.asarray(geometry["pose"], float)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise PhotofitError(f"{sidecar_path}: geometry.pose: expected a finite 4x4 matrix")
        geometry["mesh"] = load_mesh(mesh_path).transformed(pose)
    return image, bit_depth, sidecar, camera, geometry, image_path, sidecar_path


def clipped_beside(sidecar, sidecar_path):
    """The clipped-pixel mask a sidecar lists under ``files.clipped`` (``photofit linearize``
    writes one beside each linear image), or None."""
    import os

    from ..io.images import read_image

    name = sidecar.get("files", {}).get("clipped")
    if not isinstance(name, str):
        return None
    mask, _ = read_image(os.path.join(os.path.dirname(sidecar_path), name))
    if mask.shape[:2] != (sidecar["camera"]["height"], sidecar["camera"]["width"]):
        raise PhotofitError(f"{sidecar_path}: files.clipped: {name} is not the image's size")
    return mask.max(axis=2) > 0.5


def fit_capture(path, model="auto", tone_curve=None, mask=None, light_colour=None,
                ambient_colour=None, robust=True, profile=None):
    """Fit a capture on disk (image + sidecar).

    ``tone_curve`` defaults to the sidecar's ``image.encoding``. With a calibration
    ``profile`` (:class:`photofit.calibrate.profile.CalibrationProfile`) the image is corrected
    by it instead (tone curve, black level, colour, vignetting, clipped pixels), and its
    calibrated light intensity, if any, makes the coefficients absolute.
    """
    import os

    image, bit_depth, sidecar, camera, geometry, image_path, sidecar_path = capture_scene(path)
    image_block = sidecar.get("image", {})
    if profile is not None:
        if tone_curve is not None:
            raise PhotofitError("--tone-curve: not with a calibration profile (it has its own)")
        linear, clipped = profile.apply(image, where=image_path)
        if light_colour is None:
            light_colour = profile.light_intensity()
        if ambient_colour is None:
            ambient_colour = profile.ambient_intensity()
        result = fit(linear, camera, geometry, mask=mask, model=model, tone_curve="linear",
                     light_colour=light_colour, ambient_colour=ambient_colour, robust=robust,
                     clipped=clipped, clip_margin_px=0)
        if result:
            result.data["assumed"]["calibration"] = {
                "saturation_level": profile.saturation_level,
                "tone_curve": profile.tone.get("curve"),
                "stages": [name for name in ("vignetting", "colour", "light")
                           if getattr(profile, name) is not None]}
            result.data["assumed"]["saturation"] = profile.saturation_level
    else:
        clipped = clipped_beside(sidecar, sidecar_path)
        curve = tone_curve or image_block.get("encoding", "linear")
        if curve not in ("srgb", "gamma", "linear"):
            raise PhotofitError(f"{sidecar_path}: image.encoding {curve!r} cannot be undone "
                                "without a calibration; give --tone-curve srgb, gamma or linear, "
                                "or --calib PROFILE")
        result = fit(image, camera, geometry, mask=mask, model=model, tone_curve=curve,
                     gamma=float(image_block.get("gamma", 2.2)),
                     saturation=None if bit_depth == 32 else 0.95, light_colour=light_colour,
                     ambient_colour=ambient_colour, robust=robust, clipped=clipped,
                     clip_margin_px=0 if clipped is not None else 2)
    result.data["capture"] = {"image": os.path.basename(image_path),
                              "sidecar": os.path.basename(sidecar_path)}
    return result
