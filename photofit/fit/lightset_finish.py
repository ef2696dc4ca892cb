r"""The last solves of the joint light-set fit (:mod:`photofit.fit.lightset`), from its optimum.

* :func:`linear_finish`: with a fitted gamma, the lights and the material again on the values
  linearised at it (the gamma held).
* :func:`stabilised_finish`: unknown lights, on the linear values (or, with a fitted gamma,
  those linearised at it, after :func:`linear_finish`), the lights and the material again by
  weighted least squares under the camera's noise, whose model the whole set measures.

**Why weights.** A camera's noise grows with the signal: shot noise is Poisson in the
electrons, so a linear value :math:`E = m + \epsilon` has

.. math::

    \operatorname{var}\epsilon = a + b\,m

(a the read noise, b the inverse full well). Plain least squares treats a highlight pixel at
m = 0.9 as a diffuse one at m = 0.1, though its noise variance is several times larger; the
maximum-likelihood fit weights each residual by :math:`1/(a + b m)`. Both a and b are the
camera's, shared by every image of a set: the set measures them from its pooled residuals
(:func:`noise_model`), which one image can only do far less precisely. The weighted fit is
made by a variance-stabilising transform (Anscombe's, generalised to read noise): with

.. math::

    c = \tfrac38 b + a / b, \qquad y = \sqrt{E + c}, \qquad
    \operatorname{E}[y] \approx \sqrt{m + \alpha'}, \quad \alpha' = c - \tfrac b4 = \tfrac b8 + a/b,

y has the constant variance b/4, so the unweighted fit of :math:`\sqrt{m + \alpha'}` to y is
the weighted fit of m to E; the constant :math:`\alpha'` is absorbed by the model's fitted
offset :math:`\alpha` (and removed from it afterwards). The set engine's encoded model
:math:`f = m^{1/\gamma}` at :math:`\gamma = 2` held is that fit, so no other kernel is needed.
Only pixels lit by :math:`N\cdot L > 0.05` at the unweighted optimum take part, as in the
8-bit sets' gamma fit: below it m is a few electrons, where the transform's expansion (and the
lobes' terminator) is least exact.

On Mitsuba's rough plastic (GGX alpha 0.1, 12 lights, 16-bit, shot and read noise, seeds
100-107) the lights' median error falls from 0.0120 to 0.0083 deg and the max from 0.024 to
0.017 deg; the unweighted fit on the same lit pixels alone gives 0.0119 / 0.0241 deg, so the
gain is the weights' (a session-10 prototype script). On its 8-bit sRGB-like
(gamma 2.2) sets, seeds 100-105: 0.0125 / 0.0252 to 0.0090 / 0.0171 deg. Linearised 8-bit
values hold the quantisation's noise too, :math:`\propto m^{2(\gamma-1)/\gamma}`, near
linear in m and a twentieth of the shot noise there: the line a + b m takes it in (b 1.04-1.07
times the shot noise's).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .lightset_residuals import residual_norms
from .lightset_solve import ALPHA, GAMMA
from .lightset_solve import Problem as _Problem
from .lightset_start import linear_values

#: ``(lights (K, 3), intensities (K, 3), shared)``: a fit's state (:mod:`.lightset_solve`).
State = tuple[np.ndarray, np.ndarray, np.ndarray]
#: The solver's sums at a state: ``(hessian, gradient, rss, count)``.
Sums = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

__all__ = ["linear_finish", "noise_model", "stabilised_finish", "LIT", "MIN_SHOT", "MAX_OFFSET"]

#: Levenberg-Marquardt steps of the weighted solve at most: it starts within noise of its
#: optimum, and stops after one or two (1, 2 and 4 give the same lights to 5 digits on the
#: bench's 96-image set).
ITERATIONS = 4
#: The pixels of the weighted solve: lit by N.L above this at the unweighted optimum.
LIT = 0.05
#: No weighted solve below this shot-noise slope b (a full well of 10 million electrons over
#: the range, beyond any camera's): the residuals are then the model's misfit or quantisation
#: (a noise-free Mitsuba GGX set: b = 4e-10; weighting by it moved the lights 0.0001 ->
#: 0.0008 deg), not a camera's noise.
MIN_SHOT = 1e-7
#: No weighted solve when the transform's offset c reaches this: the noise is then not
#: shot-like (a float render, or read noise dominating), the weights 1/(m + c) vary by less
#: than 2x over [0, 1] and float32 would lose the signal in sqrt(E + c).
MAX_OFFSET = 1.0


def linear_finish(
    encoded: _Problem, data: list[Any], used: np.ndarray, state: State
) -> tuple[State, Sums, _Problem]:
    r"""With a fitted gamma, the last solve on the values linearised at it, gamma held.

    The noise of a camera is added before its tone curve: the encoded value of
    :math:`m + \epsilon` is on average below :math:`m^{1/\gamma}` by
    :math:`\tfrac12 |f''(m)|\,\mathrm{var}\,\epsilon`, most where m is small, so the
    encoded residuals see a darker terminator than the model's and tilt every light away from
    the view (a Mitsuba GGX 8-bit set with shot noise: +0.03 deg in every image), while
    :math:`E^\gamma` is :math:`m + \epsilon` again, unbiased. The gamma stays the encoded
    fit's (residuals where 8-bit quantisation is uniform); the lights and the material are
    solved again from that optimum, in a few Gauss-Newton steps.
    """
    values, normals, view, sphere = data[0], data[1], data[2], data[6]
    linear = np.ascontiguousarray(linear_values(values, float(state[2][GAMMA])), np.float32)
    free_global = encoded.global_mask.copy()
    free_global[GAMMA] = False
    problem = _Problem(
        linear, used, normals, view, encoded.mode, encoded.local_mask, free_global, data[5], sphere
    )
    if problem.robust:
        _, _, _, rss, count = problem.sums(state)[0]
        problem.huber = 1.345 * np.sqrt(rss.sum() / max(count.sum(), 1))
    state, sums = problem.solve(state, iterations=3 if sphere is None else 8, tolerance=1e-7)
    return state, sums, problem


def noise_model(
    values: np.ndarray,
    used: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    name: str,
    state: State,
) -> tuple[float, float]:
    r"""The camera's noise :math:`\operatorname{var} = a + b\,m` from a set's pooled residuals.

    Per pixel the squared RGB residual of the fit, :math:`\sum_c r_c^2`, has the expectation
    :math:`3a + b \sum_c m_c`; a and b are its least-squares line against :math:`\sum_c E_c`
    over every used pixel of every image (the observed values for the model's: their noise
    averages out in the line). Returns ``(a, b)``, a clipped at 0.
    """
    residual, _ = residual_norms(values, normals, view, name, state, False)
    square = residual[used].astype(np.float64) ** 2
    level = values[used].astype(np.float64).sum(axis=1)
    spread = level - level.mean() if len(level) >= 3 else np.zeros(1)
    if not np.any(spread):
        return 0.0, 0.0
    b = float(spread @ (square - square.mean()) / (spread @ spread))  # the least-squares line
    return max(float(square.mean() - b * level.mean()) / 3.0, 0.0), b


def stabilised_finish(
    fine: _Problem,
    data: list[Any],
    used: np.ndarray,
    state: State,
    name: str,
    linear: np.ndarray | None = None,
) -> tuple[State, Sums, _Problem, dict[str, float]] | None:
    """The weighted last solve on linear values (see the module), from the unweighted optimum.

    Returns ``(state, sums, problem, noise)`` with the state's offset and gamma in the linear
    model's terms again and ``noise`` the measured ``{"read": a, "shot": b, "offset": c}``, or
    None where the noise is not shot-like (:data:`MIN_SHOT`, :data:`MAX_OFFSET`).
    """
    values, normals, view, sphere = data[0], data[1], data[2], data[6]
    values = values if linear is None else linear  # with a fitted gamma: E^gamma
    a, b = noise_model(values, used, fine.normals_at(state[2]), view, name, state)
    if not b >= MIN_SHOT:
        return None
    c = 0.375 * b + a / b
    if not c < MAX_OFFSET:
        return None
    lights, intensities, shared = state
    lit = np.einsum("pi,ki->kp", fine.normals_at(shared), lights) > LIT
    stabilised = np.sqrt(np.clip(values.astype(np.float64) + c, 0.0, None)).astype(np.float32)
    offset = 0.125 * b + a / b
    start = shared.copy()
    start[ALPHA] += offset
    start[GAMMA] = 2.0
    problem = _Problem(
        stabilised,
        used & lit,
        normals,
        view,
        fine.mode,
        fine.local_mask,
        fine.global_mask,
        data[5],
        sphere,
        encoded=True,
    )
    if problem.robust:
        _, _, _, rss, count = problem.sums((lights, intensities, start))[0]
        problem.huber = 1.345 * np.sqrt(rss.sum() / max(count.sum(), 1))
    solved, sums = problem.solve(
        (lights, intensities, start), iterations=ITERATIONS if sphere is None else 8, tolerance=1e-7
    )
    shared = solved[2].copy()
    shared[ALPHA] = np.maximum(shared[ALPHA] - offset, 0.0)
    shared[GAMMA] = state[2][GAMMA]
    noise = {"read": a, "shot": b, "offset": c}
    return (solved[0], solved[1], shared), sums, problem, noise
