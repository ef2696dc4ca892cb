r"""Finding a ColorChecker in an image: the patches' sampling regions and their values.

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

The colour correction fitted to the patch values is :mod:`photofit.calibrate.colour`'s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError
from .chart_grid import (
    MIN_UNSATURATED,
    _colour_misfit,
    _fit_grid,
    _grid_points,
    _jacobian,
    _ladder_ok,
    _map,
    _pitch,
    _register,
    _unsaturated,
)
from .reference import (
    CHART_COLUMNS,
    CHART_PATCHES,
    CHART_ROWS,
    NEUTRALS,
    chart_names,
    chart_reference,
)

__all__ = ["SAMPLING_SHRINK", "ChartDetection", "detect_chart", "patch_values"]

#: Fraction of the measured patch half-size kept in the sampling region.
SAMPLING_SHRINK = 0.7
#: Largest RMS misfit (stored units) of the affine map from the reference colours to the
#: found patches' (:func:`_colour_misfit`) for a chart to be accepted. Synthetic captures
#: (four tone curves, exposures 0.3-3, gains, colour matrix, JPEG) give 0.014-0.026; grids of
#: random colours, or of the chart's colours shuffled around its true neutral row, 0.17-0.28.
MAX_COLOUR_MISFIT = 0.1
#: Fewest pixels a sampling region may have.
MIN_REGION_PIXELS = 9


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

    def region_mask(self, index: int, shape: tuple[int, ...]) -> np.ndarray:
        """(H, W) bool mask of the pixels whose centres lie in patch ``index``'s region."""
        rows, cols = _region_pixels(self.regions[index], shape)
        mask = np.zeros(shape[:2], bool)
        mask[rows, cols] = True
        return mask

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {
            "method": self.method,
            "cost": float(self.cost),
            "refined": int(self.refined),
            "corners_px": np.round(self.corners, 3).tolist(),
            "patches": [
                {
                    "name": name,
                    "centre_px": np.round(c, 3).tolist(),
                    "region_px": np.round(r, 3).tolist(),
                }
                for name, c, r in zip(self.names, self.centres, self.regions, strict=True)
            ],
        }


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
    cross = edge[:, 0, None] * (py - start[:, 1, None]) - edge[:, 1, None] * (
        px - start[:, 0, None]
    )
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


def _region_colours(encoded, regions):
    """(24, 3) median stored colour of each sampling region; NaN where a region is empty."""
    colours = np.full((CHART_PATCHES, 3), np.nan)
    for k, quad in enumerate(regions):
        rows, cols = _region_pixels(quad, encoded.shape)
        if rows.size:
            colours[k] = np.median(encoded[rows, cols], axis=0)
    return colours


def detect_chart(image: ArrayLike, where: str = "image") -> ChartDetection:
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
    import cv2  # start-up cost: OpenCV loads only when used

    bgr = _to_bgr8(image, where)
    detector = cv2.mcc.CCheckerDetector_create()  # type: ignore[attr-defined]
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
    corners = _map(
        homography,
        [
            [-0.5, -0.5],
            [CHART_COLUMNS - 0.5, -0.5],
            [CHART_COLUMNS - 0.5, CHART_ROWS - 0.5],
            [-0.5, CHART_ROWS - 0.5],
        ],
    )
    sizes = [_region_pixels(r, encoded.shape)[0].size for r in regions]
    if min(sizes) < MIN_REGION_PIXELS:
        raise PhotofitError(
            f"{where}: no ColorChecker found (a chart too small to sample: "
            f"{min(sizes)} pixels in a patch)"
        )
    colours = _region_colours(encoded, regions)
    if not _ladder_ok(colours[list(NEUTRALS)].mean(axis=1), len(NEUTRALS)):
        raise PhotofitError(f"{where}: no ColorChecker found")
    unsaturated = _unsaturated(colours)
    count = int(np.isfinite(unsaturated).all(axis=1).sum())
    if count < MIN_UNSATURATED:
        raise PhotofitError(
            f"{where}: no ColorChecker found (only {count} of {CHART_PATCHES} "
            f"patches unsaturated, {MIN_UNSATURATED} needed to recognise the "
            f"chart's colours; lower the exposure)"
        )
    if _colour_misfit(unsaturated, chart_reference(None)) > MAX_COLOUR_MISFIT:
        raise PhotofitError(f"{where}: no ColorChecker found")
    return ChartDetection(
        regions, centres, corners, tuple(chart_names()), refined, float(checker.getCost())
    )


def patch_values(
    linear_image: ArrayLike,
    detection: ChartDetection,
    clipped: ArrayLike | None = None,
    trim: float = 0.2,
) -> np.ndarray:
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
            raise PhotofitError(
                f"clipped: shape {clipped.shape} does not match the image's {image.shape[:2]}"
            )
    values = np.full((CHART_PATCHES, 3), np.nan)
    for k, quad in enumerate(detection.regions):
        rows, cols = _region_pixels(quad, image.shape)
        if rows.size == 0 or (clipped is not None and clipped[rows, cols].any()):
            continue
        samples = np.sort(image[rows, cols], axis=0)
        cut = int(np.floor(trim * samples.shape[0]))
        values[k] = samples[cut : samples.shape[0] - cut].mean(axis=0)
    return values
