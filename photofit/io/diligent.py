"""Photo sets in the DiLiGenT layout, which photometric-stereo tools already read, and plain
folders of images.

A folder with ``filenames.txt`` (one image per line), ``light_directions.txt`` (one ``x y z``
per line, camera space: x right, y up, z toward the viewer), ``light_intensities.txt`` (one
``r g b`` per line), ``mask.png`` and the images (16-bit PNG in DiLiGenT itself; 8-bit TGA and
others are read too). Optionally ``Normal_gt.png``: normals encoded as ``(n + 1) / 2`` in a 16-bit
PNG (rows down, RGB = xyz).

What users have is often less: no ``filenames.txt`` (a folder of images, taken in sorted name
order, or a list given elsewhere), a count line on top of the light lists (``12`` then 12
rows), no light lists at all (the lights are what is to be calibrated), a mask named
``NAME.mask.tga`` or anything else. :func:`read_light_set` reads all of these.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError
from .files import (
    output_transaction,
    read_lines,  # size and line caps
    write_json,
    write_text,
)
from .images import write_pixels

__all__ = [
    "LightSet",
    "read_light_set",
    "find_mask",
    "format_light_list",
    "encode_normal_map",
    "write_set_folder",
    "IMAGE_SUFFIXES",
]


@dataclass(frozen=True)
class LightSet:
    """The lists of a DiLiGenT folder (images are read on demand).

    ``directions`` is None when the folder lists no lights; ``intensities`` is None when it
    lists no intensities (then all ones are assumed where lights are listed).
    """

    folder: str
    filenames: tuple
    directions: np.ndarray | None
    intensities: np.ndarray | None
    mask_path: str | None

    def image_path(self, index: int) -> str:
        return os.path.join(self.folder, self.filenames[index])


def _read_rows(path, columns, positive=False):
    lines = [line.split() for line in read_lines(path)]
    if lines and len(lines[0]) == 1 and columns > 1:  # a count line on top: "12" then 12 rows
        try:
            declared = float(lines[0][0])
        except ValueError:
            declared = -1.0
        if declared != len(lines) - 1:
            raise PhotofitError(
                f"{path}: line 1 is not {columns} numbers, nor the count of the "
                f"{len(lines) - 1} rows below it"
            )
        lines = lines[1:]
    rows = []
    for number, parts in enumerate(lines, 1):
        try:
            values = [float(p) for p in parts]
        except ValueError:
            values = []
        if len(values) != columns or not all(np.isfinite(values)):
            raise PhotofitError(f"{path}: line {number} is not {columns} finite numbers")
        if max(abs(v) for v in values) > 1e6:  # 1e308 overflows when it is normalised
            raise PhotofitError(f"{path}: line {number}: numbers above 1e6 in magnitude")
        if positive and min(values) < 1e-6:  # an intensity: the albedo is divided by it
            raise PhotofitError(f"{path}: line {number}: intensities must be at least 1e-6")
        rows.append(values)
    return np.array(rows, dtype=float).reshape(-1, columns)


#: Image files a plain folder is read for (sorted by name).
IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".tga", ".jpg", ".jpeg", ".exr", ".bmp")


def _is_auxiliary(name):
    lower = name.lower()
    return "mask" in lower or lower.startswith(("normal_gt", "."))


def _read_names(path):
    return tuple(read_lines(path))


def find_mask(folder: str) -> str | None:
    """``mask.png``, else the one file whose name has ``mask`` in it; None when there is none."""
    if os.path.exists(os.path.join(folder, "mask.png")):
        return os.path.join(folder, "mask.png")
    found = sorted(
        n for n in os.listdir(folder) if "mask" in n.lower() and n.lower().endswith(IMAGE_SUFFIXES)
    )
    if len(found) > 1:
        raise PhotofitError(
            f"{folder}: several mask files ({', '.join(found[:3])}); give the one to use"
        )
    return os.path.join(folder, found[0]) if found else None


def read_light_set(
    folder: str,
    list_path: str | None = None,
    mask_path: str | None = None,
    require_lights: bool = True,
) -> LightSet:
    """Read a light set's lists, checking that they agree.

    Parameters
    ----------
    folder : path
        A DiLiGenT-layout folder, or a plain folder of images.
    list_path : path, optional
        The image names, one a line (relative to ``folder``); default ``filenames.txt``, else
        every image file of the folder in sorted order (masks and ``Normal_gt`` left out).
    mask_path : path, optional
        The sphere's mask; default :func:`find_mask`.
    require_lights : bool
        Refuse a folder without ``light_directions.txt`` (its lights are not known).
    """
    folder = os.fspath(folder)
    if not os.path.isdir(folder):
        raise PhotofitError(f"{folder}: not a folder")
    names_path = (
        os.path.join(folder, "filenames.txt") if list_path is None else os.fspath(list_path)
    )
    if list_path is not None or os.path.exists(names_path):
        filenames = _read_names(names_path)
    else:
        names_path = folder
        filenames = tuple(
            sorted(
                n
                for n in os.listdir(folder)
                if n.lower().endswith(IMAGE_SUFFIXES)
                and not _is_auxiliary(n)
                and os.path.isfile(os.path.join(folder, n))
            )
        )
        if not filenames:
            raise PhotofitError(f"{folder}: no filenames.txt and no image files")
    for name in filenames:
        if os.path.isabs(name) or ".." in name.replace("\\", "/").split("/"):
            raise PhotofitError(f"{names_path}: {name!r} points outside the folder")
    if len(filenames) == 0:
        raise PhotofitError(f"{names_path}: lists no images")
    seen: dict[str, int] = {}
    for number, name in enumerate(filenames, 1):
        first = seen.setdefault(os.path.normpath(name), number)
        if first != number:
            raise PhotofitError(
                f"{names_path}: line {number}: {name!r} is listed twice (line {first})"
            )
    directions_path = os.path.join(folder, "light_directions.txt")
    directions = intensities = None
    if os.path.exists(directions_path) or require_lights:
        directions = _read_rows(directions_path, 3)
    intensities_path = os.path.join(folder, "light_intensities.txt")
    if os.path.exists(intensities_path):
        intensities = _read_rows(intensities_path, 3, positive=True)
    counts = [("images", len(filenames))]
    if directions is not None:
        counts.append(("light_directions.txt", len(directions)))
    if intensities is not None:
        counts.append(("light_intensities.txt", len(intensities)))
    if len({n for _, n in counts}) > 1:
        raise PhotofitError(
            f"{folder}: "
            + ", ".join(f"{what} {n}" for what, n in counts)
            + " lines: they must agree"
        )
    if directions is not None:
        lengths = np.linalg.norm(directions, axis=1)
        if np.any(lengths == 0):
            raise PhotofitError(
                f"{directions_path}: line {int(np.argmin(lengths)) + 1} is a "
                "direction of zero length"
            )
        directions = directions / lengths[:, None]
        if intensities is None:
            intensities = np.ones((len(filenames), 3))
    if mask_path is None:
        mask_path = find_mask(folder)
    elif not os.path.isfile(mask_path):
        raise PhotofitError(f"{mask_path}: no such file")
    return LightSet(folder, filenames, directions, intensities, mask_path)


def format_light_list(rows: Iterable[Iterable[float]]) -> str:
    """Write rows of numbers, one line each, as DiLiGenT's text lists do."""
    return "".join(" ".join(f"{v:.9g}" for v in row) + "\n" for row in rows)


def encode_normal_map(normals: ArrayLike) -> np.ndarray:
    """Unit normals (H, W, 3) -> uint16 (n + 1) / 2 codes; zero vectors map to mid-grey."""
    return np.rint(np.clip((np.asarray(normals) + 1.0) / 2.0, 0, 1) * 65535).astype(np.uint16)


#: The files of a calibrated light set besides its images.
_SET_FILES = (
    "filenames.txt",
    "light_directions.txt",
    "light_intensities.txt",
    "mask.png",
    "photofit.json",
    "lights.json",
)


def write_set_folder(
    output: str,
    source_folder: str,
    filenames: Sequence[str],
    directions: np.ndarray,
    intensities: np.ndarray,
    mask: np.ndarray,
    sidecar: dict[str, Any],
    results: dict[str, Any],
    force: bool = False,
    link_images: bool = True,
) -> str:
    """Write a complete light set: the lists, ``mask.png``, the images and two JSON files.

    The images are symbolic links to ``source_folder``'s files (relative, so the pair can move
    together), or copies where links cannot be made; ``photofit.json`` is the set's sidecar
    (camera, sphere, the tone curve found) and ``results`` goes to ``lights.json``. Every path
    is checked before anything is written, and the set is one transaction
    (:func:`photofit.io.files.output_transaction`): all of it appears, or none of it, and a
    folder this call made is removed again.
    """
    output = os.fspath(output)
    links = [] if not link_images else list(filenames)
    at = {name: os.path.join(output, name) for name in (*_SET_FILES, *links)}
    created = []  # the folders this call makes: removed again if it fails
    for folder in {output, *(os.path.dirname(path) for path in at.values())}:
        missing, folder = [], os.path.abspath(folder)
        while not os.path.isdir(folder):
            missing.append(folder)
            folder = os.path.dirname(folder)
        for made in reversed(missing):
            os.mkdir(made)
            created.append(made)
    try:
        # one transaction: every file staged, then all moved into place, or none
        with output_transaction(at.values(), force) as staged:
            listed = "".join(f + "\n" for f in filenames)
            write_text(staged[at["filenames.txt"]], listed, True)
            write_text(staged[at["light_directions.txt"]], format_light_list(directions), True)
            write_text(staged[at["light_intensities.txt"]], format_light_list(intensities), True)
            mask_codes = np.asarray(mask, np.uint8) * 255
            write_pixels(staged[at["mask.png"]], mask_codes, force=True)
            for name in links:
                source = os.path.abspath(os.path.join(source_folder, name))
                final = os.path.dirname(os.path.abspath(at[name]))  # the link's text is
                try:  # relative to where it will lie, so the pair can move together
                    os.symlink(os.path.relpath(source, final), staged[at[name]])
                except OSError:
                    shutil.copyfile(source, staged[at[name]])
            write_json(staged[at["photofit.json"]], sidecar, True)
            write_json(staged[at["lights.json"]], results, True)
    except BaseException:
        for folder in reversed(created):
            shutil.rmtree(folder, ignore_errors=True)
        raise
    return output
