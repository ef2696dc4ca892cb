"""Argument types shared by the commands (each error names the value and what is wrong).

Every number given on the command line is checked here, once: finite, of the right kind, and
in the range that makes physical sense for what it sets (:data:`LARGEST`: no intensity, gain or
time photofit takes is larger). The library checks the same values again where they arrive
(``Material.validate``, ``Light.validate``), naming its Python arguments.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable, Sequence

#: The largest magnitude of a coefficient, an intensity or a coordinate given on the command
#: line (1e308 would overflow the moment it is squared).
LARGEST = 1e6


def _shown(text):
    """The text a user gave, as an error message quotes it (at most 40 characters)."""
    return repr(text) if len(text) <= 40 else repr(text[:37] + "...")


def vector3(text: str) -> list[float]:
    """``"x,y,z"`` -> three finite floats, each of magnitude at most :data:`LARGEST`."""
    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(
            f"expected three numbers like 0.3,0.5,0.8, got {_shown(text)}"
        )
    if max(abs(v) for v in values) > LARGEST:
        raise argparse.ArgumentTypeError(
            f"{_shown(text)}: each number must be at most {LARGEST:g} in magnitude"
        )
    return values


def direction(text: str) -> list[float]:
    """``"x,y,z"``: a direction, three numbers not all zero (normalised by the library)."""
    values = vector3(text)
    if math.hypot(*values) < 1e-9:
        raise argparse.ArgumentTypeError(f"{_shown(text)}: the light direction cannot be zero")
    return values


def intensity_rgb(text: str) -> list[float]:
    """``"r,g,b"``: a light's intensity, each >= 0 and not all zero."""
    values = vector3(text)
    if min(values) < 0:
        raise argparse.ArgumentTypeError(f"{_shown(text)}: intensities cannot be negative")
    if max(values) < 1e-6:  # 1e-320 is not zero, but dividing by it overflows
        raise argparse.ArgumentTypeError(
            f"{_shown(text)}: a light of intensity 0 (below 1e-6) lights nothing"
        )
    return values


def positive_rgb(text: str) -> list[float]:
    """``"r,g,b"``, each > 0 (gains)."""
    values = vector3(text)
    if min(values) <= 0:
        raise argparse.ArgumentTypeError(f"{_shown(text)}: each value must be > 0")
    return values


def non_negative_rgb(text: str) -> list[float]:
    """``"r,g,b"``, each >= 0 (an ambient intensity, a colour; zero allowed)."""
    values = vector3(text)
    if min(values) < 0:
        raise argparse.ArgumentTypeError(f"{_shown(text)}: values cannot be negative")
    return values


def number(
    low: float = -LARGEST, high: float = LARGEST, low_open: bool = False
) -> Callable[[str], float]:
    """A finite float in ``[low, high]`` (``low_open``: above ``low``)."""

    def parse(text):
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {_shown(text)}")
        if not (low < value if low_open else low <= value) or value > high:
            bracket = "(" if low_open else "["
            raise argparse.ArgumentTypeError(
                f"must be in {bracket}{low:g}, {high:g}], got {_shown(text)}"
            )
        return value

    parse.__name__ = "number"
    return parse


def whole_number(low: int = 0, high: int = 10**9) -> Callable[[str], int]:
    """A whole number in ``[low, high]``."""

    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a whole number, got {_shown(text)}"
            ) from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be in {low:,}..{high:,}, got {_shown(text)}")
        return value

    parse.__name__ = "whole number"
    return parse


def positive_int(text: str) -> int:
    """A whole number >= 1 (a limit, a count)."""
    return whole_number(1, 10**15)(text)


def image_size(text: str) -> tuple[int, ...]:
    """``"512"`` or ``"640x480"`` -> (width, height), each >= 1."""
    parts = text.lower().split("x")
    try:
        values = [int(p) for p in parts]
    except ValueError:
        values = []
    if len(values) == 1:
        values = values * 2
    if len(values) != 2 or min(values) < 1:
        raise argparse.ArgumentTypeError(
            f"expected a size like 512 or 640x480 (>= 1 pixel), got {_shown(text)}"
        )
    return tuple(values)


def finite_float(text: str) -> float:
    """A finite float of magnitude at most :data:`LARGEST`."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {_shown(text)}")
    if abs(value) > LARGEST:
        raise argparse.ArgumentTypeError(
            f"{_shown(text)}: must be at most {LARGEST:g} in magnitude"
        )
    return value


def int_list(text: str, high: int = 10**6, longest: int = 64) -> list[int]:
    """``"256,512"`` -> [256, 512], each in 1..``high``, at most ``longest`` of them."""
    try:
        values = [int(p) for p in text.split(",")]
    except ValueError:
        values = []
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected whole numbers like 256,512, got {_shown(text)}")
    if max(values) > high or len(values) > longest:
        raise argparse.ArgumentTypeError(
            f"at most {longest} numbers, each at most {high:,}, got {_shown(text)}"
        )
    return values


def int_list_upto(high: int, longest: int = 64) -> Callable[[str], list[int]]:
    """:func:`int_list` with another largest value."""

    def parse(text):
        return int_list(text, high, longest)

    parse.__name__ = "whole numbers"
    return parse


def name_list(valid: Sequence[str]) -> Callable[[str], list[str]]:
    """A comma-separated list of names out of ``valid``."""

    def parse(text):
        names = [p.strip() for p in text.split(",") if p.strip()]
        bad = [n for n in names if n not in valid]
        if not names or bad:
            raise argparse.ArgumentTypeError(
                f"unknown {', '.join(bad) or 'empty list'} (valid: {', '.join(valid)})"
            )
        return names

    return parse


def float_list(
    count: int | None = None,
    low: float = -LARGEST,
    high: float = LARGEST,
    longest: int = 1000,
) -> Callable[[str], list[float]]:
    """Comma-separated finite floats in ``[low, high]`` (exactly ``count`` of them when given,
    at most ``longest``)."""

    def parse(text):
        try:
            values = [float(p) for p in text.split(",")]
        except ValueError:
            values = []
        if (
            not values
            or not all(math.isfinite(v) for v in values)
            or (count is not None and len(values) != count)
            or len(values) > longest
        ):
            what = f"{count} numbers" if count else "numbers"
            raise argparse.ArgumentTypeError(
                f"expected {what} separated by commas, got {_shown(text)}"
            )
        if min(values) < low or max(values) > high:
            raise argparse.ArgumentTypeError(
                f"each number must be in [{low:g}, {high:g}], got {_shown(text)}"
            )
        return values

    return parse


def cores() -> int:
    """The CPU cores this process may run on (its affinity mask; ``os.cpu_count()`` where the
    system has none)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def add_output_arguments(
    parser: argparse.ArgumentParser,
    metavar: str,
    help: str,
    force_help: str,
    required: bool = True,
) -> None:
    """``-o/--output`` (the file or folder to write) and ``--force`` (replace what is there):
    every writing command's pair."""
    parser.add_argument("-o", "--output", required=required, metavar=metavar, help=help)
    parser.add_argument("--force", action="store_true", help=force_help)


def add_jobs_argument(parser: argparse.ArgumentParser, what: str) -> None:
    """``--jobs N``: threads for the independent per-image work ``what`` (default: the cores
    there are). Any N gives the same bytes."""
    parser.add_argument(
        "--jobs",
        type=whole_number(1, 256),
        default=cores(),
        metavar="N",
        help=f"threads for {what} (default: the {cores()} cores there are; "
        "any number gives the same results)",
    )
