r"""The solver of the joint light-set fit: block Levenberg-Marquardt with a Schur complement.

Per image a 5x5 block (two tangent angles of :math:`L_k`, three intensities :math:`I_{k,c}`),
and outside them the shared parameters, numbered as the kernel's (:mod:`.lightset_kernels`)
less 5: :math:`\rho` 0-2, :math:`\sigma` 3-5, :math:`\log n` 6, :math:`\alpha` 7-9,
:math:`\gamma` 10 and the sphere's q 11-13 (:mod:`.sphere_refine`). With the per-image blocks
:math:`U_k`, the shared block :math:`V` and the couplings :math:`W_k`, the damped step solves

.. math::

    \Bigl(V - \sum_k W_k^T U_k^{-1} W_k\Bigr)\,\delta_g = b_g - \sum_k W_k^T U_k^{-1} b_k,
    \qquad \delta_k = U_k^{-1}(b_k - W_k \delta_g),

so a step costs one pass over the pixels and :math:`O(K)` small solves. The steps are
projected: the coefficients and intensities stay at or above 0, :math:`\log n` and
:math:`\gamma` inside their ranges and q within :data:`.sphere_refine.BOUND_PX`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numba
import numpy as np

from ..lobes import family_basis, family_mode
from ..model import SHININESS_RANGE, normalize
from .bounds import free_parameters
from .lightset_kernels import joint_sums
from .select import CANDIDATES, MODELS
from .sphere_refine import BOUND_PX

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from .sphere_refine import SphereModel

    #: ``(lights (K, 3), intensities (K, 3), shared)``: the state of a fit.
    State = tuple[np.ndarray, np.ndarray, np.ndarray]

__all__ = [
    "Problem",
    "statistics",
    "load_kernels",
    "model_names",
    "SET_MODELS",
    "SHARED",
    "RHO",
    "SIGMA",
    "LOGN",
    "ALPHA",
    "GAMMA",
    "SPHERE",
]

#: The single-image fitter's models (:data:`photofit.fit.select.MODELS`): every family of the
#: registry, Oren-Nayar's sigma in the shape slot as 1/sigma (its specular colour held at 0).
SET_MODELS = MODELS

SHARED = 14
RHO, SIGMA, LOGN, ALPHA, GAMMA, SPHERE = (
    slice(0, 3),
    slice(3, 6),
    6,
    slice(7, 10),
    10,
    slice(11, 14),
)
LOG_N = (np.log(SHININESS_RANGE[0]), np.log(SHININESS_RANGE[1]))
GAMMA_RANGE = (0.3, 5.0)
_NO_JACOBIAN = np.zeros((1, 3, 3))
#: Below this many pixel-images a pass runs on one thread: waking the kernel's threads costs
#: more than it saves (8 images of 2,237 pixels: 20-30 ms of CPU on two threads against 1-2 ms
#: on one, on a loaded machine); the sums do not depend on the thread count.
SERIAL_WORK = 50_000
_LOWER, _UPPER = np.zeros(SHARED), np.full(SHARED, np.inf)
_LOWER[LOGN], _UPPER[LOGN] = LOG_N
_LOWER[GAMMA], _UPPER[GAMMA] = GAMMA_RANGE
_LOWER[SPHERE], _UPPER[SPHERE] = -BOUND_PX, BOUND_PX


def _tangents(lights):
    helper = np.where(np.abs(lights[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = normalize(np.cross(lights, helper))
    return t1, np.cross(lights, t1)


class Problem:
    r"""The data and the free parameters of one fit.

    ``sphere`` (a :class:`.sphere_refine.SphereModel` of these pixels) makes the normals a
    function of the state's q; without it, or with q not free, ``normals`` are fixed.
    ``encoded``: the model is :math:`m^{1/\gamma}` (None: where gamma is free; True with gamma
    held, :func:`.lightset_finish.stabilised_finish`'s square root).
    """

    def __init__(
        self,
        values: np.ndarray,
        used: np.ndarray,
        normals: np.ndarray,
        view: np.ndarray,
        mode: int,
        free_local: np.ndarray,
        free_global: np.ndarray,
        robust: bool,
        sphere: SphereModel | None = None,
        encoded: bool | None = None,
    ) -> None:
        self.values, self.used, self.normals, self.view = values, used, normals, view
        self.encoded = bool(free_global[GAMMA]) if encoded is None else encoded
        self.mode = mode
        self.local_mask, self.global_mask = free_local, free_global
        self.local = np.flatnonzero(free_local)
        self.glob = np.flatnonzero(free_global)
        self.huber = 0.0
        self.robust = robust
        self.sphere = sphere if sphere is not None and free_global[SPHERE].any() else None

    def normals_at(self, shared: np.ndarray) -> np.ndarray:
        """The normals under the state's sphere."""
        return self.normals if self.sphere is None else self.sphere.normals(shared[SPHERE])

    def sums(self, state: State) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, np.ndarray]]:
        lights, intensities, shared = state
        t1, t2 = _tangents(lights)
        normals, jacobian = self.normals, _NO_JACOBIAN
        if self.sphere is not None:
            normals = self.sphere.normals(shared[SPHERE])
            jacobian = self.sphere.jacobian(shared[SPHERE])
        threads = numba.get_num_threads()
        if self.values.shape[0] * self.values.shape[1] < SERIAL_WORK:
            numba.set_num_threads(1)
        try:
            sums = joint_sums(
                self.values,
                self.used,
                normals,
                self.view,
                lights,
                t1,
                t2,
                intensities,
                shared[RHO].copy(),
                shared[SIGMA].copy(),
                float(shared[LOGN]),
                shared[ALPHA].copy(),
                float(shared[GAMMA]),
                self.encoded,
                self.mode,
                self.huber,
                jacobian,
                self.sphere is not None,
            )
        finally:
            numba.set_num_threads(threads)
        return sums, (t1, t2)

    def blocks(
        self, hessian: np.ndarray, gradient: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        local, glob = self.local, 5 + self.glob
        u = hessian[:, local][:, :, local]
        w = hessian[:, local][:, :, glob]
        v = hessian[:, glob][:, :, glob].sum(axis=0)
        return u, w, v, gradient[:, local], gradient[:, glob].sum(axis=0)

    def step(
        self,
        hessian: np.ndarray,
        gradient: np.ndarray,
        damping: float,
        state: State | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The damped step; with ``state``, a parameter at a bound is held there when the
        gradient pulls it outward (:func:`photofit.fit.bounds.free_parameters`) or the step
        would take it out: a projected step that moved it would not be the step the model
        predicts, and would not descend."""
        u, w, v, bl, bg = self.blocks(hessian, gradient)
        held_g = np.zeros(len(self.glob), bool)
        held_l = np.zeros(bl.shape, bool)
        if state is None:
            return self._solve(u, w, v, bl, bg, held_l, held_g, damping)

        shared = state[2][self.glob]
        lower, upper = _LOWER[self.glob], _UPPER[self.glob]
        intensity = self.local >= 2  # local 2-4: the intensities, bounded at 0
        level = state[1][:, self.local[intensity] - 2]
        held_g = ~free_parameters(shared, bg, lower, upper)
        held_l[:, intensity] = ~free_parameters(level, bl[:, intensity], 0.0, np.inf)
        for _ in range(4):
            dl, dg = self._solve(u, w, v, bl, bg, held_l, held_g, damping)
            out_g = ~held_g & (((shared <= lower) & (dg < 0)) | ((shared >= upper) & (dg > 0)))
            out_l = np.zeros(bl.shape, bool)
            out_l[:, intensity] = ~held_l[:, intensity] & (level <= 0) & (dl[:, intensity] < 0)
            if not (out_g.any() or out_l.any()):
                break
            held_g |= out_g
            held_l |= out_l
        return dl, dg

    def _solve(self, u, w, v, bl, bg, held_l, held_g, damping):
        """The Schur-complement solve of the damped system, the held parameters fixed."""
        k = len(u)
        if held_l.any():  # a held intensity: its row and column out of its image's block
            u, w, bl = u.copy(), w.copy(), np.where(held_l, 0.0, bl)
            kk, ii = np.nonzero(held_l)
            u[kk, ii, :] = 0.0
            u[kk, :, ii] = 0.0
            u[kk, ii, ii] = 1.0
            w[kk, ii, :] = 0.0
        if damping:
            v = v + damping * np.diag(np.diag(v) + 1e-12)
            if len(self.local):
                u = u + damping * (
                    np.eye(len(self.local)) * (np.diagonal(u, axis1=1, axis2=2) + 1e-12)[:, None, :]
                )
        dl = np.zeros((k, len(self.local)))
        if len(self.local):
            u_inv = np.linalg.inv(u)
            uw = u_inv @ w  # (K, l, g)
            reduced = v - np.einsum("kla,klb->ab", w, uw)
            rhs = bg - np.einsum("kla,kl->a", w, np.einsum("kab,kb->ka", u_inv, bl))
        else:
            reduced, rhs = v, bg
        if held_g.any():  # a held shared parameter: its row and column out of the system
            reduced, rhs = reduced.copy(), np.where(held_g, 0.0, rhs)
            reduced[held_g, :] = 0.0
            reduced[:, held_g] = 0.0
            reduced[held_g, held_g] = 1.0
        dg = np.linalg.lstsq(reduced, rhs, rcond=None)[0] if len(self.glob) else np.zeros(0)
        if len(self.local):
            dl = np.einsum("kab,kb->ka", u_inv, bl - np.einsum("kag,g->ka", w, dg))
        return dl, dg

    def apply(
        self,
        state: State,
        tangents: tuple[np.ndarray, np.ndarray],
        dl: np.ndarray,
        dg: np.ndarray,
    ) -> State:
        lights, intensities, shared = state
        full = np.zeros((len(lights), 5))
        full[:, self.local] = dl
        t1, t2 = tangents
        lights = normalize(lights + full[:, :1] * t1 + full[:, 1:2] * t2)
        # projected steps: the coefficients and intensities are physical, never below 0
        intensities = np.maximum(intensities + full[:, 2:5], 0.0)
        shared = shared.copy()
        shared[self.glob] += dg
        for block in (RHO, SIGMA, ALPHA):
            shared[block] = np.maximum(shared[block], 0.0)
        shared[LOGN] = np.clip(shared[LOGN], *LOG_N)
        shared[GAMMA] = np.clip(shared[GAMMA], *GAMMA_RANGE)
        shared[SPHERE] = np.clip(shared[SPHERE], -BOUND_PX, BOUND_PX)
        return lights, intensities, shared

    def solve(
        self, state: State, iterations: int = 60, tolerance: float = 1e-10
    ) -> tuple[State, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        (hessian, gradient, loss, rss, count), tangents = self.sums(state)
        damping, total = 1e-4, loss.sum()
        for _ in range(iterations):
            dl, dg = self.step(hessian, gradient, damping, state)
            _, _, _, bl, bg = self.blocks(hessian, gradient)
            if np.sum(dl * bl) + dg @ bg <= tolerance * total:
                break  # the model's predicted decrease of the loss (delta . J^T r) is nothing
            trial = self.apply(state, tangents, dl, dg)
            (h2, g2, loss2, rss2, count2), tangents2 = self.sums(trial)
            if loss2.sum() <= total:
                improvement = total - loss2.sum()
                state, tangents, total = trial, tangents2, loss2.sum()
                hessian, gradient, rss, count = h2, g2, rss2, count2
                damping = max(damping / 4, 1e-9)
                if improvement <= tolerance * total:
                    break
            else:
                damping *= 8
                if damping > 1e8:
                    break
        return state, (hessian, gradient, rss, count)


def statistics(
    problem: Problem,
    state: State,
    sums: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    observations: int,
) -> dict[str, Any]:
    """Standard errors from the undamped Gauss-Newton matrix (classical, sigma^2 from RSS)."""
    lights, intensities, shared = state
    hessian, gradient, rss_per_image, count = sums
    rss = float(rss_per_image.sum())
    free = len(problem.glob) + len(problem.local) * len(lights)
    variance = rss / max(observations - free, 1)
    u, w, v, _, _ = problem.blocks(hessian, gradient)
    shared_std = np.zeros(SHARED)
    local_std = np.zeros((len(lights), 5))
    light_cov = np.zeros((len(lights), 2, 2))
    if len(problem.local):
        u_inv = np.linalg.pinv(u)
        uw = u_inv @ w
        reduced = v - np.einsum("kla,klb->ab", w, uw)
        s_inv = np.linalg.pinv(reduced) if len(problem.glob) else np.zeros((0, 0))
        cov_local = u_inv + np.einsum("kag,gh,kbh->kab", uw, s_inv, uw)
        local_std[:, problem.local] = np.sqrt(
            np.clip(np.diagonal(cov_local, axis1=1, axis2=2), 0, None) * variance
        )
        light_cov = cov_local[:, :2, :2] * variance
    else:
        s_inv = np.linalg.pinv(v) if len(problem.glob) else np.zeros((0, 0))
    shared_std[problem.glob] = np.sqrt(np.clip(np.diag(s_inv), 0, None) * variance)
    # as the single-image fit (photofit.fit.describe): the total angular standard error
    # sqrt(trace) and the circle holding 95% of the anisotropic error, both floored at the
    # solver's precision
    from .describe import _angle_std, _cone

    light_cov = 0.5 * (light_cov + light_cov.transpose(0, 2, 1))
    angle_std = np.array([_angle_std(c) for c in light_cov])
    cone95 = np.array([_cone(c) for c in light_cov])
    result = {
        "lights": lights,
        "intensities": intensities,
        "angle_std_deg": angle_std,
        "cone95_deg": cone95,
        "intensity_std": local_std[:, 2:5],
        "rho": shared[RHO],
        "rho_std": shared_std[RHO],
        "sigma": shared[SIGMA],
        "sigma_std": shared_std[SIGMA],
        "shininess": float(np.exp(shared[LOGN])),
        "shininess_std": float(np.exp(shared[LOGN]) * shared_std[LOGN]),
        "alpha": shared[ALPHA],
        "alpha_std": shared_std[ALPHA],
        "gamma": float(shared[GAMMA]),
        "gamma_std": float(shared_std[GAMMA]),
        "residual_rmse": float(np.sqrt(rss / max(observations, 1))),
        "observations": int(observations),
        "images": int(len(lights)),
        "pixels": int(problem.values.shape[1]),
    }
    if problem.sphere is not None:
        q = shared[SPHERE]
        centre, radius = problem.sphere.sphere(q)
        result["sphere"] = {
            "offset_px": q.copy(),
            "offset_std_px": shared_std[SPHERE],
            "at_bound": bool(np.any(np.abs(q) >= BOUND_PX)),
            "centre_camera": centre,
            "radius": radius,
            "circle_px": problem.sphere.circle(q),
        }
    return result


def model_names(model: str, families: Sequence[str] | None = None) -> tuple[str, ...]:
    """The families :func:`photofit.fit.lightset.fit_set` fits under ``model`` (Lambert
    first under "auto*"): what :func:`load_kernels` loads ahead of it."""
    if not model.startswith("auto"):
        return (model,)
    chosen = families if families is not None else [n for n in CANDIDATES[model] if n in SET_MODELS]
    return ("lambert", *chosen)


def load_kernels(names: Iterable[str]) -> None:
    """Load the numba kernels a set fit of the families ``names`` runs (from numba's cache).

    Each family's kernels are read from the cache on their first call, 0.06-0.15 CPU-s each
    (nine for "auto" on a known-light set, :func:`photofit.fit.lightset.model_names`: 0.4-0.6
    CPU-s in all). A light set's pipeline runs this in a thread while its images are decoded
    (the decoders release the GIL), so that time is spent beside the reading, not after it.
    It runs each kernel once on tiny arrays of the fit's own types (one numba signature per
    kernel) and keeps nothing.
    """
    normals = normalize(np.array([[0.1, 0.2, 1.0], [0.3, -0.1, 1.0], [-0.2, 0.1, 1.0]]))
    view = np.tile([0.0, 0.0, 1.0], (len(normals), 1))
    values = np.full((1, len(normals), 3), 0.5, np.float32)
    used = np.ones(values.shape[:2], bool)
    lights, levels = normalize(np.array([[0.2, 0.1, 1.0]])), np.ones((1, 3))
    shared = np.zeros(SHARED)
    shared[RHO], shared[SIGMA], shared[LOGN], shared[GAMMA] = 0.5, 0.1, np.log(10.0), 1.0
    free_global = np.ones(SHARED, bool)
    free_global[SPHERE] = False
    for name in names:
        if name != "lambert":  # its lobe values: a lobe's start and the residuals
            family_basis(name, lights[0], normals, view, 10.0)
        problem = Problem(
            values, used, normals, view, family_mode(name), np.ones(5, bool), free_global, False
        )
        problem.sums((lights, levels, shared))
