"""Start-up cost of the command line: what ``--help`` imports, and that the parsers' choices are
the library's own names (cli/choices.py writes them out so that --help imports nothing heavy).

Times are measured by ``photofit bench cli``, not asserted here; what is asserted is the cause
of a slow --help: a heavy module imported before argparse has parsed.
"""

import argparse
import importlib
import subprocess
import sys

import pytest
from photofit_cli import choices
from photofit_cli.main import build_parser

HEAVY = (
    "numpy",
    "numba",
    "cv2",
    "trimesh",
    "matplotlib",
    "scipy",
    "colour",
    "skimage",
    "pandas",
    "pyrender",
    "mitsuba",
)
SUBCOMMANDS = (
    "fit", "render", "report", "synth", "lights", "calibrate", "linearize", "normals", "bench"
)  # fmt: skip
BENCHMARKS = ("speed", "fit", "stereo", "run", "summary", "mitsuba", "lights", "cli")

HELPS = (
    [["--help"]]
    + [[s, "--help"] for s in SUBCOMMANDS]
    + [["bench", b, "--help"] for b in BENCHMARKS]
)


def test_help_covers_every_subcommand():
    # a new subcommand or benchmark is added to HELPS's lists, or this fails
    def names(parser):
        action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        return action.choices

    commands = names(build_parser())
    assert set(commands) == set(SUBCOMMANDS)
    assert set(names(commands["bench"])) == set(BENCHMARKS)


_PROBE = """
import contextlib, io, sys
from photofit_cli.main import main
for argv in {helps!r}:
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out):
            main(argv)
    except SystemExit as exc:
        assert exc.code == 0, (argv, exc.code)
    assert "usage: photofit" in out.getvalue(), argv
print("heavy:", ",".join(sorted(m for m in {heavy!r} if m in sys.modules)))
"""


def test_help_imports_nothing_heavy():
    # one process runs every --help: none of them may have loaded a heavy module
    done = subprocess.run(
        [sys.executable, "-c", _PROBE.format(helps=HELPS, heavy=HEAVY)],
        capture_output=True,
        text=True,
        check=True,
    )
    assert done.stdout.splitlines()[-1] == "heavy: "


@pytest.mark.parametrize("name", sorted(choices.LIBRARY))
def test_choices_are_the_librarys(name):
    module, attribute = choices.LIBRARY[name]
    value = getattr(importlib.import_module(module), attribute)
    if isinstance(value, dict):
        value = tuple(value)
    assert (tuple(value) if isinstance(value, (tuple, list)) else value) == getattr(choices, name)


def test_importing_photofit_does_not_load_the_model():
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys, photofit; print('numba' in sys.modules, 'numpy' in sys.modules)",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert done.stdout.split() == ["False", "False"]
    import photofit
    from photofit.model import Material

    assert photofit.Material is Material


def test_icosphere_is_trimeshs_without_importing_it():
    import numpy as np
    import trimesh

    from photofit.mesh import icosphere

    for n in range(5):
        reference = trimesh.creation.icosphere(subdivisions=n)
        mesh = icosphere(n, radius=2.0, centre=(1.0, 0.0, 0.0))
        np.testing.assert_array_equal(mesh.faces, reference.faces)
        np.testing.assert_allclose(
            mesh.vertices, [1.0, 0.0, 0.0] + 2.0 * reference.vertices, rtol=0, atol=1e-12
        )


@pytest.mark.parametrize("name", ["meshes/sphere-320.obj", "meshes/capsule.obj"])
def test_plain_obj_is_read_as_trimesh_reads_it(name):
    import io

    import numpy as np
    import trimesh

    from photofit.mesh import _plain_obj, load_mesh
    from photofit.samples import sample_path

    data = sample_path(name).read_bytes()
    reference = trimesh.load(io.BytesIO(data), file_type="obj", force="mesh", process=False)
    vertices, faces = _plain_obj(data)
    np.testing.assert_array_equal(vertices, reference.vertices)
    np.testing.assert_array_equal(faces, reference.faces)
    assert len(load_mesh(sample_path(name)).faces) == len(reference.faces)
    assert _plain_obj(data.replace(b"\nf ", b"\nvn 0 0 1\nf ", 1)) is None  # trimesh's then


def test_pose_matrix_is_scipys_euler_xyz():
    import numpy as np
    from scipy.spatial.transform import Rotation

    from photofit.synth.scene import pose_matrix

    rng = np.random.default_rng(1234)
    for angles in rng.uniform(-360, 360, (50, 3)):
        np.testing.assert_allclose(
            pose_matrix(angles, (1, 2, 3))[:3, :3],
            Rotation.from_euler("xyz", angles, degrees=True).as_matrix(),
            rtol=0,
            atol=1e-14,
        )
    np.testing.assert_array_equal(pose_matrix(), np.eye(4))


def test_bench_cli_prints_medians_beside_the_floor():
    from photofit.bench.cli_speed import format_cli_table, run_cli_benchmark

    floor, rows = run_cli_benchmark(1, only=lambda name: name == "--help")
    assert [r.name for r in rows] == ["--help"] and rows[0].error is None
    assert rows[0].median_s > 0 and rows[0].median_cpu_s > 0 and floor.median_cpu_s > 0
    table = format_cli_table(floor, rows)
    assert "| `--help` |" in table and "× floor" in table and "| 0.3 |" in table


def test_bench_cli_processes_use_bytecode_as_an_installed_package(tmp_path, monkeypatch):
    # the timed commands compile nothing from source, also where this environment says not
    # to write bytecode (it cost 0.18 s of CPU per fit)
    from photofit.bench.cli_speed import bytecode_env, time_command

    monkeypatch.setenv("PYTHONDONTWRITEBYTECODE", "1")
    probe = "import sys; sys.exit(0 if not sys.dont_write_bytecode else 3)"
    time_command([sys.executable, "-c", probe], tmp_path, 1, env=bytecode_env())
    with pytest.raises(RuntimeError, match="exit 3"):
        time_command([sys.executable, "-c", probe], tmp_path, 1)


def test_bench_cli_times_numbas_start_up_beside_the_commands():
    from photofit.bench.cli_speed import NUMBA_START, format_cli_table, run_cli_benchmark

    floor, rows = run_cli_benchmark(1, only=lambda name: name in (NUMBA_START, "--help"))
    numba = next(r for r in rows if r.name == NUMBA_START)
    assert numba.error is None and numba.command == "python -m photofit.bench.numba_start"
    # numba's start-up is well above the floor (measured 0.6 s CPU) and above --help's
    helps = next(r for r in rows if r.name == "--help")
    assert numba.median_cpu_s > floor.median_cpu_s + 0.1 and numba.median_cpu_s > helps.median_cpu_s
    assert "numba's start-up is " in format_cli_table(floor, rows)


# ---- reading sets: only the kept pixels converted, any number of threads the same bytes -----


def _image_files(folder):
    import cv2
    import numpy as np
    from PIL import Image

    from photofit.io.images import write_image

    rng = np.random.default_rng(7)
    files = []
    for name, data in (
        ("rgb8.png", rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)),
        ("rgb16.png", rng.integers(0, 65536, (30, 40, 3), dtype=np.uint16)),
        ("grey16.png", rng.integers(0, 65536, (30, 40), dtype=np.uint16)),
        ("rgba8.png", rng.integers(0, 256, (30, 40, 4), dtype=np.uint8)),
        ("photo.jpg", rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)),
    ):
        cv2.imwrite(str(folder / name), data)
        files.append(folder / name)
    Image.fromarray(rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)).save(folder / "t.tga")
    write_image(folder / "f.exr", rng.random((30, 40, 3)).astype(np.float32))
    return files + [folder / "t.tga", folder / "f.exr"]


def test_reading_some_pixels_gives_the_frames_values_there(tmp_path):
    import cv2
    import numpy as np

    from photofit.io.images import read_image

    rng = np.random.default_rng(3)
    for path in _image_files(tmp_path):
        image, bits = read_image(path)
        pixels = rng.choice(30 * 40, 200, replace=False)
        picked, picked_bits = read_image(path, pixels=pixels)
        assert picked.dtype == np.float32 and picked.shape == (200, 3) and bits == picked_bits
        assert picked.tobytes() == image.reshape(-1, 3)[pixels].tobytes(), path.name
        if path.suffix == ".png":  # the values are the stored ones over 2^b - 1, RGB order
            stored = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            stored = np.repeat(stored[..., None], 3, 2) if stored.ndim == 2 else stored
            expected = stored[..., 2::-1].astype(np.float32) / (2**bits - 1)
            assert image.tobytes() == np.ascontiguousarray(expected).tobytes(), path.name


def test_a_sets_images_are_the_same_read_by_any_number_of_threads(tmp_path):
    import numpy as np

    from photofit.errors import PhotofitError
    from photofit.io.diligent import read_light_set
    from photofit.io.images import read_image
    from photofit.pipeline import read_set_images
    from photofit.samples import sample_path

    light_set = read_light_set(sample_path("lights12"))
    with pytest.raises(PhotofitError, match="001.png: image is 128x128, x 0x0"):  # the size check
        next(read_set_images(light_set, (0, 0), "x", None, 1))
    height, width = read_image(light_set.image_path(0))[0].shape[:2]
    shape = (height, width)
    pixels = np.arange(0, height * width, 37)
    whole = [
        image.reshape(-1, 3)[pixels].tobytes()
        for image in read_set_images(light_set, shape, "x", lambda p, image, b: image, 1)
    ]
    assert len(whole) == len(light_set.filenames)
    for jobs in (1, 2, 3):
        picked = [
            image.tobytes()
            for image in read_set_images(
                light_set, shape, "x", lambda p, image, b: image, jobs, pixels=pixels
            )
        ]
        assert picked == whole, jobs
    reader = read_set_images(light_set, shape, "x", lambda p, image, b: p, 2)
    assert next(reader) == light_set.image_path(0)
    reader.close()  # a reader that stops early leaves no thread decoding the rest


def _outputs(folder):
    """Every file's bytes under ``folder``; a fit's measured time taken out of its JSON."""
    import json

    found = {}
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            data = path.read_bytes()
            if path.suffix == ".json":
                value = json.loads(data)
                value.get("metrics", {}).pop("fit_time_s", None)
                value.pop("fit_time_s", None)
                data = json.dumps(value, sort_keys=True).encode()
            found[str(path.relative_to(folder))] = data
    return found


def _photofit(*args, cwd):
    from pathlib import Path

    command = str(Path(sys.executable).with_name("photofit"))
    done = subprocess.run(
        [command, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=600
    )
    assert done.returncode == 0, done.stderr
    return done


@pytest.mark.slow
def test_lights_and_fit_dir_with_1_and_2_jobs_write_the_same_bytes(tmp_path):
    from photofit.samples import sample_path

    sets = sample_path("lights12")
    for jobs in (1, 2):
        out = tmp_path / f"jobs{jobs}"
        out.mkdir()
        _photofit(
            "lights",
            sets,
            "-o",
            out / "set",
            "--jobs",
            jobs,
            "--report",
            out / "page.html",
            cwd=tmp_path,
        )
        _photofit("fit", sets, "-o", out / "fit.json", "--jobs", jobs, cwd=tmp_path)
    one, two = _outputs(tmp_path / "jobs1"), _outputs(tmp_path / "jobs2")
    assert {"set/lights.json", "page.html", "fit.json"} <= set(one) and len(one) > 10
    assert one == two  # every byte but the fits' measured seconds


def test_numba_threads_sleep_between_parallel_loops_unless_the_user_says(tmp_path):
    # GNU OpenMP's spinning workers cost 100x per parallel call on a busy 2-core machine
    # (cli/main.py); photofit sets the passive policy before numba loads libgomp
    import os

    probe = (
        "import os, sys\nfrom photofit_cli.main import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "sys.stderr.write(os.environ.get('OMP_WAIT_POLICY', 'unset'))"
    )
    for given, expected in ((None, "PASSIVE"), ("ACTIVE", "ACTIVE")):
        env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
        if given:
            env["OMP_WAIT_POLICY"] = given
        done = subprocess.run(
            [sys.executable, "-c", probe],
            capture_output=True,
            text=True,
            env=env,
            cwd=tmp_path,
            check=True,
        )
        assert done.stderr == expected


def test_special_functions_are_scipys_without_importing_it():
    import numpy as np
    from scipy import special

    from photofit.fit.special import gammaincinv, log_ndtr

    z = np.concatenate([np.linspace(-60.0, 30.0, 40001), [-30.0, 0.0, -1e3]])
    # measured: 1.8e-13 at the top (erfc's relative error near 1e-197)
    np.testing.assert_allclose(log_ndtr(z), special.log_ndtr(z), rtol=5e-13, atol=0)
    for a in np.linspace(0.3, 3.0, 28):
        for p in (0.5, 0.95, 0.99):  # measured: 4e-14
            assert gammaincinv(a, p) == pytest.approx(special.gammaincinv(a, p), rel=1e-13)


def test_a_fit_does_not_import_scipy_special():
    # the fit path's two special functions are photofit's own (0.05-0.1 s of start-up)
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from photofit.pipeline.capture import fit_capture; "
            "from photofit.samples import sample_path; "
            "assert fit_capture(sample_path('glossy-sphere.png')); "
            "print('scipy.special' in sys.modules)",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert done.stdout.split() == ["False"]


def test_a_fit_command_imports_neither_pyyaml_nor_numbas_unused_modules(tmp_path):
    # cli.startup.numba_without_yaml (no .numba_config.yaml in the folder: numba needs no
    # PyYAML, 17-21 ms), photofit.jit's environments of numba modules (numba.np.arrayobj
    # and npyimpl: 0.04 s) and io.images' PNG header (Pillow's PNG plugin: 14 ms); about
    # 1 CPU-s (the sample's fit without its report, in a new process). A kernel that is
    # compiled, not loaded from numba's cache (a cold cache, or the first run after a kernel
    # edit), imports numba's lowering modules; the run is then repeated once, on the cache the
    # first run filled, and only the repeat is judged (R6 of session 10).
    command = [
        sys.executable,
        "-c",
        "import sys; from photofit_cli.main import main; "
        "from photofit.samples import sample_path; "
        f"assert main(['fit', str(sample_path('glossy-sphere.png')), '-o', "
        f"{str(tmp_path / 'g.json')!r}, '--no-report', '--force']) == 0; "
        "print(*(m in sys.modules for m in ('numba', 'yaml', 'numba.np.arrayobj', "
        "'numba.np.npyimpl', 'PIL.PngImagePlugin')))",
    ]
    done = subprocess.run(command, capture_output=True, text=True, check=True, cwd=tmp_path)
    if done.stdout.split()[-5:][2:4] != ["False", "False"]:
        done = subprocess.run(command, capture_output=True, text=True, check=True, cwd=tmp_path)
    assert done.stdout.split()[-5:] == ["True", "False", "False", "False", "False"]
