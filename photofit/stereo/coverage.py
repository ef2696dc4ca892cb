"""How often the material's 95% intervals on estimated normals hold the truth, over seeded sets.

One light set of the glossy capsule (``photofit/bench/capsule.obj``, the scanline shader's
Phong shading: the exact model at its G-buffer's normals) is rendered once; each seed draws the
16-bit sensor's shot and read noise anew. Per seed: the refined normals with a per-pixel
ambient (:func:`photofit.stereo.estimate_normals`), then the Phong material on them with the
observations the refinement kept, with the classical intervals
(:func:`photofit.fit.joint.fit_known_lights`) and with the jackknife's
(:func:`photofit.stereo.material.material_with_jackknife`, whose replicates give both).
The ambient light keeps the truth off the bound ka >= 0 (an estimate held at a bound is
another matter).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from typing import Any

import numpy as np

from ..model import Light, Material
from ..raster import render
from ..synth.capture import exact_normals
from ..synth.lightset import spread_lights
from ..synth.scene import mesh_scene, pose_matrix
from ..synth.sensor import Sensor
from . import angular_errors, estimate_normals
from .material import JACKKNIFE_GROUPS, material_with_jackknife

__all__ = ["PARAMETERS", "render_frames", "coverage_study"]

#: The parameters scored, in order: kd*C_s (R, G, B), ks*C_sp (R, G, B), n.
PARAMETERS = ("kd R", "kd G", "kd B", "ks R", "ks G", "ks B", "n")


def render_frames(
    size: int = 64,
    lights: int = 12,
    ks: float = 0.3,
    shininess: float = 40.0,
    ambient: float = 0.05,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Noise-free frames of the capsule: (frames (K, P, 3), directions, intensities, truth (7,),
    normals (P, 3))."""
    colour = np.array([0.9, 0.6, 0.4])
    material = Material(kd=0.7, ka=0.5, ks=ks, shininess=shininess, surface_colour=colour)
    mesh = os.path.join(os.path.dirname(os.path.dirname(__file__)), "bench", "capsule.obj")
    scene = mesh_scene(
        mesh, material, Light(ambient=np.zeros(3)), size, size, pose=pose_matrix((70, 0, 30))
    )
    directions, intensities = spread_lights(lights, seed=2)
    intensities = 0.8 * intensities
    frames = [
        render(
            scene.mesh,
            scene.camera,
            material,
            Light(direction=d, colour=i, ambient=np.full(3, ambient)),
            "phong",
        )
        for d, i in zip(directions, intensities, strict=True)
    ]
    mask = frames[0].mask
    truth = np.concatenate([0.7 * colour, np.full(3, ks), [shininess]])
    return (
        np.stack([frame.image[mask] for frame in frames]),
        directions,
        intensities,
        truth,
        exact_normals(scene)[mask].astype(np.float64),
    )


def coverage_study(
    seeds: Iterable[int], size: int = 64, lights: int = 12, groups: int | None = None
) -> dict[str, Any]:
    """Coverage of the classical and the jackknife 95% intervals over ``seeds``.

    Returns
    -------
    dict
        ``classical`` and ``jackknife``: (7,) fractions of the seeds whose interval holds the
        truth (:data:`PARAMETERS`); ``bias_over_se`` (7,): the mean error over its spread
        across seeds; ``se_ratio``: each interval's mean standard error over that spread
        (``classical``, ``jackknife``); ``pixels``; ``mean_normal_error_deg``.
    """
    groups = groups or JACKKNIFE_GROUPS
    clean, directions, intensities, truth, true_normals = render_frames(size, lights)
    sensor = Sensor(bit_depth=16, full_well=20000, read_noise=5)
    rows, normal_errors = [], []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        # the sensor sees the whole frame; only the object's pixels matter, so they are its
        values = np.stack(
            [sensor.capture(frame[:, None, :], rng)[:, 0] / 65535.0 for frame in clean]
        )
        estimate = estimate_normals(
            values, directions, intensities, method="refined", ambient=True
        )["estimate"]
        ok = np.all(np.isfinite(estimate.normals), axis=1)
        normal_errors.append(float(np.mean(angular_errors(estimate.normals[ok], true_normals[ok]))))
        fitted = material_with_jackknife(
            values[:, ok],
            estimate.normals[ok],
            np.array([0.0, 0.0, 1.0]),
            directions,
            intensities,
            "phong",
            (estimate.weights[ok] > 0.1).T,
            groups=groups,
        )
        value = np.concatenate(
            [
                fitted["diffuse_rgb"]["value"],
                fitted["specular_rgb"]["value"],
                [fitted["shininess"]["value"]],
            ]
        )
        jack = np.concatenate(
            [
                fitted["diffuse_rgb"]["std"],
                fitted["specular_rgb"]["std"],
                [fitted["shininess"]["std"]],
            ]
        )
        plain = fitted["uncertainty"]["classical_std"]
        classical = np.concatenate(
            [plain["diffuse_rgb"], plain["specular_rgb"], [plain["shininess"]]]
        )
        rows.append((value, classical, jack, fitted["uncertainty"]["t975"]))
    value, classical, jack = (np.array([row[i] for row in rows]) for i in range(3))
    quantile = rows[0][3]
    error = value - truth
    spread = error.std(axis=0)
    return {
        "classical": np.mean(np.abs(error) <= 1.959964 * classical, axis=0),
        "jackknife": np.mean(np.abs(error) <= quantile * jack, axis=0),
        "bias_over_se": error.mean(axis=0) / spread,
        "se_ratio": {
            "classical": classical.mean(axis=0) / spread,
            "jackknife": jack.mean(axis=0) / spread,
        },
        "pixels": int(clean.shape[1]),
        "seeds": len(rows),
        "mean_normal_error_deg": float(np.mean(normal_errors)),
    }
