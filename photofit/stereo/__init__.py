"""Photometric stereo: per-pixel normals and albedo of any object, from images under known lights.

The pipeline photofit runs for an object without a mesh: lights from a sphere
(``photofit lights``), then the object's normals from the same lights (this package), then its
material fitted on those normals (:func:`photofit.fit.joint.fit_known_lights`, or any fit on a
normal-map geometry, :func:`photofit.geometry_normals.normal_map_surface`).

* :func:`photofit.stereo.lambert.woodham` — Woodham's least squares, the baseline;
* :func:`photofit.stereo.lambert.robust_lambert` — shadows and highlights left out per pixel,
  with thresholds from a fitted noise model;
* :func:`photofit.stereo.refine.refine_normals` — a shared Phong/Blinn lobe fitted with the
  per-pixel normals (the highlight modelled rather than discarded);
* :func:`photofit.stereo.integrate.integrate_normals` — depth from the normals;
* :func:`photofit.pipeline.normals.normals_from_folder` — all of it on a DiLiGenT-layout folder
  (above this package: it reads and writes the files).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import PhotofitError, check_choice

__all__ = ["estimate_normals", "METHODS", "angular_errors"]

METHODS = ("woodham", "robust", "refined")


def angular_errors(estimated, truth):
    """Angles (degrees) between rows of two (P, 3) arrays of unit vectors."""
    cosine = np.clip(np.sum(np.asarray(estimated) * np.asarray(truth), axis=-1), -1.0, 1.0)
    return np.degrees(np.arccos(cosine))


def estimate_normals(values, directions, intensities=None, view=None, method="refined",
                     ambient=False, lobe="phong", observed=None, progress=False):
    """Normals, albedo and confidence of P object pixels seen under K known lights.

    Parameters
    ----------
    values : (K, P, 3) array
        Linear values of the same pixels in each image.
    directions : (K, 3) array
        Unit light directions (camera space).
    intensities : (K, 3) array, optional
        RGB light intensities (default ones).
    view : (P, 3) array, optional
        Unit view vectors (default ``(0, 0, 1)``: orthographic); used by the refinement.
    method : {"woodham", "robust", "refined"}
    ambient : bool
        Fit a per-pixel ambient term (not with "woodham").
    lobe : {"phong", "blinn"}
    observed : (P, K) bool array, optional
        Observations that may be used (e.g. not clipped); Woodham's baseline uses all.
    progress : bool
        A progress bar (tqdm; shown on terminals only) over the refinement's rounds.

    Returns
    -------
    dict
        ``estimate`` (:class:`~photofit.stereo.lambert.NormalEstimate`), ``albedo_rgb``
        (P, 3) and ``summary`` (JSON-ready).
    """
    # start-up cost: the numba kernels; `import photofit.stereo` stays light
    from .lambert import channel_albedo, grey_observations, robust_lambert, woodham

    check_choice("method", method, METHODS)
    check_choice("lobe", lobe, ("phong", "blinn"))
    grey, column = grey_observations(values, intensities)
    count = grey.shape[1]
    intensities = np.ones((count, 3)) if intensities is None else np.asarray(intensities, float)
    view = np.broadcast_to(np.array([0.0, 0.0, 1.0]) if view is None else
                           np.asarray(view, np.float64), (len(grey), 3))
    observed = np.ones(grey.shape, bool) if observed is None else np.asarray(observed, bool)
    ambient_column = column if ambient and method != "woodham" else None
    # pixels lit in fewer than three images cannot be measured (dark, or outside the object)
    keep = np.count_nonzero((grey > 0) & observed, axis=1) >= 3
    if not keep.any():
        raise PhotofitError("values: no pixel is lit in three images")
    if method == "woodham":
        estimate = woodham(grey[keep], directions)
    else:
        estimate = robust_lambert(grey[keep], directions, ambient_column, observed[keep])
    estimate, keep = _measured(estimate, keep)
    if method == "refined":
        from tqdm import tqdm  # start-up cost: tqdm, only for the refinement

        from .refine import REFINE_ROUNDS, refine_normals  # start-up cost: the numba kernels

        with tqdm(total=REFINE_ROUNDS, desc="refining", unit="round",
                  disable=None if progress else True, leave=False) as bar:
            estimate = refine_normals(grey[keep], directions, view[keep], estimate,
                                      ambient_column, observed[keep], lobe,
                                      progress=bar.update)
        estimate, keep = _measured(estimate, keep)
    # start-up cost: photofit.model loads the numba kernels
    from ..model import diffuse_factor, specular_factor

    light = np.asarray(directions, float)
    light = light / np.linalg.norm(light, axis=1, keepdims=True)
    shading = diffuse_factor(light[None], estimate.normals[:, None])
    offset = None
    if estimate.material is not None:
        offset = estimate.material["specular"] * specular_factor(
            light[None], estimate.normals[:, None], view[keep][:, None],
            estimate.material["shininess"], lobe)
    if estimate.ambient is not None:
        extra = estimate.ambient[:, None] * column[None]
        offset = extra if offset is None else offset + extra
    weights = estimate.weights if method != "woodham" else (shading > 0).astype(float)
    albedo = np.zeros((len(grey), 3))
    albedo[keep] = channel_albedo(np.asarray(values)[:, keep], intensities, shading, weights,
                                  offset)
    estimate = _scatter(estimate, keep)
    std = estimate.std_deg[np.isfinite(estimate.std_deg)]
    summary = {"estimator": estimate.method, "iterations": int(estimate.iterations),
               "ambient": bool(ambient_column is not None),
               "angle_std_deg": {"median": float(np.median(std)) if len(std) else None,
                                 "p90": float(np.percentile(std, 90)) if len(std) else None},
               "observations_used": float(np.mean(estimate.weights[keep] > 0.1)),
               "pixels_unmeasured": int(np.sum(~keep))}
    if estimate.noise is not None:
        summary["noise_model"] = {"s0": estimate.noise.s0, "s1": estimate.noise.s1,
                                  "formula": "sigma^2 = s0^2 + s1^2 * expected (grey units)"}
    if estimate.material is not None:
        summary["material"] = {**estimate.material,
                               "units": "grey: light-intensity units, mean over channels"}
    return {"estimate": estimate, "albedo_rgb": albedo, "summary": summary}


def _measured(estimate, keep):
    """The estimate without its pixels whose normal is not finite, and ``keep`` updated."""
    fine = np.all(np.isfinite(estimate.normals), axis=1) & (estimate.albedo > 0)
    if fine.all():
        return estimate, keep
    if not fine.any():
        raise PhotofitError("values: no pixel's normal could be measured")
    keep = keep.copy()
    keep[np.flatnonzero(keep)[~fine]] = False
    return _subset(estimate, fine), keep


def _subset(estimate, rows):
    return replace(estimate, normals=estimate.normals[rows], albedo=estimate.albedo[rows],
                   ambient=None if estimate.ambient is None else estimate.ambient[rows],
                   std_deg=estimate.std_deg[rows], weights=estimate.weights[rows])


def _scatter(estimate, keep):
    """The estimate over every pixel: NaN normals, zero albedo, infinite error elsewhere."""
    def full(array, fill):
        out = np.full((len(keep),) + array.shape[1:], fill, float)
        out[keep] = array
        return out

    return replace(estimate, normals=full(estimate.normals, np.nan),
                   albedo=full(estimate.albedo, 0.0),
                   ambient=None if estimate.ambient is None else full(estimate.ambient, 0.0),
                   std_deg=full(estimate.std_deg, np.inf), weights=full(estimate.weights, 0.0))
