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

import numpy as np

from ..errors import PhotofitError, check_choice

__all__ = ["TONE_CURVES", "srgb_encode", "srgb_decode", "encode", "decode"]

TONE_CURVES = ("srgb", "gamma", "linear")


def srgb_encode(linear):
    """sRGB encoding of linear values (clipped to [0, 1])."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def srgb_decode(encoded):
    """Linear values of sRGB-encoded values (inverse of :func:`srgb_encode`)."""
    e = np.clip(np.asarray(encoded, dtype=np.float64), 0.0, 1.0)
    return np.where(e <= 0.04045, e / 12.92, np.power((e + 0.055) / 1.055, 2.4))


def _check_gamma(gamma):
    if not np.isfinite(gamma) or gamma <= 0:
        raise PhotofitError(f"gamma: must be a finite number > 0, got {gamma}")


def encode(linear, curve="srgb", gamma=2.2):
    """Encode linear values with a named tone curve (see the module docstring)."""
    check_choice("tone curve", curve, TONE_CURVES)
    if curve == "srgb":
        return srgb_encode(linear)
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    if curve == "linear":
        return x
    _check_gamma(gamma)
    return np.power(x, 1.0 / gamma)


def decode(encoded, curve="srgb", gamma=2.2):
    """Linear values of encoded values (inverse of :func:`encode`)."""
    check_choice("tone curve", curve, TONE_CURVES)
    if curve == "srgb":
        return srgb_decode(encoded)
    e = np.clip(np.asarray(encoded, dtype=np.float64), 0.0, 1.0)
    if curve == "linear":
        return e
    _check_gamma(gamma)
    return np.power(e, gamma)
