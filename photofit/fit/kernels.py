"""Single-pass numba kernels for the estimators' full-resolution steps.

Each visits the pixels once and keeps only small sums, instead of building (P, k) design
matrices: for the Lambert estimator the Gram matrices of ``[N, 1, I]`` and ``[N.L, 1, I]`` and
the selection of lit, non-outlier pixels; for the refinement the Gram matrix of the model's
basis and its derivatives with the pixel values (:func:`shading_gram`).

The public functions are Python wrappers: they pass every array the kernel reads as a read-only
view (:func:`photofit.jit.readonly`: one numba signature per kernel), and the kernels
that evaluate lobes are templates compiled per lobe family on its first use
(:class:`photofit.lobes.dispatch.FamilyKernels`), given the current coating's index and table
at run time (``medium``, :func:`photofit.lobes.medium.coating_medium`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..jit import readonly
from ..lobes.dispatch import FamilyKernels, diffuse_lobe, specular_lobe
from ..lobes.medium import coating_medium

#: Modes of :func:`shading_gram`: the packed fitter modes of the lobe registry
#: (:func:`photofit.lobes.family_mode`; GGX and Beckmann with the coated diffuse are
#: ``photofit.lobes.family_mode("ggx")`` etc.).
LAMBERT, PHONG, BLINN = 0, 1, 2

__all__ = [
    "normal_gram",
    "cosine_gram",
    "select_lit_inliers",
    "shading_gram",
    "cluster_scores",
    "largest_residuals",
    "basis_rows",
    "lobe_with_derivatives",
    "LAMBERT",
    "PHONG",
    "BLINN",
]

#: The kernels that evaluate lobes, per packed mode (``_LOBE_KERNELS.family(mode)``).
_LOBE_KERNELS = FamilyKernels()


def normal_gram(normals: np.ndarray, values: np.ndarray, used: np.ndarray) -> np.ndarray:
    """Gram matrix (7, 7) of the rows [nx, ny, nz, 1, I_r, I_g, I_b] of the used pixels."""
    return _normal_gram(readonly(normals), readonly(values), readonly(used))


@njit(cache=True)
def _normal_gram(normals, values, used):
    gram = np.zeros((7, 7))
    row = np.empty(7)
    for p in range(normals.shape[0]):
        if not used[p]:
            continue
        row[0], row[1], row[2], row[3] = normals[p, 0], normals[p, 1], normals[p, 2], 1.0
        row[4], row[5], row[6] = values[p, 0], values[p, 1], values[p, 2]
        for i in range(7):
            for j in range(i, 7):
                gram[i, j] += row[i] * row[j]
    for i in range(7):
        for j in range(i):
            gram[i, j] = gram[j, i]
    return gram


def cosine_gram(
    normals: np.ndarray, values: np.ndarray, used: np.ndarray, light: np.ndarray
) -> np.ndarray:
    """Gram matrix (5, 5) of the rows [N.L, 1, I_r, I_g, I_b] of the used pixels."""
    return _cosine_gram(readonly(normals), readonly(values), readonly(used), readonly(light))


@njit(cache=True)
def _cosine_gram(normals, values, used, light):
    gram = np.zeros((5, 5))
    row = np.empty(5)
    for p in range(normals.shape[0]):
        if not used[p]:
            continue
        row[0] = normals[p, 0] * light[0] + normals[p, 1] * light[1] + normals[p, 2] * light[2]
        row[1] = 1.0
        row[2], row[3], row[4] = values[p, 0], values[p, 1], values[p, 2]
        for i in range(5):
            for j in range(i, 5):
                gram[i, j] += row[i] * row[j]
    for i in range(5):
        for j in range(i):
            gram[i, j] = gram[j, i]
    return gram


def select_lit_inliers(
    normals: np.ndarray,
    values: np.ndarray,
    valid: np.ndarray,
    light: np.ndarray,
    rho: np.ndarray,
    alpha: np.ndarray,
    tolerance: np.ndarray,
    lit_threshold: float,
    out: np.ndarray,
) -> int:
    """out[p] = valid, lit (N.L > lit_threshold) and |I - (rho N.L + alpha)| <= tolerance;
    returns the count."""
    arrays = (normals, values, valid, light, rho, alpha, tolerance)
    # mypy reads numba's Dispatcher.__call__ as taking no arguments after a star-argument
    return _select_lit_inliers(*map(readonly, arrays), float(lit_threshold), out)  # type: ignore[call-arg]


@njit(cache=True)
def _select_lit_inliers(normals, values, valid, light, rho, alpha, tolerance, lit_threshold, out):
    count = 0
    for p in range(normals.shape[0]):
        keep = valid[p]
        if keep:
            cos = normals[p, 0] * light[0] + normals[p, 1] * light[1] + normals[p, 2] * light[2]
            keep = cos > lit_threshold
            if keep:
                for c in range(3):
                    if abs(values[p, c] - (rho[c] * cos + alpha[c])) > tolerance[c]:
                        keep = False
                        break
        out[p] = keep
        count += keep
    return count


@_LOBE_KERNELS.template(inline="always")
def lobe_with_derivatives(
    lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, shininess, mode, medium
):
    """The specular lobe of ``mode`` and its derivatives ``(s, ds1, ds2, ds/dlog slot)``.

    The formulas are the registry's (:mod:`photofit.lobes`, e.g. :mod:`photofit.lobes.phong`:
    d(R.V)/de_i = 2 tn_i (N.V) - vt_i, ds/de_i = n s / cos beta * dcos/de_i,
    ds/d(log n) = n s log(cos beta)); ``shininess`` is the fitter's shape slot (n, or 1/alpha
    for a microfacet lobe). A template (see the module); the kernels of the fitter and of the
    joint set fit call it.
    """
    return specular_lobe(
        lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, shininess, mode, medium
    )


@_LOBE_KERNELS.template(inline="always")
def _basis_row(row, values, normals, view, p, light, t1, t2, shininess, mode, medium):
    """Fill ``row`` with pixel p's [B, I] (the columns are listed in :func:`shading_gram`;
    its kernels write the same row out themselves)."""
    lx, ly, lz = light[0], light[1], light[2]
    nx, ny, nz = normals[p, 0], normals[p, 1], normals[p, 2]
    vx, vy, vz = view[p, 0], view[p, 1], view[p, 2]
    tn1 = nx * t1[0] + ny * t1[1] + nz * t1[2]
    tn2 = nx * t2[0] + ny * t2[1] + nz * t2[2]
    vt1 = vx * t1[0] + vy * t1[1] + vz * t1[2]
    vt2 = vx * t2[0] + vy * t2[1] + vz * t2[2]
    d, row[0], row[1], dd_slot = diffuse_lobe(
        lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, shininess, mode, medium
    )
    k = 4
    if mode == LAMBERT:
        row[2], row[3] = d, 1.0
    else:
        k = 9
        s, row[2], row[3], row[4] = lobe_with_derivatives(
            lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, shininess, mode, medium
        )
        row[5], row[6], row[7], row[8] = d, 1.0, s, dd_slot
    row[k], row[k + 1], row[k + 2] = values[p, 0], values[p, 1], values[p, 2]


#: Pixels per block of :func:`shading_gram`: the rows are filled a block at a time and the
#: block's Gram matrix added by one BLAS product (a 256 x 12 block is 24 kB, in cache).
GRAM_BLOCK = 256


def shading_gram(
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    light: np.ndarray,
    t1: np.ndarray,
    t2: np.ndarray,
    shininess: float,
    mode: int,
    weights: np.ndarray,
) -> np.ndarray:
    r"""Weighted Gram matrix of [B, I] for the refinement (see :mod:`photofit.fit.refine`).

    B's columns: Lambert (mode 0) ``[dd1, dd2, d, 1]``; a specular family (Phong 1, Blinn-Phong
    2, the microfacet ones) ``[dd1, dd2, ds1, ds2, ds_logn, d, 1, s, dd_logn]`` (dd_logn, the
    diffuse lobe's slot derivative, is 0 but for the rough-coated diffuse); then the three
    channels of I. d and s are the
    model's own scalar functions; their derivatives follow the refinement's docstring.
    The sum :math:`\sum_p w_p r_p r_p^T` is taken :data:`GRAM_BLOCK` rows at a time, each
    block's as one matrix product :math:`(W R)^T R`. ``weights`` empty: all 1.
    """
    arrays = map(readonly, (values, normals, view, light, t1, t2))
    family = _LOBE_KERNELS.family(mode)
    kernel = family._lambert_gram if mode == LAMBERT else family._shading_gram
    return kernel(*arrays, float(shininess), int(mode), coating_medium(mode), readonly(weights))


@_LOBE_KERNELS.template(cache=True)
def _shading_gram(values, normals, view, light, t1, t2, shininess, mode, medium, weights):
    # a specular family (or Oren-Nayar): 9 basis columns, the row written out so that its size
    # is a constant and the loop-invariant light and tangents are read once (1.3-1.5x faster
    # than through _basis_row, the same numbers)
    gram = np.zeros((12, 12))
    rows = np.zeros((GRAM_BLOCK, 12))
    weighted = np.zeros((GRAM_BLOCK, 12))
    use_weights = weights.shape[0] > 0
    lx, ly, lz = light[0], light[1], light[2]
    t10, t11, t12 = t1[0], t1[1], t1[2]
    t20, t21, t22 = t2[0], t2[1], t2[2]
    count = normals.shape[0]
    for start in range(0, count, GRAM_BLOCK):
        filled = min(GRAM_BLOCK, count - start)
        for q in range(filled):
            p = start + q
            nx, ny, nz = normals[p, 0], normals[p, 1], normals[p, 2]
            vx, vy, vz = view[p, 0], view[p, 1], view[p, 2]
            tn1 = nx * t10 + ny * t11 + nz * t12
            tn2 = nx * t20 + ny * t21 + nz * t22
            vt1 = vx * t10 + vy * t11 + vz * t12
            vt2 = vx * t20 + vy * t21 + vz * t22
            d, dd1, dd2, dd_slot = diffuse_lobe(
                lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, shininess, mode, medium
            )
            s, ds1, ds2, ds_slot = lobe_with_derivatives(
                lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, shininess, mode, medium
            )
            row = rows[q]
            row[0], row[1], row[2], row[3], row[4] = dd1, dd2, ds1, ds2, ds_slot
            row[5], row[6], row[7], row[8] = d, 1.0, s, dd_slot
            row[9], row[10], row[11] = values[p, 0], values[p, 1], values[p, 2]
            w = weights[p] if use_weights else 1.0
            for i in range(12):
                weighted[q, i] = w * row[i]
        if filled < GRAM_BLOCK:  # the last block: its unused rows add nothing
            weighted[filled:] = 0.0
        gram += np.dot(weighted.T, rows)
    return 0.5 * (gram + gram.T)  # (w r_i) r_j and (w r_j) r_i round differently


@_LOBE_KERNELS.template(cache=True)
def _lambert_gram(values, normals, view, light, t1, t2, shininess, mode, medium, weights):
    # Lambert (mode 0): 4 basis columns, as _shading_gram
    gram = np.zeros((7, 7))
    rows = np.zeros((GRAM_BLOCK, 7))
    weighted = np.zeros((GRAM_BLOCK, 7))
    use_weights = weights.shape[0] > 0
    lx, ly, lz = light[0], light[1], light[2]
    t10, t11, t12 = t1[0], t1[1], t1[2]
    t20, t21, t22 = t2[0], t2[1], t2[2]
    count = normals.shape[0]
    for start in range(0, count, GRAM_BLOCK):
        filled = min(GRAM_BLOCK, count - start)
        for q in range(filled):
            p = start + q
            nx, ny, nz = normals[p, 0], normals[p, 1], normals[p, 2]
            vx, vy, vz = view[p, 0], view[p, 1], view[p, 2]
            tn1 = nx * t10 + ny * t11 + nz * t12
            tn2 = nx * t20 + ny * t21 + nz * t22
            vt1 = vx * t10 + vy * t11 + vz * t12
            vt2 = vx * t20 + vy * t21 + vz * t22
            d, dd1, dd2, _ = diffuse_lobe(
                lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, shininess, mode, medium
            )
            row = rows[q]
            row[0], row[1], row[2], row[3] = dd1, dd2, d, 1.0
            row[4], row[5], row[6] = values[p, 0], values[p, 1], values[p, 2]
            w = weights[p] if use_weights else 1.0
            for i in range(7):
                weighted[q, i] = w * row[i]
        if filled < GRAM_BLOCK:  # the last block: its unused rows add nothing
            weighted[filled:] = 0.0
        gram += np.dot(weighted.T, rows)
    return 0.5 * (gram + gram.T)


def cluster_scores(
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    light: np.ndarray,
    t1: np.ndarray,
    t2: np.ndarray,
    shininess: float,
    mode: int,
    coefficients: np.ndarray,
    linear: np.ndarray,
    mix: np.ndarray,
    index: np.ndarray,
    clusters: np.ndarray,
    n_clusters: int,
    n_parameters: int,
) -> np.ndarray:
    """Per-cluster sums of the score J_i^T r_i, for a cluster-robust (sandwich) covariance.

    ``coefficients`` (k_lin, 3) are the linear coefficients of the columns ``linear`` of B;
    channel c's Jacobian row is ``B @ mix[c]`` and lands on the parameters ``index[c]``.
    """
    kernel = _LOBE_KERNELS.family(mode)._cluster_scores
    return kernel(
        *map(readonly, (values, normals, view, light, t1, t2)),
        float(shininess),
        int(mode),
        coating_medium(mode),
        *map(readonly, (coefficients, linear, mix, index, clusters)),
        int(n_clusters),
        int(n_parameters),
    )


@_LOBE_KERNELS.template(cache=True)
def _cluster_scores(
    values,
    normals,
    view,
    light,
    t1,
    t2,
    shininess,
    mode,
    medium,
    coefficients,
    linear,
    mix,
    index,
    clusters,
    n_clusters,
    n_parameters,
):
    size = (4 if mode == LAMBERT else 9) + 3
    k = size - 3
    scores = np.zeros((n_clusters, n_parameters))
    row = np.empty(size)
    for p in range(normals.shape[0]):
        _basis_row(row, values, normals, view, p, light, t1, t2, shininess, mode, medium)
        cluster = clusters[p]
        for c in range(3):
            model = 0.0
            for j in range(linear.shape[0]):
                model += coefficients[j, c] * row[linear[j]]
            residual = row[k + c] - model
            for q in range(mix.shape[2]):
                jac = 0.0
                for i in range(k):
                    jac += row[i] * mix[c, i, q]
                scores[cluster, index[c, q]] += jac * residual
    return scores


def largest_residuals(
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    light: np.ndarray,
    shininess: float,
    mode: int,
    coefficients: np.ndarray,
    out: np.ndarray,
) -> None:
    """out[p] = max over channels of |I_c - (rho_c d + alpha_c + sigma_c s)| at pixel p."""
    kernel = _LOBE_KERNELS.family(mode)._largest_residuals
    arrays = map(readonly, (values, normals, view, light))
    kernel(*arrays, float(shininess), int(mode), coating_medium(mode), readonly(coefficients), out)


@_LOBE_KERNELS.template(cache=True)
def _largest_residuals(values, normals, view, light, shininess, mode, medium, coefficients, out):
    lx, ly, lz = light[0], light[1], light[2]
    for p in range(normals.shape[0]):
        nx, ny, nz = normals[p, 0], normals[p, 1], normals[p, 2]
        vx, vy, vz = view[p, 0], view[p, 1], view[p, 2]
        d = diffuse_lobe(
            lx, ly, lz, nx, ny, nz, vx, vy, vz, 0.0, 0.0, 0.0, 0.0, shininess, mode, medium
        )[0]
        s = specular_lobe(
            lx, ly, lz, nx, ny, nz, vx, vy, vz, 0.0, 0.0, 0.0, 0.0, shininess, mode, medium
        )[0]
        largest = 0.0
        for c in range(3):
            model = coefficients[0, c] * d + coefficients[1, c]
            if mode != LAMBERT:
                model += coefficients[2, c] * s
            largest = max(largest, abs(values[p, c] - model))
        out[p] = largest


def basis_rows(
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    light: np.ndarray,
    t1: np.ndarray,
    t2: np.ndarray,
    shininess: float,
    mode: int,
    out: np.ndarray,
) -> None:
    """out[p] = pixel p's row [B, I] (columns as in :func:`shading_gram`), for the few pixels
    whose residuals are not plain squares (censored, clipped ones)."""
    kernel = _LOBE_KERNELS.family(mode)._basis_rows
    arrays = map(readonly, (values, normals, view, light, t1, t2))
    kernel(*arrays, float(shininess), int(mode), coating_medium(mode), out)


@_LOBE_KERNELS.template(cache=True)
def _basis_rows(values, normals, view, light, t1, t2, shininess, mode, medium, out):
    for p in range(normals.shape[0]):
        _basis_row(out[p], values, normals, view, p, light, t1, t2, shininess, mode, medium)
