r"""A fitted shading model as the JSON-ready blocks of ``fit.json``.

Every coefficient gets its value, standard error and 95% interval. A coefficient held at its
physical bound (a product at 0, n at an end of :data:`photofit.model.SHININESS_RANGE`) is marked
``"at_bound": "lower"`` (or ``"upper"``) and gets the one-sided interval
:math:`[0, 1.645\,\sigma]` (for n: :math:`[1, e^{1.645\,\sigma_{\log n}}]`), :math:`\sigma`
the standard error it would have if it were free; n's intervals stay inside its range. With a
misfit term the standard errors are split into the part the pixel noise explains
(``std_noise``) and the part model misfit adds (``std_misfit``),
:math:`\sigma^2 = \sigma_\text{noise}^2 + \sigma_\text{misfit}^2`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..model import SHININESS_RANGE
from .special import gammaincinv

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from numpy.typing import ArrayLike

    from .refine import ShadingFit

__all__ = ["Z95", "Z95_ONE_SIDED", "PRECISION_FLOOR", "describe"]

Z95 = 1.959963984540054
Z95_ONE_SIDED = 1.6448536269514722
#: The solver stops where the cost changes by 1e-12 of the signal, which fixes the parameters to
#: about this relative precision: no standard error is reported below it.
PRECISION_FLOOR = 1e-6


def _std(covariance, values):
    std = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    return np.maximum(std, PRECISION_FLOOR * np.maximum(np.abs(values), 1e-3))


def _channel_block(values, std, state, noise_std=None):
    intervals, at_bound = [], []
    for v, s, b in zip(values, std, state, strict=True):
        if b < 0:
            intervals.append([0.0, float(Z95_ONE_SIDED * s)])
        else:
            intervals.append([float(v - Z95 * s), float(v + Z95 * s)])
        at_bound.append("lower" if b < 0 else None)
    block = {"value": [float(v) for v in values], "std": [float(s) for s in std], "ci95": intervals}
    if any(at_bound):
        block["at_bound"] = at_bound
    if noise_std is not None:
        block["std_noise"] = [float(min(n, s)) for n, s in zip(noise_std, std, strict=True)]
        block["std_misfit"] = [
            float(np.sqrt(max(s * s - n * n, 0.0))) for n, s in zip(noise_std, std, strict=True)
        ]
    return block


def _cone(covariance):
    r"""Radius (degrees) of the circle about L holding 95% of its error distribution.

    The squared angle is :math:`\lambda_1 \chi^2_1 + \lambda_2 \chi^2_1` (the eigenvalues of
    the tangent angles' covariance), taken as :math:`a \chi^2_\nu` with the same mean and
    variance (Satterthwaite): :math:`a = (\lambda_1^2 + \lambda_2^2) / (\lambda_1 +
    \lambda_2)`, :math:`\nu = (\lambda_1 + \lambda_2)^2 / (\lambda_1^2 + \lambda_2^2)`;
    exact for a round error (:math:`\chi^2_2`) and a flat one (:math:`\chi^2_1`).
    """
    block = covariance[:2, :2]
    if not np.all(np.abs(block) < 1e150):
        return float("inf")  # not determined
    eigen = np.maximum(np.linalg.eigvalsh(block), PRECISION_FLOOR**2)
    scale = float(np.sum(eigen**2) / np.sum(eigen))
    dof = float(np.sum(eigen) ** 2 / np.sum(eigen**2))
    return float(np.degrees(np.sqrt(scale * 2.0 * gammaincinv(dof / 2.0, 0.95))))


def _angle_std(covariance):
    if not np.all(np.abs(np.diag(covariance)[:2]) < 1e150):
        return float("inf")
    return max(
        float(np.degrees(np.sqrt(max(np.trace(covariance[:2, :2]), 0.0)))),
        float(np.degrees(PRECISION_FLOOR)),
    )


def describe(
    shading: ShadingFit,
    model: str,
    light_colour: ArrayLike | None = None,
    ambient_colour: ArrayLike | None = None,
    noise_covariance: np.ndarray | None = None,
) -> dict[str, Any]:
    """The light, product and coefficient blocks of a :class:`~photofit.fit.refine.ShadingFit`.

    ``noise_covariance`` (the part of ``shading.covariance`` the pixel noise explains), when
    given, splits every standard error into noise and misfit (module docstring).
    """
    cov = shading.covariance
    specular = shading.specular is not None
    slot = shading.shininess is not None  # Oren-Nayar: a slot (1/sigma), no specular row
    state = shading.bound if shading.bound is not None else np.zeros(len(cov), np.int8)
    values = np.concatenate(
        [
            [0.0, 0.0],
            [] if not slot else [1.0],
            np.column_stack(
                [shading.diffuse, shading.ambient]
                + ([] if shading.specular is None else [shading.specular])
            ).ravel(),
        ]
    )
    std = _std(cov, values)
    noise_std = None if noise_covariance is None else _std(noise_covariance, values)
    shared = 3 if slot else 2
    per = 3 if specular else 2
    idx = {
        name: [shared + per * c + k for c in range(3)]
        for k, name in enumerate(["diffuse", "ambient", "specular"][:per])
    }
    light = {
        "direction": [float(v) for v in shading.light_direction],
        "angle_std_deg": _angle_std(cov),
        "cone95_deg": _cone(cov),
    }
    if noise_covariance is not None:
        light["cone95_noise_deg"] = min(_cone(noise_covariance), light["cone95_deg"])
        light["angle_std_noise_deg"] = min(_angle_std(noise_covariance), light["angle_std_deg"])
    result = {"model": model, "light": light}
    for name, key in (
        ("diffuse", "diffuse_rgb"),
        ("ambient", "ambient_rgb"),
        ("specular", "specular_rgb"),
    )[:per]:
        result[key] = _channel_block(
            getattr(shading, name),
            std[idx[name]],
            state[idx[name]],
            None if noise_std is None else noise_std[idx[name]],
        )
    if slot:
        n, log_n_std = cast(float, shading.shininess), float(std[2])  # slot: not None
        low, high = SHININESS_RANGE

        def within(log_offset):  # n e^offset, inside n's range
            return float(np.clip(np.exp(np.clip(np.log(n) + log_offset, -700, 700)), low, high))

        block = {
            "value": float(n),
            "std": float(n * log_n_std),
            "ci95": [within(-Z95 * log_n_std), within(Z95 * log_n_std)],
        }
        if state[2] < 0:
            block["at_bound"] = "lower"
            block["ci95"] = [float(n), within(Z95_ONE_SIDED * log_n_std)]
        elif state[2] == 1:
            block["at_bound"] = "upper"
            block["ci95"] = [within(-Z95_ONE_SIDED * log_n_std), float(n)]
        elif state[2] > 1:  # no highlight: n is not determined at all
            block["std"] = None
            block["ci95"] = [float(low), float(high)]
        if noise_std is not None and state[2] <= 1:
            block["std_noise"] = float(n * min(noise_std[2], log_n_std))
            block["std_misfit"] = float(n * np.sqrt(max(log_n_std**2 - noise_std[2] ** 2, 0.0)))
        result["shininess"] = block
    result["coefficients"] = _coefficients(shading, light_colour, ambient_colour)
    return result


def _coefficients(shading, light_colour, ambient_colour):
    """The notes' coefficients, when the light's scale is known (else relative to I_i = 1)."""
    direct = np.ones(3) if light_colour is None else np.asarray(light_colour, float)
    ambient = np.ones(3) if ambient_colour is None else np.asarray(ambient_colour, float)
    albedo = shading.diffuse / direct
    kd = float(np.max(albedo))
    colour = albedo / kd if kd > 0 else albedo
    with np.errstate(divide="ignore", invalid="ignore"):
        ka_per_channel = shading.ambient / ambient / np.where(colour > 0, colour, np.nan)
    derived = {
        "kd": kd,
        "surface_colour": [float(c) for c in colour],
        "ka": float(np.nanmean(ka_per_channel)) if np.any(colour > 0) else 0.0,
        "scale": "absolute"
        if light_colour is not None
        else "relative to the light's intensity (unknown: I_i = 1 assumed)",
        "convention": "kd is the largest channel of kd*C_s; surface_colour = kd*C_s / kd",
    }
    if shading.specular is not None:
        per_channel = shading.specular / direct
        derived["ks"] = float(np.mean(per_channel))
        derived["specular_colour"] = [
            float(c) for c in per_channel / max(np.max(per_channel), 1e-300)
        ]
        derived["shininess"] = float(shading.shininess)
    return derived
