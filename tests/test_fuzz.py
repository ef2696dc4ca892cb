"""A bounded fuzz run of the loaders: mutated files give a PhotofitError or load, nothing else.

Each loader gets seeded random byte mutations (flips, truncations, insertions) of a valid file,
for a fixed number of cases and at most a few seconds; anything but success or the documented
one-line error (PhotofitError) fails the test.
"""

import shutil
import time
import zlib
from pathlib import Path

import numpy as np
import pytest
import trimesh

from photofit import PhotofitError
from photofit.io.capture import load_sidecar
from photofit.io.diligent import read_light_set
from photofit.io.images import read_image, write_image
from photofit.io.material import load_material
from photofit.io.profile import read_profile, write_profile
from photofit.mesh import load_mesh

SAMPLES = Path(__file__).resolve().parents[1] / "samples"
CASES, SECONDS = 150, 6.0


def mutate(data, rng):
    data = bytearray(data)
    for _ in range(int(rng.integers(1, 6))):
        kind = rng.integers(0, 4)
        position = int(rng.integers(0, max(len(data), 1)))
        if kind == 0 and data:
            data[position % len(data)] ^= 1 << int(rng.integers(0, 8))
        elif kind == 1:
            data = data[:position]
        elif kind == 2:
            data[position:position] = rng.bytes(int(rng.integers(1, 16)))
        elif data:
            data[position % len(data)] = int(rng.integers(0, 256))
    return bytes(data)


def sources(tmp_path):
    write_image(tmp_path / "seed.png", np.random.default_rng(0).uniform(0, 1, (16, 16, 3)))
    write_image(tmp_path / "seed.jpg", np.random.default_rng(1).uniform(0, 1, (16, 16, 3)))
    write_image(tmp_path / "seed.exr", np.random.default_rng(2).uniform(0, 1, (16, 16, 3)))
    trimesh.creation.box().export(tmp_path / "seed.obj")
    trimesh.creation.box().export(tmp_path / "seed.ply")
    from photofit.calibrate.estimate import make_profile
    from photofit.synth.dng import write_dng
    from photofit.synth.sensor import Sensor

    flat = Sensor(vignetting=0.3, bit_depth=16).capture(np.full((24, 32, 3), 0.5), None)
    write_profile(
        tmp_path / "seed.json",
        make_profile("gamma", gamma=2.2, dark=flat * 0.0, flat=flat / 65535.0, bit_depth=16),
    )
    write_dng(tmp_path / "seed.dng", np.random.default_rng(3).uniform(0, 1, (16, 24, 3)))
    return {
        "profile": (tmp_path / "seed.json", read_profile),
        "dng": (tmp_path / "seed.dng", read_image),
        "png": (tmp_path / "seed.png", read_image),
        "jpeg": (tmp_path / "seed.jpg", read_image),
        "exr": (tmp_path / "seed.exr", read_image),
        "sidecar": (SAMPLES / "glossy-sphere.json", load_sidecar),
        "material": (SAMPLES / "materials" / "glossy-orange.json", load_material),
        "obj": (tmp_path / "seed.obj", load_mesh),
        "ply": (tmp_path / "seed.ply", load_mesh),
    }


@pytest.mark.parametrize(
    "kind", ["png", "jpeg", "exr", "dng", "sidecar", "material", "profile", "obj", "ply"]
)
def test_fuzzed_files(tmp_path, kind):
    source, loader = sources(tmp_path)[kind]
    original = source.read_bytes()
    rng = np.random.default_rng(zlib.crc32(kind.encode()))  # the same cases every run
    target = tmp_path / f"fuzz{source.suffix}"
    start = time.perf_counter()
    for case in range(CASES):
        if time.perf_counter() - start > SECONDS:
            break
        target.write_bytes(mutate(original, rng))
        try:
            loader(target)
        except PhotofitError as exc:
            assert "\n" not in str(exc) and str(target) in str(exc), (case, str(exc))


def test_fuzzed_light_set_lists(tmp_path):
    folder = tmp_path / "set"
    shutil.copytree(SAMPLES / "lights12", folder)
    rng = np.random.default_rng(7)
    start = time.perf_counter()
    for _case in range(CASES):
        if time.perf_counter() - start > SECONDS:
            break
        for name in ("filenames.txt", "light_directions.txt", "light_intensities.txt"):
            original = (SAMPLES / "lights12" / name).read_bytes()
            (folder / name).write_bytes(mutate(original, rng) if rng.random() < 0.5 else original)
        try:
            read_light_set(folder)
        except PhotofitError as exc:
            assert "\n" not in str(exc)


HOSTILE_NUMBERS = [
    "Infinity",
    "-Infinity",
    "NaN",
    "1e308",
    "-1e400",
    "9" * 400,
    "9" * 5000,
    '"1"',
    "true",
    "null",
    "[]",
    "{}",
    "[1, 2]",
    "-0",
    "1e-320",
]


def _numbers_replaced(text, rng):
    """The JSON text with one to three of its numbers replaced by hostile values."""
    import re

    spans = [m.span() for m in re.finditer(r"(?<![\w.\"])-?\d+(\.\d+)?([eE][-+]?\d+)?", text)]
    for k in sorted(
        rng.choice(len(spans), min(len(spans), int(rng.integers(1, 4))), replace=False),
        reverse=True,
    ):
        start, end = spans[k]
        text = text[:start] + HOSTILE_NUMBERS[int(rng.integers(len(HOSTILE_NUMBERS)))] + text[end:]
    return text


def _finite_numbers(value):
    import math

    if isinstance(value, dict):
        return all(_finite_numbers(v) for v in value.values())
    if isinstance(value, list | tuple):
        return all(_finite_numbers(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return True


@pytest.mark.parametrize("kind", ["sidecar", "material", "profile", "definition"])
def test_hostile_numbers_in_json(tmp_path, kind):
    """Valid JSON, invalid values (issue 16): a PhotofitError naming the file, or a load whose
    every number is finite; never another exception."""
    from photofit.bench.matrix import load_definition

    found = sources(tmp_path)
    source, loader = {
        **found,
        "definition": (
            Path(__file__).resolve().parents[1] / "photofit" / "bench" / "standard.json",
            load_definition,
        ),
    }[kind]
    original = source.read_text()
    rng = np.random.default_rng(zlib.crc32(b"numbers" + kind.encode()))
    target = tmp_path / "fuzz_numbers.json"
    if kind == "definition":  # its capsule mesh is found beside it
        shutil.copy(source.parent / "capsule.obj", tmp_path / "capsule.obj")
    start = time.perf_counter()
    for case in range(CASES):
        if time.perf_counter() - start > SECONDS:
            break
        target.write_text(_numbers_replaced(original, rng))
        try:
            loaded = loader(target)
        except PhotofitError as exc:
            assert "\n" not in str(exc) and str(target) in str(exc), (case, str(exc))
            continue
        data = getattr(loaded, "data", loaded)
        assert _finite_numbers(data if isinstance(data, dict | list) else vars(data)), case
