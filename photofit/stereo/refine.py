r"""Non-Lambertian photometric stereo: a shared specular lobe fitted with per-pixel normals.

The grey observations (:func:`photofit.stereo.lambert.grey_observations`) are modelled with the
notes' terms, from :mod:`photofit.model` (one formula, one place):

.. math::

    J_{pk} = \rho_p\, \max(L_k\cdot N_p, 0) + S\, s(L_k, N_p, V_p; n) \;[+\, a_p u_k]

with the per-pixel albedo :math:`\rho_p` (and ambient :math:`a_p`), and one specular strength
:math:`S` and exponent :math:`n` for the whole object (the Phong lobe
:math:`s = \max(R\cdot V, 0)^n`, or Blinn-Phong's). Any other family of the lobe registry
with a specular lobe (:data:`LOBES`: GGX and Beckmann with the rough-coated diffuse, beside
Lambert, glTF) replaces :math:`\max(L\cdot N, 0)` by its diffuse lobe :math:`d` and
:math:`s` by its peak-normalised specular lobe (:func:`photofit.lobes.family_basis`), n by the
fitter's slot :math:`q = 1/\alpha` (a rough-coated :math:`d` moves with it: the material step
then projects the per-pixel terms out again at every q). Starting from the robust Lambertian
normals, two steps alternate:

* **material step** — for a given n the model is linear in :math:`\rho_p, a_p` (per pixel) and
  S (shared): the per-pixel terms are projected out pixel by pixel and S is the one weighted
  least-squares coefficient left; n is found by a bounded search over log n of that profiled
  residual;
* **normal step** — per pixel, damped Gauss-Newton over the normal's two tangent angles,
  :math:`\rho_p` and :math:`a_p`, with S and n fixed (the normal's derivatives by finite
  differences of the same model functions).

Observations are weighted by Tukey's biweight of their residual over the noise model (cast
shadows and anything else the model does not describe drop out; the highlights now stay). The
angular standard error is :math:`\sqrt{C_{11} + C_{22}}` of the tangent angles' covariance
:math:`(J^T W J)^{-1}`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError
from ..lobes import FAMILIES, family_basis, family_shape
from ..model import SHININESS_RANGE, diffuse_factor, normalize, specular_factor
from .lambert import TUKEY_C, NormalEstimate, fit_noise_model

__all__ = [
    "REFINE_ROUNDS",
    "REGISTRY_ROUNDS",
    "LOBES",
    "lobe_terms",
    "refine_normals",
    "profile_material",
]

#: The notes' lobes, evaluated by photofit.model's formulas (bit for bit as before the registry).
NOTES_LOBES = ("phong", "blinn")
#: The refinement's shared lobes: every registry family with a specular lobe (its diffuse lobe
#: the per-pixel albedo's), Phong and Blinn first.
LOBES = NOTES_LOBES + tuple(
    name for name, (specular, _) in FAMILIES.items() if specular and name not in NOTES_LOBES
)

#: Alternations of the material step and the normal step (the notes' lobes) ...
REFINE_ROUNDS = 4
#: ... and a registry family's, whose slot (1/alpha) is searched over its whole range every
#: round (a rough-coated diffuse moves with it, so a local search can be trapped: on Mitsuba's
#: GGX alpha 0.2 rough-plastic capsule the local search ended at alpha 0.98, 0.86 deg; the
#: whole range every round 0.30 deg, and 8 rounds 0.27 deg, alpha 0.2004).
REGISTRY_ROUNDS = 8
#: The noise model's floor in the refinement, relative to the brightest value: the model's own
#: precision (renderers and ground truths interpolate shading normals differently at about this
#: level, and a highlight magnifies it); without it noise-free data reject the highlights.
MODEL_PRECISION = 1e-3
#: Finite-difference step of the normal's tangent angles (radians).
ANGLE_STEP = 1e-6


def _tukey(residual, sigma):
    scaled = residual / (TUKEY_C * sigma)
    return np.where(np.abs(scaled) < 1.0, (1.0 - scaled**2) ** 2, 0.0)


def lobe_terms(
    light: np.ndarray, normals: np.ndarray, view: np.ndarray, shininess: float, lobe: str
) -> tuple[np.ndarray, np.ndarray]:
    """(P, K) diffuse and specular factors: the notes' model for Phong and Blinn, else the
    registry family's (:func:`photofit.lobes.family_basis`, one light at a time) at the slot
    ``shininess``."""
    if lobe in NOTES_LOBES:
        diffuse = diffuse_factor(light[None], normals[:, None])
        specular = specular_factor(light[None], normals[:, None], view[:, None], shininess, lobe)
        return diffuse, specular
    diffuse, specular = np.empty((2, len(normals), len(light)))
    for k, direction in enumerate(light):
        diffuse[:, k], specular[:, k] = family_basis(lobe, direction, normals, view, shininess)
    return diffuse, specular


def _project_out(columns, weights, target):
    """Residual of ``target`` (P, K) after per-pixel weighted least squares on ``columns``."""
    if columns.shape[2] == 1:  # one column: a ratio of sums, no solve
        column = columns[..., 0]
        denominator = np.einsum("pk,pk,pk->p", weights, column, column) + 1e-300
        ratio = np.einsum("pk,pk,pk->p", weights, column, target) / denominator
        return target - ratio[:, None] * column
    gram = np.einsum("pk,pki,pkj->pij", weights, columns, columns)
    ridge = 1e-12 * np.trace(gram, axis1=1, axis2=2) + 1e-300  # a pixel with no weight: 0
    gram += ridge[:, None, None] * np.eye(columns.shape[2])
    rhs = np.einsum("pk,pki,pk->pi", weights, columns, target)
    coefficients = np.linalg.solve(gram, rhs[..., None])[..., 0]
    return target - np.einsum("pki,pi->pk", columns, coefficients)


def profile_material(
    grey: np.ndarray,
    light: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    weights: np.ndarray,
    ambient_column: np.ndarray | None = None,
    lobe: str = "phong",
    around: float | None = None,
) -> tuple[float, float]:
    """The shared specular strength S and exponent n for fixed normals (the material step).

    n is searched over the whole of :data:`~photofit.model.SHININESS_RANGE` (a log grid, then
    Brent's method), or, given ``around`` (the previous round's n), within a factor
    :math:`e^{0.5}` of it.

    Returns
    -------
    strength : float
    shininess : float
    """
    # start-up cost: scipy.optimize, only for the refinement
    from scipy.optimize import minimize_scalar

    fixed = None

    def projected_out(diffuse):  # the per-pixel terms' columns, and grey without them
        columns = (
            diffuse[..., None]
            if ambient_column is None
            else np.stack([diffuse, np.broadcast_to(ambient_column[None], diffuse.shape)], -1)
        )
        projected = _project_out(columns, weights, grey)
        weighted = weights * projected
        return columns, weighted, float(np.einsum("pk,pk->", weighted, projected))

    if lobe in NOTES_LOBES or FAMILIES[lobe][1] == "lambert":  # d does not depend on the slot
        fixed = projected_out(lobe_terms(light, normals, view, SHININESS_RANGE[0], lobe)[0])

    def solve(log_n):
        if lobe in NOTES_LOBES:  # the notes' lobe alone (its d is fixed)
            diffuse = None
            highlight = specular_factor(
                light[None], normals[:, None], view[:, None], float(np.exp(log_n)), lobe
            )
        else:
            diffuse, highlight = lobe_terms(light, normals, view, float(np.exp(log_n)), lobe)
        columns, weighted, total = fixed if fixed is not None else projected_out(diffuse)
        off = _project_out(columns, weights, highlight)
        denominator = float(np.einsum("pk,pk,pk->", weights, off, off))
        across = float(np.einsum("pk,pk->", weighted, off))
        strength = max(across / denominator, 0.0) if denominator > 0 else 0.0
        # sum w (projected - S off)^2, expanded
        return strength, total - 2.0 * strength * across + strength**2 * denominator

    lo, hi = np.log(SHININESS_RANGE[0]), np.log(SHININESS_RANGE[1])
    if around is None:
        grid = np.linspace(lo, hi, 13)
        costs = [solve(g)[1] for g in grid]
        best = int(np.argmin(costs))
        centre, half, best_cost = grid[best], grid[1] - grid[0], costs[best]
    else:
        centre, half = float(np.log(around)), 0.5
        best_cost = solve(centre)[1]
    result = minimize_scalar(
        lambda g: solve(g)[1],
        method="bounded",
        bounds=(max(lo, centre - half), min(hi, centre + half)),
        options={"xatol": 1e-3},
    )
    log_n = float(result.x) if result.fun <= best_cost else float(centre)
    return solve(log_n)[0], float(np.exp(log_n))


def _tangents(normals):
    helper = np.where(np.abs(normals[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    first = normalize(np.cross(normals, helper))
    return first, np.cross(normals, first)


def _model(light, normals, view, albedo, ambient, ambient_column, strength, shininess, lobe):
    diffuse, specular = lobe_terms(light, normals, view, shininess, lobe)
    value = albedo[:, None] * diffuse + strength * specular
    if ambient_column is not None:
        value = value + ambient[:, None] * ambient_column[None]
    return value, diffuse, specular


def _normal_equations(columns, weights, residual):
    """:math:`J^T W J` (P, m, m) and :math:`J^T W r` (P, m) from the Jacobian's (P, K) columns
    (pairwise sums: no (P, K, m) array)."""
    m = len(columns)
    hessian = np.empty((len(residual), m, m))
    gradient = np.empty((len(residual), m))
    for i in range(m):
        weighted = weights * columns[i]
        gradient[:, i] = np.einsum("pk,pk->p", weighted, residual)
        for j in range(i, m):
            hessian[:, i, j] = hessian[:, j, i] = np.einsum("pk,pk->p", weighted, columns[j])
    return hessian, gradient


def _normal_steps(
    grey, light, view, state, weights, ambient_column, strength, shininess, lobe, steps
):
    """Per-pixel Levenberg-Marquardt over (two tangent angles, albedo[, ambient])."""
    normals, albedo, ambient = state
    damping = np.full(len(grey), 1e-3)
    value, diffuse, specular = _model(
        light, normals, view, albedo, ambient, ambient_column, strength, shininess, lobe
    )
    cost = np.einsum("pk,pk->p", weights, (grey - value) ** 2)
    hessian = None
    for _ in range(steps):
        first, second = _tangents(normals)
        columns = []
        for tangent in (first, second):
            moved = normalize(normals + ANGLE_STEP * tangent)
            d2, s2 = lobe_terms(light, moved, view, shininess, lobe)
            columns.append(
                (albedo[:, None] * (d2 - diffuse) + strength * (s2 - specular)) / ANGLE_STEP
            )
        columns.append(diffuse)
        if ambient_column is not None:
            columns.append(np.broadcast_to(ambient_column[None], diffuse.shape))
        hessian, gradient = _normal_equations(columns, weights, grey - value)
        scale = np.einsum("pii->pi", hessian) + 1e-30
        damped = hessian + (damping[:, None] * scale)[:, :, None] * np.eye(len(columns))
        step = np.linalg.solve(damped, gradient[..., None])[..., 0]
        trial_normals = normalize(normals + step[:, :1] * first + step[:, 1:2] * second)
        trial_albedo = albedo + step[:, 2]
        trial_ambient = ambient + step[:, 3] if ambient_column is not None else ambient
        trial, trial_diffuse, trial_specular = _model(
            light,
            trial_normals,
            view,
            trial_albedo,
            trial_ambient,
            ambient_column,
            strength,
            shininess,
            lobe,
        )
        trial_cost = np.einsum("pk,pk->p", weights, (grey - trial) ** 2)
        better = trial_cost < cost
        kept = better[:, None]
        value = np.where(kept, trial, value)
        diffuse = np.where(kept, trial_diffuse, diffuse)
        specular = np.where(kept, trial_specular, specular)
        normals = np.where(better[:, None], trial_normals, normals)
        albedo = np.where(better, trial_albedo, albedo)
        ambient = np.where(better, trial_ambient, ambient)
        cost = np.where(better, trial_cost, cost)
        damping = np.where(better, damping / 3.0, damping * 4.0)
    return (normals, albedo, ambient), hessian


def refine_normals(
    grey: ArrayLike,
    directions: ArrayLike,
    view: ArrayLike,
    start: NormalEstimate,
    ambient_column: np.ndarray | None = None,
    observed: ArrayLike | None = None,
    lobe: str = "phong",
    rounds: int | None = None,
    steps: int = 3,
    progress: Callable[[], object] | None = None,
) -> NormalEstimate:
    """Alternate the material step and the normal step (see the module docstring).

    Parameters
    ----------
    grey, directions, ambient_column, observed
        As in :func:`~photofit.stereo.lambert.robust_lambert`.
    view : (P, 3) array
        Unit view vectors.
    start : NormalEstimate
        The robust Lambertian estimate (normals, albedo, noise model, its weights).
    lobe : str
        One of :data:`LOBES` (a registry family with a specular lobe; the slot is its shape
        parameter's: n, or 1/alpha for a microfacet lobe).
    rounds, steps : int
        Alternations (default :data:`REFINE_ROUNDS` for Phong and Blinn,
        :data:`REGISTRY_ROUNDS` for the others), and normal steps in each.
    progress : callable, optional
        Called once per round.

    Returns
    -------
    NormalEstimate
        With ``material`` = ``{"lobe", "specular", "shininess"}`` (and ``alpha`` for a
        microfacet lobe, ``shininess`` then its slot 1/alpha; specular in the grey
        observations' units: :math:`k_{sp}` times the specular tint's mean, relative to the
        lights' intensities).
    """
    grey = np.asarray(grey, np.float64)
    light = np.asarray(directions, np.float64)
    view = np.broadcast_to(np.asarray(view, np.float64), (len(grey), 3))
    allowed = np.ones(grey.shape) if observed is None else np.asarray(observed, np.float64)
    normals, albedo = start.normals.copy(), start.albedo.copy()
    ambient = np.zeros(len(grey)) if start.ambient is None else start.ambient.copy()
    lambert = albedo[:, None] * diffuse_factor(light[None], normals[:, None])
    if ambient_column is not None:
        lambert = lambert + ambient[:, None] * ambient_column[None]
    noise = start.noise
    if noise is None:
        raise PhotofitError(
            "start: needs a noise model (robust_lambert's estimate; woodham's has none)"
        )
    sigma = noise.sigma(lambert)
    # first weights: everything but what is far darker than the Lambertian fit (cast shadows)
    weights = allowed * (grey - lambert > -TUKEY_C * sigma)
    strength, shininess = 0.0, float(SHININESS_RANGE[0])
    hessian = None
    notes = lobe in NOTES_LOBES
    rounds = (REFINE_ROUNDS if notes else REGISTRY_ROUNDS) if rounds is None else rounds
    for round_ in range(rounds):
        strength, shininess = profile_material(
            grey,
            light,
            normals,
            view,
            weights / sigma**2,
            ambient_column,
            lobe,
            around=shininess if round_ and notes else None,
        )
        value = _model(
            light, normals, view, albedo, ambient, ambient_column, strength, shininess, lobe
        )[0]
        noise = fit_noise_model(grey - value, value, weights, relative_floor=MODEL_PRECISION)
        sigma = noise.sigma(value)
        weights = allowed * _tukey(grey - value, sigma)
        (normals, albedo, ambient), hessian = _normal_steps(
            grey,
            light,
            view,
            (normals, albedo, ambient),
            weights / sigma**2,
            ambient_column,
            strength,
            shininess,
            lobe,
            steps,
        )
        if progress is not None:
            progress()
    if hessian is None:
        raise PhotofitError(f"rounds: must be at least 1, got {rounds}")
    with np.errstate(invalid="ignore"):
        covariance = np.linalg.pinv(hessian)
        std = np.degrees(np.sqrt(np.maximum(covariance[:, 0, 0] + covariance[:, 1, 1], 0.0)))
    material = {"lobe": lobe, "specular": float(strength), "shininess": float(shininess)}
    shape = family_shape(lobe)
    if shape is not None and shape.name != "n":  # a microfacet lobe: the slot is 1/alpha
        material[shape.name] = float(shape.from_slot(shininess))
    return NormalEstimate(
        normals,
        albedo,
        None if ambient_column is None else ambient,
        std,
        weights,
        noise,
        "refined",
        rounds,
        material,
    )
