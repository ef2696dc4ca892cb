r"""Joint least-squares refinement of the notes' model over the light and the coefficients.

Per pixel and channel c the model is

.. math::

    m_c = \rho_c\, d + \alpha_c + \sigma_c\, s, \qquad d = \max(L\cdot N, 0), \quad
    s = \max(R\cdot V, 0)^n \ (0 \text{ where } L\cdot N \le 0)

(``d`` and ``s`` come from :mod:`photofit.model`; :math:`\sigma_c = 0` for Lambert). For fixed
:math:`L` and :math:`n` it is linear in :math:`\rho, \alpha, \sigma`, so the initial ``n`` is
found by solving that linear problem over a grid of exponents. Then a Levenberg-Marquardt
iteration with the analytic Jacobian refines everything at once: :math:`L` through two tangent
angles :math:`\delta_1, \delta_2` (re-centred every step, so :math:`L` stays a unit vector and no
pole is special), :math:`\log n`, and the 3 to 9 linear coefficients. With

.. math::

    \cos\beta = R\cdot V = 2 (L\cdot N)(N\cdot V) - L\cdot V, \qquad
    \frac{\partial \cos\beta}{\partial \delta_k} = 2 (t_k\cdot N)(N\cdot V) - t_k\cdot V,

the derivatives are :math:`\partial d/\partial\delta_k = [L\cdot N > 0]\, t_k\cdot N`,
:math:`\partial s/\partial\delta_k = n\, s/\cos\beta\; \partial\cos\beta/\partial\delta_k` and
:math:`\partial s/\partial \log n = n\, s \ln\cos\beta`. The Jacobian is never formed whole: each
channel's block is accumulated into the normal equations. Robust fitting re-weights residuals
with Huber weights (iteratively re-weighted least squares) against a MAD scale.

The covariance of the parameters is :math:`\hat s^2 (J^T W J)^{-1}` with
:math:`\hat s^2 = \mathrm{RSS}_W / (m - p)`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..errors import PhotofitError
from ..lobes import family_basis
from ..model import SHININESS_RANGE, diffuse_factor, specular_factor
from .bounds import (
    _bound_state,
    _bounded_inverse,
    _embed_held,
    _parameter_values,
    free_parameters,
    nonnegative_gram_solve,
    parameter_bounds,
)
from .normal_equations import (
    huber_weights,
    newton_decrease,
    normal_equations,
    reweighted_equations,
    tangent_basis,
)
from .shading_fit import ShadingFit, predicted_values

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from .bounds import Censored

__all__ = [
    "ShadingFit",
    "refine",
    "initial_shininess",
    "tangent_basis",
    "parameter_bounds",
    "predicted_values",
]

LOG_N_RANGE = (np.log(SHININESS_RANGE[0]), np.log(SHININESS_RANGE[1]))
#: LM stops where a Gauss-Newton step would decrease the cost by at most this many residual
#: variances: the optimum is at most sqrt(SETTLED) = 0.032 standard errors away (see refine).
SETTLED = 1e-3
#: A robust fit re-weights at most this many times (every 3 iterations, and where it stops with
#: weights computed before its last step; see refine).
REWEIGHTINGS = 6


def _basis(light, normals, view, shininess, lobe="phong"):
    if lobe not in ("phong", "blinn") and shininess is not None:  # a registry family
        return family_basis(lobe, light, normals, view, shininess)
    d = diffuse_factor(light, normals)
    s = None if shininess is None else specular_factor(light, normals, view, shininess, lobe)
    return d, s


def initial_shininess(
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    light: np.ndarray,
    grid: np.ndarray | None = None,
    max_pixels: int = 4096,
    lobe: str = "phong",
) -> float:
    """The exponent on a log grid (1..1000) whose linear solve fits best, with L fixed.

    The grid's linear problems are assembled and solved as one stack: each exponent's Gram
    matrix of [d, 1, (s)] and its unbounded solve; only an exponent whose optimum is not well
    inside x >= 0 gets :func:`_linear_solve`'s bounded solve (the same residual sums).
    """
    grid = np.geomspace(*SHININESS_RANGE, 13) if grid is None else np.asarray(grid, np.float64)
    step = max(1, len(values) // max_pixels)
    v, nrm, vw = values[::step], normals[::step], view[::step]
    if lobe in ("phong", "blinn"):
        d = diffuse_factor(light, nrm)
        bases = [(d, specular_factor(light, nrm, vw, n, lobe)) for n in grid]
    else:  # a registry family: its diffuse lobe may share the slot (rough-coated, Oren-Nayar)
        bases = [_basis(light, nrm, vw, n, lobe) for n in grid]
    rows = np.empty((len(grid), 2 if bases[0][1] is None else 3, len(v)))
    rows[:, 1] = 1.0
    for k, (d, s) in enumerate(bases):
        rows[k, 0] = d
        if s is not None:
            rows[k, 2] = s
    gram = rows @ rows.transpose(0, 2, 1)
    rhs = rows @ v
    signal = np.sum(v * v)
    conditioned = np.linalg.cond(gram)
    totals = np.full(len(grid), np.inf)
    ok = conditioned < 1e12
    interior = np.zeros(len(grid), bool)
    if ok.any():
        x = np.linalg.solve(gram[ok], rhs[ok])
        margin = 1e-6 * np.max(np.abs(x), axis=1, keepdims=True)
        inside = np.all(x > margin, axis=(1, 2)) & (conditioned[ok] < 1e10)
        interior[np.flatnonzero(ok)[inside]] = True
        totals[interior] = signal - np.sum(x[inside] * rhs[interior], axis=(1, 2))
    for j in np.flatnonzero(ok & ~interior):  # an optimum at or near x = 0: bounded
        totals[j] = float(signal - np.sum(nonnegative_gram_solve(gram[j], rhs[j]) * rhs[j]))
    totals[np.isnan(totals)] = np.inf
    return float(grid[int(np.argmin(totals))])


def _linear_solve(values, d, s, weights, rss_only=False):
    r"""(k, 3) non-negative least-squares coefficients of I_c on [d, 1, (s)].

    From the normal equations, bounded by :func:`photofit.fit.bounds.nonnegative_gram_solve`
    (every coefficient is a product of reflectances and intensities, so >= 0). With
    ``rss_only`` the residual sum of squares instead (inf when the system is singular): at the
    bounded optimum :math:`x^T G x = x^T b` (complementary slackness), so
    :math:`\mathrm{RSS} = I^T I - x^T b`.
    """
    rows = np.empty((2 if s is None else 3, len(d)))
    rows[0], rows[1] = d, 1.0
    if s is not None:
        rows[2] = s
    weighted = rows if weights is None else rows * weights
    gram = weighted @ rows.T
    rhs = weighted @ values
    if rss_only and not np.linalg.cond(gram) < 1e12:
        return np.inf
    coefficients = nonnegative_gram_solve(gram, rhs)
    if rss_only:
        signal = np.sum(values * values if weights is None else values * values * weights[:, None])
        return float(signal - np.sum(coefficients * rhs))
    return coefficients


def _unpack_step(step, slot, per_channel):
    """The step's light angles, slot and (k, 3) coefficients: ``slot`` says whether there is a
    shape slot, ``per_channel`` is 3 with a specular coefficient, else 2 (Lambert, and
    Oren-Nayar, whose slot is its diffuse lobe's sigma)."""
    shared = 3 if slot else 2
    return step[:2], (step[2] if slot else 0.0), step[shared:].reshape(3, per_channel).T


def _apply(light, shininess, coefficients, step, slot):
    delta, dlogn, dcoef = _unpack_step(step, slot, len(coefficients))
    t1, t2 = tangent_basis(light)
    new_light = light + delta[0] * t1 + delta[1] * t2
    new_light /= np.linalg.norm(new_light)
    new_n = None
    if slot:
        new_n = float(np.exp(np.clip(np.log(shininess) + dlogn, *LOG_N_RANGE)))
    return new_light, new_n, np.maximum(coefficients + dcoef, 0.0)  # projected on x >= 0


def refine(
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    light: np.ndarray,
    shininess: float | None = None,
    robust: bool = False,
    sample_pixels: int = 16384,
    max_iterations: int = 50,
    lobe: str = "phong",
    plain_rss: bool = True,
    censored: Censored | None = None,
    prior: np.ndarray | None = None,
) -> ShadingFit:
    r"""Levenberg-Marquardt refinement of the Lambert (``shininess=None``) or Phong model.

    The iterations run first on an even subsample of about ``sample_pixels`` pixels, then a few
    more on all of them (which also give the covariance), so the cost grows with the pixel count
    only through those last iterations. See :func:`_levenberg_marquardt` for the parameters.

    Without censored pixels either stage stops when the undamped Gauss-Newton step
    :math:`\delta` is predicted to decrease the cost by at most :data:`SETTLED` residual
    variances :math:`\hat s^2`. With :math:`\mathrm{cov} = \hat s^2 (J^T W J)^{-1}` that
    decrease is :math:`\delta^T J^T W J \delta = \hat s^2 \lVert\delta\rVert^2`, the squared
    length of the step in standard errors. So the estimate is within 0.032 standard errors of
    the optimum (of the cost's quadratic model), and that step is not evaluated. On all the
    pixels that is usually the second step from the subsample's optimum: the Gram matrix is
    evaluated there and after the first step, whose Gram matrix gives the covariance. The
    second stage starts with the damping the first ended with (at most 1e-3); a rejected step
    raises it to at least 1e-3, the first stage's start.

    A robust fit (iteratively re-weighted) computes its Huber weights every 3 iterations, and
    where it would stop with weights computed before its last step; from then on after every
    step. It stops only with weights computed at the estimate (re-weighted and settled, or
    re-weighted by so little that the optimum moves by at most 0.032 standard errors:
    :math:`\Delta g^T H^{-1} \Delta g \le` :data:`SETTLED` :math:`\hat s^2`, with
    :math:`\Delta g = J^T \Delta W r`), or after :data:`REWEIGHTINGS` re-weightings.
    """
    values = np.asarray(values, np.float64)
    step = max(1, len(values) // max(sample_pixels, 1))
    if step > 1:
        coarse, damping = _levenberg_marquardt(
            values[::step],
            normals[::step],
            view[::step] if np.ndim(view) == 2 else view,
            light,
            shininess,
            robust,
            max_iterations,
            lobe=lobe,
            censored=None if censored is None else censored.subset(slice(None, None, step)),
            prior=None if prior is None else prior[::step],
            plain_rss=False,  # not used: the second stage's is
        )
        light, shininess = coarse.light_direction, coarse.shininess
        start = np.vstack(
            [coarse.diffuse, coarse.ambient]
            + ([] if coarse.specular is None else [coarse.specular])
        )
        # the coarse stage settled the robust weights' pattern: compute them once, here
        weights = (
            huber_weights(values, normals, view, light, shininess, start, lobe=lobe)
            if robust
            else None
        )
        return _levenberg_marquardt(
            values,
            normals,
            view,
            light,
            shininess,
            False,
            3 if censored is None or not len(censored) else 8,
            lobe=lobe,
            coefficients=start,
            weights=weights,
            plain_rss=plain_rss,
            censored=censored,
            prior=prior,
            damping=min(damping, 1e-3),  # the first stage's, at most the usual start
            rejected=1e-3,
        )[0]
    return _levenberg_marquardt(
        values,
        normals,
        view,
        light,
        shininess,
        robust,
        max_iterations,
        lobe=lobe,
        plain_rss=plain_rss,
        censored=censored,
        prior=prior,
    )[0]


def _levenberg_marquardt(
    values,
    normals,
    view,
    light,
    shininess=None,
    robust=False,
    max_iterations=50,
    tolerance=1e-9,
    lobe="phong",
    coefficients=None,
    weights=None,
    plain_rss=True,
    censored=None,
    prior=None,
    damping=1e-3,
    rejected=0.0,
):
    """Bounded Levenberg-Marquardt on all the given pixels: the fit and the final damping.

    Each step moves the parameters :func:`photofit.fit.bounds.free_parameters` allows (a
    coefficient at 0 pulled lower, or n at an end of its range pulled outward, is held) and is
    projected on the bounds (:func:`parameter_bounds`).

    Parameters
    ----------
    values : (P, 3) linear pixel values
    normals : (P, 3) unit normals
    view : (P, 3) or (3,) unit view vectors
    light : (3,) initial unit light direction
    shininess : float or None
        Initial n for the Phong model; None fits Lambert.
    robust : bool
        Huber re-weighting of the residuals (IRLS; when, see :func:`refine`).
    censored : photofit.fit.bounds.Censored, optional
        Clipped pixels, with Tobit-style residuals (weight 1).
    prior : (P,) array, optional
        Fixed per-pixel weights (e.g. :math:`g^2` for values divided by a gain g, so that the
        cost is that of the undivided values, :mod:`photofit.fit.gain`); the robust weights
        multiply them, and ``plain_rss`` keeps them.
    damping, rejected : float
        The initial Marquardt damping (of the diagonal of J^T W J), and the least it is after
        a rejected step (which multiplies it by 8).
    """
    values = np.ascontiguousarray(values, np.float64)
    normals = np.ascontiguousarray(normals, np.float64)
    view = np.ascontiguousarray(np.broadcast_to(view, normals.shape), np.float64)
    light = np.asarray(light, np.float64) / np.linalg.norm(light)
    slot = shininess is not None  # a shape slot: n, 1/alpha or Oren-Nayar's 1/sigma
    if slot:
        shininess = float(np.clip(shininess, *SHININESS_RANGE))
    prior = np.ones(len(values)) if prior is None else np.asarray(prior, np.float64)
    weights = prior if weights is None else np.asarray(weights, np.float64) * prior
    if coefficients is None:
        d, s = _basis(light, normals, view, shininess, lobe)
        coefficients = _linear_solve(values, d, s, weights)
    coefficients = np.maximum(coefficients, 0.0)
    specular = len(coefficients) == 3
    lower, upper = parameter_bounds(specular, slot)

    def equations(light, shininess, coefficients):
        return normal_equations(
            values, normals, view, light, shininess, coefficients, weights, lobe, censored
        )

    cost, jtj, jtr = equations(light, shininess, coefficients)
    # the cost comes from expanded sums (I.I - 2 x.B^T I + x^T G x): below this it is rounding
    cost_floor = 1e-12 * float(np.sum(values**2))
    converged = False
    iteration = 0
    observations = 3 * len(values) + (0 if censored is None else 3 * len(censored))
    settles = censored is None or not len(censored)  # the Tobit terms are not Gauss-Newton's
    # robust: the weights are stale (not computed at the current estimate); how many times they
    # were computed, the iteration they last were, whether a stop asked for them, and whether
    # one did before (then they are computed after every step: IRLS; see refine)
    stale, reweightings, last, pending, eager = robust, 0, 0, False, False
    for iteration in range(1, max_iterations + 1):
        reweight = stale and reweightings < REWEIGHTINGS and (eager or iteration - last >= 3)
        if reweight:
            new_weights = prior * huber_weights(
                values, normals, view, light, shininess, coefficients, lobe=lobe
            )
            estimate = (light, shininess, coefficients)
            cost, jtj, jtr, pull = reweighted_equations(
                (cost, jtj, jtr), weights, new_weights, values, normals, view, estimate, lobe
            )
            weights, stale, reweightings, last = new_weights, False, reweightings + 1, iteration
        free = free_parameters(_parameter_values(shininess, coefficients), jtr, lower, upper)
        variance = cost / max(observations - len(jtr), 1)
        if reweight and pending and newton_decrease(jtj, pull, free) <= SETTLED * variance:
            converged = True  # the new weights move the optimum by at most 0.032 standard errors
            break
        pending = False
        diagonal = np.diag(jtj).copy()
        # a column the pixels do not see (a lobe too narrow to reach any of them: 1e-218 of
        # the others) is damped as an empty one, else the damped system stays singular
        diagonal[diagonal <= 1e-14 * diagonal.max()] = 1.0
        step = np.zeros(len(jtr))
        try:
            system = (jtj + damping * np.diag(diagonal))[np.ix_(free, free)]
            step[free] = np.linalg.solve(system, jtr[free])
        except np.linalg.LinAlgError:
            raise PhotofitError("no shading variation to fix the light direction") from None
        # the optimum is at most 0.032 standard errors away (see refine): the step is not taken
        stop = settles and newton_decrease(jtj, jtr, free) <= SETTLED * variance
        if not stop:
            candidate = _apply(light, shininess, coefficients, step, slot)
            new_cost, new_jtj, new_jtr = equations(*candidate)
            if new_cost <= cost + cost_floor:
                improvement = cost - new_cost
                light, shininess, coefficients = candidate
                cost, jtj, jtr = new_cost, new_jtj, new_jtr
                damping = max(damping / 4.0, 1e-12)
                small_step = np.max(np.abs(step[: 3 if slot else 2])) < 1e-9
                stop = small_step or improvement <= tolerance * cost + cost_floor
                stale = stale or (robust and not stop)
            else:
                damping = max(8.0 * damping, rejected)  # too long: damp until one decreases it
                # no step, however short, decreases the cost: a minimum
                stop = damping > 1e12 or np.max(np.abs(step[: 3 if slot else 2])) < 1e-9
        if stop and stale and reweightings < REWEIGHTINGS:
            pending = eager = True  # the optimum of stale weights: re-weight here, go on
        elif stop:
            converged = True
            break
    # a coefficient projected to rounding distance of 0 is at its bound
    coefficients = np.where(
        np.abs(coefficients) <= 1e-12 * max(np.abs(coefficients).max(), 1e-300), 0.0, coefficients
    )
    state = _bound_state(shininess, coefficients)
    dof = max(observations - int(np.sum(state == 0)), 1)
    inverse, full = _bounded_inverse(jtj, state)
    with np.errstate(invalid="ignore"):  # a singular system (inf) at zero cost: unbounded
        covariance = np.nan_to_num(
            _embed_held(inverse * (cost / dof), full, state, cost / dof), nan=np.inf
        )
    bound_z = np.zeros(len(jtr))
    if np.any(np.abs(state) == 1) and np.all(np.isfinite(full)):
        # where the unbounded optimum lies, one Gauss-Newton step away, in standard errors
        try:
            unbounded = np.linalg.solve(jtj, jtr)
        except np.linalg.LinAlgError:
            unbounded = np.zeros(len(jtr))
        held = np.abs(state) == 1
        std = np.sqrt(np.maximum(full[held] * cost / dof, 1e-300))
        bound_z[held] = state[held] * unbounded[held] / std  # > 0: past the bound
    plain_cost = cost if np.all(weights == prior) else np.nan
    if plain_rss and not np.all(weights == prior):
        plain_cost = normal_equations(
            values, normals, view, light, shininess, coefficients, prior, lobe, censored
        )[0]
    fit = ShadingFit(
        light,
        shininess,
        coefficients[0].copy(),
        coefficients[1].copy(),
        coefficients[2].copy() if specular else None,
        covariance,
        cost,
        plain_cost,
        observations,
        iteration,
        converged,
        state,
        bound_z,
    )
    return fit, damping
