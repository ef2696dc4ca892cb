r"""Sensor levels: the black level, the saturation (clipping) level and the clipped-pixel mask.

A sensor records :math:`d = \mathrm{clip}(b + x, 0, 1)` for linear exposure :math:`x`, with the
black level :math:`b` (a fraction of the range) and clipping at a saturation level, which a
camera's processing may move below the top code. Three measurements:

* :func:`black_level` — :math:`b` per channel, from a dark frame (a robust mean of the
  linearised values) or from a fit that estimated it
  (:func:`~photofit.calibrate.tone.estimate_gamma` on a bracket, or on chart patches);
* :func:`saturation_level` — the code at which the sensor clips, found as the pile-up at the
  top of the histogram of the brightest exposure;
* :func:`clipped_mask` — pixels with any channel at or above the saturation level, grown by a
  margin (noise lets pixels just below the clip through, and their values are truncated).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError

__all__ = [
    "black_level",
    "saturation_level",
    "clipped_mask",
    "grow_mask",
    "integer_top",
    "stored_values",
]

#: A dark frame's pixels further than this many robust standard deviations (1.4826 MAD) from
#: the median are left out of the black level (hot pixels, cosmic rays).
DARK_OUTLIER_SIGMAS = 5.0

#: More of a dark frame's pixels than this at 0 (clipped): the black level is estimated as the
#: mean of a normal distribution censored at 0 (the plain mean would be biased up).
CENSORED_FRACTION = 0.01

#: A code "piles up" when it holds at least this many times the mean count of the codes below
#: it (``PILE_UP_WINDOW`` of them) ...
PILE_UP_RATIO = 4.0
PILE_UP_WINDOW = 8
#: ... and at least this fraction of a channel's pixels;
PILE_UP_MIN_FRACTION = 1e-3
#: and it is the top of the histogram: codes above it hold less than this fraction of the pixels.
PILE_UP_ABOVE_FRACTION = 1e-3


def integer_top(array: np.ndarray, name: str) -> int:
    """The top code of an integer image (255 for uint8, 65535 for uint16), else an error."""
    dtype = np.asarray(array).dtype
    if dtype == np.uint8:
        return 255
    if dtype == np.uint16:
        return 65535
    raise PhotofitError(f"{name}: expected 8- or 16-bit integer codes (uint8, uint16), got {dtype}")


def stored_values(array: ArrayLike, name: str) -> np.ndarray:
    """Stored values in [0, 1] (float64) of an integer image (code / top code) or a float one."""
    array = np.asarray(array)
    if array.dtype in (np.uint8, np.uint16):
        return array.astype(np.float64) / integer_top(array, name)
    if not np.issubdtype(array.dtype, np.floating):
        raise PhotofitError(f"{name}: expected uint8, uint16 or float values, got {array.dtype}")
    if not np.all(np.isfinite(array)):
        raise PhotofitError(f"{name}: has NaN or infinite values")
    return array.astype(np.float64)


def _check_colour_image(array, name):
    array = np.asarray(array)
    if array.ndim != 3 or array.shape[2] != 3 or array.shape[0] < 1 or array.shape[1] < 1:
        raise PhotofitError(f"{name}: expected shape (H, W, 3), got {array.shape}")
    return array


def black_level(
    dark_frame: ArrayLike | None = None,
    *,
    decode: Callable[[np.ndarray], np.ndarray] | None = None,
    estimate: dict[str, Any] | None = None,
) -> np.ndarray:
    r"""The black level :math:`b` per channel, as a fraction of the linear range.

    From a dark frame (lens capped, or the shortest exposure of a black target): the values
    are linearised, :math:`d = \mathrm{decode}(E)`, and :math:`b_c` is the mean of
    :math:`d` over the pixels of channel :math:`c` within ``DARK_OUTLIER_SIGMAS`` robust
    standard deviations (:math:`1.4826\,\mathrm{MAD}`) of the median. Linearising each pixel
    before averaging keeps the mean unbiased (noise is additive in the linear domain); the mean
    rather than the median recovers :math:`b` between two codes, which noise dithers. When
    more than ``CENSORED_FRACTION`` of the pixels sit at 0 (a black level within the noise of
    0, clipped), :math:`b_c` is the mean of a normal distribution censored at 0, fitted by
    maximum likelihood, instead (hot pixels are still left out).

    Parameters
    ----------
    dark_frame : (H, W, 3) array, optional
        Stored values: uint8, uint16, or floats in [0, 1].
    decode : callable, optional
        Maps stored values in [0, 1] to linear sensor values (the tone curve's inverse, e.g.
        ``lambda e: photofit.calibrate.tone.decode(e, "gamma", 2.4)``); identity (linear data)
        by default. Not a :class:`~photofit.calibrate.response.ResponseCurve`'s ``decode``:
        a response curve is measured relative to the black level, which it removes.
    estimate : dict, optional
        A fit that estimated :math:`b` (:func:`photofit.calibrate.tone.estimate_gamma` or
        :func:`~photofit.calibrate.tone.estimate_gamma_from_patches`): its ``"black_level"``
        is returned. Give either ``dark_frame`` or ``estimate``.

    Returns
    -------
    (3,) float64 array
    """
    if (dark_frame is None) == (estimate is None):
        raise PhotofitError(
            "black_level: give either a dark frame or an estimate, not "
            + ("both" if dark_frame is not None else "neither")
        )
    if estimate is not None:
        try:
            value = np.asarray(estimate.get("black_level"), dtype=np.float64)
        except (AttributeError, TypeError, ValueError):
            value = np.empty(0)
        if value.shape != (3,) or not np.all(np.isfinite(value)):
            raise PhotofitError("estimate: has no black_level of three finite values")
        return value
    stored = stored_values(_check_colour_image(dark_frame, "dark frame"), "dark frame")
    linear = stored if decode is None else np.asarray(decode(stored), dtype=np.float64)
    values = linear.reshape(-1, 3)
    median = np.median(values, axis=0)
    spread = 1.4826 * np.median(np.abs(values - median), axis=0)
    level = np.empty(3)
    for c in range(3):
        kept = values[:, c]
        at_floor = kept <= 0.0
        if np.mean(at_floor) > CENSORED_FRACTION:
            # the clip piles pixels up at 0, so the MAD says little: the spread between the
            # 84th and 98th percentiles (+1 and +2 sigma) of the uncensored side does
            one, two = np.quantile(kept, [0.8413, 0.9772])
            kept = kept[kept <= one + DARK_OUTLIER_SIGMAS * max(two - one, 0.0)]
            level[c] = _censored_mean(kept, kept <= 0.0)
        else:
            if spread[c] > 0:
                kept = kept[np.abs(kept - median[c]) <= DARK_OUTLIER_SIGMAS * spread[c]]
            level[c] = kept.mean()
    return level


def _censored_mean(values, at_floor):
    r"""The mean :math:`\mu` of a normal sample clipped at 0 (a Tobit fit).

    A black level near 0 with read noise :math:`\sigma` clips part of the dark frame at 0, and
    the plain mean of what is left is biased up (by up to :math:`\sigma/\sqrt{2\pi}`). The
    likelihood of the values above 0, :math:`\phi((x - \mu)/\sigma)/\sigma`, and of those at
    0, :math:`\Phi(-\mu/\sigma)`, is maximised over :math:`(\mu, \log\sigma)`.
    """
    from scipy.optimize import minimize  # start-up cost: SciPy loads only when used
    from scipy.stats import norm  # start-up cost: SciPy loads only when used

    above = values[~at_floor]
    floored = int(at_floor.sum())
    if above.size < 2:
        return 0.0  # all at the floor: the level is at most 0 as far as the frame can tell

    unit = max(float(np.std(values)), 1e-12)  # work in units of the spread: both O(1)

    def negative_log_likelihood(params):
        mu, sigma = params[0] * unit, unit * np.exp(params[1])
        return -(np.sum(norm.logpdf(above, mu, sigma)) + floored * norm.logcdf(-mu / sigma))

    start = [float(np.mean(values)) / unit, 0.0]
    return float(minimize(negative_log_likelihood, start, method="BFGS").x[0] * unit)


def _pile_up_code(counts):
    """Highest code that piles up at the top of one channel's histogram, or None."""
    total = counts.sum()
    if total == 0:
        return None
    above = np.cumsum(counts[::-1])[::-1] - counts  # pixels strictly above each code
    for code in np.nonzero(counts)[0][::-1]:
        if above[code] > PILE_UP_ABOVE_FRACTION * total:
            return None  # past the top of the histogram: nothing piles up there
        below = counts[max(0, code - PILE_UP_WINDOW) : code]
        baseline = below.mean() if below.size else 0.0
        if counts[code] >= PILE_UP_MIN_FRACTION * total and counts[code] >= PILE_UP_RATIO * (
            baseline + 1.0
        ):
            return int(code)
    return None


def saturation_level(images: Sequence[np.ndarray] | np.ndarray) -> float:
    r"""The level at which the sensor clips, as a fraction of the range (code / top code).

    In the brightest image (the largest mean) each channel's histogram is searched from the top
    for a pile-up: a code :math:`c` with :math:`n_c \ge 4(\bar n_{c-8..c-1} + 1)` and
    :math:`n_c \ge 10^{-3} N`, above which fewer than :math:`10^{-3} N` pixels lie (:math:`N`
    pixels per channel). Clipping maps every exposure above the level to one code, so the
    clipped pixels stand as a spike at the top of the histogram. The lowest such code over the
    channels is returned (the conservative choice for :func:`clipped_mask`, which masks a
    pixel when any channel reaches it); 1.0 (the top code) when no channel piles up — nothing
    clipped below the top. A flat, unclipped region that is the brightest thing in the image
    also piles up: use the brightest exposure of a bracket, where the clip is reached.

    Parameters
    ----------
    images : (H, W, 3) integer array, or a sequence of them
        uint8 or uint16 codes (a bracket: the brightest is used).

    Returns
    -------
    float
    """
    if isinstance(images, np.ndarray):
        images = [images]
    images = list(images)
    if not images:
        raise PhotofitError("images: no image given")
    arrays = [_check_colour_image(image, f"image {i}") for i, image in enumerate(images)]
    tops = [integer_top(array, f"image {i}") for i, array in enumerate(arrays)]
    brightness = [array.mean() / top for array, top in zip(arrays, tops, strict=True)]
    brightest = int(np.argmax(brightness))
    array, top = arrays[brightest], tops[brightest]
    codes = [_pile_up_code(np.bincount(array[..., c].ravel(), minlength=top + 1)) for c in range(3)]
    found = [code for code in codes if code is not None]
    return min(found) / top if found else 1.0


def clipped_mask(stored: ArrayLike, saturation_level: float, margin_px: int = 2) -> np.ndarray:
    r"""Pixels clipped in any channel, grown by ``margin_px``: :math:`\max_c E_c \ge s`, dilated.

    The dilation is by a square of side :math:`2m + 1` (``cv2.dilate``): noise lets pixels
    just below the clip through next to a clipped region, and their values are truncated too.

    Parameters
    ----------
    stored : (H, W, 3) array
        uint8 or uint16 codes, or stored values in [0, 1].
    saturation_level : float or (3,) sequence
        Level in [0, 1] (e.g. :func:`saturation_level`, or 0.95 to keep off the shoulder).
    margin_px : int
        Clipped regions grow by this many pixels (0: no growth).

    Returns
    -------
    (H, W) bool array
    """
    values = stored_values(_check_colour_image(stored, "stored"), "stored")
    level = np.asarray(saturation_level, dtype=np.float64)
    if (
        level.shape not in ((), (3,))
        or not np.all(np.isfinite(level))
        or np.any(level <= 0)
        or np.any(level > 1)
    ):
        raise PhotofitError(
            f"saturation_level: expected a level in (0, 1] (or three), got {saturation_level!r}"
        )
    return grow_mask(np.any(values >= level, axis=2), margin_px)


def grow_mask(mask: ArrayLike, margin_px: int) -> np.ndarray:
    """A (H, W) bool mask dilated by a square of side ``2 margin_px + 1`` (``cv2.dilate``)."""
    if int(margin_px) != margin_px or margin_px < 0:
        raise PhotofitError(f"margin_px: expected a whole number >= 0, got {margin_px!r}")
    mask = np.asarray(mask, bool)
    if margin_px and mask.any():
        import cv2  # start-up cost: OpenCV loads only when used

        size = 2 * int(margin_px) + 1
        mask = cv2.dilate(mask.astype(np.uint8), np.ones((size, size), np.uint8)) > 0
    return mask
