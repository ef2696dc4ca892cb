"""Photo sets in the DiLiGenT layout, which photometric-stereo tools already read.

A folder with ``filenames.txt`` (one image per line), ``light_directions.txt`` (one ``x y z``
per line, camera space: x right, y up, z toward the viewer), ``light_intensities.txt`` (one
``r g b`` per line), ``mask.png`` and the images (16-bit PNG in DiLiGenT itself; 8-bit TGA and
others are read too). Optionally ``Normal_gt.png``: normals encoded as ``(n + 1) / 2`` in a 16-bit
PNG (rows down, RGB = xyz).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..errors import PhotofitError

__all__ = ["LightSet", "read_light_set", "format_light_list", "encode_normal_map"]


@dataclass(frozen=True)
class LightSet:
    """The lists of a DiLiGenT folder (images are read on demand)."""

    folder: str
    filenames: tuple
    directions: np.ndarray
    intensities: np.ndarray
    mask_path: str | None

    def image_path(self, index):
        return os.path.join(self.folder, self.filenames[index])


def _read_rows(path, columns):
    try:
        with open(path, encoding="utf-8") as handle:
            lines = [line.split() for line in handle if line.strip()]
    except FileNotFoundError:
        raise PhotofitError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise PhotofitError(f"{path}: not a text file") from None
    rows = []
    for number, parts in enumerate(lines, 1):
        try:
            values = [float(p) for p in parts]
        except ValueError:
            values = []
        if len(values) != columns or not all(np.isfinite(values)):
            raise PhotofitError(f"{path}: line {number} is not {columns} finite numbers")
        rows.append(values)
    return np.array(rows, dtype=float).reshape(-1, columns)


def read_light_set(folder):
    """Read a DiLiGenT-layout folder's lists, checking that they agree."""
    folder = os.fspath(folder)
    if not os.path.isdir(folder):
        raise PhotofitError(f"{folder}: not a folder")
    names_path = os.path.join(folder, "filenames.txt")
    try:
        with open(names_path, encoding="utf-8") as handle:
            filenames = tuple(line.strip() for line in handle if line.strip())
    except FileNotFoundError:
        raise PhotofitError(f"{names_path}: no such file") from None
    except UnicodeDecodeError:
        raise PhotofitError(f"{names_path}: not a text file") from None
    for name in filenames:
        if os.path.isabs(name) or ".." in name.replace("\\", "/").split("/"):
            raise PhotofitError(f"{names_path}: {name!r} points outside the folder")
    directions = _read_rows(os.path.join(folder, "light_directions.txt"), 3)
    intensities_path = os.path.join(folder, "light_intensities.txt")
    intensities = (_read_rows(intensities_path, 3) if os.path.exists(intensities_path)
                   else np.ones((len(filenames), 3)))
    if not (len(filenames) == len(directions) == len(intensities)):
        raise PhotofitError(f"{folder}: filenames.txt has {len(filenames)} lines, "
                            f"light_directions.txt {len(directions)}, light_intensities.txt "
                            f"{len(intensities)}: they must agree")
    if len(filenames) == 0:
        raise PhotofitError(f"{names_path}: lists no images")
    lengths = np.linalg.norm(directions, axis=1)
    if np.any(lengths == 0):
        raise PhotofitError(f"{os.path.join(folder, 'light_directions.txt')}: line "
                            f"{int(np.argmin(lengths)) + 1} is a direction of zero length")
    directions = directions / lengths[:, None]
    mask = os.path.join(folder, "mask.png")
    return LightSet(folder, filenames, directions, intensities,
                    mask if os.path.exists(mask) else None)


def format_light_list(rows):
    """Write rows of numbers, one line each, as DiLiGenT's text lists do."""
    return "".join(" ".join(f"{v:.9g}" for v in row) + "\n" for row in rows)


def encode_normal_map(normals):
    """Unit normals (H, W, 3) -> uint16 (n + 1) / 2 codes; zero vectors map to mid-grey."""
    return np.rint(np.clip((np.asarray(normals) + 1.0) / 2.0, 0, 1) * 65535).astype(np.uint16)
