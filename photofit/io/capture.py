"""Reading captures: an image and its JSON sidecar, validated field by field.

The sidecar's schema is written by :mod:`photofit.synth.capture`; users' own captures need only
``schema``, ``schema_version``, ``camera`` and ``geometry`` (``truth`` is never read here).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..errors import PhotofitError, check_choice
from ..validate import check_fields, check_number, check_numbers, is_number, require
from .files import read_json_object
from .images import read_image

__all__ = [
    "CAPTURE_SCHEMA",
    "SUPPORTED_SCHEMA_VERSIONS",
    "load_sidecar",
    "load_capture",
    "find_sidecar",
    "check_sphere_geometry",
    "check_image_block",
]

#: The tone curves a sidecar's ``image.encoding`` may name.
ENCODINGS = ("srgb", "gamma", "linear", "response")

CAPTURE_SCHEMA = "photofit.capture"
SUPPORTED_SCHEMA_VERSIONS = (1,)
_TOP_LEVEL = {
    "schema",
    "schema_version",
    "camera",
    "geometry",
    "image",
    "files",
    "truth",
    "bracket",
}


def load_sidecar(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and validate a capture sidecar; every error names the file and the field."""
    path = os.fspath(path)
    data = read_json_object(path, "a JSON object")
    check_fields(data, _TOP_LEVEL, path)
    if require(data, "schema", str, path) != CAPTURE_SCHEMA:
        raise PhotofitError(f"{path}.schema: expected {CAPTURE_SCHEMA!r}, got {data['schema']!r}")
    version = require(data, "schema_version", int, path)
    if version not in SUPPORTED_SCHEMA_VERSIONS:
        raise PhotofitError(
            f"{path}.schema_version: {version} is not supported (this photofit "
            f"reads {', '.join(map(str, SUPPORTED_SCHEMA_VERSIONS))})"
        )
    from ..camera import camera_from_dict  # start-up cost: loads the numba kernels

    camera_from_dict(require(data, "camera", dict, path), where=f"{path}: camera")
    geometry = require(data, "geometry", dict, path)
    kind = require(geometry, "kind", str, f"{path}: geometry")
    if kind == "sphere":
        check_sphere_geometry(geometry, f"{path}: geometry")
    elif kind == "mesh":
        require(geometry, "path", str, f"{path}: geometry")
        pose = require(geometry, "pose", list, f"{path}: geometry")
        if len(pose) != 4 or not all(
            isinstance(row, list) and len(row) == 4 and all(is_number(v, finite=True) for v in row)
            for row in pose
        ):
            raise PhotofitError(f"{path}: geometry.pose: expected a 4x4 matrix of finite numbers")
    elif kind == "normals":  # a normal map file beside the sidecar (photofit.io.normalmap)
        require(geometry, "path", str, f"{path}: geometry")
    else:
        raise PhotofitError(
            f"{path}: geometry.kind: expected 'sphere', 'mesh' or 'normals', got {kind!r}"
        )
    check_image_block(data.get("image", {}), f"{path}: image")
    files = data.get("files", {})
    if not isinstance(files, dict):
        raise PhotofitError(f"{path}.files: expected dict, got {type(files).__name__}")
    return data


def check_sphere_geometry(geometry: dict[str, Any], where: str) -> None:
    """A sphere's ``geometry`` block (a capture's sidecar, a light set's ``photofit.json``):
    ``radius`` in (0, 1e9], ``centre_camera`` three finite numbers, and where given
    ``centre_image`` two and ``radius_image_px`` > 0 (each at most 1e9 in magnitude)."""
    radius = require(geometry, "radius", float, where)
    check_number(f"{where}.radius", radius, 0, 1e9, low_open=True)
    check_numbers(f"{where}.centre_camera", require(geometry, "centre_camera", list, where), 3)
    for value in require(geometry, "centre_camera", list, where):
        check_number(f"{where}.centre_camera", value, -1e9, 1e9)
    if "centre_image" in geometry:
        for value in check_numbers(f"{where}.centre_image", geometry["centre_image"], 2):
            check_number(f"{where}.centre_image", value, -1e9, 1e9)
    if "radius_image_px" in geometry:
        check_number(f"{where}.radius_image_px", geometry["radius_image_px"], 0, 1e9, low_open=True)


def check_image_block(image: Any, where: str) -> None:
    """A sidecar's ``image`` block: ``bit_depth`` a whole number 1..32, ``encoding`` one of
    the tone curves photofit undoes, ``gamma`` in (0, 10]."""
    if not isinstance(image, dict):
        raise PhotofitError(f"{where}: expected dict, got {type(image).__name__}")
    if "bit_depth" in image:
        check_number(f"{where}.bit_depth", image["bit_depth"], 1, 32, integer=True)
    if "encoding" in image:
        check_choice(f"{where}.encoding", image["encoding"], ENCODINGS)
    if "gamma" in image:
        check_number(f"{where}.gamma", image["gamma"], 0, 10, low_open=True)


def find_sidecar(image_path: str | os.PathLike[str]) -> str | None:
    """``NAME.json`` beside ``NAME.png`` (None when there is none)."""
    candidate = os.path.splitext(os.fspath(image_path))[0] + ".json"
    return candidate if os.path.isfile(candidate) else None


def load_capture(path: str | os.PathLike[str]) -> tuple[np.ndarray, int, dict[str, Any], str, str]:
    """An image and its sidecar, from the path of either.

    Returns
    -------
    image : (H, W, 3) float32
        As stored (still encoded), in [0, 1].
    bit_depth : int
    sidecar : dict
    image_path, sidecar_path : str
    """
    path = os.fspath(path)
    if path.lower().endswith(".json"):
        sidecar_path = path
        sidecar = load_sidecar(path)
        files = sidecar.get("files", {})
        name = files.get("image") if isinstance(files, dict) else None
        if not isinstance(name, str):
            raise PhotofitError(f"{path}: files.image: missing (which image is this?)")
        image_path = os.path.join(os.path.dirname(path), name)
    else:
        image_path = path
        if not os.path.isfile(path):  # the image itself first, then its sidecar
            raise PhotofitError(f"{path}: no such image")
        found = find_sidecar(path)
        if found is None:
            raise PhotofitError(
                f"{path}: no sidecar {os.path.splitext(path)[0]}.json beside it "
                "(or find the sphere in the image: detect_sphere=True)"
            )
        sidecar_path = found
        sidecar = load_sidecar(sidecar_path)
    image, bit_depth = read_image(image_path)
    width, height = sidecar["camera"]["width"], sidecar["camera"]["height"]
    if image.shape[:2] != (height, width):
        raise PhotofitError(
            f"{image_path}: image is {image.shape[1]}x{image.shape[0]} but "
            f"{sidecar_path} says camera {width}x{height}"
        )
    return image, bit_depth, sidecar, image_path, sidecar_path
