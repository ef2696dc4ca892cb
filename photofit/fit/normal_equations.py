r"""The normal equations of the separable shading fit, assembled from one pass over the pixels.

Every channel's Jacobian is the basis matrix B (the derivatives of d and s along the light's two
tangent angles and log n, then d, 1 and s themselves; :func:`photofit.fit.kernels.shading_gram`)
times a small matrix of the coefficients, :math:`J_c = B M_c`, so

.. math::

    J^T W J = \sum_c M_c^T (B^T W B) M_c, \qquad J^T W r = \sum_c M_c^T (B^T W I_c - B^T W B x_c)

needs only the Gram matrix of [B, I]. Split from :mod:`photofit.fit.refine` (the
Levenberg-Marquardt iteration that uses them) and used by :mod:`photofit.fit.covariance` too.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..lobes import family_mode
from .bounds import censored_normal_equations
from .kernels import LAMBERT, largest_residuals, shading_gram

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from .bounds import Censored

__all__ = [
    "tangent_basis",
    "shading_statistics",
    "channel_maps",
    "kernel_mode",
    "normal_equations",
    "newton_decrease",
    "huber_weights",
    "reweighted_equations",
]


def tangent_basis(direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors perpendicular to ``direction`` and to each other.

    :math:`t_1 = d \\times h / |d \\times h|` (h the x axis, or y where d is near it) and
    :math:`t_2 = d \\times t_1`, the cross products written out: ``np.cross``'s own (the same
    products and differences, so the same numbers) costs 40 us a call in axis handling, and a
    single-image fit calls this about 4,700 times.
    """
    x, y, z = float(direction[0]), float(direction[1]), float(direction[2])
    if abs(x) < 0.9:  # h = (1, 0, 0): d x h = (0, z, -y)
        t1 = np.array([0.0, z, -y])
    else:  # h = (0, 1, 0): d x h = (-z, 0, x)
        t1 = np.array([-z, 0.0, x])
    t1 /= np.linalg.norm(t1)
    a, b, c = t1
    return t1, np.array([y * c - z * b, z * a - x * c, x * b - y * a])


# Columns of the basis matrix B (see photofit.fit.kernels.shading_gram): the derivatives of
# d and s, then d, 1 and s themselves: ("dd1", "dd2", "ds1", "ds2", "ds_logn", "d", "one",
# "s", "dd_logn") for a specular family (dd_logn: the rough-coated diffuse's slot derivative,
# 0 for the others), ("dd1", "dd2", "d", "one") for Lambert.


def shading_statistics(
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    light: np.ndarray,
    shininess: float | None,
    weights: np.ndarray,
    lobe: str = "phong",
) -> tuple[np.ndarray, int]:
    """Gram matrix of [B, I] (weighted): everything the normal equations need, in one pass.

    Every channel's Jacobian is B times a small matrix of the coefficients (see
    :func:`normal_equations`), so the pixels are visited once per evaluation, by
    :func:`photofit.fit.kernels.shading_gram`.
    """
    t1, t2 = tangent_basis(light)
    mode = kernel_mode(shininess, lobe)
    uniform = np.all(weights == 1.0)
    gram = shading_gram(
        values,
        normals,
        view,
        light,
        t1,
        t2,
        1.0 if shininess is None else float(shininess),
        mode,
        np.empty(0) if uniform else np.ascontiguousarray(weights, np.float64),
    )
    return gram, (4 if shininess is None else 9)


def channel_maps(coefficients: np.ndarray, slot: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per channel c: the matrix M_c with J_c = B @ M_c, and the parameters J_c's columns are.

    ``slot``: whether the family has a shape slot (B has 9 columns); ``coefficients`` (3, 3)
    with a specular row, (2, 3) without (Lambert; Oren-Nayar, whose slot is its diffuse
    lobe's: only its dd_logn column moves the slot).
    Returns ``linear`` (the columns d, 1, (s) of B), ``mix`` (3, k, q) and ``index`` (3, q).
    """
    specular = len(coefficients) == 3
    k = 9 if slot else 4
    shared = 3 if slot else 2
    per_channel = 3 if specular else 2
    linear = np.array([5, 6, 7] if specular else ([5, 6] if slot else [2, 3]))
    mix = np.zeros((3, k, shared + per_channel))
    index = np.zeros((3, shared + per_channel), np.int64)
    for c in range(3):
        x = coefficients[:, c]
        mix[c, 0, 0] = mix[c, 1, 1] = x[0]  # rho * dd
        if specular:
            mix[c, 2, 0] = mix[c, 3, 1] = mix[c, 4, 2] = x[2]  # sigma * ds
        if slot:
            mix[c, 8, 2] = x[0]  # rho * dd/dlog n (the rough-coated diffuse, Oren-Nayar)
        for j, column in enumerate(linear):
            mix[c, column, shared + j] = 1.0
        index[c] = list(range(shared)) + [shared + per_channel * c + j for j in range(per_channel)]
    return linear, mix, index


def kernel_mode(shininess: float | None, lobe: str) -> int:
    """The kernels' mode of a lobe family (:func:`photofit.lobes.family_mode`: Phong 1,
    Blinn 2, the microfacet families with their diffuse lobe)."""
    return LAMBERT if shininess is None else family_mode(lobe)


def normal_equations(
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    light: np.ndarray,
    shininess: float | None,
    coefficients: np.ndarray,
    weights: np.ndarray,
    lobe: str = "phong",
    censored: Censored | None = None,
) -> tuple[float, np.ndarray, np.ndarray]:
    """Residual cost, J^T W J and J^T W r of the current parameters.

    ``censored`` (:class:`photofit.fit.bounds.Censored`) adds the clipped pixels' terms.
    """
    gram, k = shading_statistics(values, normals, view, light, shininess, weights, lobe)
    basis_gram = gram[:k, :k]
    linear, mix, index = channel_maps(coefficients, shininess is not None)
    size = int(index.max()) + 1
    jtj = np.zeros((size, size))
    jtr = np.zeros(size)
    cost = 0.0
    for c in range(3):
        x = coefficients[:, c]
        b_dot_i = gram[:k, k + c]
        model_dot_i = x @ b_dot_i[linear]
        model_dot_model = x @ basis_gram[np.ix_(linear, linear)] @ x
        cost += float(gram[k + c, k + c] - 2.0 * model_dot_i + model_dot_model)
        residual_dot_b = b_dot_i - basis_gram[:, linear] @ x
        jtj[np.ix_(index[c], index[c])] += mix[c].T @ basis_gram @ mix[c]
        jtr[index[c]] += mix[c].T @ residual_dot_b
    cost = max(cost, 0.0)
    if censored is not None and len(censored):
        t1, t2 = tangent_basis(light)
        extra = censored_normal_equations(
            censored,
            light,
            t1,
            t2,
            1.0 if shininess is None else shininess,
            kernel_mode(shininess, lobe),
            coefficients,
            linear,
            mix,
            index,
            size,
        )
        cost, jtj, jtr = cost + extra[0], jtj + extra[1], jtr + extra[2]
    return cost, jtj, jtr


def newton_decrease(jtj: np.ndarray, jtr: np.ndarray, free: np.ndarray) -> float:
    r"""The decrease of the cost the undamped Gauss-Newton step over the ``free`` parameters
    predicts: :math:`g^T H^{-1} g` with :math:`g = J^T W r`, :math:`H = J^T W J` (inf where H
    is singular). With :math:`\mathrm{cov} = \hat s^2 H^{-1}` it is :math:`\hat s^2` times
    the step's squared length in standard errors."""
    try:
        newton = np.linalg.solve(jtj[np.ix_(free, free)], jtr[free])
    except np.linalg.LinAlgError:
        return float("inf")
    return float(newton @ jtr[free])


def huber_weights(
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    light: np.ndarray,
    shininess: float | None,
    coefficients: np.ndarray,
    k: float = 1.345,
    lobe: str = "phong",
) -> np.ndarray:
    """Huber weights min(1, k s / |r|) of each pixel's largest residual, s = 1.4826 MAD."""
    residual = np.empty(len(values))
    if len(coefficients) == 2:  # no specular row (Lambert, Oren-Nayar): the kernel reads three
        coefficients = np.vstack([coefficients, np.zeros(3)])
    largest_residuals(
        np.ascontiguousarray(values),
        np.ascontiguousarray(normals),
        np.ascontiguousarray(np.broadcast_to(view, np.shape(normals))),
        light,
        1.0 if shininess is None else float(shininess),
        kernel_mode(shininess, lobe),
        np.ascontiguousarray(coefficients, np.float64),
        residual,
    )
    scale = 1.4826 * np.median(residual[:: max(1, len(residual) // 16384)])
    if not scale > 1e-12 * max(np.abs(values).max(), 1e-300):
        return np.ones(len(values))
    return np.minimum(1.0, k * scale / np.maximum(residual, 1e-300))


def reweighted_equations(
    equations: tuple[float, np.ndarray, np.ndarray],
    old: np.ndarray,
    new: np.ndarray,
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    estimate: tuple[np.ndarray, float | None, np.ndarray],
    lobe: str = "phong",
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    r"""The normal equations (:func:`normal_equations`: cost, J^T W J, J^T W r) with the
    weights ``new`` from their ``equations`` with the weights ``old``, and the gradient the
    change adds, :math:`\Delta g = J^T (W' - W) r`; ``estimate`` is (light, shininess,
    coefficients).

    All three sums are linear in the weights, so only the pixels whose weight changed are
    visited (those Huber weighs below 1 before or after: 3.6% on the bench's clean sphere), the
    increases and the decreases each with non-negative weights. The censored pixels' terms
    (weight 1) do not change.
    """
    change = new - old
    cost, jtj, jtr = equations
    gradient = np.zeros(len(jtr))
    for sign, part in ((1.0, change > 0), (-1.0, change < 0)):
        if part.any():
            data = values[part], normals[part], view[part]
            terms = normal_equations(*data, *estimate, np.abs(change[part]), lobe)
            cost, jtj, gradient = (
                cost + sign * terms[0],
                jtj + sign * terms[1],
                gradient + sign * terms[2],
            )
    return max(cost, 0.0), jtj, jtr + gradient, gradient
