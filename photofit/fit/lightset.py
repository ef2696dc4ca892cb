r"""The joint fit of a light set: one sphere, one material, one light per image.

Every image k of a set shows the same sphere with the same material under its own light
:math:`L_k` of RGB intensity :math:`I_{k,c}`. Per pixel p and channel c the notes' model is

.. math::

    m_{kpc} = I_{kc}\,\bigl(\rho_c \max(L_k\cdot N_p, 0) + \sigma_c\, s(L_k, N_p, V_p; n)\bigr)
              + \alpha_c, \qquad E_{kpc} = m_{kpc}^{1/\gamma} + \text{noise},

with :math:`\rho_c = k_d C_{s,c}`, :math:`\sigma_c` the specular colour times :math:`k_{sp}`,
:math:`\alpha_c` a shared ambient (or black) offset and :math:`s` the Phong or Blinn lobe.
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
one pass over the pixels and :math:`O(K)` small solves. Lambert, Phong (and Blinn) are compared
by BIC over the whole set.
"""

from __future__ import annotations

import time

import numba
import numpy as np

from ..errors import PhotofitError, check_choice
from ..model import SHININESS_RANGE, normalize, specular_factor
from .lambert import fit_lambert
from .lightset_kernels import BLINN, LAMBERT, PHONG
from .lightset_solve import ALPHA as _ALPHA
from .lightset_solve import GAMMA as _GAMMA
from .lightset_solve import LOG_N as _LOG_N
from .lightset_solve import LOGN as _LOGN
from .lightset_solve import RHO as _RHO
from .lightset_solve import SHARED as _SHARED
from .lightset_solve import SIGMA as _SIGMA
from .lightset_solve import SPHERE as _SPHERE
from .lightset_solve import Problem as _Problem
from .lightset_solve import statistics as _statistics
from .sphere_refine import TRUSTED_PX

__all__ = ["fit_set", "set_residuals", "SET_MODELS", "set_threads"]

SET_MODELS = ("auto", "lambert", "phong", "blinn", "auto-all")
_MODES = {"lambert": LAMBERT, "phong": PHONG, "blinn": BLINN}


def set_threads(jobs):
    """Use ``jobs`` threads for the kernel (None: numba's default)."""
    if jobs is not None:
        if int(jobs) != jobs or jobs < 1:
            raise PhotofitError(f"jobs: must be a whole number >= 1, got {jobs}")
        numba.set_num_threads(min(int(jobs), numba.config.NUMBA_NUM_THREADS))


def _linear(values, gamma):
    return np.power(np.clip(values, 0, None), gamma) if gamma != 1.0 else values


def _lambert_start(values, used, normals, gamma):
    """Per-image closed-form Lambert fits (on the linearised values): L_k, I_k, alpha."""
    step = max(1, values.shape[1] // 4096)  # a start: an even sample of the pixels is enough
    values, used, normals = values[:, ::step], used[:, ::step], np.ascontiguousarray(
        normals[::step])
    lights, intensities, ambients = [], [], []
    for k in range(len(values)):
        linear = np.ascontiguousarray(_linear(values[k].astype(np.float64), gamma))
        try:
            estimate = fit_lambert(linear, normals, used[k], iterations=2, sample_pixels=2048)
        except PhotofitError as exc:
            raise PhotofitError(f"image {k + 1}: {exc}") from None
        lights.append(estimate.light_direction)
        intensities.append(np.maximum(estimate.diffuse, 1e-6))
        ambients.append(estimate.ambient)
    return np.array(lights), np.array(intensities), np.median(ambients, axis=0)


def _start_gamma(values, used, normals, grid=(1.0, 1.4, 1.8, 2.2, 2.6, 3.0)):
    """The exponent of the grid whose Lambert fits leave the smallest median residual."""
    pick = np.linspace(0, len(values) - 1, min(len(values), 6)).astype(int)
    best, best_score = grid[0], np.inf
    for gamma in grid:
        try:
            lights, intensities, alpha = _lambert_start(values[pick], used[pick], normals, gamma)
        except PhotofitError:
            continue
        d = np.clip(np.einsum("pi,ki->kp", normals, lights), 0, None)
        model = np.clip(intensities[:, None, :] * d[..., None] + alpha, 1e-9, None)
        lit = used[pick] & (d > 0.1)
        score = np.median(((values[pick] - model ** (1 / gamma)) ** 2)[lit])
        if score < best_score:
            best, best_score = gamma, score
    return best


def _start_shininess(values, used, normals, view, lights, intensities, rho, alpha, gamma, lobe):
    """Grid over n with L fixed: sigma_c by linear least squares on what Lambert leaves."""
    pick = np.linspace(0, len(values) - 1, min(len(values), 12)).astype(int)
    step = max(1, values.shape[1] // 4096)
    e = _linear(values[pick, ::step].astype(np.float64), gamma)
    ok = used[pick, ::step]
    n_, v_ = normals[::step], view[::step]
    best = (np.inf, 10.0, np.zeros(3))
    for shininess in np.exp(np.linspace(*_LOG_N, 14)):
        rows = [specular_factor(lights[k], n_, v_, shininess, lobe=lobe) for k in pick]
        s = np.array(rows)[..., None] * intensities[pick][:, None, :]  # (k, p, 3)
        d = np.clip(np.einsum("pi,ki->kp", n_, lights[pick]), 0, None)
        rest = e - intensities[pick][:, None, :] * rho * d[..., None] - alpha
        sigma = np.array([np.sum((s[..., c] * rest[..., c])[ok]) /
                          max(np.sum((s[..., c] ** 2)[ok]), 1e-300) for c in range(3)])
        sigma = np.clip(sigma, 0, None)
        rss = np.sum(((rest - sigma * s) ** 2)[ok])
        if rss < best[0]:
            best = (rss, shininess, sigma)
    return best[1], best[2]


def _candidates(data, used, names, lights, intensities, rho, alpha, gamma):
    """Each model's coarse fit from the same start, the sphere as given: name -> (problem,
    state, sums, BIC)."""
    values, normals, view, known, fit_gamma, robust = data[:6]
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
        if name == "lambert":
            free_global[_SIGMA] = free_global[_LOGN] = False
        else:
            n0, sigma0 = _start_shininess(values, used, normals, view, lights, intensities, rho,
                                          alpha, gamma, name)
            shared[_LOGN], shared[_SIGMA] = np.log(n0), np.maximum(sigma0, 1e-4)
        free_local = np.full(5, not known)
        coarse = _coarse_problem(values, used, normals, view, _MODES[name], free_local,
                                 free_global, robust, None)
        state, sums = coarse.solve((lights.copy(), intensities.copy(), shared),
                                   tolerance=1e-8)
        parameters = len(coarse.glob) + len(coarse.local) * count
        fits[name] = (coarse, state, sums, _bic(sums[2].sum(), int(sums[3].sum()),
                                                parameters))
    return fits


def _residual_norms(values, normals, view, name, state, encoded):
    r"""Per image and pixel, :math:`|r_{kp}|` (RGB norm) and :math:`d_{kp} = \max(0, L_k\cdot N_p)`.

    The model is the module's: :math:`m = I_k(\rho\, d + \sigma\, s) + \alpha`, encoded as
    :math:`m^{1/\gamma}` when ``encoded``.
    """
    lights, intensities, shared = state
    residual = np.empty(values.shape[:2], np.float32)  # image by image: (P, 3) at a time
    d = np.empty(values.shape[:2], np.float32)
    for k in range(len(lights)):
        d[k] = np.clip(normals @ lights[k], 0, None)
        m = intensities[k] * shared[_RHO] * d[k][:, None] + shared[_ALPHA]
        if name != "lambert":
            lobe = specular_factor(lights[k], normals, view, float(np.exp(shared[_LOGN])),
                                   lobe=name)
            m += intensities[k] * shared[_SIGMA] * lobe[:, None]
        if encoded:
            m = np.power(np.clip(m, 1e-9, None), 1.0 / shared[_GAMMA])
        residual[k] = np.sqrt(np.sum((values[k] - m) ** 2, axis=1))
    return residual, d


def set_residuals(values, normals, view, fit):
    """The RGB norm of the residual of a :func:`fit_set` result at each image's pixels.

    Parameters
    ----------
    values : (K, P, 3) array
        The values ``fit`` was fitted to (encoded ones when it estimated the gamma).
    normals, view : (P, 3) arrays
    fit : dict
        :func:`fit_set`'s result.

    Returns
    -------
    (K, P) float32 array
    """
    values = np.asarray(values, np.float32)
    if values.ndim == 2:
        values = values[None]
    shared = np.zeros(_SHARED)
    shared[_RHO], shared[_SIGMA], shared[_ALPHA] = fit["rho"], fit["sigma"], fit["alpha"]
    shared[_LOGN], shared[_GAMMA] = np.log(fit["shininess"]), fit["gamma"]
    state = (np.asarray(fit["lights"]), np.asarray(fit["intensities"]), shared)
    return _residual_norms(values, np.asarray(normals, float), np.asarray(view, float),
                           fit["model"], state, fit["fit_gamma"])[0]


def _inconsistent_pixels(values, used, normals, view, name, state, encoded, limit=4.0):
    r"""Pixels the fit misses in most of the images where they are lit.

    Per pixel p, the median over the images that light it (:math:`L_k\cdot N_p > 0.1`) of
    :math:`|r_{kp}| / s`, with :math:`s` = 1.4826 MAD of all lit residuals; above ``limit``
    the pixel is not the sphere's (a highlight misfit or noise moves with the light, an
    occluder does not).
    """
    residual, d = _residual_norms(values, normals, view, name, state, encoded)
    lit = used & (d > 0.1)
    if lit.sum() < 100:
        return np.zeros(values.shape[1], bool)
    scale = 1.4826 * np.median(residual[lit]) + 1e-12
    score = np.where(lit, residual / np.float32(scale), np.float32(np.nan))
    enough = lit.sum(axis=0) >= 2
    median = np.full(values.shape[1], 0.0)
    median[enough] = np.nanmedian(score[:, enough], axis=0)
    return median > limit


def _coarse_problem(values, used, normals, view, mode, free_local, free_global, robust,
                    sphere, stride=8):
    every = slice(None, None, stride)
    return _Problem(np.ascontiguousarray(values[:, every]),
                    np.ascontiguousarray(used[:, every]), np.ascontiguousarray(
                        normals[every]), np.ascontiguousarray(view[every]), mode,
                    free_local, free_global, robust,
                    sphere.take(every) if sphere is not None else None)


def _grown(rejected, sphere, iterations=2):
    """``rejected`` grown by ``iterations`` pixels in the image: an occluder's edge pixels,
    part covered, are wrong by less than the rejection's limit, and pull a refined sphere."""
    from scipy import ndimage  # start-up cost: SciPy's ndimage, only for rejected pixels

    if not rejected.any():
        return rejected
    rows, cols = np.divmod(sphere.pixels, sphere.camera.width)
    image = np.zeros(sphere.camera.shape, bool)
    image[rows[rejected], cols[rejected]] = True
    return ndimage.binary_dilation(image, iterations=iterations)[rows, cols]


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
    problem = _coarse_problem(values, used, normals, view, coarse.mode, coarse.local_mask,
                              free_global, coarse.robust, sphere)
    state, sums = problem.solve(state, tolerance=1e-8)
    if np.max(np.abs(state[2][_SPHERE])) > TRUSTED_PX:
        return state[2][_SPHERE].copy()
    parameters = len(problem.glob) + len(problem.local) * len(values)
    fits[name] = (problem, state, sums, _bic(sums[2].sum(), int(sums[3].sum()), parameters))
    return None


def _fine_solve(coarse, data, used, state, sums):
    """Finish on every pixel from the coarse optimum (Huber weights from its residuals)."""
    values, normals, view, sphere = data[0], data[1], data[2], data[6]
    problem = _Problem(values, used, normals, view, coarse.mode, coarse.local_mask,
                       coarse.global_mask, data[5], sphere)
    if problem.robust:
        problem.huber = 1.345 * np.sqrt(sums[2].sum() / max(sums[3].sum(), 1))
    # from the coarse optimum, within noise of this one, Gauss-Newton needs a step or two (the
    # sphere, pinned by all pixels together, a few more)
    state, sums = problem.solve(state, iterations=3 if sphere is None else 8, tolerance=1e-7)
    return state, sums, problem


def _highlight_matters(result, z95=1.959963984540054):
    """The single-image rule for a set: ks above 0 at 95% in every channel, n off its floor.

    A specular lobe at n = 1 (its range's lower end) or with a coefficient indistinguishable
    from 0 is not a highlight the data measure, whatever BIC says of a few extra parameters.
    """
    sigma, sigma_std = result["sigma"], result["sigma_std"]
    return bool(np.all(sigma - z95 * sigma_std > 0)
                and result["shininess"] > SHININESS_RANGE[0] * 1.001)


def _bic(rss, observations, parameters):
    return observations * np.log(max(rss, 1e-300) / observations) + parameters * np.log(
        observations)


def fit_set(values, used, normals, view, model="auto", lights=None, intensities=None,
            fit_gamma=False, robust=True, jobs=None, reject_pixels=True, sphere=None):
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
    model : {"auto", "lambert", "phong", "blinn", "auto-all"}
        "auto": the lower BIC of Lambert and Phong; "auto-all" also Blinn-Phong.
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

    Returns
    -------
    dict
        ``model``, ``lights`` ((K, 3)), ``intensities`` ((K, 3)) with ``angle_std_deg``,
        ``intensity_std`` (K, 3), and the shared ``rho``, ``sigma``, ``shininess``, ``alpha``,
        ``gamma`` with their standard errors (``*_std``), ``model_selection`` (BIC per model),
        ``residual_rmse``, ``observations``, ``fit_time_s``; with ``sphere`` also ``sphere``
        (``offset_px`` q and ``offset_std_px``, ``at_bound``, ``centre_camera``, ``radius``,
        ``circle_px`` (u, v, radius)); ``sphere_refused_px``: None, or the move q (px) of a
        refined sphere that was not used (:data:`.sphere_refine.TRUSTED_PX`).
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
        raise PhotofitError(f"sphere: {len(sphere.pixels)} pixels, the values "
                            f"{values.shape[1]}")
    set_threads(jobs)
    gamma = _start_gamma(values, used, normals) if fit_gamma else 1.0
    if known:
        lights = normalize(np.asarray(lights, np.float64))
        intensities = np.asarray(intensities, np.float64)
        if lights.shape != (count, 3) or intensities.shape != (count, 3):
            raise PhotofitError(f"lights, intensities: one (3,) row per image ({count}) needed")
        step = max(1, values.shape[1] // 4096)  # a start: an even sample is enough
        d = np.clip(np.einsum("pi,ki->kp", normals[::step], lights), 0, None)
        e = _linear(values[:, ::step].astype(np.float64), gamma)
        sub = used[:, ::step]
        rho, alpha = np.zeros(3), np.zeros(3)
        for c in range(3):
            x = (intensities[:, None, c] * d)[sub]
            design = np.column_stack([x, np.ones_like(x)])
            rho[c], alpha[c] = np.linalg.lstsq(design, e[..., c][sub], rcond=None)[0]
    else:
        lights, intensities, alpha = _lambert_start(values, used, normals, gamma)
        rho = np.ones(3)
    if fit_gamma:  # m^(1/gamma) is steep at 0: only pixels the first estimate lights
        used = used & (np.einsum("pi,ki->kp", normals, lights) > 0.05)
    names = {"auto": ("lambert", "phong"), "auto-all": ("lambert", "phong", "blinn")}.get(
        model, (model,))
    data = [values, normals, view, known, fit_gamma, robust, sphere]
    # the model, and the pixels that are not the sphere's, with the sphere as given; then the
    # sphere refined (a stand in front of it would pull it)
    fits = _candidates(data, used, names, lights, intensities, rho, alpha, gamma)
    chosen = min(fits, key=lambda key: fits[key][3])  # by BIC on the same coarse sample
    rejected = np.zeros(values.shape[1], bool)
    for _ in range(2 if reject_pixels else 0):  # a stand, a label, dust: wrong in every image
        bad = _inconsistent_pixels(values, used, normals, view, chosen, fits[chosen][1],
                                   fit_gamma) & ~rejected
        if bad.sum() <= 0.001 * len(bad):
            break
        rejected |= bad
        used = used & ~rejected[None, :]
        lights, intensities, shared = fits[chosen][1]
        fits = _candidates(data, used, names, lights, intensities, shared[_RHO],
                           shared[_ALPHA], shared[_GAMMA])
        chosen = min(fits, key=lambda key: fits[key][3])
    selection = {"criterion": "BIC", **{k: float(v[3]) for k, v in fits.items()}}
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
    if model.startswith("auto") and chosen != "lambert" and not _highlight_matters(result):
        chosen = "lambert"  # BIC's pick, but no measurable highlight: the simpler model
        if data[6] is not None:
            refused = _with_sphere(fits, chosen, data, used, state[2][_SPHERE])
            if refused is not None:
                data[6] = None
        state, sums, problem = _fine_solve(fits[chosen][0], data, used, *fits[chosen][1:3])
        result = _statistics(problem, state, sums, int(sums[3].sum()))
    result.update(model=chosen, known_lights=known, fit_gamma=bool(fit_gamma),
                  pixels_rejected=int(rejected.sum()), rejected=rejected,
                  model_selection=selection, sphere_refused_px=refused,
                  fit_time_s=time.perf_counter() - start)
    return result
