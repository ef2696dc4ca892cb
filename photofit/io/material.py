"""Material files: JSON with the coefficients of :class:`photofit.model.Material`.

Example::

    {"kd": 0.7, "ka": 0.1, "ks": 0.4, "shininess": 30,
     "surface_colour": [0.9, 0.6, 0.3], "specular_tint": "white"}

Every field is optional (the defaults of :class:`~photofit.model.Material`); an unknown field or
a value of the wrong type is an error naming the file and the field.
"""

from __future__ import annotations

import os
from typing import Any

from ..errors import PhotofitError
from ..model import Material
from .files import read_json_object

__all__ = ["MATERIAL_FIELDS", "load_material"]

MATERIAL_FIELDS = {
    "kd": (int, float),
    "ka": (int, float),
    "ks": (int, float),
    "shininess": (int, float),
    "surface_colour": (list,),
    "specular_tint": (str,),
}


def load_material(path: str | os.PathLike[str],
                  overrides: dict[str, Any] | None = None) -> Material:
    """Read a material file; ``overrides`` (a dict of fields) win over the file's values."""
    path = os.fspath(path)
    data = read_json_object(path, "a JSON object of material fields")
    for key, value in data.items():
        if key not in MATERIAL_FIELDS:
            raise PhotofitError(f"{path}: unknown field {key!r} "
                                f"(valid: {', '.join(MATERIAL_FIELDS)})")
        if isinstance(value, bool) or not isinstance(value, MATERIAL_FIELDS[key]):
            raise PhotofitError(f"{path}: field {key!r} has the wrong type "
                                f"({type(value).__name__})")
    if "surface_colour" in data:
        colour = data["surface_colour"]
        if len(colour) != 3 or not all(isinstance(c, int | float) and not isinstance(c, bool)
                                       for c in colour):
            raise PhotofitError(f"{path}: field 'surface_colour' must be 3 numbers")
    data.update(overrides or {})
    material = Material(**data)
    try:
        return material.validate()
    except PhotofitError as exc:
        raise PhotofitError(f"{path}: {exc}") from None
