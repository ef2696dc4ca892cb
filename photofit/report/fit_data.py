r"""What the report reads of a fit, checked before anything is re-rendered.

:func:`check_fit_data` accepts a successful single-image fit (``FitResult.data`` or the whole
``fit.json`` object, ``schema`` ``photofit.fit``) and refuses anything else with one
:class:`~photofit.errors.PhotofitError` line naming the file and the field. Required, because
the re-render is made of them:

* ``light.direction`` — three finite numbers with :math:`\bigl|\,|L| - 1\bigr| \le 10^{-3}`
  (:data:`UNIT_TOLERANCE`; the notes' vectors are unit vectors, and the fitter writes one);
* ``diffuse_rgb.value``, ``ambient_rgb.value`` — three finite numbers each;
* with a highlight (``specular_rgb``): ``specular_rgb.value`` (three finite numbers) and
  ``shininess.value``, a finite n in :data:`photofit.model.SHININESS_RANGE`.

Optional, checked only when present (the page shows what there is): every ``ci95`` (three
intervals for a colour, one for n; an interval's ends are numbers, or null where the fit could
not bound it), ``light.angle_std_deg`` and ``light.cone95_deg`` (a number or null),
``coefficients`` (``kd``, ``ka``, ``surface_colour``, and ``ks``, ``scale`` if there),
``metrics`` (``residual_rmse``, ``psnr_db``, ``pixels_used``), ``model_selection.note``,
``model`` and ``message``; and what says how the capture is read back: ``assumed.tone_curve``
(a string), ``assumed.gamma`` (its exponent, when that is ``gamma``), ``assumed.saturation`` (a
level in (0, 1], or null: nothing clips),
``capture.image`` (a file name) and ``capture.detected_sphere_px`` (``u``, ``v`` and a
``radius`` > 0, in pixels); a coefficient's ``at_bound`` ("lower", "upper" or null per channel,
one for n) and the ``warnings`` list (objects with a ``code`` and a ``message``).
"""

from __future__ import annotations

import math
from typing import Any

from ..errors import PhotofitError
from ..model import SHININESS_RANGE
from ..validate import is_number

__all__ = ["UNIT_TOLERANCE", "check_fit_data"]

#: Largest departure of the fitted light direction's length from 1.
UNIT_TOLERANCE = 1e-3

_REQUIRED = ("light", "diffuse_rgb", "ambient_rgb")


def _finite(value):
    return is_number(value, finite=True)


def _bound(value):
    """An interval's end or a standard deviation: a number (non-finite allowed) or null."""
    return value is None or is_number(value)


class _Fields:
    """Reads fields of one fit, each error naming the file and the field's dotted path."""

    def __init__(self, where):
        self.where = where

    def fail(self, path, expected):
        raise PhotofitError(f"{self.where}: {path}: expected {expected}")

    def block(self, data, key, path=None, required=True):
        path = path or key
        if key not in data:
            if required:
                self.fail(path, "a JSON object (missing)")
            return None
        if not isinstance(data[key], dict):
            self.fail(path, "a JSON object")
        return data[key]

    def number(self, data, key, path, required=True, check=_finite, expected="a finite number"):
        if key not in data:
            if required:
                self.fail(path, f"{expected} (missing)")
            return None
        if not check(data[key]):
            self.fail(path, expected)
        return data[key]

    def numbers(self, data, key, path, count=3, required=True):
        value = data.get(key)
        if key not in data and not required:
            return None
        if not (isinstance(value, list) and len(value) == count and all(map(_finite, value))):
            self.fail(path, f"{count} finite numbers" + ("" if key in data else " (missing)"))
        return value

    def text(self, data, key, path):
        if key in data and not isinstance(data[key], str):
            self.fail(path, "a string")

    def interval(self, value):
        return isinstance(value, list) and len(value) == 2 and all(map(_bound, value))

    def intervals(self, data, path, count):
        """An optional ``ci95``: ``count`` intervals (count 1: one interval, not nested)."""
        if "ci95" not in data:
            return
        value = data["ci95"]
        ok = (
            self.interval(value)
            if count == 1
            else isinstance(value, list) and len(value) == count and all(map(self.interval, value))
        )
        if not ok:
            self.fail(
                f"{path}.ci95",
                "a pair of numbers (low, high)"
                if count == 1
                else f"{count} pairs of numbers (low, high)",
            )


def _check_kind(data, where):
    if not isinstance(data, dict):
        raise PhotofitError(f"{where}: expected a photofit fit (a JSON object)")
    if "schema" in data and data["schema"] != "photofit.fit":
        raise PhotofitError(
            f"{where}: not a photofit fit (schema {data['schema']!r}, expected 'photofit.fit')"
        )
    if data.get("success") is False:
        raise PhotofitError(
            f"{where}: the fit failed ({data.get('message', 'no reason given')})"
            "; there is nothing to re-render"
        )
    for key in _REQUIRED:
        if key not in data:
            if "images" in data:
                raise PhotofitError(
                    f"{where}: a joint fit over a photo set has no single capture to re-render"
                )
            raise PhotofitError(f"{where}: not a photofit fit (missing field '{key}')")


def _check_light(fields, data):
    light = fields.block(data, "light")
    direction = fields.numbers(light, "direction", "light.direction")
    length = math.sqrt(sum(v * v for v in direction))
    if abs(length - 1.0) > UNIT_TOLERANCE:
        fields.fail(
            "light.direction",
            f"a unit vector (|L| = {length:.6g}, not within {UNIT_TOLERANCE:g} of 1)",
        )
    for key in ("angle_std_deg", "cone95_deg"):
        fields.number(
            light, key, f"light.{key}", required=False, check=_bound, expected="a number or null"
        )


def _check_products(fields, data):
    keys = ["diffuse_rgb", "ambient_rgb"] + (["specular_rgb"] if "specular_rgb" in data else [])
    for key in keys:
        block = fields.block(data, key)
        fields.numbers(block, "value", f"{key}.value")
        fields.intervals(block, key, 3)
    if "specular_rgb" in data:
        shininess = fields.block(data, "shininess")
        low, high = SHININESS_RANGE
        fields.number(
            shininess,
            "value",
            "shininess.value",
            check=lambda n: _finite(n) and low <= n <= high,
            expected=f"a shininess n from {low:g} to {high:g}",
        )
        fields.intervals(shininess, "shininess", 1)


_BOUNDS = (None, "lower", "upper")


def _check_bounds_and_warnings(fields, data):
    """``at_bound`` (per channel "lower"/"upper"/null, or one for n) and ``warnings`` (a list
    of objects with a ``code`` and a ``message``)."""
    for key, count in (
        ("diffuse_rgb", 3),
        ("ambient_rgb", 3),
        ("specular_rgb", 3),
        ("shininess", 1),
    ):
        block = data.get(key)
        if not isinstance(block, dict) or "at_bound" not in block:
            continue
        value = block["at_bound"]
        ok = (
            value in _BOUNDS
            if count == 1
            else isinstance(value, list)
            and len(value) == count
            and all(v in _BOUNDS for v in value)
        )
        if not ok:
            fields.fail(
                f"{key}.at_bound",
                '"lower", "upper" or null'
                if count == 1
                else f'{count} of "lower", "upper" or null',
            )
    if "warnings" not in data:
        return
    warnings = data["warnings"]
    if not isinstance(warnings, list):
        fields.fail("warnings", "a list")
    for i, warning in enumerate(warnings):
        if not (
            isinstance(warning, dict)
            and isinstance(warning.get("code"), str)
            and isinstance(warning.get("message"), str)
        ):
            fields.fail(f"warnings[{i}]", "an object with a code and a message (strings)")


def _check_optional_blocks(fields, data):
    _check_bounds_and_warnings(fields, data)
    fields.text(data, "model", "model")
    from .. import lobes  # start-up cost: the lobe registry (numba kernels) only when a fit is read

    if "model" in data and data["model"] not in lobes.FAMILIES:
        fields.fail("model", f"one of {', '.join(lobes.FAMILIES)}")
    fields.text(data, "message", "message")
    selection = fields.block(data, "model_selection", required=False)
    if selection is not None:
        fields.text(selection, "note", "model_selection.note")
    coefficients = fields.block(data, "coefficients", required=False)
    if coefficients:
        for key in ("kd", "ka"):
            fields.number(coefficients, key, f"coefficients.{key}")
        fields.number(coefficients, "ks", "coefficients.ks", required=False)
        fields.numbers(coefficients, "surface_colour", "coefficients.surface_colour")
        fields.text(coefficients, "scale", "coefficients.scale")
    assumed = fields.block(data, "assumed", required=False)
    if assumed is not None:
        fields.text(assumed, "tone_curve", "assumed.tone_curve")
        fields.number(
            assumed,
            "saturation",
            "assumed.saturation",
            required=False,
            check=lambda s: s is None or (_finite(s) and 0 < s <= 1),
            expected="a level in (0, 1] or null",
        )
        fields.number(
            assumed,
            "gamma",
            "assumed.gamma",
            required=False,
            check=lambda g: _finite(g) and 0 < g <= 10,
            expected="a gamma in (0, 10]",
        )
    capture = fields.block(data, "capture", required=False)
    if capture is not None:
        fields.text(capture, "image", "capture.image")
        circle = (
            fields.block(
                capture, "detected_sphere_px", "capture.detected_sphere_px", required=False
            )
            if capture.get("detected_sphere_px") is not None
            else None
        )
        if circle is not None:
            for key in ("u", "v"):
                fields.number(circle, key, f"capture.detected_sphere_px.{key}")
            fields.number(
                circle,
                "radius",
                "capture.detected_sphere_px.radius",
                check=lambda r: _finite(r) and r > 0,
                expected="a number > 0",
            )
    metrics = fields.block(data, "metrics", required=False)
    if metrics is not None:
        for key in ("residual_rmse", "psnr_db", "pixels_used"):
            fields.number(
                metrics,
                key,
                f"metrics.{key}",
                required=False,
                check=_bound,
                expected="a number or null",
            )


def check_fit_data(data: dict[str, Any], where: str = "fit") -> dict[str, Any]:
    """Raise :class:`PhotofitError` unless ``data`` holds everything the report reads, well
    formed (module docstring); return ``data``.

    Parameters
    ----------
    data : dict
        ``FitResult.data`` or the whole ``fit.json`` object.
    where : str
        The file (or "fit") the errors name.
    """
    _check_kind(data, where)
    fields = _Fields(where)
    _check_light(fields, data)
    _check_products(fields, data)
    _check_optional_blocks(fields, data)
    return data
