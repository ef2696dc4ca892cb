"""Argument types shared by the commands (each error names the value and what is wrong)."""

from __future__ import annotations

import argparse
import math


def vector3(text):
    """``"x,y,z"`` -> three finite floats."""
    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected three numbers like 0.3,0.5,0.8, got {text!r}")
    return values


def image_size(text):
    """``"512"`` or ``"640x480"`` -> (width, height), each >= 1."""
    parts = text.lower().split("x")
    try:
        values = [int(p) for p in parts]
    except ValueError:
        values = []
    if len(values) == 1:
        values = values * 2
    if len(values) != 2 or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected a size like 512 or 640x480 (>= 1 pixel), "
                                         f"got {text!r}")
    return tuple(values)


def finite_float(text):
    """A finite float."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def int_list(text):
    """``"256,512"`` -> [256, 512], each >= 1."""
    try:
        values = [int(p) for p in text.split(",")]
    except ValueError:
        values = []
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected whole numbers like 256,512, got {text!r}")
    return values


def name_list(valid):
    """A comma-separated list of names out of ``valid``."""

    def parse(text):
        names = [p.strip() for p in text.split(",") if p.strip()]
        bad = [n for n in names if n not in valid]
        if not names or bad:
            raise argparse.ArgumentTypeError(f"unknown {', '.join(bad) or 'empty list'} "
                                             f"(valid: {', '.join(valid)})")
        return names

    return parse


def float_list(count=None):
    """Comma-separated finite floats (exactly ``count`` of them when given)."""

    def parse(text):
        try:
            values = [float(p) for p in text.split(",")]
        except ValueError:
            values = []
        if not values or not all(math.isfinite(v) for v in values) or (
                count is not None and len(values) != count):
            what = f"{count} numbers" if count else "numbers"
            raise argparse.ArgumentTypeError(f"expected {what} separated by commas, "
                                             f"got {text!r}")
        return values

    return parse
