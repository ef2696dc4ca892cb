"""What a lobe is (:class:`Lobe`, :class:`Parameter`) and how the fitter lays out its vector
(:class:`ParameterLayout`). No formulas here: each lobe's file has its own.

The single-image fitter (:mod:`photofit.fit.refine`) has one nonlinear shape slot beside the
light's two tangent angles, searched on a log scale within [1, 1000]. A specular lobe maps its
one shape parameter p onto it by a power, ``slot = p ** slot_power``: Phong's and Blinn's n is
the slot itself (power 1); a microfacet lobe's roughness alpha is stored as its sharpness
1/alpha (power -1), so alpha in [0.001, 1]. The kernels' derivative column of the slot is
d s / d log(slot).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from numpy.typing import ArrayLike

__all__ = ["Parameter", "Lobe", "ParameterLayout", "SLOT_RANGE"]

#: The fitter's shape slot range (photofit.model.SHININESS_RANGE).
SLOT_RANGE = (1.0, 1000.0)


@dataclass(frozen=True)
class Parameter:
    """A lobe's nonlinear parameter.

    Attributes
    ----------
    name : str
    range : (float, float)
        Accepted values (inclusive).
    scale : {"log", "linear"}
        The scale it is searched on.
    slot_power : float
        The fitter's slot is ``value ** slot_power`` (0: not fitted by the single-image fitter).
    """

    name: str
    range: tuple
    scale: str = "log"
    slot_power: float = 1.0

    def to_slot(self, value: ArrayLike) -> np.ndarray:
        return np.asarray(value, float) ** self.slot_power

    def from_slot(self, slot: ArrayLike) -> np.ndarray:
        return np.asarray(slot, float) ** (1.0 / self.slot_power)


@dataclass(frozen=True)
class Lobe:
    """One reflectance lobe of the registry.

    Attributes
    ----------
    name : str
        The registry's key (and the ``--model`` name of the specular ones).
    kind : {"diffuse", "specular"}
    mode : int
        Its id in the numba dispatch (:mod:`photofit.lobes.dispatch`), per kind.
    parameters : tuple of Parameter
        Nonlinear parameters (at most one for a lobe the single-image fitter fits).
    brdf_scale : float or callable
        With coefficient 1 the BRDF is ``brdf_scale * value / (N.L)`` (a callable takes the
        parameters): what the energy test integrates, so that a coefficient <= 1 reflects at
        most what it receives.
    summary : str
    diffuse : str or None
        For a specular fitter family: the diffuse lobe fitted with it.
    """

    name: str
    kind: str
    mode: int
    parameters: tuple
    brdf_scale: float | Callable[..., float] = 1.0
    summary: str = ""
    diffuse: str | None = None

    def scale_at(self, *values: float) -> float:
        return self.brdf_scale(*values) if callable(self.brdf_scale) else self.brdf_scale

    @property
    def shape(self) -> Parameter | None:
        """The parameter in the fitter's shape slot (None without one)."""
        return self.parameters[0] if self.parameters else None


class ParameterLayout:
    """Names the indices of the single-image fitter's parameter vector.

    ``[delta_1, delta_2, (shape), then per channel c: rho_c, alpha_c, (sigma_c)]``: the light's
    tangent angles, the specular lobe's shape slot (log scale), and per channel the diffuse,
    ambient and specular products.

    Parameters
    ----------
    specular : Lobe or None
        The specular lobe (None: Lambert only).
    """

    CHANNELS = 3

    def __init__(self, specular: Lobe | None = None) -> None:
        self.lobe = specular
        self.light = np.array([0, 1])
        self.shape = 2 if specular is not None else None
        shared = 3 if specular is not None else 2
        per = 3 if specular is not None else 2
        self.per_channel = per
        base = shared + per * np.arange(self.CHANNELS)
        self.diffuse = base
        self.ambient = base + 1
        self.specular = base + 2 if specular is not None else None
        self.size = shared + per * self.CHANNELS

    @property
    def names(self) -> list[str]:
        names = ["delta_1", "delta_2"]
        if self.lobe is not None:
            names.append(f"log_{cast(Parameter, self.lobe.shape).name}_slot")  # a specular lobe
        for c in "rgb":
            names += [f"rho_{c}", f"ambient_{c}"] + ([f"sigma_{c}"] if self.lobe else [])
        return names

    def index(self, name: str) -> int:
        """The index of a parameter by its name (see :attr:`names`)."""
        return self.names.index(name)
