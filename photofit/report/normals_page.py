"""The report of a photometric-stereo run (``photofit normals --report``): one HTML page.

* the normal map (:math:`(n+1)/2` as RGB), the albedo, the angular standard error and, when the
  folder has a ground truth, the angular error against it;
* the object re-rendered by the scanline shader in flat, Gouraud and Phong shading beside one
  capture of the set: the mesh is the integrated depth (``depth.ply``) with the estimated
  normals as its vertex normals, the material the estimate's (median RGB albedo, the shared
  lobe of the refinement), under that capture's light.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..model import Light, Material
from ..raster import render
from ..stereo.integrate import normal_map_mesh
from .canvas import diverging, panel_grid
from .figures import _bounds, _scale, display

__all__ = ["normals_report_html", "rerender_depth_mesh"]


def rerender_depth_mesh(
    result: dict[str, Any],
    direction: ArrayLike,
    intensity: ArrayLike,
    modes: Sequence[str] = ("flat", "gouraud", "phong"),
) -> dict[str, np.ndarray]:
    """The depth mesh re-rendered under one light: ``{mode: (H, W, 3) linear image}``."""
    camera, mask = result["camera"], result["mask"]
    mesh = normal_map_mesh(result["normals"], mask, camera, result["depth"])
    albedo = np.median(result["albedo"][mask], axis=0)
    strength = result["summary"].get("material", {})
    kd = float(np.max(albedo)) if np.max(albedo) > 0 else 1.0
    material = Material(
        kd=kd,
        ka=0.0,
        ks=float(strength.get("specular", 0.0)),
        shininess=float(strength.get("shininess", 20.0)),
        surface_colour=albedo / kd,
    )
    light = Light(
        direction=np.asarray(direction, float),
        colour=np.asarray(intensity, float),
        ambient=np.zeros(3),
    )
    return {mode: render(mesh, camera, material, light, mode).image for mode in modes}


def _error_colours(values, limit):
    """Angles in [0, limit] as white (0) to red (limit); NaN grey."""
    colours = diverging(np.clip(values, 0, limit), limit)
    return np.where(np.isfinite(values)[..., None], colours, 0.85)


def normals_report_html(
    result: dict[str, Any],
    capture: np.ndarray,
    index: int,
    direction: ArrayLike,
    intensity: ArrayLike,
    ground_truth: np.ndarray | None = None,
) -> str:
    """The page, as a string.

    Parameters
    ----------
    result : dict
        :func:`photofit.pipeline.normals.normals_from_folder`'s result (with a depth map).
    capture : (H, W, 3) array
        One image of the set, linear.
    index : int
        Its number in the set (for the caption).
    direction, intensity : (3,) arrays
        Its light.
    ground_truth : (H, W) array, optional
        Angular error map (degrees) against the folder's ground truth, NaN off the object.
    """
    mask = result["mask"]
    rows, cols = _bounds(mask)
    crop = (rows, cols)
    scale = _scale(max(mask[crop].shape), 256)
    normals = np.where(mask[..., None], (result["normals"] + 1) / 2, 1.0)
    top = float(np.percentile(result["albedo"][mask], 99.5))  # a few outliers do not dim it
    albedo = np.clip(result["albedo"] / max(top, 1e-12), 0, 1)
    std = result["std_deg"]
    std_limit = float(np.nanpercentile(std, 95)) if np.isfinite(std).any() else 1.0
    maps = [
        ("normals (n+1)/2", normals[crop]),
        ("albedo", display(np.where(mask[..., None], albedo, 1.0))[crop]),
        (f"angular s.e. (0-{std_limit:.2g}°)", _error_colours(std, std_limit)[crop]),
    ]
    if ground_truth is not None:
        limit = float(np.nanpercentile(ground_truth, 95)) or 1.0
        maps.append((f"error vs truth (0-{limit:.2g}°)", _error_colours(ground_truth, limit)[crop]))
    panels = [maps]
    if result["depth"] is not None:
        renders = rerender_depth_mesh(result, direction, intensity)
        peak = max(float(np.max(capture[mask])), 1e-12)
        shown = [(f"capture {index + 1}", display(np.clip(capture / peak, 0, 1))[crop])]
        shown += [
            (name, display(np.clip(image / peak, 0, 1))[crop])
            for name, image in zip(("flat", "Gouraud", "Phong"), renders.values(), strict=True)
        ]
        panels.append(shown)
    png = panel_grid(panels, scale=scale)
    summary = result["summary"]
    table = "".join(
        f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>"
        for k, v in _rows(summary)
    )
    image = base64.b64encode(png).decode("ascii")
    return (
        "<!doctype html><html><head><meta charset=utf-8><title>photofit normals</title>"
        "<style>body{font-family:system-ui,sans-serif;max-width:64rem;margin:2rem auto;"
        "padding:0 1rem;color:#222}table{border-collapse:collapse}th,td{border:1px solid "
        "#ccc;padding:.25rem .6rem;text-align:left}figure img{max-width:100%}"
        "figcaption{color:#555}</style></head><body>"
        f"<h1>Photometric stereo: {html.escape(str(summary['folder']))}</h1>"
        f"<table>{table}</table><figure><img alt='normal map, albedo, errors, re-renders' "
        f"src='data:image/png;base64,{image}'><figcaption>Top: the estimated normals, the "
        "albedo (sRGB), the angular standard error and, with a ground truth, the angular "
        "error against it. Bottom: one capture of the set and the integrated depth mesh "
        "(estimated normals as its vertex normals, the estimated material) re-rendered "
        "under the same light by photofit's scanline shader in flat, Gouraud and Phong "
        "shading; all shown on the capture's scale.</figcaption></figure></body></html>"
    )


def _rows(summary):
    yield (
        "method",
        f"{summary['method']} ({summary['images']} images, {summary['pixels']:,} pixels)",
    )
    std = summary["angle_std_deg"]
    yield "angular standard error", f"median {std['median']:.3g}°, 90th pct. {std['p90']:.3g}°"
    error = summary.get("angular_error_deg")
    if error:
        yield (
            f"error vs {error['against']}",
            (
                f"mean {error['mean']:.3f}°, median "
                f"{error['median']:.3f}°, 90th pct. "
                f"{error['p90']:.3f}°"
            ),
        )
    material = summary.get("material")
    if material:
        yield (
            "shared lobe",
            (
                f"{material['lobe']}: specular {material['specular']:.4f}, "
                f"n {material['shininess']:.2f}"
            ),
        )
    yield "time", f"{summary['time_s']['total']:.1f} s"
