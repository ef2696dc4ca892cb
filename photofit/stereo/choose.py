r"""The refinement's shared lobe chosen from the data: ``lobe="auto"``.

Each family of :data:`AUTO_LOBES` is refined from the same robust Lambertian start
(:func:`photofit.stereo.refine.refine_normals`). Their robust weights differ, so the choice is
made on one objective for all: the sum of Tukey's biweight loss over the observations that may
be used,

.. math::

    \Sigma_f = \sum_{p,k} \frac{c^2}{6}\left(1 - \left(1 - u_{pk}^2\right)^3\right),
    \quad u_{pk} = \min\left(1, \frac{|J_{pk} - \hat J^f_{pk}|}{c\,\sigma(\hat J^f_{pk})}\right),

with :math:`c` the refinement's Tukey constant and one noise model :math:`\sigma` for every
family: the fitted noise model of the family whose model leaves the smallest median
:math:`\sigma` (the best model's noise estimate is the nearest to the images' own; a worse
model's, inflated by its misfit, would make every loss quadratic). Every family has the same
parameters (per pixel a normal, an albedo and an ambient; one shared strength and slot), so
the lowest :math:`\Sigma_f` is chosen with no penalty term.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike

from .lambert import TUKEY_C, NoiseModel, NormalEstimate
from .refine import lobe_terms, refine_normals

__all__ = ["AUTO_LOBES", "refine_auto", "tukey_loss"]

#: The families ``lobe="auto"`` refines: the notes' Phong and Mitsuba's rough plastics.
AUTO_LOBES = ("phong", "ggx", "beckmann")


def tukey_loss(residual: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Tukey's biweight loss (c^2/6)(1 - (1 - u^2)^3), u = min(1, |r| / (c sigma))."""
    u = np.minimum(np.abs(residual) / (TUKEY_C * sigma), 1.0)
    return TUKEY_C**2 / 6.0 * (1.0 - (1.0 - u**2) ** 3)


def _prediction(
    estimate: NormalEstimate,
    light: np.ndarray,
    view: np.ndarray,
    ambient_column: np.ndarray | None,
) -> np.ndarray:
    material = estimate.material
    if material is None:
        raise ValueError("estimate: not a refined estimate (it has no material)")
    diffuse, specular = lobe_terms(
        light, estimate.normals, view, material["shininess"], material["lobe"]
    )
    value = estimate.albedo[:, None] * diffuse + material["specular"] * specular
    if ambient_column is not None and estimate.ambient is not None:
        value = value + estimate.ambient[:, None] * ambient_column[None]
    return value


def refine_auto(
    grey: ArrayLike,
    directions: ArrayLike,
    view: ArrayLike,
    start: NormalEstimate,
    ambient_column: np.ndarray | None = None,
    observed: ArrayLike | None = None,
    lobes: tuple[str, ...] = AUTO_LOBES,
    progress: Callable[[], object] | None = None,
) -> NormalEstimate:
    """Refine with each of ``lobes`` and keep the lowest :math:`\\Sigma_f` (module docstring);
    the estimate's ``material`` has ``candidates``: each family's loss."""
    grey = np.asarray(grey, np.float64)
    light = np.asarray(directions, np.float64)
    view = np.broadcast_to(np.asarray(view, np.float64), (len(grey), 3))
    allowed = np.ones(grey.shape, bool) if observed is None else np.asarray(observed, bool)
    fits, predictions = {}, {}
    for lobe in lobes:
        fits[lobe] = refine_normals(
            grey, light, view, start, ambient_column, observed, lobe, progress=progress
        )
        predictions[lobe] = _prediction(fits[lobe], light, view, ambient_column)
    finite = np.all(np.isfinite(grey), axis=1)
    for lobe in lobes:
        finite &= np.all(np.isfinite(predictions[lobe]), axis=1)
    models: list[NoiseModel] = [f.noise for f in fits.values() if f.noise is not None]
    noise = min(models, key=lambda model: float(np.median(model.sigma(grey[finite]))))
    losses = {}
    for lobe in lobes:
        value = predictions[lobe][finite]
        loss = tukey_loss(grey[finite] - value, noise.sigma(value))
        losses[lobe] = float(np.sum(loss[allowed[finite]]))
    chosen = min(losses, key=losses.__getitem__)
    material = {**(fits[chosen].material or {}), "candidates": losses, "criterion": "tukey loss"}
    return replace(fits[chosen], material=material)
