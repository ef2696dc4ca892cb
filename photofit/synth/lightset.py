"""Multi-light synthetic sets in the DiLiGenT layout (see :mod:`photofit.io.diligent`)."""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np

from ..errors import PhotofitError
from ..io.diligent import encode_normal_map, format_light_list
from ..io.files import check_output_path, write_json, write_text
from ..io.images import write_pixels
from ..model import Light
from .capture import CAPTURE_SCHEMA_VERSION, exact_normals, render_scene

__all__ = ["spread_lights", "write_light_set"]


def spread_lights(count, seed=0, min_elevation_deg=25.0, max_elevation_deg=65.0):
    """``count`` light directions around the view axis, and RGB intensities near 1.

    Azimuths are evenly spaced (with a seeded offset), elevations (angle from the image plane)
    alternate between the bounds; intensities are seeded, 0.7 to 1.3 per channel.
    """
    if int(count) != count or count < 1:
        raise PhotofitError(f"lights: must be a whole number >= 1, got {count}")
    rng = np.random.default_rng(seed)
    azimuths = np.radians(rng.uniform(0, 360) + np.arange(count) * 360.0 / count)
    tilt = np.where(np.arange(count) % 2 == 0, min_elevation_deg, max_elevation_deg)
    polar = np.radians(90.0 - tilt)  # angle from the view axis +z
    directions = np.stack([np.sin(polar) * np.cos(azimuths), np.sin(polar) * np.sin(azimuths),
                           np.cos(polar)], axis=-1)
    intensities = rng.uniform(0.7, 1.3, size=(count, 3))
    return directions, intensities


def write_light_set(folder, scene, sensor, directions, intensities, renderer="pyrender-phong",
                    shading="phong", seed=0, force=False):
    """Render one image per light and write the folder in the DiLiGenT layout.

    The images are 16-bit PNGs (whatever bit depth the sensor names), encoded with the sensor's
    tone curve (linear by default); ``photofit.json`` beside them holds photofit's sidecar
    (camera, geometry, the image encoding, truth).
    """
    folder = os.fspath(folder)
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise PhotofitError(f"{folder}: exists and is not a folder")
    os.makedirs(folder, exist_ok=True)
    sensor = replace(sensor, bit_depth=16, jpeg_quality=None) if sensor.bit_depth != 16 else sensor
    sensor.validate()
    names = [f"{k + 1:03d}.png" for k in range(len(directions))]
    outputs = names + ["filenames.txt", "light_directions.txt", "light_intensities.txt",
                       "mask.png", "Normal_gt.png", "photofit.json"]
    for name in outputs:
        check_output_path(os.path.join(folder, name), force)
    rng = np.random.default_rng(seed)
    coverage = None
    for name, direction, intensity in zip(names, directions, intensities, strict=True):
        light = Light(direction=direction, colour=intensity, ambient=scene.light.ambient)
        radiance, coverage = render_scene(scene.with_light(light.validate()), renderer, shading)
        write_pixels(os.path.join(folder, name), sensor.capture(radiance, rng), force=force)
    texts = {"filenames.txt": "".join(n + "\n" for n in names),
             "light_directions.txt": format_light_list(directions),
             "light_intensities.txt": format_light_list(intensities)}
    for name, text in texts.items():
        write_text(os.path.join(folder, name), text, force)
    write_pixels(os.path.join(folder, "mask.png"),
                 np.rint(np.clip(coverage, 0, 1) * 255).astype(np.uint8), force=force)
    write_pixels(os.path.join(folder, "Normal_gt.png"), encode_normal_map(exact_normals(scene)),
                 force=force)
    sidecar = {"schema": "photofit.lightset", "schema_version": CAPTURE_SCHEMA_VERSION,
               "camera": scene.camera.to_dict(), "geometry": scene.geometry,
               "image": {"bit_depth": 16, "encoding": sensor.tone_curve},
               "truth": {"renderer": renderer, "shading": shading,
                         "material": scene.material.to_dict(),
                         "ambient": [float(a) for a in scene.light.ambient],
                         "sensor": sensor.to_dict(), "seed": int(seed)}}
    write_json(os.path.join(folder, "photofit.json"), sidecar, force)
    return folder
