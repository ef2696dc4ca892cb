r"""The noise floor measured in an image: white, and correlated over a few pixels.

**The white-noise floor.** Pixel noise is white; a wrong model's residual is smooth over the
object. The difference of two neighbouring pixels' residuals cancels the smooth part. Shot
noise's variance grows with the value, so the pairs are sorted by their fitted value
:math:`\bar m = (m_p + m_q)/2` into :data:`NOISE_BINS` bins of equal count, the noise is
measured robustly in each, and the floor is their RMS, the RMS noise over the pixels:

.. math::

    \hat\sigma_\text{noise}^2 = \frac 1 B \sum_{b=1}^{B}
    \Bigl(1.4826\,\mathrm{MAD}_{(p, q) \in b}(r_p - r_q)\Bigr)^2 / 2

over horizontally and vertically adjacent pixels p, q (per channel; robust: sharp misfit makes
large differences). One MAD over all the pairs would measure the typical pixel's noise, below
the RMS when the variance varies over the object (it made the ratio below about 1.10 on
captures of the exact model under shot noise).
The lack-of-fit ratio :math:`\hat\sigma_r / \hat\sigma_\text{noise}` (:math:`\hat\sigma_r` the
residuals' RMS) is 1 for a model that describes the data up to noise.

**Noise correlated over a few pixels** (a JPEG's 8x8 blocks, which quantise away much of the
noise's high frequencies and keep its low ones; demosaicing; interpolation) cancels in
adjacent differences too: on JPEG (quality 92) captures of the exact model the white-noise
floor is about half the residuals' RMS (lack-of-fit ratio 1.7-2.1), and 8x8 blocks' means are
4.3-6.3 times what it leaves in them (:func:`block_ratio`), although the model is exact (JPEG
seeds 0-25 of :mod:`photofit.bench.coverage`). The uncertainty's noise part holds such errors
(its cluster sandwich over blocks up to 8 px, :mod:`photofit.fit.covariance`), so what is
compared with it is measured at that scale, as the noise's **correlation factors**
(:func:`correlation_factors`): how much more noise power the pairs :data:`NOISE_LAG` px apart
(where noise correlated within a block has lost its correlation, and a misfit smooth over the
object still cancels), and the block means (from neighbouring blocks' differences, which
cancel a smooth misfit as adjacent pixels' do, and hold noise however it is correlated inside a
block), hold than the adjacent pairs say. Each is the median over the bins of fitted value and
the channels: noise correlated over a few pixels is so everywhere on the object, while a misfit
local to a part of it (a highlight whose shape the lobe does not match) moves a bin or two.
Divided by their square roots, the lack-of-fit ratio is 1.16-1.41 and the block ratio
1.03-1.73 on those JPEG captures; on pyrender-pbr captures (seeds 0-9) they are 1.00-1.15
against 0.99-1.16 and 1.07-2.45 against 1.18-3.30. For white noise both factors are 1.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .threads import thread_map

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from numpy.typing import ArrayLike

__all__ = [
    "NOISE_BINS",
    "NOISE_LAG",
    "noise_floor",
    "noise_at",
    "block_ratio",
    "correlation_factors",
]

#: Bins of fitted value the noise floor is measured in (:func:`noise_floor`).
NOISE_BINS = 8
#: Pixels between the pairs of the floor for noise correlated over a few pixels: the largest
#: cluster of the uncertainty's noise part (:data:`photofit.fit.surface.CLUSTER_PX`).
NOISE_LAG = 8


def _binned_noise(residuals, rows, cols, fitted=None, lag=1):
    r"""Per bin of fitted value (module docstring): the pairs' mean fitted value and the noise
    power :math:`\sigma_b^2`, both (B, 3); None when fewer than 20 pairs exist. The pairs are
    ``lag`` pixels apart along a row or a column (1: adjacent). ``fitted`` None: one bin."""
    rows = np.asarray(rows, np.int64)
    cols = np.asarray(cols, np.int64)
    r0, c0 = rows.min(), cols.min()
    height, width = rows.max() - r0 + 1 + lag, cols.max() - c0 + 1 + lag
    index = np.full((height, width), -1, np.int64)
    index[rows - r0, cols - c0] = np.arange(len(rows))
    pairs = []
    for a, b in ((index[:, :-lag], index[:, lag:]), (index[:-lag, :], index[lag:, :])):
        both = (a >= 0) & (b >= 0)
        pairs.append((a[both], b[both]))
    first = np.concatenate([p[0] for p in pairs])
    second = np.concatenate([p[1] for p in pairs])
    if len(first) < 20:
        return None
    difference = np.take(residuals, first, axis=0) - np.take(residuals, second, axis=0)
    channels = difference.shape[1]
    if fitted is None:
        level = np.zeros_like(difference)
        bins = [np.arange(len(first))[:, None].repeat(channels, 1)]
    else:
        level = (np.take(fitted, first, axis=0) + np.take(fitted, second, axis=0)) / 2.0
        count = max(1, min(NOISE_BINS, len(first) // 50))
        if np.all(np.isfinite(level)) and np.all(np.isfinite(difference)):
            return _equal_count_bins(difference, level, count)
        order = np.argsort(level, axis=0, kind="stable")
        bins = np.array_split(order, count)
    levels = np.empty((len(bins), channels))
    power = np.empty((len(bins), channels))
    for b, members in enumerate(bins):
        d = np.take_along_axis(difference, members, axis=0)
        mad = np.median(np.abs(d - np.median(d, axis=0)), axis=0)
        power[b] = (1.4826 * mad) ** 2 / 2.0
        levels[b] = np.take_along_axis(level, members, axis=0).mean(axis=0)
    return levels, power


def _equal_count_bins(difference, level, count):
    r""":func:`_binned_noise`'s bins without its stable argsort (the same numbers, to the bit):
    per channel the pairs in stable order of ``level`` (finite) split into ``count`` bins of
    equal count (``np.array_split``'s sizes). A pair's bin is its rank's; a pair whose level is
    no bin's first value (:math:`t_k`) has the rank's bin, the number of :math:`t_k` below its
    level, without a rank; the ties of a :math:`t_k` are ranked by index, as a stable sort
    does. The bin's mean level is the mean of the sorted levels' rows (``np.sort``, far
    cheaper than the argsort), laid out as the argsort's were; the medians take any order.
    ``difference`` and ``level`` finite (:func:`_median`)."""
    total, channels = level.shape
    sizes = np.full(count, total // count)
    sizes[: total % count] += 1
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    sorted_rows = thread_map(np.sort, level.T, total)  # a channel's sort each, as np.sort's
    ordered = np.ascontiguousarray(np.array(sorted_rows).T)  # sorted along contiguous rows
    levels = np.empty((count, channels))
    for b in range(count):
        levels[b] = ordered[starts[b] : starts[b] + sizes[b]].mean(axis=0)
    differences = np.ascontiguousarray(difference.T)  # a channel's: a contiguous row

    def channel_mad(c):  # one channel's bins' MADs (channels at once: fit.threads)
        column, values = level[:, c], ordered[:, c]
        firsts = values[starts[1:]]  # t_k, k = 1 .. count - 1
        which = np.searchsorted(firsts, column, side="left")
        tied = np.flatnonzero(firsts[np.minimum(which, count - 2)] == column) if count > 1 else []
        if len(tied):
            tie = column[tied]
            by_value = np.argsort(tie, kind="stable")  # by value, then index
            grouped = tie[by_value]
            rank = (
                np.searchsorted(values, grouped, side="left")
                + np.arange(len(grouped))
                - np.searchsorted(grouped, grouped, side="left")
            )
            which[tied[by_value]] = np.searchsorted(starts, rank, side="right") - 1
        members = np.argsort(which.astype(np.int8), kind="stable")  # a radix sort
        grouped_difference = np.take(differences[c], members)
        out = np.empty(count)
        for b in range(count):
            d = grouped_difference[starts[b] : starts[b] + sizes[b]]
            out[b] = _median(np.abs(d - _median(d)))
        return out

    mad = np.stack(thread_map(channel_mad, range(channels), total), axis=1)
    return levels, (1.4826 * mad) ** 2 / 2.0  # as arrays: a scalar's ** 2 rounds otherwise


def _median(values):
    """``np.median`` of finite 1-d ``values``, without its partition at the last element (the
    check for NaN): the middle one, or the mean of the middle two."""
    half = len(values) // 2
    if len(values) % 2:
        return np.partition(values, half)[half]
    return np.partition(values, (half - 1, half))[half - 1 : half + 1].mean()


def noise_floor(
    residuals: np.ndarray,
    rows: ArrayLike,
    cols: ArrayLike,
    fitted: np.ndarray | None = None,
    lag: int = 1,
) -> np.ndarray | None:
    """Per channel noise sigma (module docstring), or None when fewer than 20 pairs exist.

    ``fitted`` (P, 3) are the fitted values the pairs are binned by (None: one bin, the
    typical pixel's noise); a bin holds at least 50 pairs. ``lag``: the pairs' distance in
    pixels (1, adjacent: white noise; :data:`NOISE_LAG`: noise correlated over fewer pixels).
    """
    binned = _binned_noise(residuals, rows, cols, fitted, lag)
    return None if binned is None else np.sqrt(binned[1].mean(axis=0))


def noise_at(
    residuals: np.ndarray, rows: ArrayLike, cols: ArrayLike, fitted: np.ndarray, level: ArrayLike
) -> np.ndarray | None:
    r"""Per channel noise sigma at the value ``level`` (3,), or None (as :func:`noise_floor`).

    The binned noise powers (module docstring) are fitted by a line in the fitted value,
    :math:`\sigma^2(m) = a + b\,m` (shot noise's variance grows linearly with the signal,
    read noise is the constant), which is evaluated at ``level``; never below the smallest
    bin's power. For the clip level of censored pixels (:class:`photofit.fit.bounds.Censored`).
    """
    binned = _binned_noise(residuals, rows, cols, fitted)
    return None if binned is None else _noise_at_binned(binned, level)


def _noise_at_binned(binned, level):  # noise_at from _binned_noise's (levels, powers)
    slope, intercept, lowest = _power_lines(binned)
    return np.sqrt(np.maximum(intercept + slope * np.asarray(level, np.float64), lowest))


def _power_lines(binned):
    r"""Per channel the line :math:`\sigma^2 = a + b\,m` through the binned powers (slope b,
    intercept a; b = 0 and a their mean with fewer than two distinct levels) and the smallest
    power, which the line is never taken below (:func:`noise_at`)."""
    levels, power = binned
    slope, intercept = np.zeros(power.shape[1]), np.empty(power.shape[1])
    for c in range(power.shape[1]):
        if len(power) >= 2 and np.ptp(levels[:, c]) > 0:
            slope[c], intercept[c] = np.polyfit(levels[:, c], power[:, c], 1)
        else:
            intercept[c] = power[:, c].mean()
    return slope, intercept, power.min(axis=0)


def block_ratio(
    residuals: np.ndarray,
    rows: ArrayLike,
    cols: ArrayLike,
    noise_power: np.ndarray | float,
    side: int = 8,
    fewest: int = 16,
) -> float | None:
    r"""RMS of the residuals' block means against what white noise leaves in them.

    :math:`T = \overline{n_b \bar r_b^2} / \hat\sigma^2_\text{noise}` over ``side`` x
    ``side`` blocks with at least ``fewest`` pixels (and the channels); white noise gives
    :math:`T \approx 1`, residuals smooth over the object :math:`T \approx 1 + n_b
    \sigma^2_\text{misfit} / \sigma^2_\text{noise}`. Returns :math:`\sqrt T`.
    """
    ids = (np.asarray(rows) // side) * (int(np.max(cols)) // side + 2) + np.asarray(cols) // side
    _, index, counts = _distinct(ids)
    sums = np.stack([np.bincount(index, r, len(counts)) for r in residuals.T], 1)  # np.add.at's
    full = counts >= fewest
    if not full.any():
        return None
    statistic = (sums[full] ** 2 / counts[full, None]).mean() / noise_power
    return float(np.sqrt(statistic))


def correlation_factors(
    residuals: np.ndarray,
    rows: ArrayLike,
    cols: ArrayLike,
    fitted: np.ndarray,
    adjacent: tuple[np.ndarray, np.ndarray] | None,
    side: int = 8,
    fewest: int = 16,
) -> tuple[float | None, float | None]:
    r"""How much more noise the pairs :data:`NOISE_LAG` px apart and the ``side`` x ``side``
    blocks' means hold than the adjacent pairs say (module docstring): :math:`(\kappa_\ell,
    \kappa_b)`, each 1 for white noise; None where it cannot be measured.

    :math:`\kappa = \mathrm{median}_{b, c}\, \sigma^2_{b c} / \sigma^2_{1, c}(\bar m_b)`
    over the bins :math:`b` of fitted value and the channels :math:`c`, :math:`\sigma^2_1`
    the adjacent pairs' power ``adjacent`` (:func:`_binned_noise`) as a line in the fitted
    value (:func:`noise_at`). For the blocks :math:`\sigma^2_{b c}` is the floor of
    :math:`z = \sqrt{n}\,\bar r` over the grid of blocks (neighbouring blocks' differences),
    :math:`\bar r` a block's mean residual, :math:`n` its pixels (at least ``fewest``).
    The median over the object: noise correlated over a few pixels is so everywhere, while a
    misfit local to a part of it (a highlight the model's lobe does not match) moves a bin or
    two.
    """
    rows = np.asarray(rows, np.int64)
    cols = np.asarray(cols, np.int64)

    def factor(binned):
        if binned is None or adjacent is None:
            return None
        levels, power = binned
        reference = _noise_at_binned(adjacent, levels) ** 2  # (B, channels)
        return float(np.median(power / np.maximum(reference, 1e-300)))

    lagged = factor(_binned_noise(residuals, rows, cols, fitted, NOISE_LAG))
    width = int(cols.max()) // side + 2
    ids = (rows // side) * width + cols // side
    blocks, index, counts = _distinct(ids)
    sums = np.array([np.bincount(index, r, len(counts)) for r in residuals.T]).T
    levels = np.array([np.bincount(index, f, len(counts)) for f in np.asarray(fitted).T]).T
    full = counts >= fewest
    if not full.any():
        return lagged, None
    z = sums[full] / np.sqrt(counts[full, None])
    grid = blocks[full]
    return lagged, factor(
        _binned_noise(z, grid // width, grid % width, levels[full] / counts[full, None])
    )


def _distinct(ids):
    """``np.unique(ids, return_inverse=True, return_counts=True)`` of block ids (integers, 0 or
    more, as many as the pixels' blocks) from one ``np.bincount``, without a sort."""
    ids = np.asarray(ids, np.int64)
    if not len(ids) or ids.min() < 0 or ids.max() >= 4 * len(ids) + 4096:
        return np.unique(ids, return_inverse=True, return_counts=True)
    counts = np.bincount(ids)
    present = counts > 0
    return np.flatnonzero(present), (np.cumsum(present) - 1)[ids], counts[present]


def _block_power(residuals, rows, cols, side, full):
    """:math:`P(S)`: the mean of :math:`n_b \bar r_b^2` over the ``side`` px blocks at least
    ``full`` filled, and the channels; None without such a block."""
    ids = (rows // side) * (int(np.max(cols)) // side + 2) + cols // side
    _, index, counts = _distinct(ids)
    keep = counts >= full * side * side
    if not keep.any():
        return None
    sums = np.stack(
        [np.bincount(index, residuals[:, c], len(counts)) for c in range(residuals.shape[1])], 1
    )
    return float(np.mean(sums[keep] ** 2 / counts[keep, None]))


def scale_growth(
    residuals: np.ndarray,
    rows: ArrayLike,
    cols: ArrayLike,
    fine: int = 8,
    coarse: int = 32,
    full: float = 0.75,
) -> float | None:
    r"""How the residuals' block-mean power grows from ``fine`` to ``coarse`` px blocks:
    :math:`\sqrt{P(S_c) / P(S_f)}`, :math:`P(S) = \overline{n_b ar r_b^2}` over the blocks
    at least ``full`` filled (and the channels); None where either cannot be measured.

    Noise independent from block to block, however correlated inside a block of up to
    :math:`S_f` px (a JPEG's 8x8 blocks), has the same :math:`P` at every scale from
    :math:`S_f` up: the growth is about 1. A misfit coherent over :math:`S_c` grows it toward
    :math:`S_c / S_f` (4). Measured on :func:`photofit.fit.diagnostics.residual_structure`'s
    residuals of Phong fits to the exact model (128x128, 8-bit, seeds 0-1): 1.02-1.15 for a
    JPEG of quality 92, 0.65-0.9 without JPEG, 2.6-3.0 for an unmodelled 10% or 30%
    vignetting, with or without JPEG, where the block ratio against the white-noise floor is
    7 for the clean JPEG and 7-31 with the vignetting.
    """
    rows = np.asarray(rows, np.int64)
    cols = np.asarray(cols, np.int64)
    low = _block_power(residuals, rows, cols, fine, full)
    high = _block_power(residuals, rows, cols, coarse, full)
    if low is None or high is None or not low > 0:
        return None
    return float(np.sqrt(high / low))
