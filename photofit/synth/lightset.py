"""Multi-light synthetic sets in the DiLiGenT layout (see :mod:`photofit.io.diligent`)."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import PhotofitError
from ..io.diligent import encode_normal_map, format_light_list
from ..io.files import LIMITS, check_output_path, output_transaction, write_json, write_text
from ..io.images import write_pixels
from ..model import Light, shade
from .capture import CAPTURE_SCHEMA_VERSION, exact_normals, render_scene
from .pyrender_render import shader_of

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from ..model import Material
    from ..raster.fragments import ImageCamera
    from .scene import Scene
    from .sensor import Sensor

#: Per light, a 3-vector: an ``(N, 3)`` array or a sequence of triples.
Vectors = Sequence[Sequence[float]] | np.ndarray

__all__ = ["spread_lights", "write_light_set", "render_exact_set", "write_exact_set"]


def spread_lights(
    count: int, seed: int = 0, min_elevation_deg: float = 25.0, max_elevation_deg: float = 65.0
) -> tuple[np.ndarray, np.ndarray]:
    """``count`` light directions around the view axis, and RGB intensities near 1.

    Azimuths are evenly spaced (with a seeded offset), elevations (angle from the image plane)
    alternate between the bounds; intensities are seeded, 0.7 to 1.3 per channel.
    """
    if int(count) != count or count < 1:
        raise PhotofitError(f"lights: must be a whole number >= 1, got {count}")
    if count > LIMITS["list_lines"]:  # the set's own lists could not be read back
        raise PhotofitError(
            f"lights: {count:,} lights, more than the limit of {LIMITS['list_lines']:,} "
            "for a set's lists (list_lines)"
        )
    rng = np.random.default_rng(seed)
    azimuths = np.radians(rng.uniform(0, 360) + np.arange(count) * 360.0 / count)
    tilt = np.where(np.arange(count) % 2 == 0, min_elevation_deg, max_elevation_deg)
    polar = np.radians(90.0 - tilt)  # angle from the view axis +z
    directions = np.stack(
        [np.sin(polar) * np.cos(azimuths), np.sin(polar) * np.sin(azimuths), np.cos(polar)], axis=-1
    )
    intensities = rng.uniform(0.7, 1.3, size=(count, 3))
    return directions, intensities


def write_light_set(
    folder: str | os.PathLike[str],
    scene: Scene,
    sensor: Sensor,
    directions: Vectors,
    intensities: Vectors,
    renderer: str = "pyrender-phong",
    shading: str = "phong",
    seed: int = 0,
    force: bool = False,
    render: Callable[[Scene], tuple[np.ndarray, np.ndarray]] | None = None,
    truth: dict[str, Any] | None = None,
) -> str:
    """Render one image per light and write the folder in the DiLiGenT layout.

    The images are PNGs of the sensor's bit depth (8 or 16; float sensors give 16), encoded
    with the sensor's tone curve (linear by default); ``photofit.json`` beside them holds
    photofit's sidecar (camera, geometry, the image encoding, truth).

    ``render(scene) -> (radiance, coverage)``, when given, renders each light's scene instead of
    :func:`photofit.synth.capture.render_scene` (e.g. Mitsuba's, :mod:`.mitsuba_render`), and
    ``truth`` (a dict) replaces the truth's ``renderer``, ``shading``, ``material`` and
    ``ambient`` entries.
    """
    folder = os.fspath(folder)
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise PhotofitError(f"{folder}: exists and is not a folder")
    created = not os.path.isdir(folder)
    if sensor.bit_depth not in (8, 16) or sensor.jpeg_quality is not None:
        sensor = replace(sensor, bit_depth=16, jpeg_quality=None)
    sensor.validate()
    names = [f"{k + 1:03d}.png" for k in range(len(directions))]
    outputs = names + [
        "filenames.txt",
        "light_directions.txt",
        "light_intensities.txt",
        "mask.png",
        "Normal_gt.png",
        "photofit.json",
    ]
    targets = {name: os.path.join(folder, name) for name in outputs}
    try:  # one transaction: every file of the set, or none (and no folder it created)
        # made inside the try: a Ctrl-C or SIGTERM just after it removes it too
        os.makedirs(folder, exist_ok=True)
        for path in targets.values():
            check_output_path(path, force)
        with output_transaction(list(targets.values()), force) as staged:
            at = {name: staged[path] for name, path in targets.items()}
            rng = np.random.default_rng(seed)
            coverage: np.ndarray | None = None
            for name, direction, intensity in zip(names, directions, intensities, strict=True):
                light = Light(
                    direction=np.asarray(direction, float),
                    colour=np.asarray(intensity, float),
                    ambient=scene.light.ambient,
                )
                lit = scene.with_light(light.validate())
                radiance, coverage = (
                    render(lit) if render is not None else render_scene(lit, renderer, shading)
                )
                write_pixels(at[name], sensor.capture(radiance, rng), force=True)
            texts = {
                "filenames.txt": "".join(n + "\n" for n in names),
                "light_directions.txt": format_light_list(directions),
                "light_intensities.txt": format_light_list(intensities),
            }
            for name, text in texts.items():
                write_text(at[name], text, True)
            assert coverage is not None  # one render per light, and names has one per light
            write_pixels(
                at["mask.png"], np.rint(np.clip(coverage, 0, 1) * 255).astype(np.uint8), force=True
            )
            write_pixels(at["Normal_gt.png"], encode_normal_map(exact_normals(scene)), force=True)
            sidecar = {
                "schema": "photofit.lightset",
                "schema_version": CAPTURE_SCHEMA_VERSION,
                "camera": scene.camera.to_dict(),
                "geometry": scene.geometry,
                "image": {
                    "bit_depth": sensor.bit_depth,
                    "encoding": sensor.tone_curve,
                    **({"gamma": float(sensor.gamma)} if sensor.tone_curve == "gamma" else {}),
                },
                "truth": {
                    **(
                        truth
                        if truth is not None
                        else {
                            "renderer": renderer,
                            "shader": shader_of(renderer, scene.material),
                            "shading": shading,
                            "material": scene.material.to_dict(),
                            "ambient": [float(a) for a in scene.light.ambient],
                        }
                    ),
                    "sensor": sensor.to_dict(),
                    "seed": int(seed),
                },
            }
            write_json(at["photofit.json"], sidecar, True)
    except BaseException:
        if created and os.path.isdir(folder) and not os.listdir(folder):
            os.rmdir(folder)
        raise
    return folder


def render_exact_set(
    directions: Vectors,
    intensities: Vectors,
    material: Material,
    sensor: Sensor,
    size: tuple[int, int] = (160, 160),
    radius_px: float | None = None,
    centre_px: Sequence[float] | None = None,
    projection: str = "orthographic",
    fov_y_deg: float = 30.0,
    ambient: float = 0.0,
    seed: int = 0,
) -> tuple[list[np.ndarray], ImageCamera, np.ndarray, float, np.ndarray]:
    """A light set rendered with the notes' model at every pixel centre of an exact sphere.

    The fastest of photofit's own renderers (no mesh, no OpenGL): N and V come from the exact
    ray-sphere intersection (:func:`photofit.geometry.sphere_surface`), the colour from
    :func:`photofit.model.shade`, and the sensor adds its noise, tone curve and quantisation.

    Returns
    -------
    images : list of (H, W, 3) arrays as stored (uint8 / uint16)
    camera : photofit.camera.Camera
    centre : (3,) sphere centre (camera space), radius : float
    mask : (H, W) bool, the sphere's pixels
    """
    # start-up cost: loads the numba kernels
    from ..camera import OrthographicCamera, PerspectiveCamera
    from ..geometry import sphere_surface  # start-up cost: loads the numba kernels

    width, height = size
    radius_px = 0.42 * min(width, height) if radius_px is None else float(radius_px)
    cu, cv = (width / 2.0, height / 2.0) if centre_px is None else centre_px
    camera: OrthographicCamera | PerspectiveCamera
    if projection == "orthographic":
        camera = OrthographicCamera(
            width, height, radius_px, radius_px, cx=width / 2.0, cy=height / 2.0
        )
        centre = np.array([(cu - width / 2.0) / radius_px, (height / 2.0 - cv) / radius_px, -3.0])
    else:
        camera = PerspectiveCamera.from_fov(width, height, fov_y_deg)
        distance = 1.0 / np.sin(np.arctan(radius_px / camera.fy))
        axis = np.array([(cu - camera.cx) / camera.fx, (camera.cy - cv) / camera.fy, -1.0])
        centre = axis / np.linalg.norm(axis) * distance
    surface = sphere_surface(camera, centre, 1.0, edge_margin_px=0.0)
    rng = np.random.default_rng(seed)
    images = []
    for direction, intensity in zip(directions, intensities, strict=True):
        light = Light(
            direction=np.asarray(direction, float),
            colour=np.asarray(intensity, float),
            ambient=np.full(3, ambient),
        )
        radiance = np.zeros((height * width, 3))
        radiance[surface.pixels] = shade(surface.normals, surface.view, material, light)
        images.append(sensor.capture(radiance.reshape(height, width, 3), rng))
    return images, camera, centre, 1.0, surface.mask


def write_exact_set(
    folder: str | os.PathLike[str],
    directions: Vectors,
    intensities: Vectors,
    material: Material,
    sensor: Sensor,
    force: bool = False,
    **options: Any,
) -> str:
    """:func:`render_exact_set` written in the DiLiGenT layout with photofit's sidecar."""
    folder = os.fspath(folder)
    images, camera, centre, radius, mask = render_exact_set(
        directions, intensities, material, sensor, **options
    )
    os.makedirs(folder, exist_ok=True)
    names = [f"{k + 1:03d}.png" for k in range(len(images))]
    for name, image in zip(names, images, strict=True):
        write_pixels(os.path.join(folder, name), image, force=force)
    texts = {
        "filenames.txt": "".join(n + "\n" for n in names),
        "light_directions.txt": format_light_list(directions),
        "light_intensities.txt": format_light_list(intensities),
    }
    for name, text in texts.items():
        write_text(os.path.join(folder, name), text, force)
    write_pixels(os.path.join(folder, "mask.png"), mask.astype(np.uint8) * 255, force=force)
    u, v, _ = camera.project(np.asarray(centre, float))
    sidecar = {
        "schema": "photofit.lightset",
        "schema_version": CAPTURE_SCHEMA_VERSION,
        "camera": camera.to_dict(),
        "geometry": {
            "type": "sphere",
            "centre_camera": [float(c) for c in centre],
            "radius": float(radius),
            "centre_image": [float(u), float(v)],
        },
        "image": {
            "bit_depth": sensor.bit_depth,
            "encoding": sensor.tone_curve,
            **({"gamma": float(sensor.gamma)} if sensor.tone_curve == "gamma" else {}),
        },
        "truth": {
            "renderer": "exact",
            "material": material.to_dict(),
            "sensor": sensor.to_dict(),
            "gamma": float(sensor.gamma),
        },
    }
    write_json(os.path.join(folder, "photofit.json"), sidecar, force)
    return folder
