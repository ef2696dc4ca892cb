"""Start-up cost of the command line: what ``--help`` imports, and that the parsers' choices are
the library's own names (cli/choices.py writes them out so that --help imports nothing heavy).

Times are measured by ``photofit bench cli``, not asserted here; what is asserted is the cause
of a slow --help: a heavy module imported before argparse has parsed.
"""

import importlib
import subprocess
import sys

import pytest
from photofit_cli import choices

HEAVY = ("numpy", "numba", "cv2", "trimesh", "matplotlib", "scipy", "colour", "skimage",
         "pandas", "pyrender", "mitsuba")
SUBCOMMANDS = ("fit", "render", "report", "synth", "lights", "calibrate", "bench")

HELPS = [["--help"]] + [[s, "--help"] for s in SUBCOMMANDS] + [
    ["bench", b, "--help"] for b in ("speed", "fit", "run", "cli", "summary")]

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
    done = subprocess.run([sys.executable, "-c", _PROBE.format(helps=HELPS, heavy=HEAVY)],
                          capture_output=True, text=True, check=True)
    assert done.stdout.splitlines()[-1] == "heavy: "


@pytest.mark.parametrize("name", sorted(choices.LIBRARY))
def test_choices_are_the_librarys(name):
    module, attribute = choices.LIBRARY[name]
    value = getattr(importlib.import_module(module), attribute)
    if isinstance(value, dict):
        value = tuple(value)
    assert (tuple(value) if isinstance(value, (tuple, list)) else value) == getattr(choices,
                                                                                    name)


def test_importing_photofit_does_not_load_the_model():
    done = subprocess.run([sys.executable, "-c", "import sys, photofit; "
                           "print('numba' in sys.modules, 'numpy' in sys.modules)"],
                          capture_output=True, text=True, check=True)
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
        np.testing.assert_allclose(mesh.vertices, [1.0, 0.0, 0.0] + 2.0 * reference.vertices,
                                   rtol=0, atol=1e-12)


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
        np.testing.assert_allclose(pose_matrix(angles, (1, 2, 3))[:3, :3],
                                   Rotation.from_euler("xyz", angles, degrees=True).as_matrix(),
                                   rtol=0, atol=1e-14)
    np.testing.assert_array_equal(pose_matrix(), np.eye(4))


def test_bench_cli_prints_medians_beside_the_floor():
    from photofit.bench.cli_speed import format_cli_table, run_cli_benchmark

    floor, rows = run_cli_benchmark(1, only=lambda name: name == "--help")
    assert [r.name for r in rows] == ["--help"] and rows[0].error is None
    assert rows[0].median_s > 0 and rows[0].median_cpu_s > 0 and floor.median_cpu_s > 0
    table = format_cli_table(floor, rows)
    assert "| `--help` |" in table and "× floor" in table and "| 0.3 |" in table
