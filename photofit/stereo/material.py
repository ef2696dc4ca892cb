r"""The material of an object on its estimated normals, with intervals that count the normals'
errors.

The joint known-lights fit (:func:`photofit.fit.joint.fit_known_lights`) takes its normals as
exact: its standard errors are the classical :math:`\hat\sigma^2 (J^T J)^{-1}` of the image
noise alone. Normals from photometric stereo are estimated from the same images, each with its
own error, so the material moves with them as well. Each pixel's normal comes from that
pixel's observations only, so the pixels (observations and estimated normal together) are
independent units, and a **delete-a-group jackknife over pixels** measures the whole spread:
the pixels are dealt into :math:`G` interleaved groups, the material is fitted :math:`G` more
times with one group left out (the model fixed to the one chosen on all pixels), and

.. math::

    \operatorname{se}_{JK}(\hat\theta) = \sqrt{\frac{G-1}{G}\sum_g
        \bigl(\hat\theta_{(g)} - \bar\theta\bigr)^2},
    \qquad \hat\theta \pm t_{0.975,\,G-1}\, \max(\operatorname{se}_{JK}, \operatorname{se}).

It also carries what the classical error misses on the image noise itself (shot noise: the
variance grows with the value). The classical error is kept as a floor (the jackknife's own
estimate of the spread has only :math:`G - 1` degrees of freedom).

Measured (:func:`photofit.stereo.coverage.coverage_study`, 50 seeded sets of the glossy
capsule, 12 lights): the jackknife's standard errors of :math:`k_s` and :math:`n` are the
seeds' spread within 12% (the classical ones 0.39-0.46 of it). What it does not count is a bias
the estimated normals leave in :math:`k_s` and :math:`n` (about 1.5 and 1.2 standard errors
low, 2-3% and about 1%): their intervals hold the truth in 0.64-0.80 of the sets, not 0.95.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError
from ..fit.joint import fit_known_lights

__all__ = ["JACKKNIFE_GROUPS", "material_with_jackknife"]

#: Groups of the delete-a-group jackknife (G fits more than the plain one).
JACKKNIFE_GROUPS = 10

_BLOCKS = ("diffuse_rgb", "specular_rgb", "ambient_rgb", "shininess", "gamma")


def _t975(dof):
    from scipy.stats import t  # start-up cost: scipy.stats, only for the intervals

    return float(t.ppf(0.975, dof))


def material_with_jackknife(
    values: ArrayLike,
    normals: ArrayLike,
    view: ArrayLike,
    directions: ArrayLike,
    intensities: ArrayLike | None = None,
    model: str = "auto",
    used: ArrayLike | None = None,
    fit_gamma: bool = False,
    groups: int = JACKKNIFE_GROUPS,
    jobs: int | None = None,
) -> dict[str, Any]:
    """:func:`photofit.fit.joint.fit_known_lights` with jackknife intervals (module docstring).

    Parameters
    ----------
    values, normals, view, directions, intensities, model, used, fit_gamma, jobs
        As in :func:`photofit.fit.joint.fit_known_lights` (``normals``: estimated).
    groups : int
        Jackknife groups G (at least 2; every group needs enough pixels to fit on the rest).

    Returns
    -------
    dict
        :func:`~photofit.fit.joint.fit_known_lights`'s result with ``std`` and ``ci95`` of
        ``diffuse_rgb``, ``specular_rgb``, ``ambient_rgb``, ``shininess`` (and ``gamma``) from the
        jackknife, and ``uncertainty``: the method, G, the t quantile, and the classical
        standard errors it replaced.
    """
    if int(groups) != groups or groups < 2:
        raise PhotofitError(f"groups: must be a whole number >= 2, got {groups}")
    values = np.asarray(values)
    normals = np.asarray(normals, np.float64)
    view = np.broadcast_to(np.asarray(view, np.float64), normals.shape)
    pixels = values.shape[1]
    if pixels < 20 * groups:
        raise PhotofitError(f"values: {pixels} pixels are too few for a {groups}-group jackknife")
    used = np.ones(values.shape[:2], bool) if used is None else np.asarray(used, bool)
    full = fit_known_lights(
        values, normals, view, directions, intensities, model, used, fit_gamma, jobs
    )
    chosen = full["model"]
    group = np.arange(pixels) % groups
    replicates: dict[str, list[np.ndarray]] = {
        name: [] for name in _BLOCKS if full.get(name) is not None
    }
    for g in range(groups):
        keep = group != g
        part = fit_known_lights(
            values[:, keep],
            normals[keep],
            view[keep],
            directions,
            intensities,
            chosen,
            used[:, keep],
            fit_gamma,
            jobs,
        )
        for name in replicates:
            replicates[name].append(np.asarray(part[name]["value"], float))
    quantile = _t975(groups - 1)
    classical = {}
    for name, reps in replicates.items():
        stack = np.array(reps)
        spread = np.sqrt((groups - 1) / groups * np.sum((stack - stack.mean(axis=0)) ** 2, axis=0))
        block = full[name]
        value, std = np.asarray(block["value"], float), np.asarray(block["std"], float)
        classical[name] = block["std"]
        wide = np.maximum(spread, std)
        scalar = np.ndim(value) == 0
        full[name] = {
            "value": block["value"],
            "std": float(wide) if scalar else wide.tolist(),
            "ci95": [float(value - quantile * wide), float(value + quantile * wide)]
            if scalar
            else [(value - quantile * wide).tolist(), (value + quantile * wide).tolist()],
        }
    full["uncertainty"] = {
        "method": "delete-a-group jackknife over pixels (normals estimated: their errors "
        "counted), the classical standard error as a floor",
        "groups": int(groups),
        "t975": quantile,
        "classical_std": classical,
    }
    return full
