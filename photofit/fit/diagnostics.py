r"""What a fit's residuals and bounds say about it: the noise floor, misfit, and warnings.

**Noise floor** (:mod:`photofit.fit.noise`): the residuals' noise measured in the image from
the differences of neighbouring pixels, binned by the fitted value; the lack-of-fit ratio
:math:`\hat\sigma_r / \hat\sigma_\text{noise}` (:math:`\hat\sigma_r` the residuals' RMS)
is 1 for a model that describes the data up to noise. For the uncertainty's lack-of-fit and
misfit terms (:mod:`photofit.fit.covariance`) it is also measured at the scale of the noise
part's clusters (pairs :data:`~photofit.fit.noise.NOISE_LAG` pixels apart, and the block means
against neighbouring blocks'), where noise correlated over a few pixels (JPEG's blocks) is
noise.

**Warnings** (:func:`fit_warnings`), each ``{"code", "message", ...numbers}``:

* ``highlight_clipped``: part of the highlight's core (fitted lobe :math:`s \ge 0.5`) is
  clipped, with the fraction; above one half the lobe is pinned mostly from below;
* ``parameter_at_bound``: coefficients held at a physical bound;
* ``optimum_outside_bounds``: the unbounded optimum lies more than
  :data:`OUTSIDE_BOUND_Z` standard errors past a bound (the model does not describe the data);
* ``residuals_structured``: the :func:`block_ratio` is above :data:`STRUCTURED_RATIO` (and
  the residuals above :data:`MISFIT_FLOOR` of the peak) and the block means' power grows
  with the block's size (:func:`smooth_misfit`: a JPEG's block noise does not), with the
  lack-of-fit ratio and where on the object the misfit is largest;
* ``highlight_underdetermined``: fewer than :data:`HIGHLIGHT_PIXELS` pixels near the
  highlight (:math:`s \ge 0.1`) to pin n;
* ``tone_curve_assumed``: the tone curve was assumed, not known;
* ``vignetting_fitted``: the image darkens (or brightens) away from its centre, and a radial
  gain was fitted and undone (:mod:`photofit.fit.gain`), with its fall-off in the corners.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..model import dot, specular_factor
from .noise import (
    NOISE_BINS,
    _binned_noise,
    _noise_at_binned,
    block_ratio,
    correlation_factors,
    noise_at,
    noise_floor,
    scale_growth,
)
from .refine import _basis, predicted_values

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from .bounds import Censored
    from .gain import GainFit
    from .refine import ShadingFit

__all__ = [
    "STRUCTURED_RATIO",
    "MISFIT_FLOOR",
    "SMOOTH_GROWTH",
    "NOISE_BINS",
    "MISFIT_INFLATION",
    "OUTSIDE_BOUND_Z",
    "HIGHLIGHT_PIXELS",
    "noise_floor",
    "noise_at",
    "clip_noise",
    "block_ratio",
    "residual_structure",
    "residuals_structured",
    "smooth_misfit",
    "misfit_weight",
    "fit_warnings",
    "lobe_counts",
]

#: Block ratio (:func:`block_ratio`) above which the residuals are called structured.
STRUCTURED_RATIO = 3.0
#: The misfit term's scale (see :func:`misfit_weight`).
MISFIT_INFLATION = 6.0
#: ... and the residuals' RMS above this fraction of the brightest value (below it, a 16-bit
#: or float image's misfit is too small to matter).
MISFIT_FLOOR = 1e-3
#: The ``residuals_structured`` warning's least growth of the block-mean power from 8 to 32 px
#: blocks (:func:`photofit.fit.noise.scale_growth`): measured 0.49-1.15 on JPEGs (quality 92)
#: and 0.70-0.91 on PNGs of the exact model, 2.51-3.02 with a 10% or 30% vignetting left
#: unmodelled (128x128, seeds 0-3; a session-8 probe script).
SMOOTH_GROWTH = 1.8
#: Standard errors past a bound beyond which the unbounded optimum is "well outside".
OUTSIDE_BOUND_Z = 3.0
#: Pixels near the highlight (s >= 0.1) fewer than this cannot pin n.
HIGHLIGHT_PIXELS = 25
_CHANNELS = "RGB"


def clip_noise(
    shading: ShadingFit,
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    tails: Censored,
    lobe: str = "phong",
) -> np.ndarray | None:
    """Per channel the noise sigma at the clip level (:func:`noise_at`), measured on the fit
    ``shading``'s residuals on the unclipped pixels, for the Tobit terms of the clipped ones
    ``tails`` (:class:`photofit.fit.bounds.Censored`); None where it cannot be measured."""
    d, s = _basis(shading.light_direction, normals, view, shading.shininess, lobe)
    coefficients = np.vstack(
        [shading.diffuse, shading.ambient]
        + ([] if s is None else [cast(np.ndarray, shading.specular)])  # s: a specular lobe
    )
    fitted = predicted_values(d, s, coefficients)
    return noise_at(values - fitted, rows, cols, fitted, _clip_level(values, tails))


def _clip_level(values, tails):  # per channel the clip levels' median (else the brightest)
    pairs = zip(tails.values.T, tails.censored.T, values.T, strict=True)
    return np.array([np.median(t[c]) if c.any() else v.max() for t, c, v in pairs])


def _regions(shading, normals, view, d, s):
    """Named parts of the object (boolean masks), for saying where the misfit is."""
    n_dot_v = dot(normals, view)
    regions = {
        "in attached shadow (N.L <= 0)": d <= 0.0,
        "near the terminator (0 < N.L < 0.15)": (d > 0) & (d < 0.15),
        "near the silhouette (N.V < 0.25)": n_dot_v < 0.25,
    }
    if s is not None:
        regions["in the highlight"] = s >= 0.1
    taken = np.zeros(len(d), bool)
    for mask in regions.values():
        taken |= mask
    regions["on the lit body"] = ~taken
    return regions


def residual_structure(
    shading: ShadingFit,
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    lobe: str = "phong",
    tails: Censored | None = None,
) -> dict[str, Any] | None:
    r"""Lack-of-fit ratio, the noise floor, and where the misfit is largest.

    Returns a dict ``{"ratio", "noise_sigma" (3,), "residual_rms" (3,), "where",
    "where_ratio"}`` or None when the noise cannot be measured (no adjacent pixels, or a
    noise-free image); with ``tails`` (clipped pixels) also ``"clip_noise"``, measured once.
    At the scale of the noise part's clusters, with the noise's correlation factors
    :math:`\kappa` (:func:`photofit.fit.noise.correlation_factors`): ``"ratio_lagged"`` (the
    ratio over :math:`\sqrt{\kappa_\ell}`; the ratio where it cannot be measured) and
    ``"block_noise_ratio"`` (the block ratio over :math:`\sqrt{\kappa_b}`; None where not).
    """
    d, s = _basis(shading.light_direction, normals, view, shading.shininess, lobe)
    coefficients = np.vstack(
        [shading.diffuse, shading.ambient]
        + ([] if s is None else [cast(np.ndarray, shading.specular)])  # s: a specular lobe
    )
    fitted = predicted_values(d, s, coefficients)
    residuals = values - fitted
    binned = _binned_noise(residuals, rows, cols, fitted)
    if binned is None:
        return None
    noise = np.sqrt(binned[1].mean(axis=0))  # noise_floor's
    noise_power = float(np.mean(noise**2))
    rms = np.sqrt(np.mean(residuals**2, axis=0))
    scale = max(float(np.max(np.abs(values))), 1e-300)
    if not noise_power > (1e-7 * scale) ** 2:
        return None  # noise-free (a float render): no floor to compare with
    ratio = float(np.sqrt(np.mean(rms**2) / noise_power))
    blocks = block_ratio(residuals, rows, cols, noise_power)
    where, where_ratio = None, 0.0
    for name, mask in _regions(shading, normals, view, d, s).items():
        if mask.sum() < 20:
            continue
        excess = float(np.mean(residuals[mask] ** 2)) / noise_power - 1.0
        if excess > where_ratio:
            where, where_ratio = name, excess
    out = {
        "ratio": ratio,
        "block_ratio": blocks,
        "noise_sigma": [float(v) for v in noise],
        "peak": scale,
        "residual_rms": [float(v) for v in rms],
        "where": where,
        "where_ratio": float(np.sqrt(max(where_ratio, 0.0) + 1.0)),
    }
    lagged, block = correlation_factors(residuals, rows, cols, fitted, binned)
    out["ratio_lagged"] = float(ratio / np.sqrt(lagged)) if lagged else ratio
    out["block_noise_ratio"] = float(blocks / np.sqrt(block)) if block and blocks else None
    out["scale_growth"] = scale_growth(residuals, rows, cols)
    if tails is not None:  # clip_noise's, from the same noise powers
        out["clip_noise"] = _noise_at_binned(binned, _clip_level(values, tails))
    return out


def residuals_structured(structure: dict[str, Any] | None) -> bool:
    """Whether the residuals are structured: their :func:`block_ratio` above
    :data:`STRUCTURED_RATIO` and their RMS above :data:`MISFIT_FLOOR` of the brightest value
    (the ``residuals_structured`` warning's rule, and the model choice's for fitting the shapes
    after Phong). False without a measured noise floor (``structure`` None or no block ratio).
    """
    if structure is None or structure.get("block_ratio") is None:
        return False
    return bool(
        structure["block_ratio"] > STRUCTURED_RATIO
        and max(structure["residual_rms"]) > MISFIT_FLOOR * structure["peak"]
    )


def smooth_misfit(structure: dict[str, Any] | None) -> bool:
    """Whether the residuals' block-mean power grows with the block's size
    (:func:`photofit.fit.noise.scale_growth` above :data:`SMOOTH_GROWTH`), as a misfit smooth
    over the object's makes it and noise independent from block to block (a JPEG's 8x8 blocks)
    does not; True where the growth cannot be measured. With :func:`residuals_structured`, the
    ``residuals_structured`` warning's rule (the model choice keeps :func:`residuals_structured`
    alone)."""
    growth = None if structure is None else structure.get("scale_growth")
    return growth is None or growth > SMOOTH_GROWTH


def misfit_weight(structure: dict[str, Any] | None, statistic: str = "block_ratio") -> float:
    r"""Weight of the misfit term: :data:`MISFIT_INFLATION` times how clearly the residuals
    are structured, :math:`\mathrm{clip}((T - 1) / (T_s - 1), 0, 1)` with :math:`T` the squared
    :func:`block_ratio` and :math:`T_s` = :data:`STRUCTURED_RATIO` squared; 0 without a
    measured noise floor (then the intervals are noise only). ``statistic``
    ``"block_noise_ratio"``: :math:`T` the squared block ratio against what noise leaves in
    block means, however correlated inside a block (:func:`residual_structure`; the
    :func:`block_ratio` where it cannot be measured).

    The coarse-block sandwich sees only the misfit the parameters could not absorb; what they
    absorbed (a radial fall-off taken up by the light's tilt and kd) biases them without a
    trace in the residuals, so the visible part is scaled up by a factor calibrated on captures
    of known truth (:mod:`photofit.bench.coverage`).
    """
    if structure is None or structure.get("block_ratio") is None:
        return 0.0
    t = (structure.get(statistic) or structure["block_ratio"]) ** 2
    return MISFIT_INFLATION * float(np.clip((t - 1.0) / (STRUCTURED_RATIO**2 - 1.0), 0.0, 1.0))


def lobe_counts(
    shading: ShadingFit,
    normals: np.ndarray,
    view: np.ndarray,
    lobe: str = "phong",
    censored: Censored | None = None,
    left_out: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict[str, int]:
    """Pixels in the fitted lobe's core (s >= 0.5) and near it (s >= 0.1), of the fitted ones,
    the censored ones and the ``left_out`` ones (a pair of normals and view vectors):
    ``{"core", "near", "core_clipped", "near_clipped", "core_left_out", "near_left_out"}``."""
    counts = {
        f"{kind}{suffix}": 0
        for kind in ("core", "near")
        for suffix in ("", "_clipped", "_left_out")
    }
    if shading.shininess is None or shading.specular is None:  # no specular lobe
        return counts
    for suffix, (nrm, vw) in (
        ("", (normals, view)),
        ("_clipped", ((censored.normals, censored.view) if censored is not None else (None, None))),
        ("_left_out", left_out if left_out is not None else (None, None)),
    ):
        if nrm is None or vw is None or not len(nrm):  # vw is None only with nrm
            continue
        s = specular_factor(shading.light_direction, nrm, vw, shading.shininess, lobe)
        counts["core" + suffix] = int(np.count_nonzero(s >= 0.5))
        counts["near" + suffix] = int(np.count_nonzero(s >= 0.1))
    return counts


def _names(state, specular, slot=None):
    slot = specular if slot is None else slot  # Oren-Nayar: a slot (sigma), no specular
    shared = 3 if slot else 2
    per = 3 if specular else 2
    kinds = ["diffuse", "ambient", "specular"][:per]
    names = []
    if slot and not specular and state[2] != 0:
        names.append({-1: "sigma at 1 (its upper bound)"}.get(int(state[2]), "sigma at 0.001"))
    elif specular and state[2] != 0:
        names.append(
            {-1: "n at 1 (its lower bound)", 1: "n at 1000 (its upper bound)"}.get(
                int(state[2]), "n undetermined (no highlight)"
            )
        )
    for k, kind in enumerate(kinds):
        channels = [_CHANNELS[c] for c in range(3) if state[shared + per * c + k] != 0]
        if channels:
            names.append(f"{kind} {'/'.join(channels)} at 0")
    return names


def fit_warnings(
    shading: ShadingFit,
    structure: dict[str, Any] | None = None,
    clipped_core: tuple[int, int] | None = None,
    near_highlight: int | None = None,
    tone_curve_known: bool = True,
    gain: GainFit | None = None,
    shape_name: str = "n",
) -> list[dict[str, Any]]:
    """The warnings of one fit (module docstring).

    Parameters
    ----------
    shading : photofit.fit.refine.ShadingFit
        The chosen model's fit.
    structure : dict, optional
        :func:`residual_structure`'s result.
    clipped_core : (clipped, core) pair of ints, optional
        Pixels of the highlight's core (s >= 0.5) that are clipped, and all of them.
    near_highlight : int, optional
        Pixels near the highlight (s >= 0.1).
    tone_curve_known : bool
    gain : photofit.fit.gain.GainFit, optional
        The vignetting gain profiled (a warning when it was kept).
    shape_name : str
        What the lobe's shape parameter is called: "n" (Phong, Blinn), "alpha" (microfacet).
    """
    warnings: list[dict[str, Any]] = []
    if clipped_core is not None and clipped_core[0] > 0:
        clipped, core = clipped_core
        fraction = clipped / max(core, 1)
        pinned = (
            "ks and n are pinned mostly from below, treat them as lower bounds"
            if shape_name == "n"
            # a narrower lobe is a higher n, a smaller alpha
            else f"ks is pinned mostly from below and {shape_name} from above, treat them as bounds"
        )
        tail = (
            f" — more than half: {pinned}"
            if fraction > 0.5
            else "; they are used as censored values (at least the clip level)"
        )
        warnings.append(
            {
                "code": "highlight_clipped",
                "fraction": float(fraction),
                "pixels": int(clipped),
                "message": f"{fraction:.0%} of the highlight's core is clipped "
                f"({clipped} of {core} pixels){tail}",
            }
        )
    state = shading.bound
    specular = shading.specular is not None
    slot = shading.shininess is not None
    if state is not None and np.any(state != 0):
        names = _names(state, specular, slot)
        warnings.append(
            {
                "code": "parameter_at_bound",
                "parameters": names,
                "message": "held at a physical bound: " + ", ".join(names),
            }
        )
        z = shading.bound_z
        if z is not None and np.max(z) > OUTSIDE_BOUND_Z:
            outside = _names(np.where(z > OUTSIDE_BOUND_Z, state, 0), specular, slot)
            warnings.append(
                {
                    "code": "optimum_outside_bounds",
                    "parameters": outside,
                    "z": float(np.max(z)),
                    "message": "the unbounded optimum lies {:.1f} standard errors "
                    "past the bound ({}): the model does not describe "
                    "these data well".format(np.max(z), ", ".join(outside)),
                }
            )
    if structure is not None and residuals_structured(structure) and smooth_misfit(structure):
        where = structure["where"] or "over the whole object"
        warnings.append(
            {
                "code": "residuals_structured",
                "ratio": structure["block_ratio"],
                "scale_growth": structure.get("scale_growth"),
                "lack_of_fit_ratio": structure["ratio"],
                "where": where,
                "message": f"residuals are structured: their 8x8-block means are "
                f"{structure['block_ratio']:.1f}x what the noise floor "
                f"measured in the image leaves (RMS {structure['ratio']:.2f}x"
                f" the floor), most {where} ({structure['where_ratio']:.1f}x)"
                ": the model misses structure; the intervals include a "
                "misfit term",
            }
        )
    if specular and near_highlight is not None and near_highlight < HIGHLIGHT_PIXELS:
        warnings.append(
            {
                "code": "highlight_underdetermined",
                "pixels": int(near_highlight),
                "message": f"only {near_highlight} pixels near the highlight "
                f"(fewer than {HIGHLIGHT_PIXELS}): n is poorly pinned",
            }
        )
    if not tone_curve_known:
        warnings.append(
            {
                "code": "tone_curve_assumed",
                "message": "the tone curve was assumed, not known (no encoding in a "
                "sidecar, no calibration, none given): every value "
                "depends on it",
            }
        )
    if gain is not None and gain.kept:
        low, high = gain.value - 1.96 * gain.std, gain.value + 1.96 * gain.std
        warnings.append(
            {
                "code": "vignetting_fitted",
                "a": float(gain.value),
                "std": float(gain.std),
                "message": f"the image's gain changes by {gain.value:+.1%} (95%: "
                f"{low:+.1%} to {high:+.1%}) from its centre to its "
                "corners (vignetting): fitted as 1 + a r^2 and undone, "
                "its uncertainty in every interval; a flat field "
                "(photofit calibrate) would measure it instead",
            }
        )
    return warnings
