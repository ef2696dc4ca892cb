"""Photometric stereo's ambient term decided from the data (issue 15): without --ambient or
--no-ambient the robust stage is solved with and without it, and the term kept when most
pixels have an ambient 3 standard errors above 0. The bundled sample (pyrender, ambient light)
and the scanline shader's capsule without ambient light (tests/test_stereo.py's sets)."""

import json
from pathlib import Path

import numpy as np
import pytest
from photofit_cli.main import main

from photofit import PhotofitError
from photofit.model import Material
from photofit.stereo import estimate_normals
from tests.test_stereo import mean_error, render_set, write_capsule_set

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow  # 4.0 CPU-s measured
def test_the_command_decides_the_ambient_term_on_the_bundled_sample(tmp_path, capsys):
    # the bundled sample has ambient light (ka 0.1): without a flag the term is fitted
    folder = ROOT / "samples" / "lights12"
    assert main(["normals", str(folder), "--integrate", "none", "-o", str(tmp_path / "a")]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((tmp_path / "a" / "stereo.json").read_text())
    choice = summary["ambient_choice"]
    assert choice["asked"] == "auto" and choice["chosen"] and summary["ambient"]
    assert choice["significant_share"] > 0.9  # measured 99.6%
    assert "ambient term fitted (99.6% of the pixels" in printed
    assert summary["angular_error_deg"]["mean"] <= 0.2  # measured 0.140° (median 0.011°)
    # --no-ambient forces it off: the error the default used to give
    assert (
        main(
            [
                "normals",
                str(folder),
                "--no-ambient",
                "--integrate",
                "none",
                "-o",
                str(tmp_path / "b"),
            ]
        )
        == 0
    )
    assert "ambient term not fitted (--no-ambient, as asked)" in capsys.readouterr().out
    off = json.loads((tmp_path / "b" / "stereo.json").read_text())
    assert not off["ambient"] and off["angular_error_deg"]["mean"] > 3  # measured 4.89°
    with pytest.raises(SystemExit) as exited:
        main(["normals", str(folder), "--ambient", "--no-ambient", "-o", str(tmp_path / "c")])
    assert exited.value.code == 2 and not (tmp_path / "c").exists()
    assert "not allowed with argument --ambient" in capsys.readouterr().err


@pytest.mark.parametrize("lights", [12, 96])
def test_a_set_without_ambient_light_keeps_no_ambient_term(tmp_path, capsys, lights):
    # the scanline shader's capsule (ks 0.3, n 40), no ambient light, 16-bit with noise
    folder = tmp_path / "capsule"
    write_capsule_set(folder, lights=lights)
    runs = {}
    for name, flags in (("auto", []), ("off", ["--no-ambient"])):
        out = tmp_path / name
        assert main(["normals", str(folder), "--integrate", "none", *flags, "-o", str(out)]) == 0
        runs[name] = (json.loads((out / "stereo.json").read_text()), np.load(out / "normal.npy"))
    printed = capsys.readouterr().out
    summary = runs["auto"][0]
    assert not summary["ambient"] and not summary["ambient_choice"]["chosen"]
    assert summary["ambient_choice"]["significant_share"] < 0.5
    assert "ambient term not fitted (" in printed
    # the same normals as with --no-ambient: the accuracy is unchanged
    np.testing.assert_array_equal(runs["auto"][1], runs["off"][1])
    assert summary["angular_error_deg"] == runs["off"][0]["angular_error_deg"]
    assert summary["angular_error_deg"]["mean"] < 0.35
    print(
        lights, summary["ambient_choice"]["significant_share"], summary["angular_error_deg"]["mean"]
    )


def test_estimate_normals_auto_ambient_matches_the_forced_choices():
    material = Material(kd=0.7, ka=0.0, ks=0.3, shininess=40.0, surface_colour=[0.9, 0.6, 0.4])
    values, truth, directions, intensities = render_set(material, lights=12, seed=5)
    auto = estimate_normals(values, directions, intensities, method="robust")
    off = estimate_normals(values, directions, intensities, method="robust", ambient=False)
    assert not auto["summary"]["ambient_choice"]["chosen"]
    np.testing.assert_array_equal(auto["estimate"].normals, off["estimate"].normals)
    # the same pixels with an ambient 0.05 added to every image (u_k = mean 1/e_k,c): kept
    lit = values + 0.05
    with_ambient = estimate_normals(lit, directions, intensities, method="robust")
    forced = estimate_normals(lit, directions, intensities, method="robust", ambient=True)
    assert with_ambient["summary"]["ambient_choice"]["chosen"]
    np.testing.assert_array_equal(with_ambient["estimate"].normals, forced["estimate"].normals)
    # measured (robust, 12 lights): 0.83° with the term, 3.43° without it on these images;
    # 0.42° on the images without ambient light, 0.81° had the term been forced there
    plain = estimate_normals(lit, directions, intensities, method="robust", ambient=False)
    assert mean_error(with_ambient["estimate"], truth) <= mean_error(plain["estimate"], truth) / 3
    forced_dark = estimate_normals(values, directions, intensities, method="robust", ambient=True)
    assert mean_error(auto["estimate"], truth) < mean_error(forced_dark["estimate"], truth)
    with pytest.raises(PhotofitError, match="ambient: expected"):
        estimate_normals(values, directions, intensities, ambient="yes")
