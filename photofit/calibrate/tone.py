r"""Tone curves: the map between linear sensor values and encoded pixel values, both in [0, 1].

* ``"srgb"`` — IEC 61966-2-1:

  .. math::

      E = \begin{cases} 12.92\,x & x \le 0.0031308 \\ 1.055\,x^{1/2.4} - 0.055 & x > 0.0031308
      \end{cases}

* ``"gamma"`` — :math:`E = x^{1/\gamma}` (``gamma`` argument, 2.2 by default);
* ``"linear"`` — :math:`E = x`.

Values are clipped to [0, 1] before encoding (a sensor saturates); decoding takes encoded
values in [0, 1]. The sRGB formulas are checked against colour-science in the tests; they are
written here because importing colour-science costs about two seconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError, check_choice
from .levels import stored_values
from .response import check_bracket

__all__ = ["TONE_CURVES", "srgb_encode", "srgb_decode", "encode", "decode"]

TONE_CURVES = ("srgb", "gamma", "linear")


def srgb_encode(linear: ArrayLike) -> np.ndarray:
    """sRGB encoding of linear values (clipped to [0, 1])."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def srgb_decode(encoded: ArrayLike) -> np.ndarray:
    """Linear values of sRGB-encoded values (inverse of :func:`srgb_encode`)."""
    e = np.clip(np.asarray(encoded, dtype=np.float64), 0.0, 1.0)
    return np.where(e <= 0.04045, e / 12.92, np.power((e + 0.055) / 1.055, 2.4))


def _check_gamma(gamma):
    if not np.isfinite(gamma) or gamma <= 0:
        raise PhotofitError(f"gamma: must be a finite number > 0, got {gamma}")


def encode(linear: ArrayLike, curve: str = "srgb", gamma: float = 2.2) -> np.ndarray:
    """Encode linear values with a named tone curve (see the module docstring)."""
    check_choice("tone curve", curve, TONE_CURVES)
    if curve == "srgb":
        return srgb_encode(linear)
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    if curve == "linear":
        return x
    _check_gamma(gamma)
    return np.power(x, 1.0 / gamma)


def decode(encoded: ArrayLike, curve: str = "srgb", gamma: float = 2.2) -> np.ndarray:
    """Linear values of encoded values (inverse of :func:`encode`)."""
    check_choice("tone curve", curve, TONE_CURVES)
    if curve == "srgb":
        return srgb_decode(encoded)
    e = np.clip(np.asarray(encoded, dtype=np.float64), 0.0, 1.0)
    if curve == "linear":
        return e
    _check_gamma(gamma)
    return np.power(e, gamma)


# ---- a gamma curve estimated from data ---------------------------------------------------------

__all__ += ["estimate_gamma", "estimate_gamma_from_patches"]

#: Starting exponents tried before the nonlinear fit (the best one in the encoded domain wins).
GAMMA_START_GRID = np.linspace(1.0, 3.5, 26)


def _schur_step(global_jac, local_jac, unit, residual, units, damping):
    r"""One damped Gauss-Newton step for globals :math:`\theta` and one local per unit.

    Each observation depends on the globals and on the local :math:`x_u` of its unit only, so
    the normal equations :math:`\begin{pmatrix} A & B \\ B^T & D \end{pmatrix}` have a diagonal
    :math:`D`; eliminating the locals leaves the Schur complement
    :math:`S = A - B D^{-1} B^T`, with :math:`S\,\delta\theta = -g_\theta + B D^{-1} g_x` and
    :math:`\delta x = -D^{-1}(g_x + B^T \delta\theta)`. Returns the steps and :math:`S`.
    """
    a = global_jac.T @ global_jac
    g_theta = global_jac.T @ residual
    d = np.bincount(unit, local_jac * local_jac, units)
    g_x = np.bincount(unit, local_jac * residual, units)
    b = np.stack([np.bincount(unit, column * local_jac, units) for column in global_jac.T])
    a = a + damping * np.diag(np.diag(a))
    d = d * (1.0 + damping)
    b_over_d = b / d
    schur = a - b_over_d @ b.T
    step_theta = np.linalg.solve(schur, -g_theta + b_over_d @ g_x)
    step_x = -(g_x + b.T @ step_theta) / d
    return step_theta, step_x, schur


def _power_model(gamma, black, x, multiplier, unit, channel):
    """E = (b_c + m x_u)^(1/gamma), its Jacobian columns, or None where b_c + m x_u <= 0."""
    z = black[channel] + multiplier * x[unit]
    if np.any(z <= 0) or not np.all(np.isfinite(z)):
        return None
    value = np.power(z, 1.0 / gamma)
    d_dz = value / (gamma * z)
    d_gamma = -value * np.log(z) / gamma**2
    global_jac = np.column_stack([d_gamma] + [d_dz * (channel == c) for c in range(3)])
    return value, global_jac, multiplier * d_dz


def _fit_power_law(encoded, multiplier, unit, channel, units, where, iterations=200):
    r"""Least squares of :math:`E = (b_c + m\,x_u)^{1/\gamma}` over :math:`\gamma`, :math:`b_c`
    and :math:`x_u`, in the encoded domain: the dict that :func:`estimate_gamma` returns."""
    try:
        return _levenberg_marquardt(encoded, multiplier, unit, channel, units, iterations)
    except np.linalg.LinAlgError:
        raise PhotofitError(
            f"{where}: the values do not determine gamma and the black level "
            "(singular normal equations)"
        ) from None


def _levenberg_marquardt(encoded, multiplier, unit, channel, units, iterations):
    present = np.unique(channel)
    onehot = np.column_stack([(channel == c).astype(np.float64) for c in present])
    best = None
    for gamma in GAMMA_START_GRID:  # linear in (b, x) once decoded with a trial gamma
        decoded = np.power(encoded, gamma)
        step, step_x, _ = _schur_step(onehot, multiplier, unit, -decoded, units, 0.0)
        step_b = np.zeros(3)
        step_b[present] = step
        z = np.clip(step_b[channel] + multiplier * step_x[unit], 1e-12, None)
        cost = np.sum((np.power(z, 1.0 / gamma) - encoded) ** 2)
        if best is None or cost < best[0]:
            best = (cost, gamma, step_b, np.clip(step_x, 1e-12, None))
    _, gamma, black, x = best
    black = np.clip(black, 1e-9, None)  # so that b + m x > 0 at the start (m >= 0)
    model = _power_model(gamma, black, x, multiplier, unit, channel)
    residual = model[0] - encoded
    cost, damping = np.sum(residual**2), 1e-3
    used = np.concatenate([[0], 1 + present])  # gamma and the channels observed
    for _ in range(iterations):
        _, global_jac, local_jac = model
        step_theta, step_x, _ = _schur_step(
            global_jac[:, used], local_jac, unit, residual, units, damping
        )
        step = np.zeros(4)
        step[used] = step_theta
        trial = _power_model(
            gamma + step[0], black + step[1:], x + step_x, multiplier, unit, channel
        )
        trial_cost = (
            np.inf if trial is None or gamma + step[0] <= 0 else np.sum((trial[0] - encoded) ** 2)
        )
        if trial_cost < cost:
            converged = cost - trial_cost <= 1e-10 * cost
            gamma, black, x, model = gamma + step[0], black + step[1:], x + step_x, trial
            residual, cost, damping = trial[0] - encoded, trial_cost, max(damping / 10, 1e-9)
            if converged:
                break
        else:
            damping *= 10.0
            if damping > 1e12:
                break
    _, _, schur = _schur_step(model[1][:, used], model[2], unit, residual, units, 0.0)
    dof = encoded.size - used.size - units
    variance = cost / dof
    covariance = variance * np.linalg.inv(schur)
    std = np.zeros(4)
    std[used] = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    return {
        "gamma": float(gamma),
        "gamma_std": float(std[0]),
        "black_level": [float(v) for v in black],
        "black_level_std": [float(v) for v in std[1:]],
        "residual_rms": float(np.sqrt(cost / encoded.size)),
        "observations": int(encoded.size),
        "dof": int(dof),
    }


def estimate_gamma(
    images: Sequence[np.ndarray],
    exposure_times: Sequence[float],
    where: str = "bracket",
    *,
    samples: int = 3000,
    low: float = 0.02,
    high: float = 0.95,
    seed: int = 0,
) -> dict[str, Any]:
    r"""The exponent :math:`\gamma` and black level :math:`b` of a gamma camera, from a bracket.

    A pixel-channel :math:`p` of linear exposure :math:`x_p` per unit time, seen at the times
    :math:`t_k`, stores

    .. math::

        E_{pk} = (b_c + t_k\,x_p)^{1/\gamma},

    and :math:`\gamma`, the black levels :math:`b_c` and every :math:`x_p` are fitted by
    Levenberg-Marquardt in the encoded domain (where shot noise is nearly uniform for
    :math:`\gamma \approx 2`: :math:`\sigma_E \propto d^{1/\gamma - 1/2}`), the per-pixel
    unknowns eliminated by the Schur complement at each step. The start is the best of a grid
    of :math:`\gamma` over 1..3.5, where the model is linear in :math:`(b, x)` once decoded.
    ``samples`` pixel-channels, drawn with ``seed`` from those with at least two observations
    in :math:`(\text{low}, \text{high})` (not clipped at either end), are used. The standard
    errors are :math:`\sqrt{\operatorname{diag}(\hat\sigma^2 S^{-1})}`, :math:`S` the Schur
    complement at the solution, :math:`\hat\sigma^2` the residual variance.

    Parameters
    ----------
    images : sequence of (H, W, 3) arrays
        uint8, uint16 or stored values in [0, 1], one per exposure.
    exposure_times : sequence of float
        Strictly increasing; only their ratios matter.
    where : str
        Names the bracket in error messages.
    samples : int
        Pixel-channels used (fewer when fewer are well exposed).
    low, high : float
        Stored values outside (low, high) are left out as clipped.
    seed : int

    Returns
    -------
    dict
        JSON-ready: ``gamma``, ``gamma_std``, ``black_level`` (3, fraction of the range),
        ``black_level_std``, ``residual_rms`` (encoded), ``observations``, ``dof``,
        ``pixels`` (pixel-channels used), ``source`` ("bracket").
    """
    images, times = check_bracket(images, exposure_times, where, eight_bit=False)
    if not 0 <= low < high <= 1:
        raise PhotofitError(f"low, high: expected 0 <= low < high <= 1, got {low}, {high}")
    if int(samples) != samples or samples < 10:
        raise PhotofitError(f"samples: expected a whole number >= 10, got {samples!r}")
    encoded = np.stack(
        [stored_values(image, f"{where}: image {k}").ravel() for k, image in enumerate(images)]
    )  # (K, H*W*3)
    valid = (encoded > low) & (encoded < high)
    candidates = np.nonzero(valid.sum(axis=0) >= 2)[0]
    if candidates.size < 10:
        raise PhotofitError(
            f"{where}: only {candidates.size} pixel values are well exposed "
            "in two or more exposures; a gamma fit needs at least 10"
        )
    rng = np.random.default_rng(seed)
    chosen = np.sort(rng.choice(candidates, min(int(samples), candidates.size), replace=False))
    exposure, unit = np.nonzero(valid[:, chosen])
    result = _fit_power_law(
        encoded[exposure, chosen[unit]], times[exposure], unit, chosen[unit] % 3, chosen.size, where
    )
    result.update(pixels=int(chosen.size), source="bracket")
    return result


def estimate_gamma_from_patches(
    encoded: ArrayLike, relative_linear: ArrayLike, where: str = "patches"
) -> dict[str, Any]:
    r"""The exponent :math:`\gamma` and black level from patches of known relative radiance.

    Patches :math:`n` of known relative linear radiance :math:`a_n` (a chart's neutral patches:
    their albedos) store, per channel :math:`c`,

    .. math::

        E_{nc} = (b_c + s_c\,a_{nc})^{1/\gamma},

    with the scale :math:`s_c` (light, exposure, gain), the black level :math:`b_c` and a shared
    :math:`\gamma` free; fitted as :func:`estimate_gamma` does (the channels in the role of its
    pixels).

    Parameters
    ----------
    encoded : (N,) or (N, C) array, C <= 3
        Each patch's mean stored value in (0, 1) per channel (clipped patches left out).
    relative_linear : (N,) or (N, C) array
        The patches' relative linear radiance (>= 0), the same for every channel when (N,).
    where : str
        Names the patches in error messages.

    Returns
    -------
    dict
        As :func:`estimate_gamma`'s, with ``source`` "patches" and ``black_level`` for the
        channels given (C values).
    """
    encoded = np.asarray(encoded, dtype=np.float64)
    if encoded.ndim == 1:
        encoded = encoded[:, None]
    if encoded.ndim != 2 or not 1 <= encoded.shape[1] <= 3:
        raise PhotofitError(
            f"{where}: encoded values must have shape (N,) or (N, C) with "
            f"C <= 3, got {encoded.shape}"
        )
    linear = np.asarray(relative_linear, dtype=np.float64)
    if linear.shape == encoded.shape[:1]:
        linear = np.repeat(linear[:, None], encoded.shape[1], axis=1)
    if linear.shape != encoded.shape:
        raise PhotofitError(
            f"{where}: relative_linear has shape {np.shape(relative_linear)}, "
            f"encoded {encoded.shape}: expected ({encoded.shape[0]},) or the same"
        )
    patches, channels = encoded.shape
    if not np.all(np.isfinite(encoded)) or not np.all(np.isfinite(linear)):
        raise PhotofitError(f"{where}: values must be finite")
    bad = np.argwhere((encoded <= 0) | (encoded >= 1))
    if bad.size:
        n, c = bad[0]
        raise PhotofitError(
            f"{where}: patch {n} channel {c} is {encoded[n, c]:g}, clipped "
            "(leave clipped patches out)"
        )
    if np.any(linear < 0):
        raise PhotofitError(f"{where}: relative_linear must be >= 0")
    needed = -(-(2 + 2 * channels) // channels)  # one more value than the 1 + 2C unknowns
    if patches < needed:
        raise PhotofitError(
            f"{where}: {patches} patches cannot fix gamma, a black level and a "
            f"scale per channel; give at least {needed}"
        )
    for c in range(channels):
        if np.ptp(linear[:, c]) <= 0:
            raise PhotofitError(
                f"{where}: the patches' relative_linear values are all equal in channel {c}"
            )
    channel = np.tile(np.arange(channels), patches)
    result = _fit_power_law(encoded.ravel(), linear.ravel(), channel, channel, channels, where)
    result["black_level"] = result["black_level"][:channels]
    result["black_level_std"] = result["black_level_std"][:channels]
    result.update(pixels=int(patches), source="patches")
    return result
