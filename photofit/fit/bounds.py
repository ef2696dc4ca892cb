r"""Physical bounds and censored observations, for every estimator of the notes' model.

**Bounds.** The notes' coefficients are reflectances and intensities: :math:`k_d, k_a, k_{sp}
\ge 0`, so the products :math:`\rho_c, \alpha_c, \sigma_c \ge 0`. For fixed :math:`L` and
:math:`n` the model is linear in them, and the bounded problem

.. math::

    \min_{x \ge 0} \; \lVert I - A x \rVert^2 = x^T G x - 2 x^T b + I^T I,
    \qquad G = A^T A, \; b = A^T I,

is solved exactly from the normal equations by the Lawson-Hanson active set
(:func:`nonnegative_gram_solve`): a variable leaves the bound only while the gradient
:math:`b - G x` pulls it up. The nonlinear refinement keeps the same rule
(:func:`free_parameters`): a coefficient at 0 whose gradient pulls it below stays fixed for the
step, the others move, and the result is projected on the bounds.

**Censored observations.** A clipped channel says "the value is at least the clip level"
:math:`c`. With Gaussian noise of sigma :math:`\sigma` at the clip level its likelihood is
:math:`P(y \ge c) = \Phi(z)`, :math:`z = (m - c)/\sigma` (Tobit). In the units of the squared
residuals of the other pixels (whose negative log-likelihood is :math:`r^2 / 2\sigma^2`) its
cost, score residual and Hessian weight are

.. math::

    \rho^2 = -2\sigma^2 \ln\Phi(z), \qquad
    -\tfrac12 \frac{\partial \rho^2}{\partial m} = \sigma\lambda(z), \qquad
    \tfrac12 \frac{\partial^2 \rho^2}{\partial m^2} = \lambda(z)\,(z + \lambda(z)),
    \qquad \lambda = \varphi / \Phi

(:func:`tobit_terms`): the score residual :math:`\sigma\lambda` takes the place of
:math:`r = y - m` in :math:`J^T r` and the weight :math:`\lambda(z + \lambda) \in (0, 1)` that
of 1 in :math:`J^T J`. The scores' expectation is 0 at the truth, pixel by pixel: an unclipped
pixel near the clip level is a sample truncated at :math:`y < c` (its mean residual is
:math:`-\sigma\varphi(z)`), and the clipped one's :math:`\Phi(z)\,\sigma\lambda(z)` balances it.
Far below the clip (:math:`z \to -\infty`) :math:`\rho \to c - m` with weight 1; far above, 0.
Without a sigma (``noise`` None) the limit :math:`\sigma \to 0` is used, the one-sided
residual :math:`r = \max(c - m, 0)`, which is biased low when the noise is not negligible
(it leaves the truncated unclipped pixels unbalanced).
:func:`censored_normal_equations` adds these terms to the refinement's normal equations; the
clipped pixels are few (a highlight's core), so they are handled row by row.

**The refit with the noise** (:func:`refit_in_contention`). The candidates are fitted first
with the limit :math:`\sigma \to 0`, the noise at the clip level is measured on their
residuals, and the fits are refitted with it. Only the censored terms change, and never
downwards: :math:`-2\sigma^2 \ln\Phi(z) \ge \max(c - m, 0)^2` everywhere (for
:math:`m < c`, :math:`\Phi(-x) \le \tfrac12 e^{-x^2/2}`; for :math:`m \ge c` the right side
is 0), so a refit's minimum cost is at least the first one's. A candidate whose first-fit BIC,
with its RSS lowered by :data:`CONTENTION_RSS` (for the robust weights and a local minimum's
slack), still exceeds the refitted first-fit winner's BIC cannot win, and keeps its first fit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..model import SHININESS_RANGE
from .kernels import basis_rows
from .special import log_ndtr

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from numpy.typing import ArrayLike

__all__ = [
    "nonnegative_gram_solve",
    "free_parameters",
    "parameter_bounds",
    "HELD",
    "Censored",
    "tobit_terms",
    "censored_normal_equations",
    "censored_scores",
    "CONTENTION_RSS",
    "refit_in_contention",
]


def nonnegative_gram_solve(
    gram: ArrayLike, rhs: ArrayLike, bounded: np.ndarray | None = None, tolerance: float = 1e-12
) -> np.ndarray:
    """Least squares with x >= 0 from the normal equations (Lawson-Hanson active set).

    Parameters
    ----------
    gram : (k, k) array
        :math:`G = A^T W A`.
    rhs : (k,) or (k, m) array
        :math:`b = A^T W I`; each column is solved on its own.
    bounded : (k,) bool array, optional
        Which variables are bounded below by 0 (default: all); the others are free.
    tolerance : float
        Relative to the largest gradient entry: smaller gradients count as zero.

    Returns
    -------
    x : array, the shape of ``rhs``
        The bounded minimiser; variables at the bound are exactly 0.
    """
    gram = np.asarray(gram, np.float64)
    rhs = np.asarray(rhs, np.float64)
    if rhs.ndim == 2:
        conditioned = bool(np.linalg.cond(gram) < 1e10)  # once for the columns
        return np.column_stack(
            [
                _nonnegative_solve(gram, rhs[:, j], bounded, tolerance, conditioned)
                for j in range(rhs.shape[1])
            ]
        )
    return _nonnegative_solve(gram, rhs, bounded, tolerance)


def _nonnegative_solve(gram, rhs, bounded, tolerance, conditioned=None):
    """One column of :func:`nonnegative_gram_solve`; ``conditioned``: whether cond(G) < 1e10
    (None: not known yet)."""
    k = len(rhs)
    bounded = np.ones(k, bool) if bounded is None else np.asarray(bounded, bool)
    interior = _solve(gram, rhs, np.ones(k, bool))
    if np.all(interior[bounded] > 1e-6 * np.max(np.abs(interior))) and (
        np.linalg.cond(gram) < 1e10 if conditioned is None else conditioned
    ):
        # the unbounded optimum is well inside the bounds: it is the bounded one, and the
        # active set below would end on this same solve (the same numbers) after k more
        return interior
    scale = tolerance * max(float(np.max(np.abs(rhs))), 1e-300)
    passive = ~bounded
    x = np.zeros(k)
    if passive.any():
        x[passive] = _solve(gram, rhs, passive)
    for _ in range(3 * k + 3):
        gradient = rhs - gram @ x
        candidates = bounded & ~passive & (gradient > scale)
        if not candidates.any():
            break
        passive[np.flatnonzero(candidates)[np.argmax(gradient[candidates])]] = True
        for _ in range(3 * k + 3):
            z = np.zeros(k)
            z[passive] = _solve(gram, rhs, passive)
            infeasible = passive & bounded & (z <= 0)
            if not infeasible.any():
                x = z
                break
            step = np.min(x[infeasible] / np.maximum(x[infeasible] - z[infeasible], 1e-300))
            x = x + step * (z - x)
            passive &= ~(bounded & (x <= scale * 1e-3))
            x[bounded & ~passive] = 0.0
    return x


def _solve(gram, rhs, selected):
    sub = gram[np.ix_(selected, selected)]
    try:
        return np.linalg.solve(sub, rhs[selected])
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(sub, rhs[selected], rcond=None)[0]


def free_parameters(
    values: np.ndarray, gradient: np.ndarray, lower: np.ndarray | float, upper: np.ndarray | float
) -> np.ndarray:
    """Which parameters a bounded Gauss-Newton step may move.

    A parameter at its lower bound whose gradient :math:`J^T r` pulls it lower (or at its upper
    bound, pulled higher) is held; the others are free. ``lower``/``upper`` are arrays of
    bounds (``-inf``/``inf`` for none).
    """
    at_lower = values <= lower
    at_upper = values >= upper
    return ~((at_lower & (gradient <= 0)) | (at_upper & (gradient >= 0)))


def parameter_bounds(specular: bool, slot: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of ``[delta_1, delta_2, (log n), per channel (rho, alpha,
    (sigma))]``: the angles are free, log n within log SHININESS_RANGE, the rest >= 0.
    ``slot`` (default: ``specular``) says whether there is a shape slot: Oren-Nayar has one
    (its 1/sigma) and no specular coefficient."""
    slot = specular if slot is None else slot
    shared = 3 if slot else 2
    size = shared + 3 * (3 if specular else 2)
    lower = np.zeros(size)
    upper = np.full(size, np.inf)
    lower[:2], upper[:2] = -np.inf, np.inf
    if slot:
        lower[2], upper[2] = np.log(SHININESS_RANGE[0]), np.log(SHININESS_RANGE[1])
    return lower, upper


def _parameter_values(shininess, coefficients):
    head = [0.0, 0.0] + ([] if shininess is None else [float(np.log(shininess))])
    return np.concatenate([head, coefficients.T.ravel()])


#: The state of n when every specular coefficient is 0 (see :func:`_bound_state`).
HELD = 2


def _bound_state(shininess, coefficients):
    """Per parameter: -1 at its lower bound, +1 at its upper bound, 0 inside; n is
    :data:`HELD` (not free, not at a bound) when the specular term is 0 in every channel
    (``coefficients`` (3, 3); (2, 3) without a specular row: Lambert, Oren-Nayar)."""
    specular = len(coefficients) == 3
    lower, upper = parameter_bounds(specular, shininess is not None)
    values = _parameter_values(shininess, coefficients)
    state = np.zeros(len(values), np.int8)
    state[values <= lower] = -1  # the coefficients: exactly 0 (projected, or set so)
    if shininess is not None:  # log n, within rounding of an end of its range
        state[2] = (
            -1 if values[2] <= lower[2] + 1e-12 else (1 if values[2] >= upper[2] - 1e-12 else 0)
        )
    if specular and np.all(coefficients[2] == 0):
        state[2] = HELD  # no highlight: n has no effect on the model
    return state


def _bounded_inverse(matrix, state):
    """Inverse of ``matrix`` over the parameters inside their bounds (0 elsewhere), and the
    full inverse's diagonal (what the held parameters' variances would be if they were free).

    A singular full matrix (a held parameter the data do not inform: n or alpha with no
    highlight) leaves the free block's inverse as it is, and each held parameter j gets the
    variance it has freed alone, :math:`1 / (A_{jj} - A_{jF} A_{FF}^{-1} A_{Fj})`: inf where
    that Schur complement is not positive (undetermined)."""
    free = state == 0
    inverse = np.zeros_like(matrix)
    try:
        inverse[np.ix_(free, free)] = np.linalg.inv(matrix[np.ix_(free, free)])
    except np.linalg.LinAlgError:
        return np.full_like(matrix, np.inf), np.full(len(matrix), np.inf)
    try:
        full = np.diag(np.linalg.inv(matrix)).copy()
    except np.linalg.LinAlgError:
        full = np.diag(inverse).copy()
        for j in np.flatnonzero(~free):
            coupling = matrix[j, free]
            schur = matrix[j, j] - coupling @ inverse[np.ix_(free, free)] @ coupling
            full[j] = 1.0 / schur if schur > 1e-12 * abs(matrix[j, j]) else np.inf
    return inverse, full


def _embed_held(covariance, full_diagonal, state, scale):
    """Held parameters (at a bound) get the variance they would have if free, times ``scale``
    (for their one-sided interval); the free ones keep ``covariance``."""
    held = np.flatnonzero(state != 0)
    covariance[held, held] = full_diagonal[held] * scale
    return covariance


@dataclass(frozen=True)
class Censored:
    """Pixels with at least one clipped channel.

    Attributes
    ----------
    values : (Q, 3) array
        Linear values; a censored channel holds its clip level c (the value is >= c).
    normals, view : (Q, 3) arrays
    censored : (Q, 3) bool array
        Which channels are clipped (the others are plain observations).
    noise : (3,) array or None
        Per channel noise sigma at the clip level, for the Tobit terms (module docstring);
        None: the limit sigma -> 0 (the one-sided residual).
    """

    values: np.ndarray
    normals: np.ndarray
    view: np.ndarray
    censored: np.ndarray
    noise: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.values)

    def subset(self, keep: np.ndarray | slice) -> Censored:
        """The pixels ``keep`` (a boolean mask or indices)."""
        return Censored(
            self.values[keep], self.normals[keep], self.view[keep], self.censored[keep], self.noise
        )


def tobit_terms(
    model: np.ndarray, level: ArrayLike, sigma: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Cost :math:`\rho^2`, score residual and Hessian weight of censored observations
    :math:`y \ge c` (module docstring), elementwise.

    Parameters
    ----------
    model, level : arrays
        The model's value m and the clip level c.
    sigma : float
        The noise sigma at the clip level; 0 gives the limit, :math:`r = \max(c - m, 0)` with
        weight :math:`[m < c]`.

    Returns
    -------
    cost, residual, weight : arrays, the shape of ``model``
    """
    gap = np.asarray(level, np.float64) - model
    if not sigma > 0:
        residual = np.maximum(gap, 0.0)
        return residual**2, residual, (gap > 0).astype(np.float64)
    z = -gap / sigma
    log_cdf = log_ndtr(z)
    mills = np.exp(-0.5 * z * z - 0.5 * np.log(2 * np.pi) - log_cdf)  # phi / Phi
    weight = np.clip(mills * (z + mills), 0.0, 1.0)
    return -2.0 * sigma**2 * log_cdf, sigma * mills, weight


def _residuals(censored, light, t1, t2, shininess, mode, coefficients, linear, mix):
    """Rows B, and per channel the Jacobian rows, the cost terms, the score residuals and the
    Hessian weights (plain residuals, their squares and 1 for the unclipped channels)."""
    k = mix.shape[1]
    rows = np.empty((len(censored), k + 3))
    basis_rows(
        np.ascontiguousarray(censored.values, np.float64),
        np.ascontiguousarray(censored.normals, np.float64),
        np.ascontiguousarray(censored.view, np.float64),
        light,
        t1,
        t2,
        float(shininess),
        mode,
        rows,
    )
    out = []
    for c in range(3):
        model = rows[:, linear] @ coefficients[:, c]
        residual = rows[:, k + c] - model
        cost, weight = residual**2, np.ones(len(residual))
        clipped = censored.censored[:, c]
        if clipped.any():
            sigma = 0.0 if censored.noise is None else float(censored.noise[c])
            cost[clipped], residual[clipped], weight[clipped] = tobit_terms(
                model[clipped], rows[clipped, k + c], sigma
            )
        out.append((rows[:, :k] @ mix[c], cost, residual, weight))
    return out


def censored_normal_equations(
    censored: Censored,
    light: np.ndarray,
    t1: np.ndarray,
    t2: np.ndarray,
    shininess: float,
    mode: int,
    coefficients: np.ndarray,
    linear: np.ndarray,
    mix: np.ndarray,
    index: np.ndarray,
    size: int,
) -> tuple[float, np.ndarray, np.ndarray]:
    """Cost, J^T J and J^T r of the censored pixels (module docstring), to add to the rest.

    ``coefficients`` (k_lin, 3) multiply the columns ``linear`` of the basis B; channel c's
    Jacobian is ``B @ mix[c]`` on the parameters ``index[c]`` (as in the refinement).
    """
    jtj = np.zeros((size, size))
    jtr = np.zeros(size)
    cost = 0.0
    if len(censored) == 0:
        return cost, jtj, jtr
    for c, (jac, terms, residual, weight) in enumerate(
        _residuals(censored, light, t1, t2, shininess, mode, coefficients, linear, mix)
    ):
        jtj[np.ix_(index[c], index[c])] += (jac * weight[:, None]).T @ jac
        jtr[index[c]] += jac.T @ residual
        cost += float(np.sum(terms))
    return cost, jtj, jtr


def censored_scores(
    censored: Censored,
    clusters: np.ndarray,
    n_clusters: int,
    light: np.ndarray,
    t1: np.ndarray,
    t2: np.ndarray,
    shininess: float,
    mode: int,
    coefficients: np.ndarray,
    linear: np.ndarray,
    mix: np.ndarray,
    index: np.ndarray,
    size: int,
) -> np.ndarray:
    """(n_clusters, size) sums of the censored pixels' scores J^T r, by cluster."""
    scores = np.zeros((n_clusters, size))
    if len(censored) == 0:
        return scores
    for c, (jac, _, residual, _) in enumerate(
        _residuals(censored, light, t1, t2, shininess, mode, coefficients, linear, mix)
    ):
        contribution = np.zeros((len(censored), size))
        contribution[:, index[c]] = jac * residual[:, None]
        np.add.at(scores, clusters, contribution)
    return scores


#: The share of its RSS a candidate's refit with the measured clip noise is allowed to lose in
#: :func:`refit_in_contention` (module docstring): 10%. Measured on 96x96 own, JPEG and Mitsuba
#: captures with clipped highlights under "auto" (lambert to gltf, every candidate refitted):
#: the refit raised the RSS by up to about 1% and lowered it by at most 0.4% (Oren-Nayar on a
#: JPEG capture, whose robust weights moved).
CONTENTION_RSS = 0.1


def refit_in_contention(candidates: dict, refit: Callable, bic: Callable) -> tuple[dict, list]:
    """Refit (``refit(name, fit)``) the candidates that can still have the lowest BIC.

    ``bic(rss, fit)`` is the candidate's BIC for a residual sum of squares. The first fits'
    winner is refitted; another candidate is refitted unless its BIC at ``(1 -
    CONTENTION_RSS)`` times its first RSS is above the refitted winner's (module docstring).

    Returns
    -------
    candidates : dict
        In the same order; the refitted fits, the first fits of the others.
    kept : list of str
        The candidates left with their first fit.
    """

    def rss(fit):
        return fit.plain_rss if np.isfinite(fit.plain_rss) else fit.rss

    first = min(candidates, key=lambda name: bic(rss(candidates[name]), candidates[name]))
    done = {first: refit(first, candidates[first])}
    best = bic(rss(done[first]), done[first])
    for name, fit in candidates.items():
        if name not in done and bic((1.0 - CONTENTION_RSS) * rss(fit), fit) <= best:
            done[name] = refit(name, fit)
    return {name: done.get(name, fit) for name, fit in candidates.items()}, [
        name for name in candidates if name not in done
    ]
