r"""The two special functions the single-image fit needs, without importing ``scipy.special``.

Importing ``scipy.special`` costs 0.05-0.1 s of CPU per process (its array-API wrappers parse
every function's docstring), more than a fit spends in both functions; numba's own start-up
imports ``scipy.linalg`` but not it. Both agree with SciPy's to 2e-13 relative (a test). The
erfc of :func:`log_ndtr` runs in a numba loop over C's ``erfc`` (the function Python's
``math.erfc`` calls: bit-identical); as a NumPy ``frompyfunc`` of ``math.erfc`` it was a
Python call per element, 2.3 of the 16 CPU-s of a 320 px Mitsuba capture's detected-sphere fit
with a clipped highlight (its Tobit terms evaluate it about 4,700 times).

* :func:`log_ndtr` — :math:`\ln\Phi(z)`, the Tobit terms' log-probability
  (:mod:`photofit.fit.bounds`): :math:`\ln(\tfrac12\operatorname{erfc}(-z/\sqrt2))` for
  :math:`z \le 0`, :math:`\operatorname{log1p}(-\tfrac12\operatorname{erfc}(z/\sqrt2))` above
  (no cancellation), and below :data:`ASYMPTOTIC_Z` the asymptotic series
  :math:`\ln\Phi(z) = -\tfrac{z^2}2 - \ln(-z) - \tfrac12\ln 2\pi + \ln(1 - z^{-2} + 3 z^{-4}
  - 15 z^{-6} + \dots)`, where erfc would underflow;
* :func:`gammaincinv` — the x with :math:`P(a, x) = p` (the regularised lower incomplete
  gamma function), for the light cone's chi-square quantile (:mod:`photofit.fit.describe`):
  Newton's iteration on :math:`P(a, x) = \frac{x^a e^{-x}}{\Gamma(a + 1)} \sum_{k \ge 0}
  \frac{x^k}{(a + 1) \cdots (a + k)}`.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

from ..jit import readonly

__all__ = ["ASYMPTOTIC_Z", "log_ndtr", "gammaincinv"]

#: Below this z, :func:`log_ndtr` uses the asymptotic series (erfc(-z/sqrt 2) is 1e-197 at
#: -30; the series' first omitted term there is 2e-16 of the sum).
ASYMPTOTIC_Z = -30.0


@njit(cache=True, nogil=True)
def _erfc_kernel(x):
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = math.erfc(x[i])
    return out


def _erfc(x: np.ndarray) -> np.ndarray:
    """:math:`\\operatorname{erfc}` of a float64 array, elementwise (``math.erfc``'s values)."""
    return _erfc_kernel(readonly(np.asarray(x, np.float64).ravel())).reshape(np.shape(x))


def log_ndtr(z: npt.ArrayLike) -> np.ndarray:
    """:math:`\\ln\\Phi(z)` elementwise, Phi the standard normal CDF (module docstring)."""
    z = np.asarray(z, np.float64)
    out = np.empty_like(z)
    high, low = z > 0.0, z < ASYMPTOTIC_Z
    middle = ~high & ~low
    out[high] = np.log1p(-0.5 * _erfc(z[high] / math.sqrt(2.0)))
    out[middle] = np.log(0.5 * _erfc(-z[middle] / math.sqrt(2.0)))
    if low.any():
        w = 1.0 / z[low] ** 2
        series = 1.0 + w * (-1.0 + w * (3.0 + w * (-15.0 + w * (105.0 + w * (-945.0)))))
        out[low] = -0.5 * z[low] ** 2 - np.log(-z[low]) - 0.5 * math.log(2 * math.pi)
        out[low] += np.log(series)
    return out


def _lower_regularised(a: float, x: float) -> float:
    """P(a, x) by its series (module docstring)."""
    term = total = 1.0 / a
    k = 0
    while abs(term) > 1e-17 * total and k < 10000:
        k += 1
        term *= x / (a + k)
        total += term
    return total * math.exp(a * math.log(x) - x - math.lgamma(a))


def gammaincinv(a: float, p: float) -> float:
    """The x >= 0 with P(a, x) = p, for a > 0 and 0 < p < 1 (module docstring)."""
    a, p = float(a), float(p)
    if not (a > 0 and 0 < p < 1):
        raise ValueError(f"gammaincinv: needs a > 0 and 0 < p < 1, got a={a}, p={p}")
    x = max(a, -math.log1p(-p))  # the exponential's quantile for a = 1
    last = math.inf
    for _ in range(100):
        density = math.exp((a - 1.0) * math.log(x) - x - math.lgamma(a))
        step = (_lower_regularised(a, x) - p) / density
        if abs(step) >= last:  # rounding noise: Newton's steps shrink until they are that
            break
        x, last = max(x - step, 0.5 * x), abs(step)
        if abs(step) <= 1e-15 * x:
            break
    return x
