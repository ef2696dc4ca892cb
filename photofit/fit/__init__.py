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
from .bounds import Censored
from .describe import Z95, describe
from .diagnostics import fit_warnings, lobe_counts, misfit_weight, residual_structure
from .lambert import fit_lambert
from .refine import initial_shininess, refine

__all__ = ["FIT_SCHEMA_VERSION", "MODELS", "FitResult", "fit_surface", "fit", "fit_capture",
           "capture_scene", "clipped_beside", "fit_detected_sphere"]

FIT_SCHEMA_VERSION = 1
#: Models the fitter knows; "auto" picks between them by BIC. "blinn" (Blinn-Phong's
#: half-vector lobe) is an extra beyond the notes, and only taken when asked or in "auto-all".
MODELS = ("auto", "lambert", "phong", "blinn", "auto-all")
#: Side of the square pixel blocks whose errors may be correlated (JPEG's 8x8 blocks).
CLUSTER_PX = 8
#: The cluster sizes of the noise covariance (photofit.fit.covariance).
CLUSTER_SIDES = (2, 4, CLUSTER_PX)
#: The misfit term's blocks: about this many across the object (each a union of clusters).
MISFIT_BLOCKS = 6
#: Fewest pixels in the fitted lobe's core (s >= 0.5) for a highlight to count.
MIN_LOBE_PIXELS = 4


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


def _bic(rss, observations, parameters):
    return float(observations * np.log(max(rss, 1e-300) / observations)
                 + parameters * np.log(observations))


_SELECTION_NOTE = ("lowest BIC (parameters at a bound not counted); Phong only when its "
                   "highlight is also measurable: peak specular term above 0.5% of the "
                   "brightest pixel, ks's 95% interval above zero, n above its lower bound, and "
                   f"at least {MIN_LOBE_PIXELS} pixels in the lobe's core")


def _highlight_matters(phong, values, counts):
    specular = phong.specular
    std = np.sqrt(np.clip(np.diag(phong.covariance)[5::3], 0.0, None))
    significant = np.all(specular - Z95 * std > 0)
    if not (significant and np.max(specular) > 0.005 * np.max(values)):
        return False
    if phong.bound is not None and phong.bound[2] < 0:
        return False  # n at 1: a broad lobe that stands in for diffuse or ambient light
    # the object's pixels under the lobe, those left out (a clipped core) included
    return counts["core"] + counts["core_clipped"] + counts["core_left_out"] >= MIN_LOBE_PIXELS


def _block_ids(rows, cols, side):
    return (rows // side) * (int(cols.max()) // side + 2) + cols // side


def fit_surface(values, normals, view, valid=None, model="auto", light_colour=None,
                ambient_colour=None, robust=True, clusters=None, censored=None, pixel_rc=None,
                tone_curve_known=True, dropped_clipped=0):
    """Fit the notes' model to pixel values at known normals and view vectors.

    Parameters
    ----------
    values : (P, 3) array
        Linear pixel values; a censored channel holds its clip level.
    normals, view : (P, 3) arrays
        Unit normals and view vectors (camera space).
    valid : (P,) bool array, optional
        Pixels to use (e.g. not of unknown value).
    model : {"auto", "lambert", "phong", "blinn", "auto-all"}
        "auto" fits Lambert and Phong and keeps the one with the lower BIC; "auto-all" also
        tries Blinn-Phong.
    light_colour, ambient_colour : (3,) array_like, optional
        Known I_i and I_a, for absolute coefficients.
    robust : bool
        Huber re-weighting in the refinement.
    clusters : (P,) int array, optional
        Groups of neighbouring pixels (e.g. 8x8 image blocks). When given, the uncertainties
        are cluster-robust (see :func:`photofit.fit.covariance.cluster_robust_covariance`);
        otherwise they assume independent pixels of equal noise.
    censored : (P, 3) bool array, optional
        Clipped channels: the value is at least the level ``values`` holds (a Tobit-style
        censored residual, :mod:`photofit.fit.bounds`).
    pixel_rc : pair of (P,) int arrays, optional
        The pixels' image rows and columns. With them the clusters are 2, 4 and 8 px
        blocks (unless given), a misfit term is added from blocks :data:`MISFIT_BLOCKS`
        across the object, and the noise floor is measured from neighbouring pixels
        (:mod:`photofit.fit.diagnostics`).
    tone_curve_known : bool
        False adds the ``tone_curve_assumed`` warning.
    dropped_clipped : int
        Clipped pixels left out by the caller (counted in the clipping warning).

    Returns
    -------
    FitResult
    """
    check_choice("model", model, MODELS)
    start = time.perf_counter()
    values = np.asarray(values, np.float64)
    valid = np.ones(len(values), bool) if valid is None else np.asarray(valid, bool)
    if censored is not None:
        censored = np.asarray(censored, bool)
        clipped_pixel = valid & censored.any(axis=1)
        clean = valid & ~clipped_pixel
    else:
        clipped_pixel, clean = None, valid
    if len(values) < 50 or clean.sum() < 50:
        return FitResult(False, f"too few object pixels to fit ({int(clean.sum())} usable, "
                                "50 needed)")
    usable = values if clean.all() else values[clean]  # one copy at most
    if not np.all(np.isfinite(values[valid])):
        return FitResult(False, "the image has NaN or infinite values on the object")
    peak = float(values[valid].max())
    if peak <= 1e-6:
        return FitResult(False, "nothing is lit: the object is black")
    spread = float(np.max(usable[:: max(1, len(usable) // 16384)].std(axis=0)))
    if spread <= 1e-6 * max(peak, 1e-12):
        return FitResult(False, "no shading variation to fix the light (the object is flat)")
    normals = np.asarray(normals, np.float64)
    view = np.asarray(np.broadcast_to(view, normals.shape), np.float64)
    groups = None
    if pixel_rc is not None:
        rows, cols = (np.asarray(a, np.int64) for a in pixel_rc)
        if clusters is None:
            clusters = [_block_ids(rows, cols, side) for side in CLUSTER_SIDES]
        extent = max(np.ptp(rows[valid]), np.ptp(cols[valid])) + 1
        side = CLUSTER_PX * max(1, int(round(extent / MISFIT_BLOCKS / CLUSTER_PX)))
        groups = _block_ids(rows, cols, side)
    if clusters is not None and isinstance(clusters, np.ndarray):
        clusters = [clusters]
    tails = None
    if clipped_pixel is not None and clipped_pixel.any():
        tails = Censored(values[clipped_pixel], normals[clipped_pixel], view[clipped_pixel],
                         censored[clipped_pixel])

    def ordered(ids):  # the fitted pixels' ids, the censored ones' after them
        ids = np.asarray(ids)
        return ids[clean] if tails is None else np.concatenate([ids[clean],
                                                                ids[clipped_pixel]])

    clusters = None if clusters is None else [ordered(ids) for ids in clusters]
    groups = None if groups is None else ordered(groups)
    left_out = None
    try:
        lambert = fit_lambert(values, normals, clean)
        candidates = {}
        if not clean.all():  # the pixels to fit, copied once
            left_out = (normals[~clean & ~clipped_pixel], view[~clean & ~clipped_pixel]) \
                if clipped_pixel is not None else (normals[~clean], view[~clean])
            values, normals, view = usable, normals[clean], view[clean]
            if pixel_rc is not None:
                rows, cols = rows[clean], cols[clean]
        comparing = model.startswith("auto")  # plain residuals are needed to compare models
        if model in ("auto", "auto-all", "lambert"):
            candidates["lambert"] = refine(values, normals, view, lambert.light_direction,
                                           None, robust, plain_rss=comparing, censored=tails)
        lobes = {"auto": ["phong"], "phong": ["phong"], "blinn": ["blinn"],
                 "auto-all": ["phong", "blinn"]}.get(model, [])
        for lobe in lobes:
            n0 = initial_shininess(values, normals, view, lambert.light_direction, lobe=lobe)
            candidates[lobe] = refine(values, normals, view, lambert.light_direction, n0,
                                      robust, lobe=lobe, plain_rss=comparing, censored=tails)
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
    counts = None
    if chosen != "lambert":
        counts = lobe_counts(candidates[chosen], normals, view, chosen, tails, left_out)
        if model.startswith("auto") and not _highlight_matters(candidates[chosen], values,
                                                               counts):
            chosen, counts = "lambert", None  # a highlight too faint to matter: keep it simple
    shading = candidates[chosen]
    lobe = chosen if chosen in ("phong", "blinn") else "phong"
    structure = None if pixel_rc is None else residual_structure(
        shading, values, normals, view, rows, cols, lobe)
    uncertainty = "independent pixels"
    noise_covariance = None
    if clusters is not None:
        from dataclasses import replace

        from .covariance import cluster_robust_covariance, positive_part

        covariance = cluster_robust_covariance(values, normals, view, shading, clusters, lobe,
                                               tails, groups)
        uncertainty = "cluster-robust (sandwich), clusters of neighbouring pixels"
        if groups is not None:
            noise_covariance, total = covariance
            weight = misfit_weight(structure)
            misfit = weight * positive_part(total - noise_covariance)
            # what the parameters absorbed: at least the lack of fit's excess over the noise
            excess = 0.0 if structure is None else max(structure["ratio"] ** 2 - 1.0, 0.0)
            misfit = misfit + positive_part(excess * noise_covariance - misfit)
            covariance = noise_covariance + misfit
            uncertainty = ("cluster-robust (sandwich) over single pixels and 2, 4 and 8 "
                           "px blocks, the largest (noise), plus a misfit term: the positive "
                           f"part of the sandwich over blocks about 1/{MISFIT_BLOCKS} of the "
                           f"object across in excess of it, times {weight:.3g} "
                           "(photofit.fit.diagnostics.misfit_weight)")
        shading = replace(shading, covariance=covariance)
    if not np.any(shading.diffuse > 0):
        return FitResult(False, "nothing is lit: the fitted diffuse term is not positive")
    data = describe(shading, chosen, light_colour, ambient_colour, noise_covariance)
    data["model_selection"] = {"criterion": "BIC", "chosen": chosen, "candidates": selection,
                               "note": _SELECTION_NOTE}
    data["uncertainty"] = uncertainty
    core = near = None
    if counts is not None:
        core = [counts["core_clipped"], counts["core"] + counts["core_clipped"]]
        near = counts["near"] + counts["near_clipped"]
    clipped_count = (0 if tails is None else len(tails)) + int(dropped_clipped)
    if core is None and clipped_count:
        core = [clipped_count, int(valid.sum()) + int(dropped_clipped)]
    elif core is not None and dropped_clipped:
        core = [core[0] + int(dropped_clipped), core[1] + int(dropped_clipped)]
    data["warnings"] = fit_warnings(shading, structure, core, near, tone_curve_known)
    residual_rms = float(np.sqrt(selection[chosen]["rss"] / shading.observations))
    data["metrics"] = {"pixels_used": int(valid.sum()), "pixels_excluded": int((~valid).sum()),
                       "pixels_censored": 0 if tails is None else len(tails),
                       "residual_rmse": residual_rms,
                       "psnr_db": float(20 * np.log10(peak / residual_rms)) if residual_rms > 0
                       else float("inf"),
                       "fit_time_s": time.perf_counter() - start}
    if structure is not None:
        data["metrics"]["noise_sigma"] = structure["noise_sigma"]
        data["metrics"]["lack_of_fit_ratio"] = structure["ratio"]
    message = f"fitted {chosen} model to {int(valid.sum()):,} pixels"
    if data["warnings"]:
        message += f" ({len(data['warnings'])} warning{'s' * (len(data['warnings']) > 1)})"
    return FitResult(True, message, data)


def fit(image, camera, geometry, mask=None, model="auto", tone_curve="linear", gamma=2.2,
        saturation=0.95, light_colour=None, ambient_colour=None, robust=True, clipped=None,
        clip_margin_px=2, censor=True, tone_curve_known=True):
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
        Stored channels at or above this are clipped; None for float images, which do not
        clip. With ``censor`` a clipped channel is a censored observation, "at least the
        saturation level" (decoded), and the pixel's other channels are used as they are;
        without, the pixels are left out with a margin of ``clip_margin_px``.
    clipped : (H, W) bool array, optional
        Clipped pixels known otherwise (a calibration profile's mask, or one beside the image):
        their value is unknown, so they are left out (grown by ``clip_margin_px``), and
        ``saturation`` is not used.
    clip_margin_px : int
        Left-out clipped regions grow by this many pixels (blooming).
    censor : bool
        Treat pixels at the saturation level as censored (default) rather than leave them out.
    tone_curve_known : bool
        False when ``tone_curve`` was assumed (adds a warning).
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
    elif geometry.get("kind") == "normals":  # a per-pixel normal map (and its mask, if any)
        from ..geometry_normals import normal_map_surface

        surface = normal_map_surface(geometry["normals"], camera, geometry.get("mask"))
        if mask is not None:
            surface = surface.select(np.asarray(mask, bool).ravel()[surface.pixels])
    else:
        surface = mesh_surface(geometry["mesh"], camera, mask)
    stored = surface.values(image)
    censored = None
    if clipped is None and saturation is not None and censor:
        censored = stored >= saturation
        dropped = np.zeros(len(stored), bool)
        if censored.all():
            return FitResult(False, "every object pixel is saturated")
    else:
        if clipped is None:
            clipped = (np.any(image >= saturation, axis=2) if saturation is not None
                       else np.zeros(camera.shape, bool))
        dropped = grow_mask(clipped, clip_margin_px).ravel()[surface.pixels]
        if dropped.all():
            return FitResult(False, "every object pixel is saturated")
    values = decode(stored, tone_curve, gamma) if tone_curve != "linear" else stored
    if censored is not None and censored.any():
        level = np.full(3, float(saturation))
        level = decode(level[None], tone_curve, gamma)[0] if tone_curve != "linear" else level
        values = np.where(censored, level, values)
    rows, cols = np.divmod(surface.pixels, camera.width)
    result = fit_surface(values, surface.normals, surface.view, ~dropped, model, light_colour,
                         ambient_colour, robust, censored=censored, pixel_rc=(rows, cols),
                         tone_curve_known=tone_curve_known, dropped_clipped=int(dropped.sum()))
    shadowed = None
    if result and geometry.get("kind") == "mesh" and not _is_convex(geometry["mesh"]):
        # the fitted light's cast shadows hold only the ambient term: left out, and refitted
        from ..model import Light
        from ..raster.shadows import cast_shadow_mask

        light = Light(direction=result.data["light"]["direction"])
        shadowed = cast_shadow_mask(geometry["mesh"], camera, light).ravel()[surface.pixels]
        if shadowed.any() and np.sum(~dropped & ~shadowed) >= 50:
            result = fit_surface(values, surface.normals, surface.view, ~dropped & ~shadowed,
                                 model, light_colour, ambient_colour, robust, censored=censored,
                                 pixel_rc=(rows, cols), tone_curve_known=tone_curve_known,
                                 dropped_clipped=int(dropped.sum()))
    if result:
        if shadowed is not None:
            result.data["metrics"]["pixels_in_cast_shadow"] = int(shadowed.sum())
        # the clipped regions grown by the margin (what a comparison of values leaves out)
        result.data["metrics"]["pixels_saturated"] = int(dropped.sum()) if censored is None \
            else int(grow_mask(np.any(image >= saturation, axis=2), clip_margin_px)
                     .ravel()[surface.pixels].sum())
        result.data["assumed"] = {"tone_curve": tone_curve, "saturation": saturation,
                                  "clipped": "censored (at least the saturation level)"
                                  if censored is not None else "left out",
                                  "geometry": geometry.get("kind"),
                                  "identifiability": "one image fixes L and the products "
                                  "I_i*kd*C_s, I_a*ka*C_s, I_i*ks and n"}
        if tone_curve == "gamma":
            result.data["assumed"]["gamma"] = float(gamma)
    return result


def _is_convex(mesh):
    """Whether a mesh is convex (it then casts no shadow on itself)."""
    from ..raster.shadows import is_convex

    return is_convex(mesh)


def fit_detected_sphere(path, model="auto", tone_curve=None, mask=None, light_colour=None,
                        ambient_colour=None, robust=True, profile=None):
    """Fit an image without a sidecar: the sphere is found in it, the camera is orthographic.

    The sphere is the circle fitted to its limb in the image (:func:`photofit.detect.
    detect_sphere_in_image`, on values decoded with the assumed tone curve), or, with a
    ``mask``, to the mask's outline (:func:`photofit.detect.detect_sphere`); the fit uses the
    disc (and the mask). A stand in front of the sphere is left to the robust fit; a mask
    leaves it out exactly. Without ``tone_curve`` (or with ``"auto"``) the curve is decided as
    for a light set (:func:`photofit.fit.tone_choice.decide_tone_curve`): a gamma estimated
    from the sphere's shading (:func:`~photofit.fit.tone_choice.gamma_from_sphere`), stated in
    ``assumed`` with its interval (sRGB when the shading cannot fix one); float files are
    linear. A calibration ``profile`` replaces it (as in :func:`fit_capture`).
    """
    import os

    from ..calibrate.tone import decode
    from ..camera import OrthographicCamera
    from ..geometry import detect_sphere, detect_sphere_in_image, sphere_from_circle
    from ..io.images import read_image

    image, bit_depth = read_image(path)
    height, width = image.shape[:2]
    if mask is not None and np.asarray(mask).shape != (height, width):
        raise PhotofitError(f"mask: shape {np.asarray(mask).shape} differs from the image's "
                            f"{(height, width)}")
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
        if tone_curve is not None:
            raise PhotofitError("--tone-curve: not with a calibration profile (it has its own)")
        linear, clipped = profile.apply(image, where=path)
        result = fit(linear, camera, geometry, mask=silhouette, model=model,
                     light_colour=profile.light_intensity() if light_colour is None
                     else light_colour, ambient_colour=profile.ambient_intensity()
                     if ambient_colour is None else ambient_colour, robust=robust,
                     clipped=clipped, clip_margin_px=0)
    else:  # the one rule of photofit lights too: named, else estimated from the sphere
        from .tone_choice import decide_tone_curve, sphere_tone

        choice = decide_tone_curve("linear" if bit_depth == 32 else tone_curve)
        curve, gamma, estimate = sphere_tone(choice, image, camera, centre, radius, silhouette)
        result = fit(image, camera, geometry, mask=silhouette, model=model, tone_curve=curve,
                     gamma=gamma, saturation=None if bit_depth == 32 else 0.95,
                     light_colour=light_colour, ambient_colour=ambient_colour, robust=robust,
                     tone_curve_known=tone_curve not in (None, "auto") or bit_depth == 32)
        _state_tone(result, choice, estimate)
    result.data["capture"] = {"image": os.path.basename(path), "sidecar": None,
                              "detected_sphere_px": {"u": circle.u, "v": circle.v,
                                                     "radius": circle.radius,
                                                     "rim_fraction": circle.rim_fraction}}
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
    if geometry["kind"] == "normals":
        from ..io.normalmap import read_normal_map

        map_path = os.path.join(os.path.dirname(sidecar_path), geometry["path"])
        geometry["normals"], geometry["mask"] = read_normal_map(map_path, shape=camera.shape)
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


def _state_tone(result, choice, estimate):
    """Say in ``result`` how the tone curve was decided, and the gamma estimated if any."""
    if not result:
        return
    assumed = result.data["assumed"]
    assumed["tone_curve_rule"] = (
        choice.source if not choice.estimated else
        "sRGB assumed (the sphere's shading could not fix a curve)" if estimate is None else
        "sRGB: it explains the sphere's shading" if estimate["curve"] == "srgb" else
        "gamma estimated from the sphere's shading")
    if estimate is not None and estimate["curve"] == "gamma":
        assumed["gamma"], assumed["gamma_ci95"] = estimate["gamma"], estimate["gamma_ci95"]
    if estimate is not None:
        low, high = estimate["gamma_ci95"]
        found = (f"gamma {estimate['gamma']:.3f} (95%: {low:.3f} to {high:.3f})"
                 if estimate["curve"] == "gamma" else
                 f"sRGB (the power law left after it: {estimate['gamma']:.4f}, 1 expected)")
        for warning in result.data["warnings"]:
            if warning["code"] == "tone_curve_assumed":
                warning["message"] = (f"the tone curve was not known: {found}, decided from "
                                      "the sphere's shading; every value depends on it")


def fit_capture(path, model="auto", tone_curve=None, mask=None, light_colour=None,
                ambient_colour=None, robust=True, profile=None):
    """Fit a capture on disk (image + sidecar).

    ``tone_curve`` defaults to the sidecar's ``image.encoding``; where it names none (or with
    ``"auto"``), a sphere's gamma is estimated from its shading (as in
    :func:`fit_detected_sphere`); other geometry is then taken as linear. With a calibration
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
        gamma, choice, estimate = float(image_block.get("gamma", 2.2)), None, None
        if geometry.get("kind") == "sphere" and bit_depth != 32 and (
                tone_curve == "auto" or (tone_curve is None and "encoding" not in image_block)):
            from .tone_choice import decide_tone_curve, sphere_tone

            choice = decide_tone_curve("auto")
            curve, gamma, estimate = sphere_tone(choice, image, camera,
                                                 geometry["centre_camera"], geometry["radius"],
                                                 mask)
        elif tone_curve == "auto":
            raise PhotofitError("tone_curve: 'auto' estimates the gamma from a sphere; this "
                                "capture's geometry is not one (name the curve instead)")
        if curve not in ("srgb", "gamma", "linear"):
            raise PhotofitError(f"{sidecar_path}: image.encoding {curve!r} cannot be undone "
                                "without a calibration; give --tone-curve srgb, gamma or linear, "
                                "or --calib PROFILE")
        result = fit(image, camera, geometry, mask=mask, model=model, tone_curve=curve,
                     gamma=gamma, saturation=None if bit_depth == 32 else 0.95,
                     light_colour=light_colour, ambient_colour=ambient_colour, robust=robust,
                     clipped=clipped, clip_margin_px=0 if clipped is not None else 2,
                     tone_curve_known=tone_curve not in (None, "auto") or
                     "encoding" in image_block)
        if choice is not None:
            _state_tone(result, choice, estimate)
    result.data["capture"] = {"image": os.path.basename(image_path),
                              "sidecar": os.path.basename(sidecar_path)}
    return result
