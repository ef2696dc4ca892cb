"""The report's figures, drawn with Pillow (:mod:`photofit.report.canvas`) as PNG bytes.

* :func:`comparison_figure` — capture | re-render | signed error, one row per shading mode;
* :func:`cosine_figure` — the capture's values against :math:`\\cos\\alpha = L \\cdot N` with
  the fitted diffuse line, and what is left against the highlight's cosine with the fitted lobe;
* :func:`highlight_figure` — the highlight region enlarged, in the capture and in each mode.

Images are shown sRGB-encoded (as a screen would show the linear values); errors and plotted
values are linear. Nothing here computes the model: the curves are the fit's own values at the
capture's pixels (:mod:`photofit.report.rerender`).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from .canvas import Canvas, Plot, diverging, panel_grid

__all__ = [
    "LUMINANCE",
    "MODE_NAMES",
    "luminance",
    "display",
    "comparison_figure",
    "cosine_figure",
    "highlight_figure",
]

#: Rec. 709 / sRGB luminance weights of linear R, G, B.
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
_CHANNELS = (("R", "#d62728"), ("G", "#2ca02c"), ("B", "#1f77b4"))
#: How the shading modes are written in figures and the page.
MODE_NAMES = {"flat": "flat", "gouraud": "Gouraud", "phong": "Phong"}


def luminance(rgb: ArrayLike) -> np.ndarray:
    """Relative luminance :math:`Y = 0.2126 R + 0.7152 G + 0.0722 B` of linear RGB."""
    return np.asarray(rgb, float) @ LUMINANCE


def display(linear: ArrayLike) -> np.ndarray:
    """Linear RGB as sRGB-encoded values in [0, 1], for showing."""
    # start-up cost (~0.1 s): the photofit.calibrate package loads only when used
    from ..calibrate.tone import srgb_encode

    return srgb_encode(linear)


_CHANNEL_RGB = {"R": (214, 39, 40), "G": (44, 160, 44), "B": (31, 119, 180)}


def _scale(size, target):
    """A whole enlargement that brings ``size`` pixels near ``target`` (at least 1)."""
    return max(1, min(8, int(target // max(size, 1))))


def _bounds(mask, margin=4):
    """Row and column slices of the mask's bounding box, grown by ``margin`` pixels."""
    rows, cols = np.nonzero(mask)
    height, width = mask.shape
    return (
        slice(max(rows.min() - margin, 0), min(rows.max() + margin + 1, height)),
        slice(max(cols.min() - margin, 0), min(cols.max() + margin + 1, width)),
    )


def comparison_figure(
    capture: np.ndarray,
    renders: Mapping[str, np.ndarray],
    mask: np.ndarray,
    limit: float | None = None,
) -> bytes:
    """Capture | re-render | signed luminance error (re-render minus capture), per mode.

    Parameters
    ----------
    capture : (H, W, 3) array
        Linear capture.
    renders : dict
        Mode name -> (H, W, 3) linear re-render.
    mask : (H, W) bool array
        The pixels compared; the error is blank elsewhere.
    limit : float, optional
        Half-range of the error colour scale (default: the largest 99.5th percentile of
        :math:`|\\Delta Y|` over the modes), the same for every mode.

    Returns
    -------
    bytes
        PNG.
    """
    box = _bounds(mask)
    errors = {
        mode: np.where(mask, luminance(image) - luminance(capture), np.nan)[box]
        for mode, image in renders.items()
    }
    if limit is None:
        limit = max(float(np.nanpercentile(np.abs(e), 99.5)) for e in errors.values())
    limit = max(limit, 1e-6)

    rows, bars = [], []
    shown_capture = display(capture[box])
    for mode, image in renders.items():
        name = MODE_NAMES.get(mode, mode)
        rows.append(
            [
                ("capture", shown_capture),
                (f"{name} re-render", display(image[box])),
                (f"{name}: ΔY, re-render − capture", diverging(errors[mode], limit)),
            ]
        )
        bars.append((limit, "ΔY linear"))
    height, width = shown_capture.shape[:2]
    return panel_grid(rows, _scale(max(height, width), 280), bars)


def cosine_figure(
    values: np.ndarray,
    cos_alpha: np.ndarray,
    diffuse_part: np.ndarray,
    highlight: tuple[np.ndarray, np.ndarray, str] | None = None,
    seed: int = 0,
    points: int = 4000,
    kept: np.ndarray | None = None,
) -> bytes:
    """The capture's values against :math:`\\cos\\alpha`, with the fitted curves.

    Parameters
    ----------
    values : (P, 3) array
        Linear capture values at the object's pixels.
    cos_alpha : (P,) array
        :math:`L \\cdot N` at those pixels, with the fitted L.
    diffuse_part : (P, 3) array
        The fit's :math:`\\rho_c \\max(\\cos\\alpha, 0) + \\alpha_c` at those pixels.
    highlight : tuple, optional
        ``(cos_beta, specular_part, label)``: the highlight's cosine at the pixels (0 where
        :math:`L \\cdot N \\le 0`), the fit's :math:`\\sigma_c \\max(\\cos\\beta, 0)^n`, and the
        axis label. A second panel shows ``values - diffuse_part`` against it.
    seed : int
        Which pixels are drawn as points (a seeded subsample of ``points``).
    kept : (P,) bool array, optional
        The pixels that may be drawn as points (e.g. not clipped); all by default. The fitted
        curves run over every pixel.

    Returns
    -------
    bytes
        PNG.
    """
    rng = np.random.default_rng(seed)
    candidates = np.arange(len(values)) if kept is None else np.flatnonzero(kept)
    shown = rng.choice(candidates, min(points, len(candidates)), replace=False)
    panels = 1 if highlight is None else 2
    canvas = Canvas(520 * panels, 400)
    order = np.argsort(cos_alpha)
    box = (80, 30, 420, 300)

    def y_range(*arrays):
        finite = np.concatenate([np.ravel(a)[np.isfinite(np.ravel(a))] for a in arrays])
        low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        pad = 0.04 * (high - low or 1.0)
        return low - pad, high + pad

    plot = Plot(
        canvas, box, (float(min(cos_alpha.min(), 0.0)), 1.0), y_range(values[shown], diffuse_part)
    )
    for c, (name, _) in enumerate(_CHANNELS):
        plot.points(cos_alpha[shown], values[shown, c], _CHANNEL_RGB[name], alpha=0.25)
    for c, (name, _) in enumerate(_CHANNELS):
        plot.line(cos_alpha[order], diffuse_part[order, c], _CHANNEL_RGB[name])
    plot.axes(
        "cos α = L·N (fitted L)",
        "linear capture value",
        "diffuse: value against cos α",
        [(f"{name}: fitted ρ max(cos α, 0) + α", _CHANNEL_RGB[name]) for name, _ in _CHANNELS],
    )
    if highlight is not None:
        cos_beta, specular_part, label = highlight
        lit = cos_beta > 0
        order = np.flatnonzero(lit)[np.argsort(cos_beta[lit])]
        rest = values - diffuse_part
        points_lit = shown[lit[shown]]
        plot = Plot(
            canvas,
            (box[0] + 520, *box[1:]),
            (0.0, 1.0),
            y_range(rest[points_lit], specular_part[order]),
        )
        for c, (name, _) in enumerate(_CHANNELS):
            plot.points(cos_beta[points_lit], rest[points_lit, c], _CHANNEL_RGB[name], 0.25)
        for c, (name, _) in enumerate(_CHANNELS):
            plot.line(cos_beta[order], specular_part[order, c], _CHANNEL_RGB[name])
        plot.axes(
            label,
            "capture − fitted diffuse and ambient",
            "highlight: what is left against cos β",
            [(f"{name}: fitted σ max(cos β, 0)^n", _CHANNEL_RGB[name]) for name, _ in _CHANNELS],
        )
    return canvas.png()


def highlight_figure(
    capture: np.ndarray,
    renders: Mapping[str, np.ndarray],
    centre: tuple[int, int],
    half_size: int,
) -> bytes:
    """The square of side ``2 half_size + 1`` around ``centre`` (row, col), enlarged.

    The crops share one display scale (sRGB-encoded, clipped at full scale), so a highlight
    that is dimmer in a re-render looks dimmer.

    Returns
    -------
    bytes
        PNG.
    """
    row, col = centre
    height, width = capture.shape[:2]
    box = (
        slice(max(row - half_size, 0), min(row + half_size + 1, height)),
        slice(max(col - half_size, 0), min(col + half_size + 1, width)),
    )
    panels = {
        "capture": capture,
        **{MODE_NAMES.get(mode, mode): image for mode, image in renders.items()},
    }

    shown = [(name, display(image[box])) for name, image in panels.items()]
    return panel_grid([shown], _scale(max(shown[0][1].shape[:2]), 200))
