r"""Placing the ColorChecker's 6x4 grid on an image: the lattice of candidate patches, the
chart's placement on it, the grid -> image homography (steps 1-3 of
:mod:`photofit.calibrate.chart`'s docstring), and the colour tests that tell the chart from a
look-alike (step 4). Image coordinates as there: pixel ``(row, col)``'s centre is at
:math:`(col + \tfrac12, row + \tfrac12)`.
"""

from __future__ import annotations

import itertools

import numpy as np

from .reference import CHART_COLUMNS, CHART_PATCHES, CHART_ROWS, NEUTRALS, chart_reference
from .tone import encode

#: Cells around mcc's grid searched for the chart's patches (mcc can be a row off, or mirrored).
SEARCH_CELLS = 2
#: Stored value at or above which a patch's colour is taken as saturated (left out of the
#: colour test that orients the chart).
SATURATED_CODE = 0.98
#: Fewest unsaturated patches the colour test needs (as many as the correction needs).
MIN_UNSATURATED = 8


def _grid_points():
    """(24, 2) grid coordinates (column, row) of the patch centres, standard order."""
    rows, cols = np.divmod(np.arange(CHART_PATCHES), CHART_COLUMNS)
    return np.stack([cols, rows], axis=1).astype(float)


def _map(homography, points):
    import cv2  # start-up cost: OpenCV loads only when used

    points = np.asarray(points, np.float64).reshape(-1, 1, 2)
    return cv2.perspectiveTransform(points, homography).reshape(-1, 2)


def _measure_patch(encoded, seed, pitch):
    """Centroid (x, y), area (pixels) and colour of the patch around ``seed``, or None.

    The patch is the connected set of pixels within tau of the colour at its centre (max over
    channels, stored values), tau = max(0.05, 5 sigma) with sigma the robust spread there; its
    colour is the median there. None when that set reaches the edge of a window of 1.5 patch
    pitches (the patch merges with the card or a neighbour, or is cut by the image border, or
    the seed is on the card or the background) or is tiny.
    """
    import cv2  # start-up cost: OpenCV loads only when used

    height, width = encoded.shape[:2]
    half = int(np.ceil(0.75 * pitch))
    cx, cy = int(np.floor(seed[0])), int(np.floor(seed[1]))
    if not (0 <= cx < width and 0 <= cy < height):
        return None
    x0, y0 = max(cx - half, 0), max(cy - half, 0)
    window = encoded[y0 : min(cy + half + 1, height), x0 : min(cx + half + 1, width)]
    sx, sy = cx - x0, cy - y0  # the seed in the window
    core_r = max(1, int(round(0.12 * pitch)))
    core = window[
        max(sy - core_r, 0) : sy + core_r + 1, max(sx - core_r, 0) : sx + core_r + 1
    ].reshape(-1, 3)
    centre_colour = np.median(core, axis=0)
    spread = 1.4826 * np.max(np.median(np.abs(core - centre_colour), axis=0))
    tau = max(0.05, 5.0 * spread)
    close = (np.max(np.abs(window - centre_colour), axis=2) < tau).astype(np.uint8)
    _, labels, stats, centroids = cv2.connectedComponentsWithStats(close, connectivity=4)
    label = labels[sy, sx]
    if label == 0:
        return None
    left, top, w, h, area = stats[label]
    if (
        left == 0
        or top == 0
        or left + w == close.shape[1]
        or top + h == close.shape[0]
        or area < 0.1 * pitch**2
    ):
        return None
    return centroids[label] + (x0 + 0.5, y0 + 0.5), float(area), centre_colour


def _pitch(homography):
    """Patch pitch (pixels) of a grid -> image homography, at the grid's centre."""
    return float(np.sqrt(abs(np.linalg.det(_jacobian(homography, _grid_points().mean(axis=0))))))


def _measure_lattice(encoded, homography, pitch):
    """Patches measured at the lattice points around the grid, {(j, i): measurement}.

    The lattice extends the grid by :data:`SEARCH_CELLS` cells on every side; a point whose
    measurement is None (card, background, a patch merged with the card) is left out.
    """
    cells = [
        (j, i)
        for i in range(-SEARCH_CELLS, CHART_ROWS + SEARCH_CELLS)
        for j in range(-SEARCH_CELLS, CHART_COLUMNS + SEARCH_CELLS)
    ]
    points = _map(homography, np.array(cells, float))
    found = {}
    for cell, point in zip(cells, points, strict=True):
        measured = _measure_patch(encoded, point, pitch)
        if measured is not None:
            found[cell] = measured
    return found


def _placements(found):
    """The chart placements on the lattice that cover the most measured patches.

    A placement maps chart cell (column, row) to lattice cell ``R (column, row) + t``, R one of
    the 8 symmetries of the square (signed permutation matrices: the chart turned by a multiple
    of 90 degrees, or mirrored, as in a mirrored photograph) and t integer.

    Returns
    -------
    list of (24, 2) int arrays
        Lattice cell of each chart patch, standard order; all with the same, largest count.
    """
    grid = _grid_points().astype(int)
    lo, hi = -SEARCH_CELLS, (CHART_COLUMNS + SEARCH_CELLS, CHART_ROWS + SEARCH_CELLS)
    best, placements = 0, []
    for swap, sx, sy in itertools.product((False, True), (1, -1), (1, -1)):
        cells = grid @ np.array([[0, sx], [sy, 0]] if swap else [[sx, 0], [0, sy]]).T
        for tx in range(lo - cells[:, 0].min(), hi[0] - cells[:, 0].max()):
            for ty in range(lo - cells[:, 1].min(), hi[1] - cells[:, 1].max()):
                placed = cells + (tx, ty)
                count = sum((int(j), int(i)) in found for j, i in placed)
                if count > best:
                    best, placements = count, [placed]
                elif count == best and count > 0:
                    placements.append(placed)
    return placements


def _colour_misfit(colours, reference):
    r"""RMS residual of the best affine map from the reference to the measured patch colours.

    ``colours`` (24, 3), NaN where not measured or saturated; the reference albedos are
    sRGB-encoded first (the stored values are encoded by some tone curve), then
    :math:`m_i \approx A\,\mathrm{srgb}(r_i) + b` by least squares over the usable patches.
    """
    usable = np.all(np.isfinite(colours), axis=1)
    if usable.sum() < MIN_UNSATURATED:
        return np.inf
    design = np.column_stack([encode(reference[usable], "srgb"), np.ones(int(usable.sum()))])
    solution = np.linalg.lstsq(design, colours[usable], rcond=None)[0]
    return float(np.sqrt(np.mean((design @ solution - colours[usable]) ** 2)))


def _register(encoded, seed_h):
    """Per chart patch (standard order), its :func:`_measure_patch` result or None.

    mcc's grid (``seed_h``) gives a lattice of patch positions, refitted to the patches found on
    it and measured again; the chart's placement on the lattice is searched, since mcc can put
    its grid a row off the chart and mirrored (seen on captures whose tone curve has a strong
    shoulder, which crowds the bright patches together near white). Of the placements covering
    the most measured patches (:func:`_placements`), those whose neutral row darkens from white
    to black come first, and among them the one whose colours fit the reference best
    (:func:`_colour_misfit`) wins.
    """
    import cv2  # start-up cost: OpenCV loads only when used

    pitch = _pitch(seed_h)
    found = _measure_lattice(encoded, seed_h, pitch)
    if len(found) >= 8:  # the lattice refitted to the patches themselves, measured again
        cells = np.array(list(found), float)
        centroids = np.array([m[0] for m in found.values()])
        lattice_h, _ = cv2.findHomography(
            cells, centroids, cv2.RANSAC, ransacReprojThreshold=0.1 * pitch
        )
        if lattice_h is not None:
            seed_h, pitch = lattice_h, _pitch(lattice_h)
            found = _measure_lattice(encoded, seed_h, pitch)
    placements = _placements(found)
    if not placements:
        return [None] * CHART_PATCHES
    reference = chart_reference(None)
    ranked = []
    for placed in placements:
        measured = [found.get((int(j), int(i))) for j, i in placed]
        colours = np.array([np.full(3, np.nan) if m is None else m[2] for m in measured])
        misfit = _colour_misfit(_unsaturated(colours), reference)
        ladder = _ladder_ok(colours[list(NEUTRALS)].mean(axis=1), 4)
        ranked.append((not ladder, misfit, len(ranked), measured))
    return min(ranked)[3]


def _fit_grid(measured, pitch):
    """Homography grid -> image, patch half-size (grid units) and the number of patches used.

    Fitted to the measured patches' centroids (RANSAC, so a patch that merges with the dark card
    is left out); (None, None, 0) when fewer than 8 were measured.
    """
    import cv2  # start-up cost: OpenCV loads only when used

    grid = _grid_points()
    used = [k for k, m in enumerate(measured) if m is not None]
    if len(used) < 8:
        return None, None, 0
    centroids = np.array([measured[k][0] for k in used])
    homography, inliers = cv2.findHomography(
        grid[used], centroids, cv2.RANSAC, ransacReprojThreshold=0.1 * pitch
    )
    if homography is None:
        return None, None, 0
    inliers = inliers.ravel().astype(bool)
    cell_areas = np.array([abs(np.linalg.det(_jacobian(homography, grid[k]))) for k in used])
    areas = np.array([measured[k][1] for k in used])
    half = 0.5 * float(np.sqrt(np.median((areas / cell_areas)[inliers])))
    return homography, min(half, 0.5), int(inliers.sum())


def _jacobian(homography, point, step=1e-3):
    """2x2 derivative of the homography's image point with respect to grid coordinates."""
    offsets = np.array([[0.0, 0.0], [step, 0.0], [0.0, step]])
    mapped = _map(homography, np.asarray(point) + offsets)
    return np.stack([mapped[1] - mapped[0], mapped[2] - mapped[0]], axis=1) / step


def _unsaturated(colours):
    """Patch colours with the saturated ones (a channel at :data:`SATURATED_CODE`) set to NaN."""
    return np.where(colours.max(axis=1, keepdims=True) < SATURATED_CODE, colours, np.nan)


def _ladder_ok(levels, fewest):
    """Neutral levels (white .. black; NaN where unmeasured) darken from white to black.

    Each measured level at most 0.02 above the one before it, the first measured at least 0.1
    above the last, and at least ``fewest`` measured: the test that rejects look-alikes.
    """
    levels = np.asarray(levels, float)
    levels = levels[np.isfinite(levels)]
    return bool(
        levels.size >= fewest and np.all(np.diff(levels) <= 0.02) and levels[0] - levels[-1] > 0.1
    )
