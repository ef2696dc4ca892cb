"""Rendering speed: photofit's scanline shader against pyrender offscreen, in the same run.

The scene is the same for both renderers: an icosphere (81,920 faces by default) filling an
orthographic view, one directional light, smooth normals. pyrender renders with its own
metallic-roughness shader on Mesa's software OpenGL (EGL, llvmpipe) and reads back colour and
depth; photofit projects, rasterizes (face index, barycentrics, depth) and shades. Times are
medians over repeats after one warm-up frame; the ratio is photofit's time over pyrender's, so
below 1 means photofit is faster. Machines here are shared, so only ratios measured in one run
are compared.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

__all__ = ["SpeedRow", "run_speed_benchmark", "format_table", "cold_start_report", "BENCH_SCENE"]

BENCH_SCENE = {
    "subdivisions": 6,
    "material": {
        "kd": 0.7,
        "ka": 0.1,
        "ks": 0.4,
        "shininess": 30.0,
        "surface_colour": [0.9, 0.6, 0.3],
    },
    "light_direction": [0.3, 0.5, 0.8],
}


@dataclass(frozen=True)
class SpeedRow:
    """One row of the speed table (times in milliseconds)."""

    size: int
    shading: str
    faces: int
    scanline_ms: float
    pyrender_ms: float

    @property
    def ratio(self) -> float:
        return self.scanline_ms / self.pyrender_ms


def _median_ms(function, repeats):
    function()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e3)


def _scene(size, subdivisions):
    from ..camera import OrthographicCamera, look_at  # start-up cost: loads the numba kernels
    from ..mesh import icosphere  # start-up cost: loads the numba kernels
    from ..model import Light, Material  # start-up cost: loads the numba kernels

    mesh = icosphere(subdivisions)
    camera = OrthographicCamera.fit_extent(size, size, 1.1, pose=look_at([0.0, 0.0, 3.0]))
    material = Material(**BENCH_SCENE["material"])
    light = Light(direction=BENCH_SCENE["light_direction"])
    return mesh, camera, material, light


def run_speed_benchmark(
    sizes: Sequence[int] = (256, 512, 1024),
    modes: Sequence[str] = ("flat", "gouraud", "phong"),
    repeats: int = 7,
    subdivisions: int = 6,
    on_row: Callable[[SpeedRow], None] | None = None,
) -> tuple[list[SpeedRow], dict[str, Any]]:
    """Time both renderers on the same scenes.

    Parameters
    ----------
    sizes : sequence of int
        Square image sizes.
    modes : sequence of str
        photofit shading modes (pyrender is timed once per size).
    repeats : int
    subdivisions : int
        Icosphere subdivisions (6 gives 81,920 faces).
    on_row : callable, optional
        Called with each :class:`SpeedRow` as soon as it is measured.

    Returns
    -------
    rows : list of SpeedRow
    jit : dict
        ``first_call_ms`` (first render minus the steady-state time) and numba cache
        ``hits``/``misses`` of the rasterizer's kernels in this process.
    """
    from ..raster import FrameBuffers, render  # start-up cost: loads the numba kernels

    # start-up cost: loads the numba kernels
    from ..raster.scanline import interpolate_kernel, rasterize_kernel

    # start-up cost: loads the numba kernels
    from ..synth.offscreen import offscreen_renderer, pyrender_scene

    rows = []
    jit: dict[str, Any] = {}
    for size in sizes:
        mesh, camera, material, light = _scene(size, subdivisions)
        buffers = FrameBuffers(size, size)
        if not jit:
            start = time.perf_counter()
            render(mesh, camera, material, light, "phong", buffers=buffers)
            first = (time.perf_counter() - start) * 1e3
            steady = _median_ms(
                partial(render, mesh, camera, material, light, "phong", buffers=buffers), 3
            )
            kernels = (rasterize_kernel, interpolate_kernel)
            jit = {
                "first_call_ms": first - steady,
                "hits": sum(sum(k.stats.cache_hits.values()) for k in kernels),
                "misses": sum(sum(k.stats.cache_misses.values()) for k in kernels),
            }
        with offscreen_renderer(size, size) as gl:
            scene = pyrender_scene(mesh, camera, light)
            pyrender_ms = _median_ms(partial(gl.render, scene), repeats)
        for mode in modes:
            scanline_ms = _median_ms(
                partial(render, mesh, camera, material, light, mode, buffers=buffers), repeats
            )
            row = SpeedRow(size, mode, len(mesh.faces), scanline_ms, pyrender_ms)
            rows.append(row)
            if on_row is not None:
                on_row(row)
    return rows, jit


def format_table(rows: Sequence[SpeedRow]) -> str:
    """A Markdown table of the rows."""
    lines = [
        "| size | faces | shading | scanline ms | pyrender ms | ratio |",
        "|---:|---:|---|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r.size}² | {r.faces:,} | {r.shading} | {r.scanline_ms:.1f} | "
            f"{r.pyrender_ms:.1f} | {r.ratio:.2f}× |"
        )
    return "\n".join(lines)


_COLD_START = """
import json, time
import trimesh  # builds the test mesh; its import is not the renderer's start-up
start = time.perf_counter()
from photofit.raster import render
from photofit.raster.scanline import interpolate_kernel, rasterize_kernel
imported = time.perf_counter()
from photofit.bench.speed import _scene
mesh, camera, material, light = _scene(64, 2)
scene_ready = time.perf_counter()
render(mesh, camera, material, light, "phong")
done = time.perf_counter()
kernels = (rasterize_kernel, interpolate_kernel)
print(json.dumps({"import_ms": (imported - start) * 1e3,
                  "first_render_ms": (done - scene_ready) * 1e3,
                  "hits": sum(sum(k.stats.cache_hits.values()) for k in kernels),
                  "misses": sum(sum(k.stats.cache_misses.values()) for k in kernels)}))
"""


def cold_start_report() -> dict[str, Any]:
    """Import and first-render cost of a new Python process (it loads the numba cache)."""
    result = subprocess.run(
        [sys.executable, "-c", _COLD_START], capture_output=True, text=True, check=True
    )
    return json.loads(result.stdout.strip().splitlines()[-1])
