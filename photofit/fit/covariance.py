r"""Uncertainty of a refined fit that holds when pixels share errors and when the model is off.

The sandwich estimator over clusters :math:`b` of neighbouring pixels,

.. math::

    C = A^{-1} \Bigl(\sum_b g_b g_b^T\Bigr) A^{-1}, \qquad A = J^T J, \quad
    g_b = \sum_{i \in b} J_i^T r_i,

keeps any correlation of the errors inside a cluster (JPEG's 8x8 blocks, interpolation) and
allows noise whose variance changes from pixel to pixel (shot noise). Its weakness: a parameter
that only one or two clusters inform (a small highlight inside one 8x8 block) has cluster
scores that cancel (the normal equations make them sum to 0), and its variance comes out near
0. So the **noise** part is taken over several cluster sizes :math:`\ell` (single pixels, 2,
4 and 8 px blocks), each parameter's variance the largest of them, with the correlations
:math:`R` of the single-pixel sandwich :math:`C_1`:

.. math::

    C = D R D, \qquad D = \mathrm{diag} \max_\ell \sqrt{(C_\ell)_{jj}}, \qquad
    R_{jk} = (C_1)_{jk} / \sqrt{(C_1)_{jj} (C_1)_{kk}}.

(The largest in the positive semi-definite sense, :math:`C \leftarrow C + (C_\ell - C)_+`, is
biased far up: the sampling noise of the difference, over all the parameters at once, leaks
into each. On captures of the exact model it made the light's cone 1.45 times the spread of the
estimates, against 1.14 for this rule.)

The **misfit** part is the same sandwich over coarse blocks (about 1/6 of the object across),
which also hold residuals structured at the scale of the object, in excess of the noise part:
:math:`(C_\text{coarse} - C_\text{noise})_+`; :func:`photofit.fit.diagnostics.misfit_weight`
scales it. The misfit the parameters absorbed leaves no residual for a sandwich to see, so the
fitter (:func:`photofit.fit.fit_surface`) also takes the misfit part at least as large as the
lack of fit's excess, :math:`D\,C_\text{noise} D` with :math:`D = \mathrm{diag}\sqrt{(\rho^2 -
1)_+}` (:func:`lack_of_fit_covariance`): :math:`\rho` the residuals' RMS over the noise floor
measured in the image, per channel for that channel's coefficients (JPEG's subsampled chroma
misfits R and B more than G), over all channels for the light and n. Parameters at a bound are
held: the sandwich is over the free ones, and a held parameter gets the variance it would have
if free, infinite where the data do not inform it (n or alpha without a highlight: stored as
:data:`UNDETERMINED`, the largest float); it stays out of the others' variances (no inf * 0)
and out of the misfit terms.
"""

from __future__ import annotations

import numpy as np

from .bounds import _bounded_inverse, _embed_held, censored_scores
from .kernels import cluster_scores
from .normal_equations import channel_maps, kernel_mode, normal_equations, tangent_basis

__all__ = ["positive_part", "pixel_scores", "cluster_robust_covariance", "lack_of_fit_covariance"]


#: What an undetermined variance is stored as (the refinement's convention: inf through
#: ``np.nan_to_num``), so that differences and products of covariances stay defined; anything
#: from :data:`DETERMINED` up means "not determined" (:mod:`photofit.fit.describe` too).
UNDETERMINED = float(np.finfo(np.float64).max)
DETERMINED = 1e150


def _determined(matrix):
    """Which parameters' rows and columns are finite and below :data:`DETERMINED`."""
    small = np.isfinite(matrix) & (np.abs(matrix) < DETERMINED)
    return np.all(small, axis=0) & np.all(small, axis=1)


def positive_part(matrix):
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
    """``full_diagonal * scale``, :data:`UNDETERMINED` where the diagonal is not finite (a held
    parameter the data do not inform, :func:`photofit.fit.bounds._bounded_inverse`), even where
    ``scale`` is 0 (inf * 0 would be NaN)."""
    finite = np.isfinite(full_diagonal) & (np.abs(full_diagonal) < DETERMINED)
    return np.where(finite, np.where(finite, full_diagonal, 0.0) * scale, UNDETERMINED)


def pixel_scores(values, normals, view, fit, lobe="phong", censored=None):
    """J^T J of the fit and each pixel's score J_i^T r_i: (p, p) and (P + Q, p), the censored
    pixels' rows (:class:`photofit.fit.bounds.Censored`) after the others."""
    values = np.ascontiguousarray(values, np.float64)
    normals = np.ascontiguousarray(normals, np.float64)
    view = np.ascontiguousarray(np.broadcast_to(view, normals.shape), np.float64)
    slot = fit.shininess is not None
    coefficients = np.vstack(
        [fit.diffuse, fit.ambient] + ([] if fit.specular is None else [fit.specular])
    )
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
    n = 1.0 if not slot else float(fit.shininess)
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
    order = np.argsort(ids, kind="stable")
    _, starts = np.unique(ids[order], return_index=True)
    return np.add.reduceat(scores[order], starts, axis=0)


def cluster_robust_covariance(
    values, normals, view, fit, clusters, lobe="phong", censored=None, groups=None
):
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
    variance = np.diag(noise).copy()
    for ids in levels:
        variance = np.maximum(variance, np.diag(sandwich(_sum_by(scores, np.asarray(ids)))))
    noise = _with_variances(noise, variance)
    if groups is None:
        return noise
    return noise, sandwich(_sum_by(scores, np.asarray(groups)))


def _with_variances(covariance, variance):
    """``covariance``'s correlations with the diagonal ``variance`` (module docstring); a
    parameter without variance (0, or not finite) keeps its row."""
    scale = np.sqrt(np.diag(covariance))
    usable = (scale > 0) & np.isfinite(scale) & np.isfinite(variance)
    factor = np.ones(len(scale))
    factor[usable] = np.sqrt(variance[usable]) / scale[usable]
    out = covariance * np.outer(factor, factor)
    out[~usable, ~usable] = np.where(
        np.isfinite(variance[~usable]), variance[~usable], covariance[~usable, ~usable]
    )
    return out


def lack_of_fit_covariance(noise, structure, specular):
    r""":math:`D\,C_\text{noise} D`, :math:`D = \mathrm{diag}\sqrt{(\rho^2 - 1)_+}` (module
    docstring): the covariance the misfit adds at least.

    Parameters
    ----------
    noise : (p, p) array
        The noise covariance, parameters ``[delta_1, delta_2, (log n), then per channel
        (rho_c, alpha_c, (sigma_c))]``.
    structure : dict or None
        :func:`photofit.fit.diagnostics.residual_structure` (``ratio``, ``residual_rms`` and
        ``noise_sigma`` per channel); None gives 0.
    specular : bool
    """
    if structure is None:
        return np.zeros_like(noise)
    shared = 3 if specular else 2
    per = (len(noise) - shared) // 3
    pooled = max(structure["ratio"] ** 2 - 1.0, 0.0)
    rms = np.asarray(structure["residual_rms"], float)
    floor = np.maximum(np.asarray(structure["noise_sigma"], float), 1e-300)
    channel = np.maximum((rms / floor) ** 2 - 1.0, 0.0)
    scale = np.sqrt(np.concatenate([np.full(shared, pooled), np.repeat(channel, per)]))
    # an undetermined (held) parameter: no excess to add to its infinite variance
    determined = _determined(noise)
    keep = np.outer(determined, determined)
    return np.where(keep, np.where(keep, noise, 0.0) * np.outer(scale, scale), 0.0)
