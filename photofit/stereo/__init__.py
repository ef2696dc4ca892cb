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
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError, check_choice

if TYPE_CHECKING:  # for the hints only: `import photofit.stereo` stays light (no numba)
    from .lambert import NormalEstimate

__all__ = [
    "estimate_normals",
    "METHODS",
    "angular_errors",
    "ambient_significance",
    "AMBIENT_Z",
    "AMBIENT_SHARE",
]

METHODS = ("woodham", "robust", "refined")
#: ``ambient="auto"``: a pixel's ambient is significant when it is this many standard errors
#: above zero ...
AMBIENT_Z = 3.0
#: ... and the ambient term is kept when this share of the measured pixels has one.
AMBIENT_SHARE = 0.5


def angular_errors(estimated: ArrayLike, truth: ArrayLike) -> np.ndarray:
    """Angles (degrees) between rows of two (P, 3) arrays of unit vectors."""
    cosine = np.clip(np.sum(np.asarray(estimated) * np.asarray(truth), axis=-1), -1.0, 1.0)
    return np.degrees(np.arccos(cosine))


def estimate_normals(
    values: ArrayLike,
    directions: ArrayLike,
    intensities: ArrayLike | None = None,
    view: ArrayLike | None = None,
    method: str = "refined",
    ambient: str | bool = "auto",
    lobe: str = "phong",
    observed: ArrayLike | None = None,
    progress: bool = False,
) -> dict[str, Any]:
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
    ambient : {"auto", True, False}
        Fit a per-pixel ambient term (not with "woodham"). "auto" (default): the robust stage
        is solved with and without it, and the term is kept when the data favour it
        (:func:`ambient_significance`: at least :data:`AMBIENT_SHARE` of the pixels have an
        ambient :data:`AMBIENT_Z` standard errors above zero); the refinement then runs once,
        with the choice.
    lobe : str
        The refinement's shared lobe: a family of the lobe registry with a specular lobe
        (:data:`photofit.stereo.refine.LOBES`: "phong" (default), "blinn", "ggx", "beckmann",
        "ggx-lambert", "beckmann-lambert", "gltf"), its diffuse lobe the per-pixel albedo's;
        or "auto": Phong, GGX and Beckmann each refined, the lowest Tukey loss under one noise
        model kept (:mod:`photofit.stereo.choose`).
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
    from .refine import LOBES

    check_choice("method", method, METHODS)
    check_choice("lobe", lobe, (*LOBES, "auto"))
    grey, column = grey_observations(values, intensities)
    count = grey.shape[1]
    intensities = np.ones((count, 3)) if intensities is None else np.asarray(intensities, float)
    view = np.broadcast_to(
        np.array([0.0, 0.0, 1.0]) if view is None else np.asarray(view, np.float64), (len(grey), 3)
    )
    observed = np.ones(grey.shape, bool) if observed is None else np.asarray(observed, bool)
    if ambient not in (True, False, "auto"):
        raise PhotofitError(f"ambient: expected True, False or 'auto', got {ambient!r}")
    ambient_column = column if ambient is not False and method != "woodham" else None
    # pixels lit in fewer than three images cannot be measured (dark, or outside the object)
    keep = np.count_nonzero((grey > 0) & observed, axis=1) >= 3
    if not keep.any():
        raise PhotofitError("values: no pixel is lit in three images")
    if method == "woodham":
        estimate = woodham(grey[keep], directions)
    else:
        estimate = robust_lambert(grey[keep], directions, ambient_column, observed[keep])
    choice = _ambient_choice(ambient, method)
    if ambient == "auto" and method != "woodham":
        share = ambient_significance(grey[keep], directions, column, estimate)
        choice = {
            "chosen": bool(share >= AMBIENT_SHARE),
            "asked": "auto",
            "significant_share": share,
            "reason": f"{share:.1%} of the pixels have an ambient {AMBIENT_Z:g} "
            f"standard errors above 0 in the robust fit (kept from "
            f"{AMBIENT_SHARE:.0%})",
        }
        if not choice["chosen"]:
            ambient_column = None
            estimate = robust_lambert(grey[keep], directions, None, observed[keep])
    estimate, keep = _measured(estimate, keep)
    if method == "refined":
        from tqdm import tqdm  # start-up cost: tqdm, only for the refinement

        # start-up cost: the numba kernels
        from .choose import AUTO_LOBES, refine_auto
        from .refine import NOTES_LOBES, REFINE_ROUNDS, REGISTRY_ROUNDS, refine_normals

        families = AUTO_LOBES if lobe == "auto" else (lobe,)
        with tqdm(
            total=sum(REFINE_ROUNDS if f in NOTES_LOBES else REGISTRY_ROUNDS for f in families),
            desc="refining",
            unit="round",
            disable=None if progress else True,
            leave=False,
        ) as bar:
            arguments = (grey[keep], directions, view[keep], estimate, ambient_column)
            if lobe == "auto":
                estimate = refine_auto(*arguments, observed[keep], progress=bar.update)
            else:
                estimate = refine_normals(*arguments, observed[keep], lobe, progress=bar.update)
        estimate, keep = _measured(estimate, keep)
    # start-up cost: photofit.model loads the numba kernels
    from ..model import diffuse_factor
    from .refine import lobe_terms

    light = np.asarray(directions, float)
    light = light / np.linalg.norm(light, axis=1, keepdims=True)
    shading = diffuse_factor(light[None], estimate.normals[:, None])
    offset = None
    if estimate.material is not None:  # the refinement's family: its diffuse and its lobe
        material = estimate.material
        shading, specular = lobe_terms(
            light, estimate.normals, view[keep], material["shininess"], material["lobe"]
        )
        offset = estimate.material["specular"] * specular
    if estimate.ambient is not None:
        extra = estimate.ambient[:, None] * column[None]
        offset = extra if offset is None else offset + extra
    weights = estimate.weights if method != "woodham" else (shading > 0).astype(float)
    albedo = np.zeros((len(grey), 3))
    albedo[keep] = channel_albedo(
        np.asarray(values)[:, keep], intensities, shading, weights, offset
    )
    estimate = _scatter(estimate, keep)
    std = estimate.std_deg[np.isfinite(estimate.std_deg)]
    summary = {
        "estimator": estimate.method,
        "iterations": int(estimate.iterations),
        "ambient": bool(ambient_column is not None),
        "ambient_choice": choice,
        "angle_std_deg": {
            "median": float(np.median(std)) if len(std) else None,
            "p90": float(np.percentile(std, 90)) if len(std) else None,
        },
        "observations_used": float(np.mean(estimate.weights[keep] > 0.1)),
        "pixels_unmeasured": int(np.sum(~keep)),
    }
    if estimate.noise is not None:
        summary["noise_model"] = {
            "s0": estimate.noise.s0,
            "s1": estimate.noise.s1,
            "formula": "sigma^2 = s0^2 + s1^2 * expected (grey units)",
        }
    if estimate.material is not None:
        summary["material"] = {
            **estimate.material,
            "units": "grey: light-intensity units, mean over channels",
        }
    return {"estimate": estimate, "albedo_rgb": albedo, "summary": summary}


def _ambient_choice(ambient, method):
    if method == "woodham":
        return {"chosen": False, "asked": ambient, "reason": "woodham fits no ambient term"}
    return {"chosen": ambient is True, "asked": ambient, "reason": "as asked"}


def ambient_significance(
    grey: ArrayLike, directions: ArrayLike, column: ArrayLike, estimate: NormalEstimate
) -> float:
    r"""Share of the pixels whose fitted ambient is more than :data:`AMBIENT_Z` standard
    errors above zero.

    The standard error of :math:`a` is the (4, 4) element of :math:`(M^T W M)^{-1}`,
    :math:`M_k = (L_k, u_k)`, :math:`W_k = w_k / \sigma_k^2` with the robust fit's final
    weights :math:`w_k` and noise model :math:`\sigma_k^2 = s_0^2 + s_1^2 \max(L_k\cdot b, 0)`.
    With no ambient light, :math:`a/\mathrm{se}(a)` is about standard normal (0.1% above 3).

    Parameters
    ----------
    grey : (P, K) array
    directions : (K, 3) array
    column : (K,) array
        The ambient column :math:`u_k`.
    estimate : NormalEstimate
        :func:`~photofit.stereo.lambert.robust_lambert` with the ambient term.

    Returns
    -------
    float
    """
    if estimate.ambient is None or estimate.noise is None:
        raise PhotofitError("estimate: needs robust_lambert's fit with the ambient term")
    light = np.asarray(directions, float)
    light = light / np.linalg.norm(light, axis=1, keepdims=True)
    design = np.column_stack([light, column])
    rows = np.all(np.isfinite(estimate.normals), axis=1) & np.isfinite(estimate.ambient)
    if not rows.any():
        return 0.0
    expected = (estimate.normals[rows] * estimate.albedo[rows, None]) @ light.T
    variance = estimate.noise.s0**2 + estimate.noise.s1**2 * np.maximum(expected, 0.0)
    normal = np.einsum("pk,ki,kj->pij", estimate.weights[rows] / variance, design, design)
    with np.errstate(invalid="ignore", divide="ignore"):
        se = np.sqrt(np.abs(np.linalg.pinv(normal)[:, 3, 3]))
        z = estimate.ambient[rows] / se
    return float(np.count_nonzero(np.nan_to_num(z, nan=0.0) > AMBIENT_Z) / len(rows))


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
    return replace(
        estimate,
        normals=estimate.normals[rows],
        albedo=estimate.albedo[rows],
        ambient=None if estimate.ambient is None else estimate.ambient[rows],
        std_deg=estimate.std_deg[rows],
        weights=estimate.weights[rows],
    )


def _scatter(estimate, keep):
    """The estimate over every pixel: NaN normals, zero albedo, infinite error elsewhere."""

    def full(array, fill):
        out = np.full((len(keep),) + array.shape[1:], fill, float)
        out[keep] = array
        return out

    return replace(
        estimate,
        normals=full(estimate.normals, np.nan),
        albedo=full(estimate.albedo, 0.0),
        ambient=None if estimate.ambient is None else full(estimate.ambient, 0.0),
        std_deg=full(estimate.std_deg, np.inf),
        weights=full(estimate.weights, 0.0),
    )
