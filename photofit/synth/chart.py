"""A ColorChecker chart in the frame, from colour-science's measured reflectance spectra.

Each of the 24 patches' reflectance spectrum ("ColorChecker N Ohta") is integrated under CIE
illuminant D65 to XYZ and converted to linear sRGB: the patch's albedo. In the scene the chart is
a flat Lambertian card facing the camera, lit by the scene's light: its radiance is
``albedo * (I_i max(L.z, 0) + I_a)`` (the notes' Lambert model with k_d = k_a = 1 and normal +z).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..calibrate.reference import chart_albedos
from ..model import Light, Material, shade

__all__ = ["CHART_ROWS", "CHART_COLUMNS", "chart_albedos", "draw_chart"]

CHART_ROWS, CHART_COLUMNS = 4, 6
CHART_BODY_ALBEDO = 0.03  # the black card between the patches


def draw_chart(radiance: np.ndarray, mask: np.ndarray, light: Light) -> dict[str, Any] | None:
    """Paint the chart into the image where the object is not, in the largest free corner.

    Parameters
    ----------
    radiance : (H, W, 3) float array
        Modified in place.
    mask : (H, W) float or bool array
        Object coverage; the chart is placed where it is zero.
    light : photofit.model.Light

    Returns
    -------
    dict or None
        JSON-ready truth: the chart's corners and each patch's box (pixels, [x0, y0, x1, y1]),
        name and linear albedo; None when no corner is free.
    """
    height, width = mask.shape
    chart_w = int(width * 0.36)
    chart_h = int(chart_w * CHART_ROWS / CHART_COLUMNS)
    pad = max(2, width // 64)
    occupied = np.asarray(mask) > 0
    for x0, y0 in (
        (width - chart_w - pad, height - chart_h - pad),
        (pad, height - chart_h - pad),
        (width - chart_w - pad, pad),
        (pad, pad),
    ):
        if x0 >= 0 and y0 >= 0 and not occupied[y0 : y0 + chart_h, x0 : x0 + chart_w].any():
            break
    else:
        return None
    albedos, names = chart_albedos()
    lit = shade(np.array([0.0, 0.0, 1.0]), None, Material(kd=1.0, ka=1.0, ks=0.0), light)
    radiance[y0 : y0 + chart_h, x0 : x0 + chart_w] = CHART_BODY_ALBEDO * lit
    cell_w, cell_h = chart_w / CHART_COLUMNS, chart_h / CHART_ROWS
    gap = 0.15
    patches = []
    for k, (albedo, name) in enumerate(zip(albedos, names, strict=True)):
        row, col = divmod(k, CHART_COLUMNS)
        px0 = int(round(x0 + (col + gap) * cell_w))
        px1 = int(round(x0 + (col + 1 - gap) * cell_w))
        py0 = int(round(y0 + (row + gap) * cell_h))
        py1 = int(round(y0 + (row + 1 - gap) * cell_h))
        radiance[py0:py1, px0:px1] = albedo * lit
        patches.append(
            {
                "name": name,
                "box_px": [px0, py0, px1, py1],
                "albedo_linear_srgb": [float(a) for a in albedo],
            }
        )
    return {
        "kind": "ColorChecker N Ohta",
        "illuminant": "D65",
        "corners_px": [
            [x0, y0],
            [x0 + chart_w, y0],
            [x0 + chart_w, y0 + chart_h],
            [x0, y0 + chart_h],
        ],
        "patches": patches,
    }
