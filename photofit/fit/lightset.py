r"""The joint fit of a light set: one sphere, one material, one light per image.

Every image k of a set shows the same sphere with the same material under its own light
:math:`L_k` of RGB intensity :math:`I_{k,c}`. Per pixel p and channel c the notes' model is

.. math::

    m_{kpc} = I_{kc}\,\bigl(\rho_c \max(L_k\cdot N_p, 0) + \sigma_c\, s(L_k, N_p, V_p; n)\bigr)
              + \alpha_c, \qquad E_{kpc} = m_{kpc}^{1/\gamma} + \text{noise},

with :math:`\rho_c = k_d C_{s,c}`, :math:`\sigma_c` the specular colour times :math:`k_{sp}`,
:math:`\alpha_c` a shared ambient (or black) offset and :math:`s` the Phong or Blinn lobe (or
a microfacet one, with its diffuse lobe in place of :math:`\max(L_k\cdot N_p, 0)`).
The highlight of a glossy sphere pins each :math:`L_k`; the shading of all images pins the
material. Both uses run the same engine:

* **unknown lights** (calibration): :math:`L_k, I_{k,c}` are estimated; only the products
  :math:`I_{k,c}\rho_c` are identifiable, so :math:`\rho_c = 1` (the intensities are relative
  to the sphere's albedo);
* **known lights**: :math:`L_k, I_{k,c}` are fixed and :math:`\rho, \sigma, n, \alpha` are fitted.

The tone curve's exponent :math:`\gamma` is one more shared parameter when it is estimated
(residuals in the encoded values, where 8-bit quantisation noise is uniform); otherwise the
values are linear and :math:`\gamma = 1`.

A sphere found in the images rather than given (a detected limb, a mask's outline) is refined
by the same fit: its centre and radius are three more shared parameters, through the normals
(:mod:`.sphere_refine`).

The solver (:mod:`.lightset_solve`) is Levenberg-Marquardt on the analytic Jacobian
(:mod:`.lightset_kernels`) with the block structure of bundle adjustment: per image a 5x5 block
(two tangent angles of L, three intensities), the shared parameters outside; the shared step
comes from the Schur complement and the per-image steps follow in closed form, so a step costs
one pass over the pixels and :math:`O(K)` small solves. The lobes are the registry's families
(:mod:`photofit.lobes`), those of the single-image fitter: Lambert, Phong, Blinn, and the
microfacet GGX and Beckmann (:mod:`.microfacet`: Cook-Torrance with the rough-coated diffuse,
Mitsuba's rough plastic, or with Lambert), compared by BIC over the whole set as
``--model auto`` compares them for one image (:data:`photofit.fit.select.CANDIDATES`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numba
import numpy as np

from ..errors import PhotofitError, check_choice
from ..lobes import FAMILIES, family_mode
from ..model import SHININESS_RANGE, normalize
from .lightset_finish import linear_finish as _linear_finish
from .lightset_finish import stabilised_finish as _stabilised_finish
from .lightset_residuals import grown as _grown
from .lightset_residuals import inconsistent_pixels as _inconsistent_pixels
from .lightset_residuals import set_residuals
from .lightset_solve import ALPHA as _ALPHA
from .lightset_solve import GAMMA as _GAMMA
from .lightset_solve import LOGN as _LOGN
from .lightset_solve import RHO as _RHO
from .lightset_solve import SET_MODELS, model_names
from .lightset_solve import SHARED as _SHARED
from .lightset_solve import SIGMA as _SIGMA
from .lightset_solve import SPHERE as _SPHERE
from .lightset_solve import Problem as _Problem
from .lightset_solve import statistics as _statistics
from .lightset_start import lambert_start, linear_values, start_gamma, start_shape
from .microfacet import is_microfacet
from .rough_diffuse import ROUGH_DIFFUSE_FAMILIES, set_roughness_matters
from .sphere_refine import TRUSTED_PX, SphereModel

__all__ = ["fit_set", "set_residuals", "SET_MODELS", "set_threads", "model_names"]

_MODES = {name: family_mode(name) for name in FAMILIES}
#: The most images the candidate models are compared on (:func:`_choose`).
SELECTION_IMAGES = 8


def set_threads(jobs: int | None) -> None:
    """Use ``jobs`` threads for the kernel (None: numba's default)."""
    if jobs is not None:
        if int(jobs) != jobs or jobs < 1:
            raise PhotofitError(f"jobs: must be a whole number >= 1, got {jobs}")
        # numba.config sets NUMBA_NUM_THREADS when it is imported (mypy cannot see it)
        numba.set_num_threads(min(int(jobs), numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]


def _candidates(
    data, used, names, lights, intensities, rho, alpha, gamma, images=None, shapes=None
):
    """Each model's coarse fit from the same start, the sphere as given: name -> (problem,
    state, sums, BIC); on the images ``images`` only, when given (their lights' start).
    ``shapes`` (a dict) keeps each family's :func:`.lightset_start.start_shape` for reuse."""
    shapes = {} if shapes is None else shapes
    values, normals, view, known, fit_gamma, robust = data[:6]
    if images is not None:
        values, used = values[images], used[images]
        lights, intensities = lights[images], intensities[images]
    count, fits = len(values), {}
    for name in names:
        shared = np.zeros(_SHARED)
        shared[_RHO], shared[_ALPHA] = np.maximum(rho, 0.0), np.maximum(alpha, 0.0)
        shared[_GAMMA] = gamma
        shared[_LOGN] = np.log(10.0)
        free_global = np.ones(_SHARED, bool)
        free_global[_RHO] = known
        free_global[_GAMMA] = fit_gamma
        free_global[_SPHERE] = False
        starts = [(intensities.copy(), shared)]
        free_global[_SIGMA] = FAMILIES[name][0] is not None  # no specular lobe: no colour
        if name == "lambert":
            free_global[_LOGN] = False
        else:
            if name not in shapes:
                shapes[name] = start_shape(
                    values, used, normals, view, lights, intensities, rho, alpha, gamma, name
                )
            starts = []
            for n0, sigma0, scale in shapes[name]:  # each local minimum of the grid
                levels, begin = intensities.copy(), shared.copy()
                begin[_LOGN], begin[_SIGMA] = np.log(n0), np.maximum(sigma0, 1e-4)
                begin[_SIGMA] *= free_global[_SIGMA]
                if known:  # another diffuse lobe's products: rho, or the (relative) intensities
                    begin[_RHO] *= scale
                else:
                    levels *= scale
                starts.append((levels, begin))
        free_local = np.full(5, not known)
        coarse = _coarse_problem(
            values, used, normals, view, _MODES[name], free_local, free_global, robust, None
        )
        state, sums = min(
            (coarse.solve((lights.copy(), *begin), tolerance=1e-8) for begin in starts),
            key=lambda solved: float(solved[1][2].sum()),
        )
        parameters = len(coarse.glob) + len(coarse.local) * count
        fits[name] = (coarse, state, sums, _bic(sums[2].sum(), int(sums[3].sum()), parameters))
    return fits


def _choose(data, used, names, start):
    """The model of the lowest BIC among ``names``, each fitted from ``start`` (lights,
    intensities, rho, alpha, gamma): ``(fits, chosen, selection)``, ``fits`` holding the
    chosen model's coarse fit on every image.

    With more than :data:`SELECTION_IMAGES` images the candidates are compared on that many,
    evenly picked, and only the chosen one is fitted on them all: each image shows the whole
    lobe, and four candidates on every image of a 96-image set would cost twice what the
    notes' two (Lambert, Phong) did.
    """
    count = len(data[0])
    images = None
    if len(names) > 1 and count > SELECTION_IMAGES:
        images = np.unique(np.linspace(0, count - 1, SELECTION_IMAGES).round().astype(int))
    shapes = {}
    fits = _candidates(data, used, names, *start, images=images, shapes=shapes)
    chosen = min(fits, key=lambda key: fits[key][3])  # by BIC on the same coarse sample
    selection = {
        "criterion": "BIC" if images is None else f"BIC on {len(images)} of the {count} images",
        **{k: float(v[3]) for k, v in fits.items()},
    }
    if images is not None:
        fits = _candidates(data, used, (chosen,), *start, shapes=shapes)
    return fits, chosen, selection


def _coarse_problem(
    values, used, normals, view, mode, free_local, free_global, robust, sphere, stride=8
):
    every = slice(None, None, stride)
    return _Problem(
        np.ascontiguousarray(values[:, every]),
        np.ascontiguousarray(used[:, every]),
        np.ascontiguousarray(normals[every]),
        np.ascontiguousarray(view[every]),
        mode,
        free_local,
        free_global,
        robust,
        sphere.take(every) if sphere is not None else None,
    )


def _with_sphere(fits, name, data, used, q=None):
    """``fits[name]`` refitted with the sphere free too, from its optimum (and the sphere q,
    when given), on the coarse sample. Returns None, or the refused q when the sphere moved
    more than :data:`.sphere_refine.TRUSTED_PX` (``fits[name]`` is then left as it was)."""
    values, normals, view, sphere = data[0], data[1], data[2], data[6]
    coarse, state = fits[name][0], fits[name][1]
    if q is not None:
        shared = state[2].copy()
        shared[_SPHERE] = q
        state = (state[0], state[1], shared)
    free_global = coarse.global_mask.copy()
    free_global[_SPHERE] = True
    problem = _coarse_problem(
        values,
        used,
        normals,
        view,
        coarse.mode,
        coarse.local_mask,
        free_global,
        coarse.robust,
        sphere,
    )
    state, sums = problem.solve(state, tolerance=1e-8)
    if np.max(np.abs(state[2][_SPHERE])) > TRUSTED_PX:
        return state[2][_SPHERE].copy()
    parameters = len(problem.glob) + len(problem.local) * len(values)
    fits[name] = (problem, state, sums, _bic(sums[2].sum(), int(sums[3].sum()), parameters))
    return None


def _fine_solve(coarse, data, used, state, sums):
    """Finish on every pixel from the coarse optimum (Huber weights from its residuals)."""
    values, normals, view, sphere = data[0], data[1], data[2], data[6]
    problem = _Problem(
        values,
        used,
        normals,
        view,
        coarse.mode,
        coarse.local_mask,
        coarse.global_mask,
        data[5],
        sphere,
    )
    if problem.robust:
        problem.huber = 1.345 * np.sqrt(sums[2].sum() / max(sums[3].sum(), 1))
    # from the coarse optimum, within noise of this one, Gauss-Newton needs a step or two (the
    # sphere, pinned by all pixels together, a few more)
    state, sums = problem.solve(state, iterations=3 if sphere is None else 8, tolerance=1e-7)
    return state, sums, problem


def _highlight_matters(result, family, z95=1.959963984540054):
    """The single-image rule for a set: ks above 0 at 95% in every channel, n off its floor
    (a rough diffuse family: :func:`.rough_diffuse.set_roughness_matters`).

    A specular lobe at n = 1 (its range's lower end) or with a coefficient indistinguishable
    from 0 is not a highlight the data measure, whatever BIC says of a few extra parameters.
    """
    if family in ROUGH_DIFFUSE_FAMILIES:
        return set_roughness_matters(result["shininess"], result["shininess_std"])
    sigma, sigma_std = result["sigma"], result["sigma_std"]
    return bool(
        np.all(sigma - z95 * sigma_std > 0) and result["shininess"] > SHININESS_RANGE[0] * 1.001
    )


def _bic(rss, observations, parameters):
    return observations * np.log(max(rss, 1e-300) / observations) + parameters * np.log(
        observations
    )


def fit_set(
    values: np.ndarray,
    used: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    model: str = "auto",
    lights: np.ndarray | None = None,
    intensities: np.ndarray | None = None,
    fit_gamma: bool = False,
    robust: bool = True,
    jobs: int | None = None,
    reject_pixels: bool = True,
    sphere: SphereModel | None = None,
    families: Sequence[str] | None = None,
    weighted: bool = True,
) -> dict[str, Any]:
    """Fit one material (and, when not given, every image's light) to a set of K images.

    Parameters
    ----------
    values : (K, P, 3) array
        The same P sphere pixels in each image: linear values, or tone-encoded ones when
        ``fit_gamma``.
    used : (K, P) bool array
        Pixels to use (not clipped, inside the mask).
    normals, view : (P, 3) arrays
        Unit normals and view vectors of those pixels (camera space).
    model : str
        One of :data:`SET_MODELS`, the single-image fitter's: a family of the lobe registry
        (:data:`photofit.lobes.FAMILIES`: "lambert", "phong", "blinn", "ggx", "beckmann",
        "ggx-lambert", "beckmann-lambert", "gltf", "oren-nayar"), or "auto" (the lowest BIC of
        Lambert and :data:`photofit.fit.select.CANDIDATES`: Phong, GGX and Beckmann with the
        rough-coated diffuse, glTF, Oren-Nayar) or "auto-all" (all of them), with a fitted gamma
        too (the tone rule, :func:`photofit.fit.tone_choice.set_tone`, compares the gamma of one
        family over the disc and at its centre, so a family that trades its diffuse fall-off
        with the tone curve on a subset does not make a curve look inconsistent).
    lights, intensities : (K, 3) arrays, optional
        Known light directions and RGB intensities (both, or neither: then they are estimated).
    fit_gamma : bool
        Estimate the tone curve's exponent, shared by all images.
    robust : bool
        Huber re-weighting (k = 1.345 robust standard deviations) after the first convergence,
        where the set shows pixels that are not the sphere's (``reject_pixels`` found some) or
        cannot show them (one image): without occluders the largest residuals are a lobe's
        misfit at the highlight, the pixels that pin the light, and down-weighting them moves
        it (a Mitsuba GGX set: 0.41 deg median plain, 0.74 re-weighted).
    jobs : int, optional
        Threads for the kernel; the result does not depend on it.
    reject_pixels : bool
        Leave out pixels that the fit misses in most images (:func:`_inconsistent_pixels`: a
        stand or clamp in front of the sphere, a label, dust) and fit again, up to twice.
    sphere : photofit.fit.sphere_refine.SphereModel, optional
        The sphere of these pixels (its normals at q = 0 are ``normals``): refine its centre
        and radius with the rest (for a sphere found in the images, not one known exactly).
    families : sequence of str, optional
        Under "auto*", the families compared beside Lambert instead of the model's candidates
        (a single image's tone checks: :func:`photofit.fit.tone_choice.gamma_from_sphere`).
    weighted : bool
        Unknown lights, two images or more: finish by weighted least squares under the camera's
        noise, measured on the set, on the linear (or linearised) values
        (:func:`.lightset_finish.stabilised_finish`).

    Returns
    -------
    dict
        ``model``, ``lights`` ((K, 3)), ``intensities`` ((K, 3)) with ``angle_std_deg``,
        ``intensity_std`` (K, 3), and the shared ``rho``, ``sigma``, ``shininess``, ``alpha``,
        ``gamma`` with their standard errors (``*_std``; ``shininess`` is the family's shape
        slot, 1/alpha or 1/sigma for a microfacet lobe or Oren-Nayar, whose ``roughness`` and
        ``roughness_std`` are alpha or sigma, else None), ``model_selection`` (BIC per model),
        ``residual_rmse``, ``observations``, ``fit_time_s``; with ``sphere`` also ``sphere``
        (``offset_px`` q and ``offset_std_px``, ``at_bound``, ``centre_camera``, ``radius``,
        ``circle_px`` (u, v, radius)); ``sphere_refused_px``: None, or the move q (px) of a
        refined sphere that was not used (:data:`.sphere_refine.TRUSTED_PX`); ``noise``: None,
        or the noise measured for the weights (``read``, ``shot``, ``offset``).
    """
    start = time.perf_counter()
    check_choice("model", model, SET_MODELS)
    values = np.ascontiguousarray(values, np.float32)
    if values.ndim != 3 or values.shape[2] != 3:
        raise PhotofitError(f"values: expected shape (K, P, 3), got {values.shape}")
    count = len(values)
    used = np.ascontiguousarray(used, bool)
    normals = np.ascontiguousarray(normals, np.float64)
    view = np.ascontiguousarray(view, np.float64)
    known = lights is not None
    if known != (intensities is not None):
        raise PhotofitError("lights, intensities: give both or neither")
    if count < 1:
        raise PhotofitError("values: no images")
    if sphere is not None and len(sphere.pixels) != values.shape[1]:
        raise PhotofitError(f"sphere: {len(sphere.pixels)} pixels, the values {values.shape[1]}")
    set_threads(jobs)
    gamma = start_gamma(values, used, normals) if fit_gamma else 1.0
    if known:
        lights = normalize(np.asarray(lights, np.float64))
        intensities = np.asarray(intensities, np.float64)
        if lights.shape != (count, 3) or intensities.shape != (count, 3):
            raise PhotofitError(f"lights, intensities: one (3,) row per image ({count}) needed")
        step = max(1, values.shape[1] // 4096)  # a start: an even sample is enough
        d = np.clip(np.einsum("pi,ki->kp", normals[::step], lights), 0, None)
        e = linear_values(values[:, ::step].astype(np.float64), gamma)
        sub = used[:, ::step]
        rho, alpha = np.zeros(3), np.zeros(3)
        for c in range(3):
            x = (intensities[:, None, c] * d)[sub]
            design = np.column_stack([x, np.ones_like(x)])
            rho[c], alpha[c] = np.linalg.lstsq(design, e[..., c][sub], rcond=None)[0]
    else:
        lights, intensities, alpha = lambert_start(values, used, normals, gamma)
        rho = np.ones(3)
    if fit_gamma:  # m^(1/gamma) is steep at 0: only pixels the first estimate lights
        used = used & (np.einsum("pi,ki->kp", normals, lights) > 0.05)
    names = model_names(model, families)
    data = [values, normals, view, known, fit_gamma, robust, sphere]
    # the model, and the pixels that are not the sphere's, with the sphere as given; then the
    # sphere refined (a stand in front of it would pull it)
    origin = (lights, intensities, rho, alpha, gamma)
    fits, chosen, selection = _choose(data, used, names, origin)
    rejected = np.zeros(values.shape[1], bool)
    for _ in range(2 if reject_pixels else 0):  # a stand, a label, dust: wrong in every image
        bad = (
            _inconsistent_pixels(values, used, normals, view, chosen, fits[chosen][1], fit_gamma)
            & ~rejected
        )
        if bad.sum() <= 0.001 * len(bad):
            break
        rejected |= bad
        used = used & ~rejected[None, :]
        lights, intensities, shared = fits[chosen][1]
        origin = (lights, intensities, shared[_RHO], shared[_ALPHA], shared[_GAMMA])
        fits, chosen, selection = _choose(data, used, names, origin)
    # the final solves' Huber weights: where occluders were found, or cannot be (one image)
    data[5] = robust and (bool(rejected.any()) or count == 1)
    refused = None
    if sphere is not None:
        rejected = _grown(rejected, sphere)
        used = used & ~rejected[None, :]
        refused = _with_sphere(fits, chosen, data, used)
        if refused is not None:
            data[6] = None  # the sphere as found
    state, sums, problem = _fine_solve(fits[chosen][0], data, used, *fits[chosen][1:3])
    result = _statistics(problem, state, sums, int(sums[3].sum()))
    if model.startswith("auto") and chosen != "lambert" and not _highlight_matters(result, chosen):
        chosen = "lambert"  # BIC's pick, but no measurable highlight: the simpler model
        if chosen not in fits:
            fits.update(_candidates(data, used, (chosen,), *origin))
        if data[6] is not None:
            refused = _with_sphere(fits, chosen, data, used, state[2][_SPHERE])
            if refused is not None:
                data[6] = None
        state, sums, problem = _fine_solve(fits[chosen][0], data, used, *fits[chosen][1:3])
        result = _statistics(problem, state, sums, int(sums[3].sum()))
    if fit_gamma:
        gamma_block = {key: result[key] for key in ("gamma", "gamma_std")}
        state, sums, problem = _linear_finish(problem, data, used, state)
        result = _statistics(problem, state, sums, int(sums[3].sum()))
        result.update(gamma_block)
    noise = None
    if not known and weighted and count > 1:  # the camera's noise, pooled (lightset_finish)
        linear = linear_values(values, state[2][_GAMMA]) if fit_gamma else None
        finished = _stabilised_finish(problem, data, used, state, chosen, linear)
        if finished is not None:
            state, sums, weighted_problem, noise = finished
            plain = {key: result[key] for key in ("residual_rmse", "observations", "gamma")}
            plain["gamma_std"] = result["gamma_std"]
            result = _statistics(weighted_problem, state, sums, int(sums[3].sum()))
            result.update(plain)
    rough = is_microfacet(chosen) or chosen in ROUGH_DIFFUSE_FAMILIES  # alpha or sigma
    roughness, ratio = (1.0 / result["shininess"], result["shininess_std"] / result["shininess"])
    result.update(
        model=chosen,
        known_lights=known,
        fit_gamma=bool(fit_gamma),
        roughness=roughness if rough else None,
        roughness_std=roughness * ratio if rough else None,
        pixels_rejected=int(rejected.sum()),
        rejected=rejected,
        model_selection=selection,
        sphere_refused_px=refused,
        noise=noise,
        fit_time_s=time.perf_counter() - start,
    )
    return result
