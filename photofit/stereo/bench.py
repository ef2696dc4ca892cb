"""``photofit bench stereo``: photometric stereo's speed and accuracy against Woodham's plain
least squares in numpy, in the same process, on a synthetic set of the glossy capsule.

The set: ``samples/meshes/capsule.obj`` (shipped as ``photofit/bench/capsule.obj``) rendered by
the scanline shader at 612x512 under photofit's spread of lights, framed to cover about 15,000
pixels, Phong material (kd 0.7, ks 0.4, n 50), through a 16-bit sensor with shot and read noise.
Each row: the median wall time of the estimator alone (images already in memory), its ratio to
the plain baseline ``numpy.linalg.lstsq(L, J.T)``, the peak memory it allocated (tracemalloc),
and the mean angle error against the G-buffer's normals.
"""

from __future__ import annotations

import os
import time
import tracemalloc
from typing import Any

import numpy as np

from ..model import Light, Material
from ..raster import render
from ..synth.capture import exact_normals
from ..synth.lightset import spread_lights
from ..synth.scene import mesh_scene, pose_matrix
from ..synth.sensor import Sensor
from . import angular_errors, estimate_normals
from .lambert import grey_observations

__all__ = ["make_set", "run_stereo_benchmark", "format_table"]

#: Margin of the framing that makes the capsule cover about 15,000 pixels of 612x512.
FRAMING_MARGIN = 2.75


def make_set(
    lights: int = 96, width: int = 612, height: int = 512, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(values (K, P, 3) float32, truth (P, 3), directions, intensities)."""
    material = Material(
        kd=0.7, ka=0.0, ks=0.4, shininess=50.0, surface_colour=np.array([0.9, 0.6, 0.4])
    )
    mesh = os.path.join(os.path.dirname(os.path.dirname(__file__)), "bench", "capsule.obj")
    scene = mesh_scene(
        mesh,
        material,
        Light(ambient=np.zeros(3)),
        width,
        height,
        pose=pose_matrix((70, 0, 30)),
        margin=FRAMING_MARGIN,
    )
    directions, intensities = spread_lights(lights, seed=seed + 3)
    intensities = 0.8 * intensities
    sensor = Sensor(bit_depth=16, full_well=20000, read_noise=5)
    rng = np.random.default_rng(seed)
    mask, stack = None, []
    for direction, intensity in zip(directions, intensities, strict=True):
        frame = render(
            scene.mesh,
            scene.camera,
            material,
            Light(direction=direction, colour=intensity, ambient=np.zeros(3)),
            "phong",
        )
        mask = frame.mask
        stack.append((sensor.capture(frame.image, rng)[mask] / 65535.0).astype(np.float32))
    truth = exact_normals(scene)[mask].astype(np.float64)
    return np.stack(stack), truth, directions, intensities


def _measure(call, repeats):
    times, peak, result = [], 0, None
    for _ in range(repeats):
        tracemalloc.start()
        start = time.perf_counter()
        result = call()
        times.append(time.perf_counter() - start)
        peak = max(peak, tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    return float(np.median(times)), peak / 2**20, result


def run_stereo_benchmark(
    lights: int = 96, width: int = 612, height: int = 512, repeats: int = 3, refine: bool = True
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Rows of ``{"name", "time_s", "ratio", "peak_mib", "mean_error_deg"}``, and the set's
    ``{"images", "pixels"}``."""
    values, truth, directions, intensities = make_set(lights, width, height)
    estimate_normals(values[:, :64], directions, intensities, method="refined")  # JIT warm-up

    def plain():
        grey, _ = grey_observations(values, intensities)
        b = np.linalg.lstsq(directions, grey.T, rcond=None)[0].T
        return b / np.linalg.norm(b, axis=1, keepdims=True)

    rows = []
    base_s, peak, normals = _measure(plain, repeats)
    rows.append(
        {
            "name": "numpy lstsq (Woodham, plain)",
            "time_s": base_s,
            "ratio": 1.0,
            "peak_mib": peak,
            "mean_error_deg": float(np.mean(angular_errors(normals, truth))),
        }
    )
    methods = ["woodham", "robust"] + (["refined"] if refine else [])
    for method in methods:
        seconds, peak, result = _measure(
            lambda m=method: estimate_normals(values, directions, intensities, method=m),
            repeats if method != "refined" else 1,
        )
        error = float(np.mean(angular_errors(result["estimate"].normals, truth)))
        rows.append(
            {
                "name": f"photofit {method}",
                "time_s": seconds,
                "ratio": seconds / base_s,
                "peak_mib": peak,
                "mean_error_deg": error,
            }
        )
    return rows, {
        "images": int(values.shape[0]),
        "pixels": int(values.shape[1]),
        "size": f"{width}x{height}",
        "cpus": os.cpu_count(),
    }


def format_table(rows: list[dict[str, Any]], info: dict[str, Any]) -> str:
    """A Markdown table of the rows."""
    lines = [
        f"{info['images']} images of {info['size']}, {info['pixels']:,} object pixels, "
        f"{info['cpus']} CPUs",
        "",
        "| estimator | time (s) | / numpy lstsq | peak memory (MiB) | mean error (°) |",
        "|---|---:|---:|---:|---:|",
    ]
    for row in rows:
        lines.append(
            f"| {row['name']} | {row['time_s']:.3f} | {row['ratio']:.1f} | "
            f"{row['peak_mib']:.0f} | {row['mean_error_deg']:.3f} |"
        )
    return "\n".join(lines)
