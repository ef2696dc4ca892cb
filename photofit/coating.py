r"""The coating's index of refraction: the given material constant of the Fresnel lobes.

The dielectric Fresnel of the Cook-Torrance lobes (GGX, Beckmann), the smooth coating's
:math:`1 - F` and the rough coating's transmittance :math:`T(\mu; \alpha, \eta)`
(:mod:`photofit.lobes.coated`, :mod:`photofit.lobes.rough_coated`) are evaluated at the
relative index

.. math::

    \eta = n_{int} / n_{ext}, \qquad n_{ext} = 1.000277 \ \text{(air, Mitsuba's default)},

:math:`n_{int}` the coating's index (``ior``; Mitsuba's ``int_ior``), default
:data:`MITSUBA_IOR` = 1.49 (polypropylene, Mitsuba's ``plastic`` and ``roughplastic``).

It is a *given* constant, not a fitted one. Measured on Mitsuba 3 spheres (256 px, one light):
on its ``roughplastic``, exactly the GGX and Beckmann families' model, the fit's BIC over the
index is lowest at the true one (by 138 to 9.8e5 at the neighbouring grid indices), but it has
more than one minimum; on a BSDF that is not the family's (``principled`` at specular 0.5,
about 1.5; a GGX plastic fitted as Beckmann) it is lowest at the ends of the range tried (1.2;
2.0), a fitted index absorbing the misfit. A wrong index mostly moves the light (up to 0.27
deg) and the physical specular reflectance, which scales as 1/F0: the pixels fix the highlight's
height, :math:`k_s F_0`, not the two apart. (README, "The coating's index of refraction".)
The fitter reads it from the current *coating*: :func:`coating` sets it for a
block of code (a :class:`contextvars.ContextVar`, so threads and asyncio tasks each see their
own), and the lobe kernels' Python wrappers pass it, with its transmittance table, to the
kernels at run time (:func:`photofit.lobes.coating_medium`): no kernel is compiled per index.

This module has no numba code and imports nothing heavy (a :class:`~photofit.material.Material`
names its ``ior`` without loading the lobe registry).
"""

from __future__ import annotations

import contextlib
import contextvars
import math
from collections.abc import Iterator

from .errors import PhotofitError

__all__ = ["AIR_IOR", "IOR_RANGE", "MITSUBA_IOR", "check_ior", "coating", "current_ior", "eta"]

#: Mitsuba's default plastic interface: polypropylene.
MITSUBA_IOR = 1.49
#: The outside medium's index (Mitsuba's ``ext_ior`` default, air).
AIR_IOR = 1.000277
#: The accepted coating indices: a dielectric denser than air (water 1.33, glass 1.5, diamond
#: 2.42); the upper end is where the rough coating's table was checked.
IOR_RANGE = (1.05, 3.0)

_CURRENT = contextvars.ContextVar("photofit_coating_ior", default=MITSUBA_IOR)


def check_ior(name: str, value: object) -> float:
    """``value`` as a float if it is a finite index in :data:`IOR_RANGE`, else a one-line
    :class:`~photofit.errors.PhotofitError` naming ``name``."""
    lo, hi = IOR_RANGE
    try:
        ior = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise PhotofitError(f"{name}: expected a number, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(ior) or not lo <= ior <= hi:
        raise PhotofitError(
            f"{name}: the coating's index of refraction must be in [{lo:g}, {hi:g}], got {value!r}"
        )
    return ior


def current_ior() -> float:
    """The coating index the lobes are evaluated at now (:data:`MITSUBA_IOR` unless set)."""
    return _CURRENT.get()


def eta(ior: float | None = None) -> float:
    """The relative index :math:`\\eta = n_{int} / 1.000277` of ``ior`` (default: the current
    coating's)."""
    return (current_ior() if ior is None else float(ior)) / AIR_IOR


@contextlib.contextmanager
def coating(ior: float | None = None, name: str = "ior") -> Iterator[float]:
    """Evaluate the Fresnel lobes at coating index ``ior`` inside the block (None: leave the
    current one); yields the index in force. ``name`` is the argument named in the error."""
    if ior is None:
        yield current_ior()
        return
    token = _CURRENT.set(check_ior(name, ior))
    try:
        yield _CURRENT.get()
    finally:
        _CURRENT.reset(token)
