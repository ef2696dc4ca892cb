"""The report's figures, drawn with matplotlib's Agg backend and returned as PNG bytes.

* :func:`comparison_figure` — capture | re-render | signed error, one row per shading mode;
* :func:`cosine_figure` — the capture's values against :math:`\\cos\\alpha = L \\cdot N` with
  the fitted diffuse line, and what is left against the highlight's cosine with the fitted lobe;
* :func:`highlight_figure` — the highlight region enlarged, in the capture and in each mode.

Images are shown sRGB-encoded (as a screen would show the linear values); errors and plotted
values are linear. Nothing here computes the model: the curves are the fit's own values at the
capture's pixels (:mod:`photofit.report.rerender`).
"""

from __future__ import annotations

import io

import numpy as np

__all__ = ["LUMINANCE", "MODE_NAMES", "luminance", "display", "comparison_figure", "cosine_figure",
           "highlight_figure"]

#: Rec. 709 / sRGB luminance weights of linear R, G, B.
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
_CHANNELS = (("R", "#d62728"), ("G", "#2ca02c"), ("B", "#1f77b4"))
#: How the shading modes are written in figures and the page.
MODE_NAMES = {"flat": "flat", "gouraud": "Gouraud", "phong": "Phong"}


def luminance(rgb):
    """Relative luminance :math:`Y = 0.2126 R + 0.7152 G + 0.0722 B` of linear RGB."""
    return np.asarray(rgb, float) @ LUMINANCE


def display(linear):
    """Linear RGB as sRGB-encoded values in [0, 1], for showing."""
    from ..calibrate.tone import srgb_encode

    return srgb_encode(linear)


def _figure(width_in, height_in):
    from matplotlib.figure import Figure

    # a Figure without pyplot: no global state, and the Agg canvas draws it
    return Figure(figsize=(width_in, height_in), dpi=100, layout="constrained")


def _png(figure):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(figure)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=100, metadata={"Software": None})
    return buffer.getvalue()


def _bounds(mask, margin=4):
    """Row and column slices of the mask's bounding box, grown by ``margin`` pixels."""
    rows, cols = np.nonzero(mask)
    height, width = mask.shape
    return (slice(max(rows.min() - margin, 0), min(rows.max() + margin + 1, height)),
            slice(max(cols.min() - margin, 0), min(cols.max() + margin + 1, width)))


def comparison_figure(capture, renders, mask, limit=None):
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
    errors = {mode: np.where(mask, luminance(image) - luminance(capture), np.nan)[box]
              for mode, image in renders.items()}
    if limit is None:
        limit = max(float(np.nanpercentile(np.abs(e), 99.5)) for e in errors.values())
    limit = max(limit, 1e-6)
    figure = _figure(9.0, 2.9 * len(renders))
    axes = figure.subplots(len(renders), 3, squeeze=False)
    for row, (mode, image) in enumerate(renders.items()):
        left, middle, right = axes[row]
        left.imshow(display(capture[box]), interpolation="nearest")
        left.set_title("capture")
        middle.imshow(display(image[box]), interpolation="nearest")
        name = MODE_NAMES.get(mode, mode)
        middle.set_title(f"{name} re-render")
        shown = right.imshow(errors[mode], cmap="RdBu_r", vmin=-limit, vmax=limit,
                             interpolation="nearest")
        right.set_title(f"{name}: ΔY, re-render − capture")
        figure.colorbar(shown, ax=right, shrink=0.85, label="linear luminance")
        for axis in axes[row]:
            axis.set_xticks([])
            axis.set_yticks([])
    return _png(figure)


def cosine_figure(values, cos_alpha, diffuse_part, highlight=None, seed=0, points=4000,
                  kept=None):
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
    figure = _figure(5.2 * panels, 4.0)
    axes = figure.subplots(1, panels, squeeze=False)[0]
    order = np.argsort(cos_alpha)
    for c, (name, colour) in enumerate(_CHANNELS):
        axes[0].scatter(cos_alpha[shown], values[shown, c], s=2, color=colour, alpha=0.25,
                        linewidths=0)
        axes[0].plot(cos_alpha[order], diffuse_part[order, c], color=colour, lw=1.5,
                     label=f"{name}: fitted ρ max(cos α, 0) + α")
    axes[0].set_xlabel("cos α = L·N (fitted L)")
    axes[0].set_ylabel("linear capture value")
    axes[0].set_title("diffuse: value against cos α")
    axes[0].legend(fontsize=7, loc="upper left")
    if highlight is not None:
        cos_beta, specular_part, label = highlight
        lit = cos_beta > 0
        order = np.flatnonzero(lit)[np.argsort(cos_beta[lit])]
        rest = values - diffuse_part
        points_lit = shown[lit[shown]]
        for c, (name, colour) in enumerate(_CHANNELS):
            axes[1].scatter(cos_beta[points_lit], rest[points_lit, c], s=2, color=colour,
                            alpha=0.25, linewidths=0)
            axes[1].plot(cos_beta[order], specular_part[order, c], color=colour, lw=1.5,
                         label=f"{name}: fitted σ max(cos β, 0)^n")
        axes[1].set_xlabel(label)
        axes[1].set_ylabel("capture − fitted diffuse and ambient")
        axes[1].set_title("highlight: what is left against cos β")
        axes[1].legend(fontsize=7, loc="upper left")
    return _png(figure)


def highlight_figure(capture, renders, centre, half_size):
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
    box = (slice(max(row - half_size, 0), min(row + half_size + 1, height)),
           slice(max(col - half_size, 0), min(col + half_size + 1, width)))
    panels = {"capture": capture,
              **{MODE_NAMES.get(mode, mode): image for mode, image in renders.items()}}
    figure = _figure(2.6 * len(panels), 2.9)
    axes = figure.subplots(1, len(panels), squeeze=False)[0]
    for axis, (name, image) in zip(axes, panels.items(), strict=True):
        axis.imshow(display(image[box]), interpolation="nearest")
        axis.set_title(name)
        axis.set_xticks([])
        axis.set_yticks([])
    return _png(figure)
