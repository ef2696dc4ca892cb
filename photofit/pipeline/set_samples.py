"""A light set's geometry and its sampled sphere pixels, read from disk for the joint fit.

The sphere comes from photofit's sidecar (``photofit.json``: camera, centre, radius), else from
a mask (a circle fitted to its outline), else it is detected once on the whole set
(:func:`photofit.geometry.detect_sphere_in_images`: the per-pixel maximum lights every visible
part of the disc). Each image is read once, in a thread pool (the decoders release the GIL, and
the order of the results is that of the files, so any number of threads gives the same bytes),
and only an even sample of at most ``max_pixels`` sphere pixels is kept: a 96-image set of
612x512 frames then takes tens of megabytes, not gigabytes. Split from
:mod:`photofit.pipeline.lightset`, which fits them.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..camera import OrthographicCamera, camera_from_dict
from ..errors import PhotofitError
from ..geometry import detect_sphere, detect_sphere_in_images, sphere_from_circle, sphere_surface
from ..io.capture import check_image_block, check_sphere_geometry
from ..io.files import read_json_object
from ..io.images import _limits, read_mask, read_stored
from ..validate import require
from . import read_set_images

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from ..calibrate.profile import CalibrationProfile
    from ..geometry import Surface
    from ..io.diligent import LightSet
    from ..raster.fragments import ImageCamera

__all__ = [
    "SATURATION",
    "SetGeometry",
    "SetSamples",
    "read_set_samples",
    "set_geometry",
    "sidecar_image",
]

#: Stored values at or above this fraction of the range are clipped (censored, left out).
SATURATION = 0.99


@dataclass(frozen=True)
class SetGeometry:
    camera: ImageCamera
    centre: np.ndarray | None
    radius: float | None
    source: str
    mask: np.ndarray | None
    sidecar: dict[str, Any] | None


@dataclass(frozen=True)
class SetSamples:
    """The sampled sphere pixels of every image: stored values (K, P, 3), clipped (K, P)."""

    values: np.ndarray
    clipped: np.ndarray
    surface: Surface
    bit_depth: int


def _read(path):
    """:func:`photofit.io.images.read_image`, PNGs on its fast path (:mod:`photofit.io.png`)."""
    stored = read_stored(path, fast_png=True)  # numba is loaded here already (geometry)
    return stored.values(), stored.bit_depth


def set_geometry(light_set: LightSet, detect: bool = False, jobs: int | None = None) -> SetGeometry:
    """The camera and the sphere of a light set (see the module docstring)."""
    mask = read_mask(light_set.mask_path) if light_set.mask_path else None
    sidecar_path = os.path.join(light_set.folder, "photofit.json")
    if os.path.exists(sidecar_path) and not detect:
        sidecar = read_json_object(sidecar_path)
        if sidecar.get("schema") != "photofit.lightset" or sidecar.get("schema_version") != 1:
            raise PhotofitError(
                f"{sidecar_path}: not a photofit light-set sidecar (schema "
                f"'photofit.lightset', schema_version 1)"
            )
        camera = camera_from_dict(
            require(sidecar, "camera", dict, sidecar_path), where=f"{sidecar_path}: camera"
        )
        geometry = require(sidecar, "geometry", dict, sidecar_path)
        if geometry.get("kind", "sphere") != "sphere":
            raise PhotofitError(
                f"{sidecar_path}: geometry.kind: a light set's object is a sphere, "
                f"got {geometry['kind']!r:.40}"
            )
        check_sphere_geometry(geometry, f"{sidecar_path}: geometry")
        check_image_block(sidecar.get("image", {}), f"{sidecar_path}: image")
        centre = np.asarray(geometry["centre_camera"], float)
        radius = float(geometry["radius"])
        if camera.width * camera.height > _limits["max_pixels"]:
            raise PhotofitError(
                f"{sidecar_path}: camera: {camera.width}x{camera.height} is more "
                f"than the limit of {_limits['max_pixels']:,} pixels (max_pixels)"
            )
        if mask is not None and mask.shape != camera.shape:
            raise PhotofitError(
                f"{light_set.mask_path}: mask is {mask.shape[1]}x"
                f"{mask.shape[0]}, the images {camera.width}x{camera.height}"
            )
        return SetGeometry(camera, centre, radius, "photofit.json", mask, sidecar)
    first, _ = _read(light_set.image_path(0))
    height, width = first.shape[:2]
    if mask is not None and mask.shape != (height, width):
        raise PhotofitError(
            f"{light_set.mask_path}: mask is {mask.shape[1]}x{mask.shape[0]}, "
            f"the images {width}x{height}"
        )
    if mask is not None and not detect:
        circle, source = detect_sphere(mask), f"circle fitted to {light_set.mask_path}"
    else:
        paths = [light_set.image_path(k) for k in range(len(light_set.filenames))]
        with ThreadPoolExecutor(max_workers=jobs or 2) as pool:
            images = (image for image, _ in pool.map(_read, paths))
            circle = detect_sphere_in_images(images, mask=mask)
        source = "detected on the set"
    camera = OrthographicCamera(width, height, 1.0, 1.0)
    centre, radius = sphere_from_circle(camera, circle)
    # a sphere detected in spite of a sidecar: its image block (the encoding) still holds
    image = read_json_object(sidecar_path).get("image") if os.path.exists(sidecar_path) else None
    return SetGeometry(
        camera,
        np.asarray(centre, float),
        float(radius),
        f"{source}: centre ({circle.u:.2f}, {circle.v:.2f}) px, radius {circle.radius:.2f} px",
        mask,
        {"image": image} if isinstance(image, dict) else None,
    )


def read_set_samples(
    light_set: LightSet,
    geometry: SetGeometry,
    max_pixels: int | None = 20000,
    jobs: int | None = None,
    progress: Callable[[int, int], object] | None = None,
    profile: CalibrationProfile | None = None,
    surface: Surface | None = None,
) -> SetSamples:
    """Read every image once and keep its values at an even sample of the sphere's pixels.

    ``max_pixels=None`` keeps every sphere pixel (the chrome fit needs the highlight's
    neighbourhood at full resolution). With a calibration ``profile`` the values are its
    linear ones (tone curve, black level, colour, vignetting undone) and its clipped mask.
    A ``surface`` (e.g. a normal map's, :mod:`photofit.pipeline.mapset`) replaces the sphere.
    """
    camera = geometry.camera
    if surface is None:  # a sphere's geometry: a normal map's (no centre) comes with its surface
        surface = sphere_surface(
            camera,
            geometry.centre,  # type: ignore[arg-type]
            geometry.radius,  # type: ignore[arg-type]
            geometry.mask,
            edge_margin_px=1.5,
        )
    if max_pixels is not None and len(surface.pixels) > max_pixels:
        step = int(np.ceil(len(surface.pixels) / max_pixels))
        keep = np.zeros(len(surface.pixels), bool)
        keep[::step] = True
        surface = surface.select(keep)
    count = len(light_set.filenames)
    values = np.empty((count, len(surface.pixels), 3), np.float32)
    clipped = np.empty((count, len(surface.pixels)), bool)
    depths = set()

    def one(path, image, bit_depth):
        if profile is not None:
            linear, clipped_image = profile.apply(image, where=path)
            return (
                surface.values(linear).astype(np.float32),
                surface.values(clipped_image[..., None])[:, 0],
            ), bit_depth
        return (image, None), bit_depth  # the kept pixels only: surface.values(frame)

    # without a profile only the kept pixels are converted to float (the same values)
    images = read_set_images(
        light_set,
        camera.shape,
        "the set's",
        one,
        jobs or 2,
        pixels=None if profile is not None else surface.pixels,
    )
    for index, ((picked, flags), bit_depth) in enumerate(images):
        values[index] = picked
        if flags is not None:
            clipped[index] = flags
        else:
            clipped[index] = (
                np.any(picked >= SATURATION, axis=1)
                if bit_depth != 32
                else np.zeros(len(picked), bool)
            )
        depths.add(bit_depth)
        if progress is not None:
            progress(index + 1, count)
    return SetSamples(values, clipped, surface, max(depths))


def sidecar_image(geometry: SetGeometry) -> dict[str, Any] | None:
    """The sidecar's ``image`` block of a set (its encoding, bit depth), or None."""
    return (geometry.sidecar or {}).get("image") if geometry.sidecar else None
