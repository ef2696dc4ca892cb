r"""Colour calibration from a ColorChecker: find the chart, white balance, a 3x3 colour matrix.

Image coordinates follow photofit's convention: pixel ``(row, col)`` covers
:math:`[col, col + 1) \times [row, row + 1)`, its centre at :math:`(col + \tfrac12,
row + \tfrac12)`.

**Detection** (:func:`detect_chart`). OpenCV-contrib's ``cv2.mcc`` detector (``MCC24``) finds the
chart and gives a first grid of patch positions. That grid is only a starting point: its patch
layout is that of the physical ColorChecker Classic, so on charts with other proportions its
patch quads drift by up to a quarter of a patch, and when bright patches clip under a tone curve
with a shoulder it can put the grid a row off the chart and mirrored (then no patch of the chart
lands where mcc says). So:

1. mcc's grid, extended by :data:`SEARCH_CELLS` cells on every side, is a lattice of candidate
   patch positions. At each, the pixels of the colour found there connected to it give a
   patch's centroid, area and colour, unless they reach out of a 1.5-pitch window (the card,
   the background, black merging with the card). The lattice is refitted to the patches found
   and measured again.
2. The chart's placement on the lattice is searched over the 8 turns and mirrors of the 6x4
   grid and all shifts: of those covering the most patches, one whose neutral row darkens from
   white to black, with the smallest misfit of an affine map from the sRGB-encoded reference
   colours to the unsaturated patches' (stored values), wins. The neutral row alone fixes the
   labelling; the misfit breaks ties.
3. A homography :math:`H` from grid coordinates :math:`(j, i)` (column, row) to the image is
   fitted to the placed patches' centroids (RANSAC, so a patch that merges with the dark card,
   such as *black*, is left out). The sampling region of patch :math:`(j, i)` is the image of
   the square :math:`[j - s h, j + s h] \times [i - s h, i + s h]` under :math:`H`, :math:`h`
   the measured patch half-size in grid units and :math:`s` = :data:`SAMPLING_SHRINK`, so
   edges (blur, JPEG ringing) stay out of the sample.
4. Look-alikes are refused: the six neutrals' regions must darken from white to black, at
   least :data:`MIN_UNSATURATED` patches must be unsaturated, and the colour misfit must stay
   under :data:`MAX_COLOUR_MISFIT`. A chart with fewer unsaturated patches is refused, saying
   so: its colours cannot tell it from a look-alike, and the correction needs as many.

Clipped patches are found like the others (a saturated patch is still a uniform square); they
are left out later, by :func:`patch_values` given the clipped mask.

**Correction** (:func:`fit_colour_correction`). For camera values :math:`c_i` (linear) and
reference linear sRGB albedos :math:`r_i` of the 24 patches:

1. white-balance gains :math:`g` (:math:`g_G = 1`) from the neutral patches :math:`N`
   (indices 18..23): :math:`g_c \propto \sum_{i \in N} c_{ic} t_{ic} / \sum_{i \in N} c_{ic}^2`
   (least squares of :math:`g_c c_{ic} \approx k\,t_{ic}`), :math:`t_i = C^{-1} r_i` the
   balanced camera value of the reference grey. Starting from :math:`C = I` (the classic
   grey-patch balance), steps 1 and 2 alternate until :math:`g` settles: the chart's greys are
   not exactly neutral, so the gains depend slightly (~0.5 %) on :math:`C`, and only the
   alternation makes exact data give the camera's exact inverse;
2. a matrix :math:`C` with every row summing to 1 (white preserving: neutrals stay neutral and
   the overall scale stays the camera's) and one exposure scalar :math:`s`, by linear least
   squares of :math:`C (g \odot c_i) \approx s\,r_i`; with :math:`C_{k2} = 1 - C_{k0} - C_{k1}`
   this is linear in 7 unknowns;
3. (``method="delta_e"``, the default) :math:`C` and :math:`s` refined by
   ``scipy.optimize.least_squares`` to minimise :math:`\sum_i \Delta E_{00}(C (g \odot c_i) / s,
   r_i)^2` (Levenberg-Marquardt from the linear solution, about 0.1-0.4 s). Least squares on
   linear values weighs the bright patches most; CIEDE2000 weighs errors as they are seen,
   which matters for the dark patches whose relative errors are largest. On nine JPEG test
   captures it lowered the mean ΔE from 0.58 to 0.56 and the matrix error from 0.013 to 0.011:
   small, because the simulated camera is exactly linear; a real camera's departures from a
   3x3 model are where the perceptual weighting pays.

:math:`\Delta E_{00}` is colour-science's CIE 2000 on CIE Lab (D65 white, :math:`Y = 1`) of
linear sRGB values through XYZ.

**Light** (:func:`chart_light`): the patches' albedos are known, so corrected values over
albedos give the irradiance at the chart, :math:`E_c = \mathrm{median}_i\, v_{ic} / r_{ic}`.
From one chart image the light's colour and the camera's white balance cannot be told apart:
the gains absorb both, so the corrected irradiance is neutral by construction and the light's
colour is only known in the camera's native channels (:math:`\propto 1/g`), camera colour
response included.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ..errors import PhotofitError, check_choice

__all__ = ["CORRECTION_METHODS", "NEUTRALS", "SAMPLING_SHRINK", "ChartDetection",
           "ColourCorrection", "chart_light", "delta_e_2000", "detect_chart",
           "fit_colour_correction", "patch_values"]

CHART_ROWS, CHART_COLUMNS, CHART_PATCHES = 4, 6, 24
#: Indices of the neutral patches (white, neutral 8, 6.5, 5, 3.5, black).
NEUTRALS = tuple(range(18, 24))
#: The bright neutrals the light is measured on (white .. neutral 5).
BRIGHT_NEUTRALS = tuple(range(18, 22))
#: Fraction of the measured patch half-size kept in the sampling region.
SAMPLING_SHRINK = 0.7
#: Cells around mcc's grid searched for the chart's patches (mcc can be a row off, or mirrored).
SEARCH_CELLS = 2
#: Stored value at or above which a patch's colour is taken as saturated (left out of the
#: colour test that orients the chart).
SATURATED_CODE = 0.98
#: Fewest unsaturated patches the colour test needs (as many as the correction needs).
MIN_UNSATURATED = 8
#: Largest RMS misfit (stored units) of the affine map from the reference colours to the
#: found patches' (:func:`_colour_misfit`) for a chart to be accepted. Synthetic captures
#: (four tone curves, exposures 0.3-3, gains, colour matrix, JPEG) give 0.014-0.026; grids of
#: random colours, or of the chart's colours shuffled around its true neutral row, 0.17-0.28.
MAX_COLOUR_MISFIT = 0.1
#: Fewest pixels a sampling region may have.
MIN_REGION_PIXELS = 9
#: Most alternations of the white balance and matrix steps (they settle in a few).
WHITE_BALANCE_ITERATIONS = 20
#: Ways of fitting the colour matrix (see the module docstring).
CORRECTION_METHODS = ("linear", "delta_e")


def _chart_names():
    from .reference import chart_albedos

    return chart_albedos()[1]


def _chart_reference(reference):
    if reference is None:
        from .reference import chart_albedos

        return np.array(chart_albedos()[0], float)
    reference = np.asarray(reference, float)
    if reference.shape != (CHART_PATCHES, 3) or not np.all(np.isfinite(reference)) \
            or np.any(reference < 0) or np.any(reference[list(NEUTRALS)] <= 0):
        raise PhotofitError(f"reference: must be (24, 3) finite albedos >= 0 (neutrals > 0), "
                            f"got shape {reference.shape}")
    return reference


# ---- detection ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class ChartDetection:
    """A ColorChecker found in an image.

    Attributes
    ----------
    regions : (24, 4, 2) float array
        Per patch, in the standard order (row by row, dark skin .. black), the sampling quad's
        corners (x, y) in image coordinates, shrunk inside the patch.
    centres : (24, 2) float array
        Patch centres (x, y).
    corners : (4, 2) float array
        Outer corners of the patch grid (the cells' outer boundary), in the chart's own order:
        the dark-skin corner, the bluish-green corner, the black corner, the white corner.
    names : tuple of str
        Patch names, as :func:`photofit.calibrate.reference.chart_albedos` gives them.
    refined : int
        Patches whose own outline was measured and used in the grid fit (the rest are placed by
        the grid).
    cost : float
        The mcc detector's fitting cost (lower is better).
    method : str
    """

    regions: np.ndarray
    centres: np.ndarray
    corners: np.ndarray
    names: tuple
    refined: int
    cost: float
    method: str = "opencv-mcc+grid"

    def region_mask(self, index, shape):
        """(H, W) bool mask of the pixels whose centres lie in patch ``index``'s region."""
        rows, cols = _region_pixels(self.regions[index], shape)
        mask = np.zeros(shape[:2], bool)
        mask[rows, cols] = True
        return mask

    def to_dict(self):
        """JSON-ready description."""
        return {"method": self.method, "cost": float(self.cost), "refined": int(self.refined),
                "corners_px": np.round(self.corners, 3).tolist(),
                "patches": [{"name": name, "centre_px": np.round(c, 3).tolist(),
                             "region_px": np.round(r, 3).tolist()}
                            for name, c, r in zip(self.names, self.centres, self.regions,
                                                  strict=True)]}


def _region_pixels(quad, shape):
    """Row and column indices of the pixels whose centres lie inside a convex quad.

    A point is inside when the cross products of every edge with the point have one sign.
    """
    height, width = shape[:2]
    x0, y0 = np.floor(quad.min(axis=0)).astype(int)
    x1, y1 = np.ceil(quad.max(axis=0)).astype(int)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
    if x1 <= x0 or y1 <= y0:
        return np.zeros(0, int), np.zeros(0, int)
    rows, cols = np.mgrid[y0:y1, x0:x1]
    px, py = cols.ravel() + 0.5, rows.ravel() + 0.5
    start, edge = quad, np.roll(quad, -1, axis=0) - quad
    cross = (edge[:, 0, None] * (py - start[:, 1, None])
             - edge[:, 1, None] * (px - start[:, 0, None]))
    inside = np.all(cross >= 0, axis=0) | np.all(cross <= 0, axis=0)
    return rows.ravel()[inside], cols.ravel()[inside]


def _to_bgr8(image, where):
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3:
        raise PhotofitError(f"{where}: expected an (H, W, 3) RGB image, got shape {image.shape}")
    if not np.all(np.isfinite(image)):
        raise PhotofitError(f"{where}: image has NaN or infinite values")
    rgb8 = np.rint(np.clip(image, 0.0, 1.0) * 255.0).astype(np.uint8)
    return np.ascontiguousarray(rgb8[..., ::-1])


def _grid_points():
    """(24, 2) grid coordinates (column, row) of the patch centres, standard order."""
    rows, cols = np.divmod(np.arange(CHART_PATCHES), CHART_COLUMNS)
    return np.stack([cols, rows], axis=1).astype(float)


def _map(homography, points):
    import cv2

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
    import cv2

    height, width = encoded.shape[:2]
    half = int(np.ceil(0.75 * pitch))
    cx, cy = int(np.floor(seed[0])), int(np.floor(seed[1]))
    if not (0 <= cx < width and 0 <= cy < height):
        return None
    x0, y0 = max(cx - half, 0), max(cy - half, 0)
    window = encoded[y0:min(cy + half + 1, height), x0:min(cx + half + 1, width)]
    sx, sy = cx - x0, cy - y0  # the seed in the window
    core_r = max(1, int(round(0.12 * pitch)))
    core = window[max(sy - core_r, 0):sy + core_r + 1,
                  max(sx - core_r, 0):sx + core_r + 1].reshape(-1, 3)
    centre_colour = np.median(core, axis=0)
    spread = 1.4826 * np.max(np.median(np.abs(core - centre_colour), axis=0))
    tau = max(0.05, 5.0 * spread)
    close = (np.max(np.abs(window - centre_colour), axis=2) < tau).astype(np.uint8)
    _, labels, stats, centroids = cv2.connectedComponentsWithStats(close, connectivity=4)
    label = labels[sy, sx]
    if label == 0:
        return None
    left, top, w, h, area = stats[label]
    if left == 0 or top == 0 or left + w == close.shape[1] or top + h == close.shape[0] \
            or area < 0.1 * pitch**2:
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
    cells = [(j, i) for i in range(-SEARCH_CELLS, CHART_ROWS + SEARCH_CELLS)
             for j in range(-SEARCH_CELLS, CHART_COLUMNS + SEARCH_CELLS)]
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
    from .tone import encode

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
    import cv2

    pitch = _pitch(seed_h)
    found = _measure_lattice(encoded, seed_h, pitch)
    if len(found) >= 8:  # the lattice refitted to the patches themselves, measured again
        cells = np.array(list(found), float)
        centroids = np.array([m[0] for m in found.values()])
        lattice_h, _ = cv2.findHomography(cells, centroids, cv2.RANSAC,
                                          ransacReprojThreshold=0.1 * pitch)
        if lattice_h is not None:
            seed_h, pitch = lattice_h, _pitch(lattice_h)
            found = _measure_lattice(encoded, seed_h, pitch)
    placements = _placements(found)
    if not placements:
        return [None] * CHART_PATCHES
    reference = _chart_reference(None)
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
    import cv2

    grid = _grid_points()
    used = [k for k, m in enumerate(measured) if m is not None]
    if len(used) < 8:
        return None, None, 0
    centroids = np.array([measured[k][0] for k in used])
    homography, inliers = cv2.findHomography(grid[used], centroids, cv2.RANSAC,
                                             ransacReprojThreshold=0.1 * pitch)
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
    return bool(levels.size >= fewest and np.all(np.diff(levels) <= 0.02)
                and levels[0] - levels[-1] > 0.1)


def _region_colours(encoded, regions):
    """(24, 3) median stored colour of each sampling region; NaN where a region is empty."""
    colours = np.full((CHART_PATCHES, 3), np.nan)
    for k, quad in enumerate(regions):
        rows, cols = _region_pixels(quad, encoded.shape)
        if rows.size:
            colours[k] = np.median(encoded[rows, cols], axis=0)
    return colours


def detect_chart(image, where="image"):
    """Find a 24-patch ColorChecker (Macbeth) chart in an image.

    Parameters
    ----------
    image : (H, W, 3) float array
        RGB values in [0, 1] as stored (encoded, e.g. sRGB), the way the detector expects a
        photograph to look.
    where : str
        Names the image in error messages (a file name).

    Returns
    -------
    ChartDetection
        Sampling regions, centres and grid corners, in the standard patch order; see the module
        docstring for how they are found.

    Raises
    ------
    PhotofitError
        ``"{where}: no ColorChecker found"`` when there is none, or when it is too small to
        sample.
    """
    import cv2

    bgr = _to_bgr8(image, where)
    detector = cv2.mcc.CCheckerDetector_create()
    if not detector.process(bgr, 1):
        raise PhotofitError(f"{where}: no ColorChecker found")
    checker = detector.getBestColorChecker()
    quads = np.asarray(checker.getColorCharts(), np.float64).reshape(CHART_PATCHES, 4, 2)
    detected_centres = quads.mean(axis=1) + 0.5  # OpenCV: pixel centres at integers
    encoded = cv2.medianBlur(bgr, 3)[..., ::-1].astype(np.float64) / 255.0
    seed_h, _ = cv2.findHomography(_grid_points(), detected_centres)
    homography, half, refined = _fit_grid(_register(encoded, seed_h), _pitch(seed_h))
    if half is None:  # too few patches measured: mcc's own patch quads, shrunk
        homography = seed_h
        areas = [abs(cv2.contourArea(q.astype(np.float32))) for q in quads]
        cell = abs(np.linalg.det(_jacobian(homography, _grid_points().mean(axis=0))))
        half = 0.5 * float(np.sqrt(np.median(areas) / cell))
    grid = _grid_points()
    square = SAMPLING_SHRINK * half * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    regions = _map(homography, (grid[:, None, :] + square).reshape(-1, 2)).reshape(-1, 4, 2)
    centres = _map(homography, grid)
    corners = _map(homography, [[-0.5, -0.5], [CHART_COLUMNS - 0.5, -0.5],
                                [CHART_COLUMNS - 0.5, CHART_ROWS - 0.5], [-0.5, CHART_ROWS - 0.5]])
    sizes = [_region_pixels(r, encoded.shape)[0].size for r in regions]
    if min(sizes) < MIN_REGION_PIXELS:
        raise PhotofitError(f"{where}: no ColorChecker found (a chart too small to sample: "
                            f"{min(sizes)} pixels in a patch)")
    colours = _region_colours(encoded, regions)
    if not _ladder_ok(colours[list(NEUTRALS)].mean(axis=1), len(NEUTRALS)):
        raise PhotofitError(f"{where}: no ColorChecker found")
    unsaturated = _unsaturated(colours)
    count = int(np.isfinite(unsaturated).all(axis=1).sum())
    if count < MIN_UNSATURATED:
        raise PhotofitError(f"{where}: no ColorChecker found (only {count} of {CHART_PATCHES} "
                            f"patches unsaturated, {MIN_UNSATURATED} needed to recognise the "
                            f"chart's colours; lower the exposure)")
    if _colour_misfit(unsaturated, _chart_reference(None)) > MAX_COLOUR_MISFIT:
        raise PhotofitError(f"{where}: no ColorChecker found")
    return ChartDetection(regions, centres, corners, tuple(_chart_names()), refined,
                          float(checker.getCost()))


def patch_values(linear_image, detection, clipped=None, trim=0.2):
    r"""Robust mean linear RGB of each patch's sampling region.

    Per channel, the mean of the values left after cutting the lowest and highest ``trim``
    fraction (a trimmed mean: robust to dust, edges and JPEG ringing, and less biased than the
    median under Poisson noise).

    Parameters
    ----------
    linear_image : (H, W, 3) float array
        Linearised values (tone curve undone, black level subtracted).
    detection : ChartDetection
    clipped : (H, W) bool array, optional
        Saturated pixels; a patch with any of them in its region gets NaN (left out of fits).
    trim : float
        Fraction cut at each end, 0 <= trim < 0.5.

    Returns
    -------
    (24, 3) float array
    """
    image = np.asarray(linear_image, np.float64)
    if image.ndim != 3 or image.shape[2] != 3:
        raise PhotofitError(f"linear_image: expected shape (H, W, 3), got {image.shape}")
    if not 0.0 <= trim < 0.5:
        raise PhotofitError(f"trim: must be in [0, 0.5), got {trim}")
    if clipped is not None:
        clipped = np.asarray(clipped, bool)
        if clipped.shape != image.shape[:2]:
            raise PhotofitError(f"clipped: shape {clipped.shape} does not match the image's "
                                f"{image.shape[:2]}")
    values = np.full((CHART_PATCHES, 3), np.nan)
    for k, quad in enumerate(detection.regions):
        rows, cols = _region_pixels(quad, image.shape)
        if rows.size == 0 or (clipped is not None and clipped[rows, cols].any()):
            continue
        samples = np.sort(image[rows, cols], axis=0)
        cut = int(np.floor(trim * samples.shape[0]))
        values[k] = samples[cut:samples.shape[0] - cut].mean(axis=0)
    return values


# ---- correction --------------------------------------------------------------------------------


#: Linear sRGB to CIE XYZ (IEC 61966-2-1, D65), the matrix colour-science uses too.
SRGB_TO_XYZ = np.array([[0.4124, 0.3576, 0.1805],
                        [0.2126, 0.7152, 0.0722],
                        [0.0193, 0.1192, 0.9505]])
#: The D65 white point (CIE 1931 2°, x 0.3127, y 0.3290) as XYZ with Y = 1.
D65_XYZ = np.array([0.3127 / 0.3290, 1.0, (1.0 - 0.3127 - 0.3290) / 0.3290])


def linear_srgb_to_lab(linear_rgb):
    r"""CIE Lab (D65 white, :math:`Y_n = 1`) of linear sRGB values, (..., 3) -> (..., 3).

    :math:`XYZ = M\,RGB`, :math:`L^* = 116 f(Y/Y_n) - 16`, :math:`a^* = 500 (f(X/X_n) -
    f(Y/Y_n))`, :math:`b^* = 200 (f(Y/Y_n) - f(Z/Z_n))` with :math:`f(t) = t^{1/3}` above
    :math:`(6/29)^3` and :math:`t / (3 (6/29)^2) + 4/29` below.
    """
    t = (np.asarray(linear_rgb, float) @ SRGB_TO_XYZ.T) / D65_XYZ
    delta = 6.0 / 29.0
    f = np.where(t > delta**3, np.cbrt(t), t / (3.0 * delta * delta) + 4.0 / 29.0)
    return np.stack([116.0 * f[..., 1] - 16.0, 500.0 * (f[..., 0] - f[..., 1]),
                     200.0 * (f[..., 1] - f[..., 2])], axis=-1)


def delta_e_2000(linear_rgb, reference_rgb, reference_lab=None):
    r"""CIEDE2000 colour difference of linear sRGB values, (..., 3) each -> (...).

    Both go linear sRGB (D65) :math:`\to` XYZ :math:`\to` CIE Lab (D65 white, :math:`Y = 1`,
    :func:`linear_srgb_to_lab`), then scikit-image's ``deltaE_ciede2000`` (the same numbers as
    ``colour.delta_E(..., method="CIE 2000")`` to 1e-12, without importing colour-science).
    ``reference_lab``, when given, is :func:`linear_srgb_to_lab` of ``reference_rgb`` already
    computed (one capture compared with several re-renders).
    """
    from skimage.color import deltaE_ciede2000

    if reference_lab is None:
        reference_lab = linear_srgb_to_lab(reference_rgb)
    return np.asarray(deltaE_ciede2000(linear_srgb_to_lab(linear_rgb), reference_lab))


@dataclass(frozen=True)
class ColourCorrection:
    r"""White balance and colour matrix from a chart: :math:`v = C (g \odot c)`.

    Attributes
    ----------
    gains : (3,) float array
        White-balance gains :math:`g`, green = 1.
    matrix : (3, 3) float array
        :math:`C`, each row summing to 1.
    scale : float
        :math:`s`: corrected values are :math:`s` times linear sRGB albedo (exposure times
        irradiance at the chart, in the camera's green units).
    delta_e : (24,) float array
        CIEDE2000 of :math:`v_i / s` against the reference per patch; NaN where left out.
    delta_e_mean, delta_e_max : float
        Over the patches used.
    method : {"linear", "delta_e"}
    """

    gains: np.ndarray
    matrix: np.ndarray
    scale: float
    delta_e: np.ndarray
    delta_e_mean: float
    delta_e_max: float
    method: str

    def apply(self, linear):
        """Corrected values :math:`(x \\odot g)\\,C^T` of linear camera values (..., 3)."""
        linear = np.asarray(linear, np.float64)
        if linear.shape[-1:] != (3,):
            raise PhotofitError(f"linear: expected shape (..., 3), got {linear.shape}")
        return (linear * self.gains) @ self.matrix.T

    def to_dict(self):
        """JSON-ready description; NaN per-patch ΔE (patches left out) as null."""
        return {"method": self.method,
                "gains": [float(v) for v in self.gains],
                "matrix": [[float(v) for v in row] for row in self.matrix],
                "scale": float(self.scale),
                "delta_e": [None if not np.isfinite(v) else float(v) for v in self.delta_e],
                "delta_e_mean": float(self.delta_e_mean),
                "delta_e_max": float(self.delta_e_max)}

    @classmethod
    def from_dict(cls, data):
        """Inverse of :meth:`to_dict`, validated: a bad field raises a PhotofitError naming it."""
        if not isinstance(data, dict):
            raise PhotofitError("colour correction: expected a JSON object")
        fields = ("method", "gains", "matrix", "scale", "delta_e", "delta_e_mean",
                  "delta_e_max")
        for name in fields:
            if name not in data:
                raise PhotofitError(f"colour correction {name}: missing")
        extra = sorted(set(data) - set(fields))
        if extra:
            raise PhotofitError(f"colour correction {extra[0]}: unknown field")
        check_choice("colour correction method", data["method"], CORRECTION_METHODS)
        gains = _numbers(data, "gains", (3,))
        if np.any(gains <= 0):
            raise PhotofitError("colour correction gains: must be > 0")
        matrix = _numbers(data, "matrix", (3, 3))
        if not np.allclose(matrix.sum(axis=1), 1.0, atol=1e-6):
            raise PhotofitError("colour correction matrix: each row must sum to 1")
        scale = _numbers(data, "scale", ())
        if scale <= 0:
            raise PhotofitError("colour correction scale: must be > 0")
        delta_e = _numbers(data, "delta_e", (CHART_PATCHES,), allow_null=True)
        stats = {name: float(_numbers(data, name, ())) for name in ("delta_e_mean",
                                                                     "delta_e_max")}
        if np.any(delta_e < 0) or min(stats.values()) < 0:
            raise PhotofitError("colour correction delta_e: must be >= 0")
        return cls(gains, matrix, float(scale), delta_e, method=data["method"], **stats)


def _numbers(data, name, shape, allow_null=False):
    value = data[name]
    if allow_null and isinstance(value, list):
        value = [np.nan if v is None else v for v in value]
    try:
        array = np.asarray(value, float)
    except (TypeError, ValueError):
        raise PhotofitError(f"colour correction {name}: must be numbers") from None
    finite = np.isfinite(array) | (np.isnan(array) if allow_null else False)
    if array.shape != shape or not np.all(finite):
        raise PhotofitError(f"colour correction {name}: expected {'x'.join(map(str, shape)) or 'a'}"
                            f" finite number{'s' if shape else ''}")
    return array


def _white_balance(patch_rgb, reference, usable, matrix):
    """Gains g (g_G = 1) from the usable neutral patches, given C (module docstring, step 1)."""
    neutrals = [k for k in NEUTRALS if usable[k]]
    if len(neutrals) < 2:
        raise PhotofitError(f"patch_rgb: {len(neutrals)} usable neutral patches (need 2)")
    c = patch_rgb[neutrals]
    target = np.linalg.solve(matrix, reference[neutrals].T).T
    gains = np.sum(c * target, axis=0) / np.sum(c * c, axis=0)
    if not np.all(gains > 0):
        raise PhotofitError("patch_rgb: the neutral patches give non-positive white balance")
    return gains / gains[1]


def _matrix_from(params):
    """(C, s) from the 7 unknowns: two free entries per row (the third makes the sum 1), s."""
    free = params[:6].reshape(3, 2)
    return np.column_stack([free, 1.0 - free.sum(axis=1)]), params[6]


def _linear_matrix(balanced, reference):
    """Least squares of C b_i = s r_i with rows of C summing to 1 (module docstring, step 2).

    For output channel k: C_k0 (b0 - b2) + C_k1 (b1 - b2) - s r_k = -b2.
    """
    n = balanced.shape[0]
    design = np.zeros((3 * n, 7))
    rhs = np.zeros(3 * n)
    for k in range(3):
        rows = slice(k * n, (k + 1) * n)
        design[rows, 2 * k] = balanced[:, 0] - balanced[:, 2]
        design[rows, 2 * k + 1] = balanced[:, 1] - balanced[:, 2]
        design[rows, 6] = -reference[:, k]
        rhs[rows] = -balanced[:, 2]
    return np.linalg.lstsq(design, rhs, rcond=None)[0]


def fit_colour_correction(patch_rgb, reference=None, method="delta_e"):
    """Fit white-balance gains and a white-preserving 3x3 matrix to a chart.

    Parameters
    ----------
    patch_rgb : (24, 3) float array
        Linear camera values of the patches (:func:`patch_values`); rows with NaN (clipped
        patches) are left out.
    reference : (24, 3) float array, optional
        Linear sRGB albedos of the patches; by default the ColorChecker's under D65
        (:func:`photofit.calibrate.reference.chart_albedos`).
    method : {"delta_e", "linear"}
        ``"linear"``: steps 1-2 of the module docstring; ``"delta_e"``: then CIEDE2000 refined.

    Returns
    -------
    ColourCorrection
    """
    method = check_choice("method", method, CORRECTION_METHODS)
    patch_rgb = np.asarray(patch_rgb, float)
    if patch_rgb.shape != (CHART_PATCHES, 3) or np.any(np.isinf(patch_rgb)):
        raise PhotofitError(f"patch_rgb: must be (24, 3) finite values (NaN rows left out), "
                            f"got shape {patch_rgb.shape}")
    reference = _chart_reference(reference)
    usable = np.all(np.isfinite(patch_rgb), axis=1)
    if usable.sum() < 8:
        raise PhotofitError(f"patch_rgb: {int(usable.sum())} usable patches (need 8)")
    gains = _white_balance(patch_rgb, reference, usable, np.eye(3))
    for _ in range(WHITE_BALANCE_ITERATIONS):
        params = _linear_matrix(patch_rgb[usable] * gains, reference[usable])
        previous, gains = gains, _white_balance(patch_rgb, reference, usable,
                                                _matrix_from(params)[0])
        if np.max(np.abs(gains / previous - 1.0)) < 1e-12:
            break
    balanced, target = patch_rgb[usable] * gains, reference[usable]
    params = _linear_matrix(balanced, target)
    if params[6] <= 0:
        raise PhotofitError("patch_rgb: the chart gives a non-positive exposure scale")
    if method == "delta_e":
        from scipy.optimize import least_squares

        def residuals(p):
            matrix, scale = _matrix_from(p)
            return delta_e_2000(balanced @ matrix.T / scale, target)

        params = least_squares(residuals, params, method="lm", ftol=1e-6, xtol=1e-6).x
    matrix, scale = _matrix_from(params)
    delta_e = np.full(CHART_PATCHES, np.nan)
    delta_e[usable] = delta_e_2000(balanced @ matrix.T / scale, target)
    return ColourCorrection(gains, matrix, float(scale), delta_e,
                            float(np.nanmean(delta_e)), float(np.nanmax(delta_e)), method)


def chart_light(patch_rgb_corrected, correction, reference=None):
    r"""The irradiance at the chart, from the bright neutral patches of known albedo.

    :math:`E_c = \mathrm{median}_{i}\; v_{ic} / r_{ic}` over white .. neutral 5 (NaN, i.e.
    clipped, patches skipped), :math:`v` the corrected values; intensity :math:`\bar E`
    (the mean over channels), colour :math:`E / \max E`. In the camera's native channels
    (before white balance) the chart's irradiance is :math:`E / g`, colour
    :math:`(1/g) / \max(1/g)`. One chart image cannot tell the light's colour from the
    camera's white balance: the gains absorb both, which makes :math:`E` neutral, and the
    native colour includes the camera's own channel response. The scale is exposure times
    irradiance; with a known exposure it is the irradiance.

    Parameters
    ----------
    patch_rgb_corrected : (24, 3) float array
        ``correction.apply(patch_values(...))``.
    correction : ColourCorrection
    reference : (24, 3) float array, optional
        As for :func:`fit_colour_correction`.

    Returns
    -------
    dict
        JSON-ready: ``irradiance``, ``intensity``, ``colour``, ``irradiance_camera``,
        ``colour_camera``, ``patches`` (names used) and a ``note``.
    """
    values = np.asarray(patch_rgb_corrected, float)
    if values.shape != (CHART_PATCHES, 3):
        raise PhotofitError(f"patch_rgb_corrected: must be (24, 3), got shape {values.shape}")
    reference = _chart_reference(reference)
    used = [k for k in BRIGHT_NEUTRALS if np.all(np.isfinite(values[k]))]
    if not used:
        raise PhotofitError("patch_rgb_corrected: white .. neutral 5 are all clipped or missing")
    irradiance = np.median(values[used] / reference[used], axis=0)
    if not np.all(irradiance > 0):
        raise PhotofitError("patch_rgb_corrected: the neutral patches give a non-positive light")
    native = irradiance / correction.gains
    names = _chart_names()
    return {"irradiance": irradiance.tolist(),
            "intensity": float(irradiance.mean()),
            "colour": (irradiance / irradiance.max()).tolist(),
            "irradiance_camera": native.tolist(),
            "colour_camera": (native / native.max()).tolist(),
            "patches": [names[k] for k in used],
            "note": "light colour and camera white balance cannot be told apart from one chart "
                    "image; the colour is given in the camera's native channels"}
