"""One validation path (photofit.validate): the helpers, and each schema's messages giving the
file and the dotted field path."""

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from photofit.errors import PhotofitError
from photofit.validate import (
    check_array,
    check_fields,
    check_number,
    check_numbers,
    is_number,
    require,
)

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"


def test_the_helpers():
    assert [is_number(v) for v in (1, 2.5, np.float32(1), np.int64(3), True, "1", None)] == [
        True,
        True,
        True,
        True,
        False,
        False,
        False,
    ]
    assert not is_number(float("inf"), finite=True) and is_number(float("inf"))
    assert check_number("kd", np.float64(0.5), 0, 1) == 0.5
    for bad, words in ((True, "expected a number"), (float("nan"), "finite"), (2, "[0, 1]")):
        with pytest.raises(PhotofitError, match=rf"^kd: .*{re.escape(words)}"):
            check_number("kd", bad, 0, 1)
    assert require({"a": 1}, "a", int, "f.json: block") == 1
    with pytest.raises(PhotofitError, match=r"^f.json: block.a: expected int, got bool$"):
        require({"a": True}, "a", int, "f.json: block")
    with pytest.raises(PhotofitError, match=r"^f.json: block: missing field 'b'$"):
        require({"a": 1}, "b", int, "f.json: block")
    with pytest.raises(PhotofitError, match=r"^f.json: unknown field 'z'$"):
        check_fields({"a": 1, "z": 2}, {"a"}, "f.json")
    assert check_numbers("c", [1, 2, 3], 3) == (1.0, 2.0, 3.0)
    with pytest.raises(PhotofitError, match=r"^f.json.c: expected 3 finite numbers >= 0$"):
        check_numbers("f.json.c", [1, -2, 3], 3, low=0)


@pytest.mark.parametrize(
    "value, shape, message",
    [
        (np.zeros((4, 2)), ("P", 3), r"normals: expected shape \(P, 3\), got \(4, 2\)"),
        (np.zeros(4), ("P", 3), r"normals: expected shape \(P, 3\), got \(4,\)"),
        (np.zeros((4, 3)), ("P",), r"normals: expected shape \(P,\), got \(4, 3\)"),
        (np.array([["a", "b", "c"]]), ("P", 3), "normals: expected numbers"),
    ],
)
def test_an_array_argument_of_the_wrong_shape_is_named(value, shape, message):
    with pytest.raises(PhotofitError, match=f"^{message}"):
        check_array("normals", value, shape)


def test_the_same_letter_is_the_same_length():
    check_array("pair", np.zeros((3, 3)), ("N", "N"))
    with pytest.raises(PhotofitError, match=r"expected shape \(N, N\), got \(3, 4\)"):
        check_array("pair", np.zeros((3, 4)), ("N", "N"))


def test_is_number_is_defined_once():
    """The tree had three private copies (report, capture, profile): one place now."""
    copies = [
        path.relative_to(ROOT)
        for path in (ROOT / "photofit").rglob("*.py")
        if re.search(r"^def _?is_number\(", path.read_text(), re.M)
    ]
    assert copies == [Path("photofit/validate.py")], copies


def _message(call):
    with pytest.raises(PhotofitError) as caught:
        call()
    return str(caught.value)


def test_each_schema_names_the_file_and_the_dotted_field(tmp_path):
    from photofit.bench.matrix import load_definition
    from photofit.io.capture import load_sidecar
    from photofit.io.profile import read_profile
    from photofit.pipeline.capture import fit_capture
    from photofit.pipeline.lightset import calibrate_light_set
    from photofit.report.fit_data import check_fit_data

    sidecar = json.loads((SAMPLES / "glossy-sphere.json").read_text())
    sidecar["geometry"]["radius"] = "big"
    (tmp_path / "cap.json").write_text(json.dumps(sidecar))
    assert _message(lambda: load_sidecar(tmp_path / "cap.json")) == (
        f"{tmp_path / 'cap.json'}: geometry.radius: expected float, got str"
    )
    (tmp_path / "p.json").write_text(
        json.dumps(
            {
                "schema": "photofit.calibration",
                "schema_version": 1,
                "tone": {"curve": "srgb", "source": "given"},
                "black_level": [0, 0],
            }
        )
    )
    assert _message(lambda: read_profile(tmp_path / "p.json")).endswith(
        "p.json.black_level: expected 3 finite numbers"
    )
    fitted = json.loads(json.dumps(fit_capture(SAMPLES / "glossy-sphere.png").to_dict()))
    fitted["light"]["direction"] = [1, "x", 0]
    assert _message(lambda: check_fit_data(fitted, "fit.json")) == (
        "fit.json: light.direction: expected 3 finite numbers"
    )
    (tmp_path / "b.json").write_text(json.dumps({"name": "x", "settings": {"size": 5}}))
    assert _message(lambda: load_definition(tmp_path / "b.json")).startswith(
        f"{tmp_path / 'b.json'}: settings.size: expected a whole number"
    )
    folder = tmp_path / "set"
    shutil.copytree(SAMPLES / "lights12", folder)
    set_sidecar = json.loads((folder / "photofit.json").read_text())
    set_sidecar["geometry"]["radius"] = -1
    (folder / "photofit.json").write_text(json.dumps(set_sidecar))
    assert _message(lambda: calibrate_light_set(folder)).startswith(
        f"{folder / 'photofit.json'}: geometry.radius: must be in (0, "
    )


def _sphere_data(size=24):
    """A small exact Lambert sphere: values, normals and view of its pixels (P about 350)."""
    from photofit.camera import OrthographicCamera, look_at
    from photofit.geometry import sphere_surface
    from photofit.model import Light, Material, shade

    camera = OrthographicCamera.fit_extent(size, size, 1.1, pose=look_at([0, 0, 3.0]))
    surface = sphere_surface(camera, [0.0, 0.0, -3.0], 1.0)
    values = shade(
        surface.normals,
        surface.view,
        Material(kd=0.6, ka=0.0, ks=0.0),
        Light(direction=[0.3, 0.4, 0.866]),
    )
    return values, surface.normals, surface.view


@pytest.mark.parametrize(
    "change, message",
    [  # {p}: the sphere's pixel count P
        ({"normals": lambda n: n[:, :2]}, r"normals: expected shape \(P, 3\), got \({p}, 2\)$"),
        (
            {"normals": lambda n: n[1:]},
            r"normals: expected shape \(P, 3\) with P = {p} \(as "
            r"values\), got \({down}, 3\)$",
        ),
        ({"values": lambda v: v[:, 0]}, r"values: expected shape \(P, 3\), got \({p},\)$"),
        ({"view": lambda v: v[:, :2]}, r"view: expected shape \(P, 3\), got \({p}, 2\)$"),
        ({"view": lambda v: v[0, :2]}, r"view: expected shape \(3,\), got \(2,\)$"),
        (
            {"valid": lambda n: np.ones(len(n) + 1, bool)},
            r"valid: expected shape \(P,\) with "
            r"P = {p} \(as values\), got \({up},\)$",
        ),
        (
            {"censored": lambda n: np.zeros(len(n), bool)},
            r"censored: expected shape \(P, 3\), "
            r"got \({p},\)$",
        ),
        (
            {"gain_basis": lambda n: np.zeros((len(n), 1))},
            r"gain_basis: expected shape \(P,\), "
            r"got \({p}, 1\)$",
        ),
        (
            {"clusters": lambda n: np.zeros(5, int)},
            r"clusters: expected shape \(P,\) with "
            r"P = {p} \(as values\), got \(5,\)$",
        ),
        (
            {"clusters": lambda n: [np.zeros(len(n), int), np.zeros(3, int)]},
            r"clusters\[1\]: expected shape \(P,\) with P = {p} \(as values\), got \(3,\)$",
        ),
        (
            {"pixel_rc": lambda n: (np.zeros(len(n), int),)},
            r"pixel_rc: expected \(rows, cols\), got 1 arrays$",
        ),
        (
            {"pixel_rc": lambda n: (np.zeros(len(n), int), np.zeros(2, int))},
            r"pixel_rc\[1\]: expected shape \(P,\) with P = {p} \(as values\), got \(2,\)$",
        ),
        (
            {"light_colour": lambda n: [1.0, 1.0]},
            r"light_colour: expected shape \(3,\), got "
            r"\(2,\)$",
        ),
        (
            {"ambient_colour": lambda n: "grey"},
            r"ambient_colour: expected numbers, got an array "
            r"of <U4$",
        ),
        ({"normals": lambda n: n.astype(str)}, r"normals: expected numbers, got an array of <U"),
    ],
)
def test_fit_surface_names_an_array_argument_of_the_wrong_shape(change, message):
    """scipy.optimize's habit: every array argument is checked before solving, the message
    naming it (before, (P, 2) normals crashed inside model.dot)."""
    from photofit.fit import fit_surface

    values, normals, view = _sphere_data()
    points = len(values)
    arguments = {"values": values, "normals": normals, "view": view}
    ((name, make),) = change.items()
    arguments[name] = make(arguments.get(name, normals))
    wanted = message.format(p=points, up=points + 1, down=points - 1)
    with pytest.raises(PhotofitError, match=f"^{wanted}"):
        fit_surface(**arguments)


def test_fit_surface_takes_lists_and_one_view_vector():
    """The checks convert as before: nested lists, one (3,) view vector for every pixel, and
    an int mask give the same fit as float64 arrays."""
    from photofit.fit import fit_surface

    values, normals, view = _sphere_data()
    reference = fit_surface(values, normals, view, model="lambert")
    assert reference, reference.message
    again = fit_surface(
        values.tolist(),
        normals.tolist(),
        [0.0, 0.0, 1.0],
        model="lambert",
        valid=np.ones(len(values), int),
    )
    assert again.data["light"]["direction"] == reference.data["light"]["direction"]
