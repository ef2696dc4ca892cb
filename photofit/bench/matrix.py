"""A benchmark definition (JSON) and the cases of its matrix.

A definition names a benchmark, fixes a few settings, and lists the values of each axis::

    {"schema": "photofit.bench.definition", "schema_version": 1, "name": "standard",
     "settings": {"size": 256, "projection": "orthographic", "shading": "phong",
                  "fit_model": "auto", "calibration": "known-sensor"},
     "axes": {"renderer": ["scanline", "pyrender-phong"],
              "geometry": ["sphere", "icosphere-4", {"name": "capsule", "mesh": "capsule.obj",
                                                     "rotate_deg": [70, 0, 30]}],
              "material": [{"name": "glossy", "kd": 0.7, "ks": 0.4, "shininess": 30}],
              "light": [{"angle_deg": 30, "azimuth_deg": 45}, [0.3, 0.5, 0.8]],
              "sensor": [{"name": "ideal"}, {"name": "srgb8", "tone_curve": "srgb",
                                             "bit_depth": 8}],
              "noise": [{"name": "none"}, {"name": "low", "full_well": 20000, "read_noise": 2}],
              "seed": [0, 1]}}

The cases are the cross product of the axes (:data:`AXES`, each with a default of one value).
Each case's parameters are written out in full (every material coefficient, every sensor field)
and hashed: :attr:`Case.case_id` (16 hex digits of SHA-256 of the canonical JSON) is stable
across runs and machines, and the case's noise seed is taken from the same hash, so a case gives
the same numbers wherever and whenever it runs. A definition's id hashes its normalised content.

Geometry values: ``"sphere"`` (an icosphere rendered, fitted as an exact sphere),
``"icosphere-N"`` (the icosphere of ``N`` subdivisions fitted as a mesh, through the scanline
shader's G-buffer), or a mesh file: a name ``"NAME"`` or ``{"mesh": "FILE"}``, looked up beside
the definition file and then in the project's ``samples/meshes``, and loaded once when the
definition is parsed (a file that is not a mesh is refused then, before anything is written;
the standard definition's ``capsule.obj`` ships beside it). Light values: a direction
``[x, y, z]`` (camera space, toward the light) or ``{"angle_deg": a, "azimuth_deg": b}`` (``a``
from the view axis +z). Sensor values: :class:`photofit.synth.sensor.Sensor` fields except the
noise, which is its own axis (``full_well``, ``read_noise``).
"""

from __future__ import annotations

import collections
import hashlib
import itertools
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import PhotofitError
from ..validate import is_number

__all__ = ["DEFINITION_SCHEMA", "AXES", "SETTINGS", "Definition", "Case", "load_definition",
           "parse_definition", "shipped_definitions", "canonical_json", "noise_level"]

DEFINITION_SCHEMA = "photofit.bench.definition"
DEFINITION_SCHEMA_VERSION = 1
#: Calibrations a case can use between the capture and the fit (see photofit.bench.case):
#: the known sensor undone, or a calibration profile measured on the sensor's frames.
CALIBRATIONS = ("known-sensor", "profile")
#: Settings shared by every case, and their defaults.
SETTINGS = {"size": 256, "projection": "orthographic", "shading": "phong", "fit_model": "auto",
            "calibration": "known-sensor"}
_DEFAULT_MATERIAL = {"name": "glossy", "kd": 0.7, "ka": 0.1, "ks": 0.4, "shininess": 30.0,
                     "surface_colour": [0.9, 0.6, 0.3], "specular_tint": "white"}
#: The axes of the matrix, in the order cases are enumerated, with their defaults.
AXES = {"renderer": ["scanline"], "geometry": ["sphere"], "material": [_DEFAULT_MATERIAL],
        "light": [[0.3, 0.5, 0.8]], "sensor": [{"name": "ideal"}], "noise": [{"name": "none"}],
        "seed": [0]}
#: Axes whose values fix the rendered radiance (cases that share them share one render).
RENDER_AXES = ("renderer", "geometry", "material", "light")
SHIPPED_FOLDER = Path(__file__).resolve().parent
SAMPLE_MESHES = SHIPPED_FOLDER.parents[1] / "samples" / "meshes"
_SENSOR_KEYS = ("exposure", "gains", "colour_matrix", "vignetting", "black_level", "tone_curve",
                "gamma", "bit_depth", "jpeg_quality")


def canonical_json(data):
    """The one JSON text of ``data`` that is hashed: sorted keys, no spaces."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _digest(data):
    return hashlib.sha256(canonical_json(data).encode()).hexdigest()


def noise_level(full_well, read_noise):
    r"""Noise standard deviation of a mid-grey signal (0.5 of the range), linear units:
    :math:`\sqrt{0.5 / F + (\sigma / F)^2}`; 0 without noise (``full_well`` None)."""
    if full_well is None:
        return 0.0
    return float(np.sqrt(0.5 / full_well + (read_noise / full_well) ** 2))


@dataclass(frozen=True)
class Case:
    """One cell of the matrix.

    Attributes
    ----------
    case_id : str
        16 hex digits of SHA-256 of :attr:`params` (canonical JSON).
    params : dict
        Everything that determines the case, written out in full (JSON-ready).
    labels : dict
        Flat, readable columns for tables (axis value names and the numbers plotted against).
    seed : int
        The noise seed, from the same hash as ``case_id``.
    mesh_path : str or None
        The mesh file found for a mesh geometry (not hashed: the case is the same wherever
        the project lives).
    """

    case_id: str
    params: dict
    labels: dict
    seed: int
    mesh_path: str | None = None

    @property
    def render_key(self):
        """What fixes the rendered radiance: cases with equal keys share one render."""
        keys = (*RENDER_AXES, "size", "projection", "shading")
        return canonical_json({k: self.params[k] for k in keys})


@dataclass(frozen=True)
class Definition:
    """A parsed benchmark definition.

    Attributes
    ----------
    name : str
    definition_id : str
        SHA-256 (16 hex digits) of :attr:`data`.
    data : dict
        The normalised definition (every axis value written out), JSON-ready.
    source : str
        Where it came from (a path), for messages.
    cases : tuple of Case
    given : dict
        The definition as given (before normalisation), for :meth:`with_settings`.
    """

    name: str
    definition_id: str
    data: dict
    source: str
    cases: tuple
    given: dict | None = None

    @property
    def renderers(self):
        return tuple(self.data["axes"]["renderer"])

    def with_settings(self, **settings):
        """The same definition with some settings replaced (``calibration="profile"``, ...),
        parsed and validated again: a new definition id and new case ids."""
        given = self.given if self.given is not None else self.data
        data = {**given, "settings": {**given.get("settings", {}), **settings}}
        return parse_definition(data, self.source)


def shipped_definitions():
    """Names of the definitions that ship with photofit (``standard``, ...)."""
    return sorted(p.stem for p in SHIPPED_FOLDER.glob("*.json"))


def load_definition(name_or_path):
    """Read a definition file, or a shipped one by name (see :func:`shipped_definitions`)."""
    from ..io.files import read_json_object

    text = os.fspath(name_or_path)
    path = Path(text)
    if not path.is_file() and text in shipped_definitions():
        path = SHIPPED_FOLDER / f"{text}.json"
    elif not path.is_file():
        raise PhotofitError(f"{text}: no such definition file or shipped definition (shipped: "
                            f"{', '.join(shipped_definitions())})")
    data = read_json_object(path, "a benchmark definition (a JSON object)")
    return parse_definition(data, os.fspath(path))


class _Where:
    """Builds one-line messages naming the definition file and the item."""

    def __init__(self, source):
        self.source = source

    def error(self, where, what):
        return PhotofitError(f"{self.source}: {where}: {what}")

    def check_keys(self, where, value, allowed):
        if not isinstance(value, dict):
            raise self.error(where, "expected an object")
        unknown = sorted(set(value) - set(allowed))
        if unknown:
            raise self.error(where, f"unknown field {unknown[0]!r} (valid: "
                                    f"{', '.join(sorted(allowed))})")


def _number(w, where, value, low=-np.inf, high=np.inf):
    if not is_number(value, finite=True) or not low <= value <= high:
        raise w.error(where, f"expected a number in [{low:g}, {high:g}], got {value!r}")
    return float(value)


def _settings(w, data):
    settings = data.get("settings", {})
    w.check_keys("settings", settings, SETTINGS)
    out = dict(SETTINGS, **settings)
    size = out["size"]
    if isinstance(size, bool) or not isinstance(size, int) or not 32 <= size <= 4096:
        raise w.error("settings.size", f"expected a whole number of pixels in 32..4096, got "
                                       f"{size!r}")
    from ..camera import PROJECTIONS
    from ..fit import MODELS
    from ..raster import SHADING_MODES

    for key, valid in (("projection", PROJECTIONS), ("shading", SHADING_MODES),
                       ("fit_model", MODELS), ("calibration", CALIBRATIONS)):
        if out[key] not in valid:
            raise w.error(f"settings.{key}", f"unknown value {out[key]!r} (valid: "
                                             f"{', '.join(valid)})")
    return out


def _renderer(w, where, value):
    from ..synth.capture import RENDERERS

    valid = (*RENDERERS, "mitsuba")  # mitsuba: photofit.synth.mitsuba_notes
    if value not in valid:
        raise w.error(where, f"unknown renderer {value!r} (valid: {', '.join(valid)})")
    return value


def _mesh_file(w, where, name, folder):
    candidates = [Path(folder) / name, SAMPLE_MESHES / name]
    if not Path(name).suffix:
        candidates += [SAMPLE_MESHES / f"{name}.obj"]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise w.error(where, f"unknown geometry {name!r}: not 'sphere', 'icosphere-N' or a mesh "
                         f"file beside the definition or in {SAMPLE_MESHES}")


def _checked_mesh(w, where, name, folder):
    """The mesh file of a geometry, loaded once (:func:`photofit.mesh.load_mesh`) so that a file
    that is not a mesh photofit reads is refused with the definition, before anything is
    written; returns its path."""
    from ..mesh import load_mesh

    path = _mesh_file(w, where, name, folder)
    try:
        load_mesh(path)
    except PhotofitError as exc:
        raise w.error(where, str(exc)) from None
    return os.fspath(path)


def _geometry(w, where, value, folder):
    """-> the normalised description (the mesh path as given, so that ids do not depend on
    where the project lives) and the file found."""
    if isinstance(value, str):
        value = {"name": value}
    w.check_keys(where, value, ("name", "mesh", "rotate_deg"))
    name = value.get("name", value.get("mesh"))
    if not isinstance(name, str) or not name:
        raise w.error(where, "expected a name or a 'mesh' file")
    rotate = [_number(w, f"{where}.rotate_deg", r, -360, 360)
              for r in value.get("rotate_deg", [0, 0, 0])]
    if len(rotate) != 3:
        raise w.error(f"{where}.rotate_deg", "expected three angles (degrees about x, y, z)")
    if "mesh" not in value and name == "sphere":
        return {"name": "sphere", "kind": "sphere", "rotate_deg": rotate}
    if "mesh" not in value and name.startswith("icosphere-"):
        level = name.split("-", 1)[1]
        if not level.isdigit() or len(level) > 2 or not 0 <= int(level) <= 7:
            raise w.error(where, f"unknown geometry {name!r} (icosphere-N takes N in 0..7)")
        return {"name": name, "kind": "icosphere", "subdivisions": int(level),
                "rotate_deg": rotate}
    mesh = value.get("mesh", name)
    if not isinstance(mesh, str) or not mesh:
        raise w.error(f"{where}.mesh", "expected a mesh file name")
    _mesh_file(w, where, mesh, folder)
    return {"name": name, "kind": "mesh", "mesh": mesh, "rotate_deg": rotate}


def _material(w, where, value):
    from ..model import SPECULAR_TINTS, Material

    w.check_keys(where, value, _DEFAULT_MATERIAL)
    out = dict(_DEFAULT_MATERIAL, **value)
    if not isinstance(out["name"], str) or not out["name"]:
        raise w.error(f"{where}.name", "expected a non-empty name")
    for key in ("kd", "ka", "ks", "shininess"):
        out[key] = _number(w, f"{where}.{key}", out[key], 0.0)
    colour = out["surface_colour"]
    if not isinstance(colour, list) or len(colour) != 3:
        raise w.error(f"{where}.surface_colour", "expected three numbers")
    out["surface_colour"] = [_number(w, f"{where}.surface_colour", c, 0.0) for c in colour]
    if out["specular_tint"] not in SPECULAR_TINTS:
        raise w.error(f"{where}.specular_tint", f"unknown value {out['specular_tint']!r}")
    try:
        Material(**{k: v for k, v in out.items() if k != "name"}).validate()
    except PhotofitError as exc:
        raise w.error(where, str(exc)) from None
    return out


def _light(w, where, value):
    if isinstance(value, list):
        value = {"direction": value}
    w.check_keys(where, value, ("name", "direction", "angle_deg", "azimuth_deg"))
    if "direction" in value:
        direction = value["direction"]
        if not isinstance(direction, list) or len(direction) != 3:
            raise w.error(f"{where}.direction", "expected three numbers")
        vector = np.array([_number(w, f"{where}.direction", c) for c in direction])
    elif "angle_deg" in value:
        angle = np.radians(_number(w, f"{where}.angle_deg", value["angle_deg"], 0, 89))
        azimuth = np.radians(_number(w, f"{where}.azimuth_deg", value.get("azimuth_deg", 0)))
        vector = np.array([np.sin(angle) * np.cos(azimuth), np.sin(angle) * np.sin(azimuth),
                           np.cos(angle)])
    else:
        raise w.error(where, "expected 'direction' or 'angle_deg'")
    norm = float(np.linalg.norm(vector))
    if not norm > 0 or vector[2] <= 0:
        raise w.error(where, "the light must have non-zero length and come from the camera's "
                             "side (z > 0)")
    unit = [float(c) for c in vector / norm]
    angle_deg = float(np.degrees(np.arccos(np.clip(unit[2], -1, 1))))
    name = value.get("name", f"{angle_deg:.0f}deg@" + ",".join(f"{c:.2f}" for c in unit))
    return {"name": str(name), "direction": unit, "angle_deg": round(angle_deg, 6)}


def _sensor(w, where, value):
    from ..synth.sensor import Sensor

    if isinstance(value, str):
        value = {"name": value}
    w.check_keys(where, value, ("name", *_SENSOR_KEYS))
    if not isinstance(value.get("name"), str) or not value["name"]:
        raise w.error(f"{where}.name", "expected a non-empty name")
    fields = {k: v for k, v in value.items() if k != "name"}
    try:
        sensor = Sensor.from_dict(fields)
    except (PhotofitError, TypeError, ValueError) as exc:
        raise w.error(where, str(exc).splitlines()[0]) from None
    data = sensor.to_dict()
    for key in ("full_well", "read_noise"):
        data.pop(key)
    return {"name": value["name"], **data}


def _check_profile_sensors(w, sensors):
    """The ``profile`` calibration gives the profile the sensor's tone curve; a ``response``
    curve would have to be measured from a bracket (not part of the benchmark)."""
    for index, sensor in enumerate(sensors):
        if sensor["tone_curve"] == "response" and sensor["bit_depth"] != 32:
            raise w.error(f"axes.sensor[{index}]", "the 'response' tone curve cannot be given "
                                                   "to a calibration profile (settings."
                                                   "calibration 'profile'): use 'known-sensor'")


def _noise(w, where, value):
    if isinstance(value, str):
        value = {"name": value}
    w.check_keys(where, value, ("name", "full_well", "read_noise"))
    if not isinstance(value.get("name"), str) or not value["name"]:
        raise w.error(f"{where}.name", "expected a non-empty name")
    full_well = value.get("full_well")
    if full_well is not None:
        full_well = _number(w, f"{where}.full_well", full_well, 1.0)
    read = _number(w, f"{where}.read_noise", value.get("read_noise", 0.0), 0.0)
    if full_well is None and read:
        raise w.error(where, "read_noise needs a full_well (the electrons at saturation)")
    return {"name": value["name"], "full_well": full_well, "read_noise": read}


def _seed(w, where, value):
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise w.error(where, f"expected a whole number >= 0, got {value!r}")
    return value


def parse_definition(data, source="definition"):
    """Validate and normalise a definition (a dict); returns a :class:`Definition`.

    Every problem is one :class:`PhotofitError` naming ``source`` and the item, e.g.
    ``"my.json: axes.shape: unknown axis (valid: renderer, geometry, ...)"``.
    """
    w = _Where(source)
    w.check_keys("definition", data, ("schema", "schema_version", "name", "description",
                                      "settings", "axes"))
    if data.get("schema", DEFINITION_SCHEMA) != DEFINITION_SCHEMA:
        raise w.error("schema", f"expected {DEFINITION_SCHEMA!r}, got {data['schema']!r}")
    if data.get("schema_version", DEFINITION_SCHEMA_VERSION) != DEFINITION_SCHEMA_VERSION:
        raise w.error("schema_version", f"expected {DEFINITION_SCHEMA_VERSION}")
    name = data.get("name")
    if not isinstance(name, str) or not name.strip():
        raise w.error("name", "expected the benchmark's name (a non-empty string)")
    settings = _settings(w, data)
    axes_in = data.get("axes", {})
    if not isinstance(axes_in, dict):
        raise w.error("axes", "expected an object")
    for axis in axes_in:
        if axis not in AXES:
            raise w.error(f"axes.{axis}", f"unknown axis (valid: {', '.join(AXES)})")
    folder = os.path.dirname(os.path.abspath(source))
    parsers = {"renderer": _renderer, "material": _material, "light": _light,
               "sensor": _sensor, "noise": _noise, "seed": _seed,
               "geometry": lambda w, where, v: _geometry(w, where, v, folder)}
    from ..io.files import LIMITS

    count = 1
    for axis, default in AXES.items():  # the size of the matrix, before any case is built
        values = axes_in.get(axis, default)
        if not isinstance(values, list) or not values:
            raise w.error(f"axes.{axis}", "expected a non-empty list of values")
        if len(values) > LIMITS["list_lines"]:
            raise w.error(f"axes.{axis}", f"{len(values):,} values, more than the limit of "
                                          f"{LIMITS['list_lines']:,} (list_lines)")
        count *= len(values)
        if count > LIMITS["cases"]:
            raise w.error(f"axes.{axis}", f"the matrix has more than {LIMITS['cases']:,} "
                                          "cases, the limit (cases)")
    axes = {}
    for axis, default in AXES.items():
        values = axes_in.get(axis, default)
        axes[axis] = [parsers[axis](w, f"axes.{axis}[{i}]", v) for i, v in enumerate(values)]
        names = [v["name"] if isinstance(v, dict) else v for v in axes[axis]]
        if axis == "sensor" and settings["calibration"] == "profile":
            _check_profile_sensors(w, axes[axis])
        counts = collections.Counter(names)  # linear, not names.count per name
        repeated = sorted({n for n in names if counts[n] > 1}, key=str)
        if repeated:
            raise w.error(f"axes.{axis}", f"the value {repeated[0]!r} appears twice")
    normalised = {"schema": DEFINITION_SCHEMA, "schema_version": DEFINITION_SCHEMA_VERSION,
                  "name": name, "settings": settings, "axes": axes}
    meshes = {g["name"]: _checked_mesh(w, f"axes.geometry[{index}]", g["mesh"], folder)
              for index, g in enumerate(axes["geometry"]) if g["kind"] == "mesh"}
    cases = tuple(_cases(settings, axes, meshes))
    return Definition(name, _digest(normalised)[:16], normalised, source, cases,
                      json.loads(json.dumps(data)))


def _labels(params):
    material, noise = params["material"], params["noise"]
    return {"renderer": params["renderer"], "geometry": params["geometry"]["name"],
            "material": material["name"], "kd": material["kd"], "ka": material["ka"],
            "ks": material["ks"], "shininess": material["shininess"],
            "light": params["light"]["name"], "light_angle_deg": params["light"]["angle_deg"],
            "sensor": params["sensor"]["name"], "noise": noise["name"],
            "noise_level": noise_level(noise["full_well"], noise["read_noise"]),
            "seed": params["seed"], "size": params["size"]}


def _cases(settings, axes, meshes):
    for values in itertools.product(*axes.values()):
        params = dict(zip(axes, values, strict=True))
        params.update(settings)
        digest = _digest(params)
        yield Case(digest[:16], params, _labels(params), int(digest[16:24], 16),
                   meshes.get(params["geometry"]["name"]))
