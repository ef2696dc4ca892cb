r"""Uncertainty of a refined fit that holds when pixels share errors and when the model is off.

The sandwich estimator over clusters :math:`b` of neighbouring pixels,

.. math::

    C = A^{-1} \Bigl(\sum_b g_b g_b^T\Bigr) A^{-1}, \qquad A = J^T J, \quad
    g_b = \sum_{i \in b} J_i^T r_i,

keeps any correlation of the errors inside a cluster (JPEG's 8x8 blocks, interpolation) and
allows noise whose variance changes from pixel to pixel (shot noise). Its weakness: a parameter
that only one or two clusters inform (a small highlight inside one 8x8 block) has cluster
scores that cancel (the normal equations make them sum to 0), and its variance comes out near
0. Two remedies. Each cluster's score is **leverage-adjusted** (the "CR2" sandwich of Bell and
McCaffrey): the fit drew toward the cluster by its own information :math:`A_b = \sum_{i \in b}
J_i^T J_i`, so its residuals are shrunk by :math:`I - H_{bb}`, and

.. math::

    \tilde g_b = J_b^T (I - H_{bb})^{-1/2} r_b
    = A^{1/2} (I - \Lambda_b)^{-1/2} A^{-1/2} g_b, \qquad
    \Lambda_b = A^{-1/2} A_b A^{-1/2}

(the same from :math:`A_b` alone; :func:`_leverage_adjusted`, each factor at most
:data:`LEVERAGE_CAP`). It matters where a cluster holds much of a parameter's information, the
highlight's for ks and n: on JPEG captures their noise part's width rose from 0.36-0.46 to
0.46-0.62 of the estimates' spread, the light's and kd's by under 5%, and ks R/B's coverage
from 0.867/0.900 to 0.900/0.967 (60 seeds, 128x128). And the **noise** part is taken over
several cluster sizes :math:`\ell` (single pixels, unadjusted, and 2, 4 and 8 px blocks), each
parameter's variance the largest of them, with the correlations :math:`R` of the single-pixel
sandwich :math:`C_1`:

.. math::

    C = D R D, \qquad D = \mathrm{diag} \max_\ell \sqrt{(C_\ell)_{jj}}, \qquad
    R_{jk} = (C_1)_{jk} / \sqrt{(C_1)_{jj} (C_1)_{kk}}.

(The largest in the positive semi-definite sense, :math:`C \leftarrow C + (C_\ell - C)_+`, is
biased far up: the difference's sampling noise leaks into each parameter; on captures of the
exact model it made the light's cone 1.45 times the estimates' spread, this rule's 1.14.)

The **misfit** part is the same sandwich over coarse blocks (about 1/6 of the object across), which
also hold residuals structured at the scale of the object, in excess of the noise part:
:math:`(C_\text{coarse} - C_\text{noise})_+`, scaled by the misfit weights
(:func:`photofit.fit.diagnostics.misfit_weight`). The misfit the parameters absorbed leaves no
residual for a sandwich to see, so the fitter also takes the misfit part at least as large as the
lack of fit's excess, :math:`D\,C_\text{noise} D` with :math:`D = \mathrm{diag}\sqrt{(\rho^2 -
1)_+}` (:func:`lack_of_fit_covariance`), :math:`\rho` the residuals' RMS over the noise floor
measured in the image; the light and the lobe's shape take both from other floors than the channel
coefficients (:mod:`photofit.fit.misfit`). The coarse blocks' sandwich is not leverage-adjusted
(the misfit weight is calibrated on it). Parameters at a bound are held: the sandwich is over the
free ones, and a held parameter gets the variance it would have if free, infinite where the data do
not inform it (n or alpha without a highlight: stored as :data:`UNDETERMINED`, the largest float);
it stays out of the others' variances (no inf * 0) and out of the misfit terms.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np

from .bounds import _bounded_inverse, _embed_held, _residuals, censored_scores
from .kernels import basis_rows, cluster_scores
from .normal_equations import channel_maps, kernel_mode, normal_equations, tangent_basis
from .threads import thread_map

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from .bounds import Censored
    from .refine import ShadingFit

__all__ = [
    "positive_part",
    "pixel_scores",
    "cluster_robust_covariance",
    "lack_of_fit_covariance",
]


#: What an undetermined variance is stored as (the refinement's convention: inf through
#: ``np.nan_to_num``), so that differences and products of covariances stay defined; anything
#: from :data:`DETERMINED` up means "not determined" (:mod:`photofit.fit.describe` too).
UNDETERMINED = float(np.finfo(np.float64).max)
DETERMINED = 1e150


def _determined(matrix):
    """Which parameters' rows and columns are finite and below :data:`DETERMINED`."""
    small = np.isfinite(matrix) & (np.abs(matrix) < DETERMINED)
    return np.all(small, axis=0) & np.all(small, axis=1)


def positive_part(matrix: np.ndarray) -> np.ndarray:
    """The positive semi-definite part of a symmetric matrix (negative eigenvalues dropped),
    over the determined parameters (:func:`_determined`); an undetermined one's rows (a held
    parameter's infinite variance) get 0, and the others keep their part."""
    determined = _determined(matrix)
    out = np.zeros_like(matrix)
    if determined.any():
        block = matrix[np.ix_(determined, determined)]
        eigen, vectors = np.linalg.eigh((block + block.T) / 2.0)
        out[np.ix_(determined, determined)] = (vectors * np.maximum(eigen, 0.0)) @ vectors.T
    return out


def _held_variances(full_diagonal, scale):
    """``full_diagonal * scale``, :data:`UNDETERMINED` where the diagonal is not finite or is
    negative (a held parameter the data do not inform), even where ``scale`` is 0."""
    finite = np.isfinite(full_diagonal) & (full_diagonal >= 0) & (full_diagonal < DETERMINED)
    return np.where(finite, np.where(finite, full_diagonal, 0.0) * scale, UNDETERMINED)


def _fit_arrays(values, normals, view, fit):
    """The kernels' float64 C arrays of the pixels (``view`` broadcast to the normals' shape),
    whether the fit has a shape slot, and its linear coefficients stacked (diffuse, ambient,
    specular if any)."""
    values = np.ascontiguousarray(values, np.float64)
    normals = np.ascontiguousarray(normals, np.float64)
    view = np.ascontiguousarray(np.broadcast_to(view, normals.shape), np.float64)
    coefficients = np.vstack(
        [fit.diffuse, fit.ambient] + ([] if fit.specular is None else [fit.specular])
    )
    return values, normals, view, fit.shininess is not None, coefficients


def pixel_scores(
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    fit: ShadingFit,
    lobe: str = "phong",
    censored: Censored | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """J^T J of the fit and each pixel's score J_i^T r_i: (p, p) and (P + Q, p), the censored
    pixels' rows (:class:`photofit.fit.bounds.Censored`) after the others."""
    values, normals, view, slot, coefficients = _fit_arrays(values, normals, view, fit)
    _, jtj, _ = normal_equations(
        values,
        normals,
        view,
        fit.light_direction,
        fit.shininess,
        coefficients,
        np.ones(len(values)),
        lobe,
        censored,
    )
    linear, mix, index = channel_maps(coefficients, slot)
    t1, t2 = tangent_basis(fit.light_direction)
    mode = kernel_mode(fit.shininess, lobe)
    n = 1.0 if not slot else float(cast(float, fit.shininess))  # slot: not None
    scores = cluster_scores(
        values,
        normals,
        view,
        fit.light_direction,
        t1,
        t2,
        n,
        mode,
        coefficients,
        linear,
        mix,
        index,
        np.arange(len(values)),
        len(values),
        len(jtj),
    )
    if censored is not None and len(censored):
        scores = np.vstack(
            [
                scores,
                censored_scores(
                    censored,
                    np.arange(len(censored)),
                    len(censored),
                    fit.light_direction,
                    t1,
                    t2,
                    n,
                    mode,
                    coefficients,
                    linear,
                    mix,
                    index,
                    len(jtj),
                ),
            ]
        )
    return jtj, scores


def _sum_by(scores, ids):
    """The rows of ``scores`` (N, m) summed by ``ids`` (N,): (K, m), K the sorted distinct ids."""
    return _segment_sums(scores.T, ids).T


def _segment_sums(rows, ids):
    """The columns of ``rows`` (m, N) summed by ``ids``: (m, K), each sum in the order of the
    columns (a ``np.bincount`` per row, far cheaper than ``np.add.reduceat``; rows at once in
    threads, :mod:`photofit.fit.threads`)."""
    inverse, count = _inverse(ids)
    sums = thread_map(lambda row: np.bincount(inverse, row, count), rows, len(inverse))
    return np.array(sums).reshape(len(rows), count)


def cluster_robust_covariance(
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    fit: ShadingFit,
    clusters: np.ndarray | list[np.ndarray],
    lobe: str = "phong",
    censored: Censored | None = None,
    groups: np.ndarray | None = None,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Noise covariance over ``clusters`` (module docstring), and the coarse one.

    Parameters
    ----------
    values, normals, view : (P, 3) arrays
    fit : photofit.fit.refine.ShadingFit
    clusters : (P + Q,) int array, or a list of them
        Cluster ids of the pixels (then of the censored ones), one array per cluster size;
        single pixels are always among them.
    censored : photofit.fit.bounds.Censored, optional
    groups : (P + Q,) int array, optional
        Coarse blocks. When given the result is the pair (noise, coarse) covariances.
    """
    jtj, scores = pixel_scores(values, normals, view, fit, lobe, censored)
    state = fit.bound if fit.bound is not None else np.zeros(len(jtj), np.int8)
    bread, full = _bounded_inverse(jtj, state)
    observations = fit.observations
    free = int(np.sum(state == 0))
    classical = np.diag(fit.covariance)
    inside = (state == 0) & (classical > 0) & np.isfinite(classical)

    def sandwich(block_scores):
        count = len(block_scores)
        correction = count / max(count - 1, 1) * (observations - 1) / max(observations - free, 1)
        covariance = correction * bread @ (block_scores.T @ block_scores) @ bread
        ratio = (
            float(np.median(np.diag(covariance)[inside] / classical[inside]))
            if inside.any()
            else 1.0
        )
        held = _held_variances(full, fit.rss / max(observations - free, 1) * ratio)
        return _embed_held(covariance, held, state, 1.0)

    noise = sandwich(scores)
    levels = [clusters] if isinstance(clusters, np.ndarray) else list(clusters)
    entries, distinct = _pixel_jacobians(values, normals, view, fit, lobe, censored)

    finer = None  # the last level's (ids, information): a coarser level nesting it sums them

    def adjusted(ids):  # the clusters' scores, leverage-adjusted (module docstring)
        nonlocal finer
        ids = np.asarray(ids)
        information = _nested_information(finer, ids)
        if information is None:
            information = _cluster_information(entries, ids)
        finer = (ids, information)
        information = _unpacked(information, distinct, len(jtj))
        return _leverage_adjusted(_sum_by(scores, ids), information, jtj, state)

    variance = np.diag(noise).copy()
    for ids in levels:
        variance = np.maximum(variance, np.diag(sandwich(adjusted(ids))))
    noise = _with_variances(noise, variance)
    if groups is None:
        return noise
    return noise, sandwich(_sum_by(scores, np.asarray(groups)))


def _pixel_jacobians(values, normals, view, fit, lobe, censored):
    r"""Each pixel's information :math:`J_i^T J_i`, its distinct entries as rows (m, P + Q), and
    where they go in a p x p matrix (:func:`_unpacked`).

    Channel c's Jacobian row is :math:`J_{ic} = B_i M_c` on the parameters ``index[c]``
    (:func:`photofit.fit.normal_equations.channel_maps`; B from one pass of the basis kernel),
    so :math:`J_i^T J_i = \sum_c J_{ic}^T J_{ic}` holds only the products :math:`J_{icq}
    J_{icr}` of each channel's q columns, summed over the channels where they share parameters
    (the light's, n's). A censored pixel's are its Tobit information
    (:func:`photofit.fit.bounds.censored_normal_equations`): its Hessian weight times them.
    """
    values, normals, view, slot, coefficients = _fit_arrays(values, normals, view, fit)
    linear, mix, index = channel_maps(coefficients, slot)
    t1, t2 = tangent_basis(fit.light_direction)
    n = 1.0 if not slot else float(cast(float, fit.shininess))  # slot: not None
    mode = kernel_mode(fit.shininess, lobe)
    k, q = mix.shape[1], mix.shape[2]
    rows = np.empty((len(values), k + 3))
    basis_rows(values, normals, view, fit.light_direction, t1, t2, n, mode, rows)
    basis = np.ascontiguousarray(rows[:, :k].T)
    count = len(values) + (0 if censored is None else len(censored))
    jacobian = np.zeros((3, q, count))  # channel c's q Jacobian rows, B @ M_c, as the kernel
    for c, i, j in zip(*np.nonzero(mix), strict=True):  # sums it (M_c is mostly 0 and 1)
        jacobian[c, j, : len(values)] += mix[c, i, j] * basis[i]
    weights = None
    if count > len(values):
        terms = (fit.light_direction, t1, t2, n, mode, coefficients, linear, mix)
        weights = np.ones((3, count))
        for c, (jac, _, _, weight) in enumerate(_residuals(censored, *terms)):
            jacobian[c, :, len(values) :] = jac.T
            weights[c, len(values) :] = weight  # Tobit: w_ic J_ic^T J_ic, w = 1 elsewhere
    first, second = np.triu_indices(q)
    p = int(index.max()) + 1
    keys = index[:, first] * p + index[:, second]  # upper triangle: index rises
    distinct = np.unique(keys)
    entries = np.zeros((len(distinct), count))
    term = np.empty(count)
    for c in range(3):  # a shared parameter pair (the light's, n's) summed in channel order
        scaled = jacobian[c] if weights is None else jacobian[c] * weights[c]
        for a, b, key in zip(first, second, keys[c], strict=True):
            np.multiply(scaled[a], jacobian[c, b], out=term)
            entries[np.searchsorted(distinct, key)] += term
    return entries, distinct


def _unpacked(entries, distinct, p):
    """(K, p, p) symmetric matrices from sums of :func:`_pixel_jacobians`' distinct entries
    (m, K) at the upper-triangle places ``distinct`` (row * p + column)."""
    where = np.full((p, p), len(distinct))  # the 0 appended below
    rows, columns = np.divmod(distinct, p)
    where[rows, columns] = where[columns, rows] = np.arange(len(distinct))
    padded = np.concatenate([entries.T, np.zeros((entries.shape[1], 1))], 1)  # (K, m + 1)
    return np.take(padded, where.ravel(), axis=1).reshape(-1, p, p)


def _inverse(ids):
    """Each of ``ids``' index among its sorted distinct values, and how many there are."""
    ids = np.asarray(ids)
    if ids.dtype.kind in "iu" and len(ids) and 0 <= ids.min() and ids.max() < 4 * len(ids):
        inverse = (np.cumsum(np.bincount(ids) > 0) - 1)[ids]  # the distinct ids without a sort
    else:
        inverse = np.unique(ids, return_inverse=True)[1]
    return inverse, int(inverse.max()) + 1 if len(inverse) else 0


def _cluster_information(entries, ids):
    r""":math:`A_b = \sum_{i \in b} J_i^T J_i` of the clusters ``ids`` (in the order of
    :func:`_sum_by`), as :func:`_pixel_jacobians`' distinct entries (m, K), the censored
    pixels' Tobit terms included."""
    return _segment_sums(entries, ids)


def _nested_information(finer, ids):
    """The clusters ``ids``' information summed from a finer level's, ``finer`` = (ids,
    information), when each of its clusters lies in one of ``ids``' (else None)."""
    if finer is None:
        return None
    fine_ids, fine = finer
    inverse, count = _inverse(fine_ids)
    coarse = np.empty(count, ids.dtype)  # each fine cluster's id in ids (without a sort)
    coarse[inverse] = ids
    if not np.array_equal(coarse[inverse], ids):
        return None
    return _segment_sums(fine, coarse)


#: The leverage adjustment's largest factor on a cluster's score, :math:`(1 - \lambda)^{-1/2}`
#: as :math:`\lambda \to 1` (a cluster that alone determines a direction of the parameters).
LEVERAGE_CAP = 10.0
#: Leverage below which the adjustment's series is used (:func:`_leverage_adjusted`).
LEVERAGE_EXACT = 0.1


def _leverage_adjusted(block_scores, information, jtj, state):
    r"""The clusters' scores :math:`A^{1/2} (I - \Lambda_b)^{-1/2} A^{-1/2} g_b`,
    :math:`\Lambda_b = A^{-1/2} A_b A^{-1/2}`, over the free parameters (module docstring).
    Where :math:`\mathrm{tr}\,\Lambda_b` is below :data:`LEVERAGE_EXACT`, the series
    :math:`I + \Lambda_b / 2` (the next term, :math:`3 \Lambda_b^2 / 8`, is below 0.4%)."""
    free = state == 0
    out = block_scores.copy()
    if not free.any():
        return out
    eigen, vectors = np.linalg.eigh(jtj[np.ix_(free, free)])
    if not np.all(eigen > 0):
        return out
    inverse_root = (vectors / np.sqrt(eigen)) @ vectors.T
    root = (vectors * np.sqrt(eigen)) @ vectors.T
    # Lambda_b w = A^(-1/2) (A_b (A^(-1/2) w)) and tr Lambda_b = tr(A_b A^-1), with A^(-1/2)
    # embedded in the p x p (0 on the held parameters, so A_b needs no selection), Lambda_b
    # itself only for the clusters that need its eigenvectors
    embedded = np.zeros_like(jtj)
    embedded[np.ix_(free, free)] = inverse_root
    whitened = block_scores[:, free] @ inverse_root
    drawn = np.einsum("kpq,kq->kp", information, block_scores @ (embedded @ embedded))
    adjusted = whitened + 0.5 * (drawn @ embedded)[:, free]
    trace = np.einsum("kpq,qp->k", information, embedded @ embedded)
    large = np.flatnonzero(trace > LEVERAGE_EXACT)
    if len(large):
        own = inverse_root @ information[large][:, free][:, :, free] @ inverse_root
        leverage, directions = np.linalg.eigh(own)
        factor = 1.0 / np.sqrt(np.clip(1.0 - leverage, LEVERAGE_CAP**-2, None))
        along = np.einsum("kqp,kq->kp", directions, whitened[large]) * factor
        adjusted[large] = np.einsum("kpq,kq->kp", directions, along)
    out[:, free] = adjusted @ root
    return out


def _with_variances(covariance, variance):
    """``covariance``'s correlations with the diagonal ``variance`` (module docstring); a row
    without variance (0, not finite) is kept, a negative one (round-off) :data:`UNDETERMINED`."""
    diagonal = np.diag(covariance)
    usable = (diagonal > 0) & np.isfinite(diagonal) & np.isfinite(variance) & (variance >= 0)
    factor = np.ones(len(diagonal))
    factor[usable] = np.sqrt(variance[usable]) / np.sqrt(diagonal[usable])
    out = covariance * np.outer(factor, factor)
    out[~usable, ~usable] = np.where(
        np.isfinite(variance[~usable]), variance[~usable], covariance[~usable, ~usable]
    )
    negative = ~(np.diag(out) >= 0)
    out[negative, :] = out[:, negative] = 0.0
    out[negative, negative] = UNDETERMINED
    return out


def lack_of_fit_covariance(
    noise: np.ndarray, structure: dict[str, Any] | None, specular: bool
) -> np.ndarray:
    r""":math:`D\,C_\text{noise} D`, :math:`D = \mathrm{diag}\sqrt{(\rho^2 - 1)_+}` (module
    docstring): the covariance the misfit adds at least; for the shared parameters
    :math:`\rho` is the structure's ``ratio_lagged`` (the floor at the noise part's scale,
    :mod:`photofit.fit.misfit`), for each channel's coefficients that channel's RMS over its
    ``noise_sigma``.

    Parameters
    ----------
    noise : (p, p) array
        The noise covariance, parameters ``[delta_1, delta_2, (log n), then per channel
        (rho_c, alpha_c, (sigma_c))]``.
    structure : dict or None
        :func:`photofit.fit.diagnostics.residual_structure` (``ratio_lagged``, and
        ``residual_rms`` and ``noise_sigma`` per channel); None gives 0.
    specular : bool
    """
    if structure is None:
        return np.zeros_like(noise)
    shared = 3 if specular else 2
    per = (len(noise) - shared) // 3
    pooled = max(structure.get("ratio_lagged", structure["ratio"]) ** 2 - 1.0, 0.0)
    rms = np.asarray(structure["residual_rms"], float)
    floor = np.maximum(np.asarray(structure["noise_sigma"], float), 1e-300)
    channel = np.maximum((rms / floor) ** 2 - 1.0, 0.0)
    scale = np.sqrt(np.concatenate([np.full(shared, pooled), np.repeat(channel, per)]))
    # an undetermined (held) parameter: no excess to add to its infinite variance
    determined = _determined(noise)
    keep = np.outer(determined, determined)
    return np.where(keep, np.where(keep, noise, 0.0) * np.outer(scale, scale), 0.0)
