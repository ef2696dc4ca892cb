"""Mitsuba 3 BSDF descriptions: the BSDFs photofit renders with, their parameters, and checks.

Pure data and validation (Mitsuba itself is not imported here): a description is
``{"type": ..., parameter: value, ...}`` in Mitsuba's own names, checked by :func:`check_bsdf`
and turned into Mitsuba's scene-dictionary form by :func:`mitsuba_bsdf`. Split from
:mod:`photofit.synth.mitsuba_render`, which renders with them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import PhotofitError, check_choice

__all__ = ["BSDF_TYPES", "BSDF_PARAMETERS", "DISTRIBUTIONS", "check_bsdf", "mitsuba_bsdf"]

#: Mitsuba BSDFs this renderer accepts.
BSDF_TYPES = ("diffuse", "plastic", "roughplastic", "roughconductor", "principled")
#: Microfacet distributions of the rough BSDFs.
DISTRIBUTIONS = ("ggx", "beckmann")
#: Parameters of each BSDF (Mitsuba's names), with the defaults used here. ``None`` means
#: Mitsuba's own default applies (and the parameter is left out). Colours are RGB triples or
#: one number; ``material`` names a conductor from Mitsuba's table (``"Al"``, ``"Au"``, ...).
BSDF_PARAMETERS: dict[str, dict[str, Any]] = {
    "diffuse": {"reflectance": 0.5},
    "plastic": {
        "diffuse_reflectance": 0.5,
        "specular_reflectance": None,
        "int_ior": 1.49,
        "ext_ior": 1.000277,
        "nonlinear": False,
    },
    "roughplastic": {
        "distribution": "ggx",
        "alpha": 0.1,
        "diffuse_reflectance": 0.5,
        "specular_reflectance": None,
        "int_ior": 1.49,
        "ext_ior": 1.000277,
        "nonlinear": False,
    },
    "roughconductor": {
        "distribution": "ggx",
        "alpha": 0.1,
        "material": "Al",
        "eta": None,
        "k": None,
        "specular_reflectance": None,
    },
    "principled": {
        "base_color": 0.5,
        "roughness": 0.5,
        "metallic": 0.0,
        "specular": 0.5,
        "spec_tint": None,
        "anisotropic": None,
        "sheen": None,
        "clearcoat": None,
        "clearcoat_gloss": None,
        "spec_trans": None,
        "eta": None,
    },
}
_COLOURS = {"reflectance", "diffuse_reflectance", "specular_reflectance", "base_color", "eta", "k"}
_STRINGS = {"distribution", "material"}
_BOOLS = {"nonlinear"}


def check_bsdf(bsdf: dict[str, Any] | str) -> dict[str, Any]:
    """A complete, validated BSDF description: ``{"type": ..., parameter: value, ...}``.

    Parameters
    ----------
    bsdf : dict or str
        Mitsuba's BSDF type (one of :data:`BSDF_TYPES`) and any of its parameters
        (:data:`BSDF_PARAMETERS`); a string is a type with the default parameters.

    Returns
    -------
    dict
        JSON-ready: the type, then every parameter with a value (given or the default).
    """
    if isinstance(bsdf, str):
        bsdf = {"type": bsdf}
    if not isinstance(bsdf, dict):
        raise PhotofitError(f"bsdf: expected a dict with a 'type' or a type name, got {bsdf!r}")
    kind = check_choice("bsdf type", bsdf.get("type"), BSDF_TYPES)
    known = BSDF_PARAMETERS[kind]
    unknown = sorted(set(bsdf) - set(known) - {"type"})
    if unknown:
        raise PhotofitError(
            f"bsdf: {kind} has no parameter {unknown[0]!r} (it has {', '.join(known)})"
        )
    out = {"type": kind}
    for name, default in known.items():
        value = bsdf.get(name, default)
        if value is None:
            continue
        if name in _STRINGS:
            if name == "distribution":
                value = check_choice(f"bsdf {name}", value, DISTRIBUTIONS)
            elif not isinstance(value, str):
                raise PhotofitError(f"bsdf {name}: expected a name, got {value!r}")
        elif name in _BOOLS:
            value = bool(value)
        else:
            array = np.asarray(value, float)
            if array.shape not in ((), (3,)) or not np.all(np.isfinite(array)) or np.any(array < 0):
                raise PhotofitError(
                    f"bsdf {name}: must be a number or an RGB triple, finite "
                    f"and >= 0, got {value!r}"
                )
            if name == "alpha" and (array.shape != () or not 0 < float(array) <= 1):
                raise PhotofitError(f"bsdf alpha: must be in (0, 1] (one number), got {value!r}")
            value = [float(v) for v in array] if array.shape == (3,) else float(array)
        out[name] = value
    return out


def mitsuba_bsdf(spec: dict[str, Any]) -> dict[str, Any]:
    """Mitsuba's scene-dictionary form of a checked BSDF description."""
    entry = {}
    for name, value in spec.items():
        if name in _COLOURS and isinstance(value, list):
            value = {"type": "rgb", "value": value}
        entry[name] = value
    return entry
