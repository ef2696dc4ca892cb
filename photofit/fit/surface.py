"""The single-image estimator on per-pixel data: :func:`fit_surface`.

Pixel values at known unit normals N and view vectors V (camera space) give the light vector
L and the notes' material: a Lambert fit for the start (:mod:`photofit.fit.lambert`), the
Levenberg-Marquardt refinement of each candidate model (:mod:`photofit.fit.refine`; clipped
channels as censored residuals, :mod:`photofit.fit.bounds`), the model chosen by BIC
(:mod:`photofit.fit.select`), cluster-robust uncertainties with a misfit term
(:mod:`photofit.fit.covariance`, :mod:`photofit.fit.diagnostics`) and the JSON blocks
(:mod:`photofit.fit.describe`), in a :class:`~photofit.fit.result.FitResult`.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import cast

import numpy as np

from ..errors import PhotofitError, check_choice
from ..validate import check_array
from .bounds import Censored, refit_in_contention
from .covariance import cluster_robust_covariance
from .describe import describe
from .diagnostics import clip_noise, fit_warnings, residual_structure
from .gain_keep import fit_gain, gains_in_contention
from .lambert import fit_lambert
from .microfacet import is_microfacet, roughness_block
from .misfit import misfit_covariance
from .refine import initial_shininess, refine
from .result import FitResult
from .rough_diffuse import sigma_block
from .screen import screened
from .select import (
    CANDIDATES,
    MODELS,
    _bic,
    families_not_fitted,
    select_model,
    selection_record,
)

__all__ = ["CLUSTER_PX", "CLUSTER_SIDES", "MISFIT_BLOCKS", "fit_surface"]

#: Side of the square pixel blocks whose errors may be correlated (JPEG's 8x8 blocks).
CLUSTER_PX = 8
#: The cluster sizes of the noise covariance (photofit.fit.covariance).
CLUSTER_SIDES = (2, 4, CLUSTER_PX)
#: The misfit term's blocks: about this many across the object (each a union of clusters).
MISFIT_BLOCKS = 6
#: Usable pixels (about; an even subsample) of the Lambert fit whose light starts refine.
START_PIXELS = 16384


def _bic_of(rss, fit):
    return _bic(rss, fit.observations, fit.parameters)


def _block_ids(rows, cols, side):
    return (rows // side) * (int(cols.max()) // side + 2) + cols // side


def _checked_arrays(
    values,
    normals,
    view,
    valid,
    censored,
    clusters,
    pixel_rc,
    gain_basis,
    light_colour,
    ambient_colour,
):
    """:func:`fit_surface`'s array arguments as arrays, each of its documented shape (one P
    for all), or a :class:`PhotofitError` naming the first that is not."""
    sizes: dict = {}
    values = check_array("values", values, ("P", 3), sizes=sizes)
    normals = check_array("normals", normals, ("P", 3), sizes=sizes)
    view = check_array("view", view, (3,) if np.ndim(view) == 1 else ("P", 3), sizes=sizes)
    if valid is not None:
        valid = check_array("valid", valid, ("P",), bool, sizes)
    if censored is not None:
        censored = check_array("censored", censored, ("P", 3), bool, sizes)
    if clusters is not None:
        several = not isinstance(clusters, np.ndarray)
        clusters = [
            check_array(f"clusters[{k}]" if several else "clusters", ids, ("P",), np.int64, sizes)
            for k, ids in enumerate(clusters if several else [clusters])
        ]
    if pixel_rc is not None:
        if len(pixel_rc) != 2:
            raise PhotofitError(f"pixel_rc: expected (rows, cols), got {len(pixel_rc)} arrays")
        pixel_rc = tuple(
            check_array(f"pixel_rc[{k}]", ids, ("P",), np.int64, sizes)
            for k, ids in enumerate(pixel_rc)
        )
    if gain_basis is not None:
        gain_basis = check_array("gain_basis", gain_basis, ("P",), sizes=sizes)
    for name, colour in (("light_colour", light_colour), ("ambient_colour", ambient_colour)):
        if colour is not None:
            check_array(name, colour, () if np.ndim(colour) == 0 else (3,))
    return values, normals, view, valid, censored, clusters, pixel_rc, gain_basis


def fit_surface(
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    valid: np.ndarray | None = None,
    model: str = "auto",
    light_colour: np.ndarray | None = None,
    ambient_colour: np.ndarray | None = None,
    robust: bool = True,
    clusters: np.ndarray | list[np.ndarray] | None = None,
    censored: np.ndarray | None = None,
    pixel_rc: tuple[np.ndarray, np.ndarray] | None = None,
    tone_curve_known: bool = True,
    dropped_clipped: int = 0,
    gain_basis: np.ndarray | None = None,
) -> FitResult:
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
    gain_basis : (P,) array, optional
        q of :func:`photofit.fit.gain.gain_basis` per pixel: a vignetting gain 1 + a q is
        profiled and kept where BIC favours it and it leaves the residuals unstructured
        (:func:`photofit.fit.gain_keep.fit_gain`); its uncertainty enters every interval.

    Returns
    -------
    FitResult
    """
    check_choice("model", model, MODELS)
    start = time.perf_counter()
    values, normals, view, valid, censored, clusters, pixel_rc, gain_basis = _checked_arrays(
        values,
        normals,
        view,
        valid,
        censored,
        clusters,
        pixel_rc,
        gain_basis,
        light_colour,
        ambient_colour,
    )
    valid = np.ones(len(values), bool) if valid is None else valid
    if censored is not None:
        clipped_pixel = valid & censored.any(axis=1)
        clean = valid & ~clipped_pixel
    else:
        clipped_pixel, clean = None, valid
    if len(values) < 50 or clean.sum() < 50:
        return FitResult(
            False, f"too few object pixels to fit ({int(clean.sum())} usable, 50 needed)"
        )
    usable = values if clean.all() else values[clean]  # one copy at most
    on_object = values if valid.all() else values[valid]
    if not np.all(np.isfinite(on_object)):
        return FitResult(False, "the image has NaN or infinite values on the object")
    peak = float(on_object.max())
    if peak <= 1e-6:
        return FitResult(False, "nothing is lit: the object is black")
    spread = float(np.max(usable[:: max(1, len(usable) // 16384)].std(axis=0)))
    if spread <= 1e-6 * max(peak, 1e-12):
        return FitResult(False, "no shading variation to fix the light (the object is flat)")
    view = np.broadcast_to(view, normals.shape)
    groups = None
    if pixel_rc is not None:
        rows, cols = pixel_rc
        if clusters is None:
            clusters = [_block_ids(rows, cols, side) for side in CLUSTER_SIDES]
        extent = max(np.ptp(rows[valid]), np.ptp(cols[valid])) + 1
        side = CLUSTER_PX * max(1, int(round(extent / MISFIT_BLOCKS / CLUSTER_PX)))
        groups = _block_ids(rows, cols, side)
    tails = None
    if clipped_pixel is not None and clipped_pixel.any():
        tails = Censored(
            values[clipped_pixel],
            normals[clipped_pixel],
            view[clipped_pixel],
            censored[clipped_pixel],
        )

    def ordered(ids):  # the fitted pixels' ids, the censored ones' after them
        ids = np.asarray(ids)
        return ids[clean] if tails is None else np.concatenate([ids[clean], ids[clipped_pixel]])

    q_tails = None
    if gain_basis is not None:
        q_tails = None if tails is None else gain_basis[clipped_pixel]
        gain_basis = gain_basis[clean]
    clusters = None if clusters is None else [ordered(ids) for ids in clusters]
    groups = None if groups is None else ordered(groups)
    left_out = phong = phong_fit = None
    first_fits: list = []  # candidates not refitted with the clip noise (fit.bounds)

    def lobe_of(name):
        return name if name != "lambert" else "phong"

    try:
        thin = max(1, int(clean.sum()) // START_PIXELS)  # only a start: from a subsample
        lambert = fit_lambert(values[::thin], normals[::thin], clean[::thin])
        candidates = {}
        if not clean.all():  # the pixels to fit, copied once
            left_out = (
                (normals[~clean & ~clipped_pixel], view[~clean & ~clipped_pixel])
                if clipped_pixel is not None
                else (normals[~clean], view[~clean])
            )
            values, normals, view = usable, normals[clean], view[clean]
            if pixel_rc is not None:
                rows, cols = rows[clean], cols[clean]
        comparing = model.startswith("auto")  # plain residuals are needed to compare models
        if model in ("auto", "auto-all", "lambert"):
            candidates["lambert"] = refine(
                values,
                normals,
                view,
                lambert.light_direction,
                None,
                robust,
                plain_rss=comparing,
                censored=tails,
            )
        lobes = CANDIDATES.get(model, [])
        not_fitted = {}
        for lobe in lobes:
            if lobe in not_fitted:
                continue
            n0 = initial_shininess(values, normals, view, lambert.light_direction, lobe=lobe)
            candidates[lobe] = refine(
                values,
                normals,
                view,
                lambert.light_direction,
                n0,
                robust,
                lobe=lobe,
                plain_rss=comparing,
                censored=tails,
            )
            if lobe == "phong" and model == "auto" and pixel_rc is not None:
                # Phong first: the other shapes only where it leaves a misfit (fit.select)
                phong_fit = candidates[lobe]
                phong = residual_structure(
                    phong_fit, values, normals, view, rows, cols, tails=tails
                )
                not_fitted = families_not_fitted(model, phong)
                not_fitted = screened(not_fitted, phong_fit, values, normals, view)  # fit.screen
        if tails is not None and pixel_rc is not None:
            # the Tobit terms need the noise at the clip level: measured on a first fit's
            # residuals, then the candidates that can still win refitted with it (fit.bounds)
            name, first = list(candidates.items())[-1]
            if phong is not None and first is candidates.get("phong") and "clip_noise" in phong:
                noise = phong["clip_noise"]  # measured with Phong's structure, above
            else:
                noise = clip_noise(first, values, normals, view, rows, cols, tails, lobe_of(name))

            def refit(name, c):
                return refine(
                    values,
                    normals,
                    view,
                    c.light_direction,
                    c.shininess,
                    robust,
                    lobe=lobe_of(name),
                    plain_rss=comparing,
                    censored=tails,
                )

            if noise is not None:
                tails = replace(tails, noise=noise)
                candidates, first_fits = refit_in_contention(candidates, refit, _bic_of)
    except PhotofitError as exc:
        return FitResult(False, str(exc))

    def select():  # a candidate chosen on its first fit is refitted, and the choice made again
        choice = select_model(candidates, model, values, normals, view, tails, left_out)
        if choice[0] not in first_fits:
            return choice
        first_fits.remove(choice[0])
        candidates[choice[0]] = refit(choice[0], candidates[choice[0]])
        return select()

    chosen, selection, counts = select()
    shading = candidates[chosen]

    def structure_of(name):
        if pixel_rc is None:
            return None
        return lambda fitted, fitted_values: (
            phong  # Phong's first fit, not refitted: its structure is measured already
            if phong is not None and fitted is phong_fit and fitted_values is values
            else residual_structure(fitted, fitted_values, normals, view, rows, cols, lobe_of(name))
        )

    gain, left = None, list[str]()
    if gain_basis is not None:

        def gained(name, contention=None):
            return fit_gain(
                values,
                normals,
                view,
                gain_basis,
                candidates[name],
                lobe_of(name),
                robust,
                tails,
                q_tails,
                structure_of(name),
                contention,
            )

        fitted = {chosen: gained(chosen)}
        if fitted[chosen][0].delta_bic > 0 and len(candidates) > 1:
            # a radial gain is in the data: each candidate that can still win with its own,
            # and BIC again (a model with more shape freedom absorbs part of a gain the data's
            # model needs; fit.gain_keep.gains_in_contention)
            for name in first_fits:  # each candidate refitted with the clip noise first
                candidates[name] = refit(name, candidates[name])
            first_fits.clear()
            chosen, selection, counts, left = gains_in_contention(
                fitted,
                candidates,
                gained,
                lambda fits: select_model(fits, model, values, normals, view, tails, left_out),
            )
        gain, shading, values, tails, structure = fitted[chosen]
    else:
        structure = structure_of(chosen)(shading, values) if pixel_rc is not None else None
    # before the intervals: a fit with nothing lit has a singular Jacobian
    if not np.any(shading.diffuse > 0) and not (  # a metal: a microfacet lobe, no diffuse
        is_microfacet(chosen) and shading.specular is not None and np.any(shading.specular > 0)
    ):
        return FitResult(False, "nothing is lit: the fitted diffuse term is not positive")
    lobe = lobe_of(chosen)
    uncertainty = "independent pixels"
    noise_covariance = None
    if clusters is not None:
        covariance = cluster_robust_covariance(
            values, normals, view, shading, clusters, lobe, tails, groups
        )
        uncertainty = "cluster-robust (sandwich), clusters of neighbouring pixels"
        if groups is not None:
            noise_covariance, total = covariance
            # what the parameters absorbed: at least the lack of fit's excess over the noise
            misfit, weights = misfit_covariance(
                noise_covariance, total, structure, shading.shininess is not None
            )
            covariance = noise_covariance + misfit
            uncertainty = (
                "cluster-robust (sandwich) over single pixels and 2, 4 and 8 "
                "px blocks, the largest (noise), plus a misfit term: the positive "
                f"part of the sandwich over blocks about 1/{MISFIT_BLOCKS} of the "
                "object across in excess of it, times {:.3g} on the light and the lobe's "
                "shape, {:.3g} on the coefficients (photofit.fit.misfit)".format(*weights)
            )
        shading = replace(shading, covariance=cast(np.ndarray, covariance))  # a pair: unpacked
    if gain is not None and gain.kept:  # the gain's uncertainty, in every parameter's
        shading = replace(shading, covariance=shading.covariance + gain.covariance_term())
        if noise_covariance is not None:
            noise_covariance = noise_covariance + gain.covariance_term(noise_only=True)
        uncertainty += "; plus the fitted vignetting gain's (photofit.fit.gain)"
    data = roughness_block(
        describe(shading, chosen, light_colour, ambient_colour, noise_covariance), chosen
    )
    data = sigma_block(data, chosen)
    data["model_selection"] = selection_record(chosen, selection, not_fitted)
    if first_fits:
        data["model_selection"]["not_refitted"] = {
            name: "out of contention: its fit without the clip noise (fit.bounds)"
            for name in first_fits
        }
    data["uncertainty"] = uncertainty
    if gain is not None:
        compared = sorted(set(fitted) - set(left))  # left: out of contention (fit.gain_keep)
        data["vignetting"] = {**gain.to_dict(), "models_compared_with_it": compared}
        data["vignetting"].update({"models_out_of_contention": sorted(left)} if left else {})
    core = near = None
    if counts is not None:
        core = (counts["core_clipped"], counts["core"] + counts["core_clipped"])
        near = counts["near"] + counts["near_clipped"]
    clipped_count = (0 if tails is None else len(tails)) + int(dropped_clipped)
    if core is None and clipped_count:
        core = (clipped_count, int(valid.sum()) + int(dropped_clipped))
    elif core is not None and dropped_clipped:
        core = (core[0] + int(dropped_clipped), core[1] + int(dropped_clipped))
    data["warnings"] = fit_warnings(
        shading,
        structure,
        core,
        near,
        tone_curve_known,
        gain,
        "alpha" if is_microfacet(chosen) else ("n" if shading.specular is not None else "sigma"),
    )
    rss = selection[chosen]["rss"]
    if gain is not None and gain.kept:
        rss = shading.plain_rss if np.isfinite(shading.plain_rss) else shading.rss
    residual_rms = float(np.sqrt(rss / shading.observations))
    data["metrics"] = {
        "pixels_used": int(valid.sum()),
        "pixels_excluded": int((~valid).sum()),
        "pixels_censored": 0 if tails is None else len(tails),
        "residual_rmse": residual_rms,
        "psnr_db": float(20 * np.log10(peak / residual_rms)) if residual_rms > 0 else float("inf"),
        "fit_time_s": time.perf_counter() - start,
    }
    if structure is not None:
        data["metrics"]["noise_sigma"] = structure["noise_sigma"]
        data["metrics"]["lack_of_fit_ratio"] = structure["ratio"]
        data["metrics"]["residual_block_ratio"] = structure["block_ratio"]
    message = f"fitted {chosen} model to {int(valid.sum()):,} pixels"
    if data["warnings"]:
        message += f" ({len(data['warnings'])} warning{'s' * (len(data['warnings']) > 1)})"
    return FitResult(True, message, data)
