"""The numba warm-up of ``make test`` (photofit/bench/warm.py) reaches the kernels it is for."""

import json
import subprocess
import sys

import pytest

from photofit.bench import warm
from photofit.lobes import DIFFUSE_STRIDE, LOBES

#: In a process of its own (this one's kernels are loaded already: test_material's collection
#: evaluates every pair): the step, then the modes whose _evaluate it compiled or loaded.
_PROBE = """
import json
from photofit.bench import warm
from photofit.lobes import _KERNELS
warm._lobe_pairs()
print(json.dumps(sorted(m for m, f in _KERNELS._families.items() if f._evaluate.signatures)))
"""


def test_the_lobe_step_reaches_every_accepted_pairs_kernel():
    # Its kernels are the ones test_material compiles at collection (its MATERIALS validate
    # every pair): in a cold cache 13 families, 35 CPU-s, in each xdist worker. Every pair's
    # _evaluate but the notes' own pairs' (Phong, Blinn-Phong over Lambert: photofit.model's
    # loops shade them).
    materials = warm.accepted_materials()
    assert ("rough-coated", "ggx") in {m.lobes for m in materials} and len(materials) >= 15
    expected = {
        LOBES[m.specular_lobe].mode + DIFFUSE_STRIDE * LOBES[m.diffuse_lobe].mode
        for m in materials
        if not m.is_notes_model
    }
    assert len(expected) >= 13
    done = subprocess.run(
        [sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert expected <= set(json.loads(done.stdout.splitlines()[-1]))


def test_steps_run_by_name_and_bad_jobs_are_refused(capsys):
    assert list(warm.STEPS)[0] == "image-fits"  # the costliest starts first
    with pytest.raises(SystemExit):
        warm.main(["--jobs", "0"])
    assert "--jobs" in capsys.readouterr().err
