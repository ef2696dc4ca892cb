"""Fitting speed: photofit's fitter against a naive joint nonlinear fit, in the same run.

The capture is a 512x512 orthographic sphere (about 170k object pixels) rendered with the
notes' model by the scanline shader, plus seeded Gaussian noise (sigma = 0.005). photofit's
Lambert fit (closed form and robust refinement) and Phong fit (Lambert start, shininess grid,
Levenberg-Marquardt with the analytic Jacobian) are timed against
``scipy.optimize.least_squares`` over all eleven parameters jointly with its default
finite-difference Jacobian, started from a generic guess (light toward the camera, n = 10).
Both accuracies are printed, and for Phong and GGX the median CPU time of the process beside
the wall time (on a loaded machine the wall time includes the time other processes held the
core). A Cook-Torrance row (:data:`MICROFACET`: GGX, alpha 0.1, the
rough-coated diffuse, rendered by the scanline shader with the registry's lobes) times
``fit_surface(model="ggx")`` on the same sphere. Run on one core: :func:`run_in_one_core`
starts a process with the BLAS and numba thread counts set to 1.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["run_fit_benchmark", "run_in_one_core", "format_fit_report"]

MATERIAL = {"kd": 0.7, "ka": 0.1, "ks": 0.4, "shininess": 30.0, "surface_colour": [0.9, 0.6, 0.3]}
LIGHT = [0.3, 0.5, 0.8]
NOISE = 0.005


def _capture(size, seed=0):
    from ..geometry import sphere_surface  # start-up cost: loads the numba kernels
    from ..model import Light, Material  # start-up cost: loads the numba kernels
    from ..raster import render  # start-up cost: loads the numba kernels
    from ..synth.scene import sphere_scene  # start-up cost: loads the numba kernels

    material = Material(**MATERIAL)
    light = Light(direction=LIGHT)
    scene = sphere_scene(material, light, size, size)
    image = render(scene.mesh, scene.camera, material, light, "phong").image
    surface = sphere_surface(scene.camera, scene.geometry["centre_camera"], 1.0)
    values = surface.values(image).astype(np.float64)
    values += np.random.default_rng(seed).normal(0.0, NOISE, values.shape)
    return values, surface, material, light


#: The Cook-Torrance row's truth: GGX with the coated diffuse (Mitsuba's rough plastic).
MICROFACET: dict[str, Any] = {
    "family": "ggx",
    "alpha": 0.1,
    "rho": [0.6, 0.5, 0.4],
    "ambient": 0.02,
    "sigma": 0.35,
}


def _microfacet_capture(size, seed=0):
    """A GGX sphere (:data:`MICROFACET`) by the scanline shader, with the same noise."""
    from ..geometry import sphere_surface  # start-up cost: loads the numba kernels
    from ..lobes import FAMILIES, evaluate  # start-up cost: loads the numba kernels
    from ..raster import project_mesh, rasterize  # start-up cost: loads the numba kernels
    from ..raster.shading import shade_fragments_with  # start-up cost: loads the numba kernels
    from ..synth.scene import sphere_scene  # start-up cost: loads the numba kernels

    truth = MICROFACET
    specular, diffuse = FAMILIES[truth["family"]]
    direction = np.asarray(LIGHT) / np.linalg.norm(LIGHT)

    def colour_at(normal, view):
        out = evaluate(
            direction,
            normal,
            np.broadcast_to(view, normal.shape),
            specular,
            diffuse,
            truth["alpha"],
        )
        return (
            np.outer(out[:, 0], truth["rho"])
            + truth["ambient"]
            + truth["sigma"] * out[:, 3][:, None]
        ).astype(np.float32)

    from ..model import Light, Material  # start-up cost: loads the numba kernels

    scene = sphere_scene(Material(), Light(direction=LIGHT), size, size)
    screen = project_mesh(scene.mesh, scene.camera)
    image = shade_fragments_with(
        rasterize(screen, scene.camera), screen, scene.camera, colour_at, "phong"
    ).reshape(size, size, 3)
    surface = sphere_surface(scene.camera, scene.geometry["centre_camera"], 1.0)
    values = surface.values(image).astype(np.float64)
    values += np.random.default_rng(seed).normal(0.0, NOISE, values.shape)
    return values, surface, direction


#: CPU seconds of this process per timed call (time.process_time), by the last _median_s.
_CPU: list[float] = []


def _median_s(function, repeats):
    """Median wall seconds of ``repeats`` calls (after one untimed), and the result; the
    median CPU seconds (this process's, so other processes on a shared core do not count)
    go to ``_CPU``."""
    function()
    times, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        result = function()
        times.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    _CPU[:] = [float(np.median(cpu))]
    return float(np.median(times)), result


def _errors(direction, shininess, ks, light, material):
    angle = float(np.degrees(np.arccos(np.clip(np.dot(direction, light.direction), -1, 1))))
    return {
        "angle_error_deg": angle,
        "shininess_rel_error": abs(shininess / material.shininess - 1.0),
        "ks_rel_error": abs(ks / material.ks - 1.0),
    }


def _naive_fit(values, surface):
    """least_squares over (theta, phi, log n, rho, alpha, sigma) jointly, 2-point Jacobian."""
    from scipy.optimize import least_squares  # start-up cost: SciPy loads only when used

    from ..fit.refine import predicted_values  # start-up cost: loads the numba kernels
    from ..model import diffuse_factor, specular_factor  # start-up cost: loads the numba kernels

    def unpack(p):
        theta, phi = p[0], p[1]
        light = np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
        return light, np.exp(p[2]), p[3:6], p[6:9], p[9:12]

    def residual(p):
        light, n, rho, alpha, sigma = unpack(p)
        d = diffuse_factor(light, surface.normals)
        s = specular_factor(light, surface.normals, surface.view, n)
        return (predicted_values(d, s, np.vstack([rho, alpha, sigma])) - values).ravel()

    start = np.concatenate(
        [[0.3, 0.0, np.log(10.0)], np.full(3, 0.5), np.full(3, 0.05), np.full(3, 0.2)]
    )
    solution = least_squares(residual, start, method="trf", x_scale="jac")
    light, n, _, _, sigma = unpack(solution.x)
    return light, float(n), float(np.mean(sigma))


def run_fit_benchmark(
    repeats: int = 5, sizes: Sequence[int] = (128, 256, 512, 1024, 2048), naive: bool = True
) -> dict[str, Any]:
    """Time the fits; returns a JSON-ready dict (see :func:`format_fit_report`)."""
    from ..fit import fit_surface  # start-up cost: loads the numba kernels
    from ..fit.lambert import fit_lambert  # start-up cost: loads the numba kernels

    values, surface, material, light = _capture(512)
    lambert_s, lambert = _median_s(lambda: fit_lambert(values, surface.normals), repeats)
    phong_s, phong = _median_s(
        lambda: fit_surface(values, surface.normals, surface.view, model="phong"), repeats
    )
    data = phong.data
    report = {
        "pixels": len(values),
        "lambert_ms": lambert_s * 1e3,
        "lambert_angle_error_deg": _errors(lambert.light_direction, 1, 1, light, material)[
            "angle_error_deg"
        ],
        "phong_ms": phong_s * 1e3,
        "phong_cpu_ms": _CPU[0] * 1e3,
        "phong": _errors(
            np.array(data["light"]["direction"]),
            data["shininess"]["value"],
            float(np.mean(data["specular_rgb"]["value"])),
            light,
            material,
        ),
        "scaling": [],
    }
    mv, ms, direction = _microfacet_capture(512)
    ggx_s, ggx = _median_s(
        lambda: fit_surface(mv, ms.normals, ms.view, model=MICROFACET["family"]), repeats
    )
    report["ggx_ms"] = ggx_s * 1e3
    report["ggx_cpu_ms"] = _CPU[0] * 1e3
    report["ggx"] = {
        "angle_error_deg": float(
            np.degrees(np.arccos(np.clip(np.dot(ggx.data["light"]["direction"], direction), -1, 1)))
        ),
        "alpha_rel_error": abs(ggx.data["roughness"]["alpha"] / MICROFACET["alpha"] - 1),
        "ks_rel_error": abs(
            float(np.mean(ggx.data["specular_rgb"]["value"])) / MICROFACET["sigma"] - 1
        ),
    }
    if naive:
        naive_s, (direction, n, ks) = _median_s(lambda: _naive_fit(values, surface), 1)
        report["naive_ms"] = naive_s * 1e3
        report["naive"] = _errors(direction, n, ks, light, material)
    for size in sizes:
        v, s, _, _ = _capture(size)
        seconds, _ = _median_s(
            lambda: fit_surface(v, s.normals, s.view, model="phong"),  # noqa: B023
            max(1, repeats if size <= 512 else 2),
        )
        report["scaling"].append(
            {
                "size": size,
                "pixels": len(v),
                "phong_ms": seconds * 1e3,
                "us_per_pixel": seconds * 1e6 / len(v),
            }
        )
    return report


def format_fit_report(report: dict[str, Any]) -> str:
    lines = [
        f"512² sphere, {report['pixels']:,} object pixels, noise sigma {NOISE}, one core",
        "",
        "| fit | median ms | CPU ms | light error ° | n rel. error | ks rel. error |",
        "|---|---:|---:|---:|---:|---:|",
        f"| photofit Lambert (closed form + robust) | {report['lambert_ms']:.1f} | | "
        f"{report['lambert_angle_error_deg']:.4f} | | |",
    ]
    p = report["phong"]
    lines.append(
        f"| photofit Phong | {report['phong_ms']:.1f} | "
        f"{report.get('phong_cpu_ms', float('nan')):.1f} | {p['angle_error_deg']:.4f} | "
        f"{p['shininess_rel_error']:.2e} | {p['ks_rel_error']:.2e} |"
    )
    if "ggx_ms" in report:
        g = report["ggx"]
        lines.append(
            f"| photofit Cook-Torrance GGX (rough-coated diffuse; alpha rel. error in n "
            f"column) | {report['ggx_ms']:.1f} | "
            f"{report.get('ggx_cpu_ms', float('nan')):.1f} | {g['angle_error_deg']:.4f} | "
            f"{g['alpha_rel_error']:.2e} | {g['ks_rel_error']:.2e} |"
        )
    if "naive_ms" in report:
        q = report["naive"]
        lines.append(
            f"| naive least_squares, all 12 parameters | {report['naive_ms']:.1f} | | "
            f"{q['angle_error_deg']:.4f} | {q['shininess_rel_error']:.2e} | "
            f"{q['ks_rel_error']:.2e} |"
        )
        lines.append("")
        lines.append(
            f"photofit Phong is {report['naive_ms'] / report['phong_ms']:.1f}x faster "
            "than the naive fit"
        )
    if "ggx_cpu_ms" in report:
        lines += [
            "",
            f"GGX / Phong: {report['ggx_ms'] / report['phong_ms']:.2f} (wall), "
            f"{report['ggx_cpu_ms'] / report['phong_cpu_ms']:.2f} (CPU); CPU ms is this "
            "process's time.process_time, which other processes on a shared core do not "
            "add to",
        ]
    lines += [
        "",
        "| image | object pixels | Phong fit ms | µs per pixel |",
        "|---:|---:|---:|---:|",
    ]
    for row in report["scaling"]:
        lines.append(
            f"| {row['size']}² | {row['pixels']:,} | {row['phong_ms']:.1f} | "
            f"{row['us_per_pixel']:.3f} |"
        )
    return "\n".join(lines)


def run_in_one_core(
    repeats: int = 5, sizes: Sequence[int] = (128, 256, 512, 1024, 2048), naive: bool = True
) -> dict[str, Any]:
    """Run :func:`run_fit_benchmark` in a new process limited to one thread everywhere."""
    env = dict(
        os.environ,
        OMP_NUM_THREADS="1",
        OPENBLAS_NUM_THREADS="1",
        MKL_NUM_THREADS="1",
        NUMBA_NUM_THREADS="1",
    )
    code = (
        "import json, sys; from photofit.bench.fit_speed import run_fit_benchmark; "
        f"print(json.dumps(run_fit_benchmark({repeats}, {tuple(sizes)!r}, {naive})))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=False
    )
    if result.returncode != 0:
        raise RuntimeError(result.stderr.strip().splitlines()[-1])
    return json.loads(result.stdout.strip().splitlines()[-1])
