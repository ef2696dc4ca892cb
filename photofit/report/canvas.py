"""Figures drawn straight into pixels with Pillow: image panels with titles, a colour bar, and
scatter/line plots with axes. The report's figures need no more than that, and matplotlib's
figure machinery (import, layout, Agg) cost about a second for the three of them.

Everything here takes sRGB-encoded ``(H, W, 3)`` float images in [0, 1] or 8-bit colours and
returns PNG bytes; no model, no metric.
"""

from __future__ import annotations

import functools
import importlib.util
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from PIL import Image

__all__ = ["diverging", "Canvas", "panel_grid", "png_bytes", "Plot"]

#: ColorBrewer's RdBu, reversed (blue for negative, red for positive): 11 anchors.
_RDBU_R = (
    np.array(
        [
            [5, 48, 97],
            [33, 102, 172],
            [67, 147, 195],
            [146, 197, 222],
            [209, 229, 240],
            [247, 247, 247],
            [253, 219, 199],
            [244, 165, 130],
            [214, 96, 77],
            [178, 24, 43],
            [103, 0, 31],
        ],
        float,
    )
    / 255.0
)
WHITE = (255, 255, 255)
INK = (34, 34, 34)
GREY = (150, 150, 150)


def diverging(values: ArrayLike, limit: float) -> np.ndarray:
    """``values`` in [-limit, limit] as RdBu_r colours, (..., 3) floats in [0, 1]; NaN white."""
    t = np.clip((np.asarray(values, float) / limit + 1.0) / 2.0, 0.0, 1.0)
    t = np.where(np.isfinite(t), t, 0.5)
    position = t * (len(_RDBU_R) - 1)
    low = np.minimum(position.astype(int), len(_RDBU_R) - 2)
    frac = (position - low)[..., None]
    colours = _RDBU_R[low] * (1.0 - frac) + _RDBU_R[low + 1] * frac
    return np.where(np.isfinite(np.asarray(values, float))[..., None], colours, 1.0)


def _font_file():
    """DejaVu Sans (Greek letters, minus signs), the copy matplotlib ships (found without
    importing matplotlib), or None."""
    spec = importlib.util.find_spec("matplotlib")
    for folder in list(spec.submodule_search_locations or []) if spec else []:
        path = os.path.join(folder, "mpl-data", "fonts", "ttf", "DejaVuSans.ttf")
        if os.path.isfile(path):
            return path
    return None


@functools.lru_cache(maxsize=4)
def _font(size):
    from PIL import ImageFont  # start-up cost: Pillow loads only to draw

    path = _font_file()
    return ImageFont.truetype(path, size) if path else ImageFont.load_default(size=size)


def _to8(image):
    return (np.clip(np.asarray(image, float), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def png_bytes(pil_image: Image.Image) -> bytes:
    """The image encoded as PNG (no metadata: the same pixels give the same bytes), by OpenCV's
    libpng with run-length deflate: three times faster than Pillow's default for a 20% larger
    file (0.1 s against 0.3-0.5 s for the comparison figure)."""
    import cv2  # start-up cost: OpenCV loads only when used

    rgb = np.asarray(pil_image.convert("RGB"))
    ok, encoded = cv2.imencode(
        ".png",
        np.ascontiguousarray(rgb[..., ::-1]),
        [cv2.IMWRITE_PNG_COMPRESSION, 3, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE],
    )
    if not ok:
        raise RuntimeError("OpenCV could not encode a report figure")
    return encoded.tobytes()


class Canvas:
    """A white RGB image to paste panels on and write text into."""

    def __init__(self, width: float, height: float) -> None:
        from PIL import Image, ImageDraw  # start-up cost: Pillow loads only to draw

        self.image = Image.new("RGB", (int(width), int(height)), WHITE)
        self.draw = ImageDraw.Draw(self.image)

    def text(
        self,
        xy: tuple[float, float],
        text: str,
        size: int = 13,
        anchor: str = "la",
        fill: tuple[int, int, int] = INK,
    ) -> None:
        self.draw.text(xy, text, font=_font(size), anchor=anchor, fill=fill)

    def paste(self, image: np.ndarray, xy: tuple[float, float], scale: int = 1) -> tuple[int, int]:
        """Paste an ``(H, W, 3)`` image in [0, 1], enlarged ``scale`` times (nearest)."""
        from PIL import Image  # start-up cost: Pillow loads only to draw

        tile = Image.fromarray(_to8(image), "RGB")
        if scale != 1:
            tile = tile.resize((tile.width * scale, tile.height * scale), Image.Resampling.NEAREST)
        self.image.paste(tile, (int(xy[0]), int(xy[1])))
        return tile.size

    def png(self) -> bytes:
        return png_bytes(self.image)


def panel_grid(
    rows: Sequence[Sequence[tuple[str, np.ndarray]]],
    scale: int = 1,
    colour_bars: Sequence[tuple[float, str] | None] | None = None,
    pad: int = 8,
    title_px: int = 20,
) -> bytes:
    """Image panels in a grid, each with its title above it.

    Parameters
    ----------
    rows : list of list of (str, (H, W, 3) array)
        Titles and sRGB images in [0, 1]; every panel of the grid the same size.
    scale : int
        Enlargement of every panel (nearest neighbour).
    colour_bars : list of (limit, label) or None, optional
        Per row, a diverging colour bar from ``-limit`` to ``limit`` right of the row.

    Returns
    -------
    bytes
        PNG.
    """
    height, width = rows[0][0][1].shape[:2]
    width, height = width * scale, height * scale
    bar = 70 if colour_bars else 0
    columns = max(len(r) for r in rows)
    canvas = Canvas(
        pad + columns * (width + pad) + bar, pad + len(rows) * (height + title_px + pad)
    )
    for r, panels in enumerate(rows):
        top = pad + r * (height + title_px + pad)
        for c, (title, image) in enumerate(panels):
            left = pad + c * (width + pad)
            canvas.text((left + width / 2, top + title_px - 5), title, anchor="ms")
            canvas.paste(image, (left, top + title_px), scale)
        bar_of_row = colour_bars[r] if colour_bars else None
        if bar_of_row is not None:
            limit, label = bar_of_row
            left = pad + columns * (width + pad)
            steps = np.linspace(limit, -limit, height)[:, None] * np.ones((1, 12))
            canvas.paste(diverging(steps, limit), (left, top + title_px))
            for value, y in ((limit, 0), (0.0, height / 2), (-limit, height)):
                canvas.text((left + 15, top + title_px + y), f"{value:+.2g}", size=11, anchor="lm")
            canvas.text((left, top + title_px - 5), label, size=11, anchor="ls")
    return canvas.png()


def _ticks(low, high, count=5):
    """Round tick values covering [low, high]."""
    span = high - low if high > low else 1.0
    raw = span / count
    magnitude = 10.0 ** np.floor(np.log10(raw))
    step = next(m * magnitude for m in (1, 2, 2.5, 5, 10) if m * magnitude >= raw)
    first = np.ceil(low / step) * step
    values = np.arange(first, high + step * 1e-6, step)
    return [0.0 if abs(v) < step * 1e-9 else float(v) for v in values]


class Plot:
    """One axes box of a figure: points and lines in data coordinates, ticks and labels.

    Parameters
    ----------
    canvas : Canvas
    box : (left, top, width, height)
        The plotting area in pixels.
    x_range, y_range : (float, float)
    """

    def __init__(
        self,
        canvas: Canvas,
        box: tuple[float, float, float, float],
        x_range: tuple[float, float],
        y_range: tuple[float, float],
    ) -> None:
        self.canvas, self.box = canvas, box
        self.x_range = x_range if x_range[1] > x_range[0] else (x_range[0], x_range[0] + 1)
        self.y_range = y_range if y_range[1] > y_range[0] else (y_range[0], y_range[0] + 1)

    def _pixels(self, x, y):
        left, top, width, height = self.box
        px = left + (np.asarray(x, float) - self.x_range[0]) / np.ptp(self.x_range) * width
        py = top + height - (np.asarray(y, float) - self.y_range[0]) / np.ptp(self.y_range) * height
        return px, py

    def points(self, x: ArrayLike, y: ArrayLike, colour: Any, alpha: float = 0.3) -> None:
        """Dots of one pixel's size blended over what is there (``alpha``)."""
        px, py = self._pixels(x, y)
        inside = np.isfinite(px) & np.isfinite(py)
        pixels = np.asarray(self.canvas.image).copy()
        cols = np.clip(px[inside].astype(int), 0, pixels.shape[1] - 1)
        rows = np.clip(py[inside].astype(int), 0, pixels.shape[0] - 1)
        for dr, dc in ((0, 0), (0, 1), (1, 0), (1, 1)):  # 2x2 dots
            r = np.clip(rows + dr, 0, pixels.shape[0] - 1)
            c = np.clip(cols + dc, 0, pixels.shape[1] - 1)
            pixels[r, c] = (pixels[r, c] * (1 - alpha) + np.asarray(colour) * alpha).astype(
                np.uint8
            )
        from PIL import Image  # start-up cost: Pillow loads only to draw

        self.canvas.image.paste(Image.fromarray(pixels, "RGB"))

    def line(
        self, x: ArrayLike, y: ArrayLike, colour: Any, width: int = 2, points: int = 400
    ) -> None:
        """A polyline through (x, y), thinned to about ``points`` vertices."""
        px, py = self._pixels(x, y)
        keep = np.isfinite(px) & np.isfinite(py)
        px, py = px[keep], py[keep]
        if len(px) > points:
            index = np.linspace(0, len(px) - 1, points).astype(int)
            px, py = px[index], py[index]
        if len(px) >= 2:
            self.canvas.draw.line(
                list(zip(px.tolist(), py.tolist(), strict=True)),
                fill=tuple(colour),
                width=width,
                joint="curve",
            )

    def axes(
        self,
        x_label: str,
        y_label: str,
        title: str,
        legend: Sequence[tuple[str, Any]] = (),
    ) -> None:
        """The frame, ticks, labels, title and a legend of (label, colour)."""
        left, top, width, height = self.box
        c = self.canvas
        c.draw.rectangle([left, top, left + width, top + height], outline=INK)
        for value in _ticks(*self.x_range):
            px, _ = self._pixels(value, self.y_range[0])
            c.draw.line([px, top + height, px, top + height + 4], fill=INK)
            c.text((px, top + height + 6), f"{value:g}", size=11, anchor="mt")
        for value in _ticks(*self.y_range):
            _, py = self._pixels(self.x_range[0], value)
            c.draw.line([left - 4, py, left, py], fill=INK)
            c.text((left - 6, py), f"{value:.3g}", size=11, anchor="rm")
        c.text((left + width / 2, top + height + 22), x_label, anchor="mt")
        c.text((left + width / 2, top - 8), title, anchor="ms")
        from PIL import Image  # start-up cost: Pillow loads only to draw

        label = Canvas(height, 18)
        label.text((height / 2, 9), y_label, anchor="mm")
        c.image.paste(label.image.transpose(Image.Transpose.ROTATE_90), (int(left) - 62, int(top)))
        for k, (name, colour) in enumerate(legend):
            y = top + 10 + 15 * k
            c.draw.line([left + 8, y, left + 26, y], fill=tuple(colour), width=2)
            c.text((left + 30, y), name, size=11, anchor="lm")
