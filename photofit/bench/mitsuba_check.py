"""How the current fitter does on Mitsuba 3's physically based spheres (``photofit bench mitsuba``).

The validation case every estimator needs: captures by a renderer nobody here wrote
(:mod:`photofit.synth.mitsuba_render`), through photofit's sensor, fitted by
:func:`photofit.fit.fit` as a user would (the sphere's geometry known, the tone curve undone).

* ``diffuse`` spheres must come back exactly: the light within 0.01° and the albedo
  (:math:`\\rho E/\\pi`, the Lambert fit's ``diffuse_rgb``) within 0.2%;
* ``roughplastic`` (GGX and Beckmann) and ``roughconductor`` spheres are the model-mismatch
  cases: the table gives the light error of the model BIC chose (``auto``: Lambert or the notes'
  Phong) and of a plain Lambert fit, the PSNR of the chosen model on the fitted pixels
  (:math:`20 \\log_{10}(\\max / \\mathrm{RMSE})`, the fit's own, noise included) and its
  "clean" PSNR against Mitsuba's noise-free radiance (the re-render PSNR of the issue).

* :func:`ior_cases`: rough plastics of another coating index (``int_ior`` 1.33, 1.49, 1.7),
  fitted with that index given (``fit(..., ior=int_ior)``, :mod:`photofit.coating`).

Every case has a fixed seed; the same call prints the same table.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..fit import fit
from ..geometry import sphere_surface
from ..report.rerender import fitted_colour
from ..synth.mitsuba_sphere import render_mitsuba_sphere
from ..synth.sensor import Sensor

__all__ = [
    "ENCODINGS",
    "MitsubaCase",
    "standard_cases",
    "ior_cases",
    "run_case",
    "run_mitsuba_check",
    "format_table",
]

#: Sensors of the cases: ideal float; 16-bit linear and 8-bit sRGB, each with shot and read
#: noise (a full well of 20,000 electrons, 2 electrons read noise).
ENCODINGS = {
    "float": {},
    "16-bit": {"bit_depth": 16, "full_well": 20000.0, "read_noise": 2.0},
    "8-bit-srgb": {"bit_depth": 8, "tone_curve": "srgb", "full_well": 20000.0, "read_noise": 2.0},
}
LIGHT = (0.3, 0.5, 0.8)
REFLECTANCE = [0.6, 0.5, 0.4]


@dataclass(frozen=True)
class MitsubaCase:
    """One sphere: a Mitsuba BSDF, a sensor encoding, a projection and an image size."""

    bsdf: dict
    encoding: str = "float"
    projection: str = "orthographic"
    size: int = 256
    light: tuple = LIGHT
    seed: int = 0
    models: tuple = field(default=("auto", "lambert"))

    @property
    def name(self) -> str:
        bsdf = self.bsdf
        label = bsdf["type"]
        if "distribution" in bsdf:
            label += f" {bsdf['distribution']} a={bsdf['alpha']:g}"
        if "int_ior" in bsdf:
            label += f" ior={bsdf['int_ior']:g}"
        if "roughness" in bsdf:
            label += f" roughness={bsdf['roughness']:g}"
        return label


def standard_cases(size: int = 256) -> list[MitsubaCase]:
    """The table's cases: diffuse in every encoding and projection, then the glossy spheres."""
    cases = [
        MitsubaCase(
            {"type": "diffuse", "reflectance": REFLECTANCE},
            encoding,
            projection,
            size,
            models=("lambert",),
        )
        for projection in ("orthographic", "perspective")
        for encoding in ENCODINGS
    ]
    for encoding, projection in (
        ("float", "orthographic"),
        ("float", "perspective"),
        ("16-bit", "orthographic"),
        ("8-bit-srgb", "orthographic"),
    ):
        for distribution in ("ggx", "beckmann"):
            for alpha in (0.05, 0.1, 0.2, 0.4):
                cases.append(
                    MitsubaCase(
                        {
                            "type": "roughplastic",
                            "distribution": distribution,
                            "alpha": alpha,
                            "diffuse_reflectance": REFLECTANCE,
                        },
                        encoding,
                        projection,
                        size,
                    )
                )
        for alpha in (0.1, 0.3):
            cases.append(
                MitsubaCase(
                    {
                        "type": "roughconductor",
                        "distribution": "ggx",
                        "alpha": alpha,
                        "material": "Al",
                    },
                    encoding,
                    projection,
                    size,
                )
            )
    cases.append(MitsubaCase({"type": "plastic", "diffuse_reflectance": REFLECTANCE}, size=size))
    for roughness in (0.3, 0.6):
        cases.append(
            MitsubaCase(
                {"type": "principled", "base_color": REFLECTANCE, "roughness": roughness}, size=size
            )
        )
    return cases


def ior_cases(size: int = 256) -> list[MitsubaCase]:
    """Rough plastics GGX and Beckmann of int_ior 1.33, 1.49 and 1.7, alpha 0.1 and 0.3, 16-bit
    and 8-bit sRGB (orthographic), each fitted under ``auto`` with its index given."""
    return [
        MitsubaCase(
            {
                "type": "roughplastic",
                "distribution": distribution,
                "alpha": alpha,
                "diffuse_reflectance": REFLECTANCE,
                "int_ior": ior,
            },
            encoding,
            "orthographic",
            size,
            models=("auto",),
        )
        for encoding in ("16-bit", "8-bit-srgb")
        for distribution in ("beckmann", "ggx")
        for ior in (1.33, 1.49, 1.7)
        for alpha in (0.1, 0.3)
    ]


def _capture(case):
    """Stored image in [0, 1], the tone curve to undo, camera, geometry, truth and times."""
    start = time.perf_counter()
    render = render_mitsuba_sphere(case.bsdf, case.light, case.size, case.projection)
    render_s = time.perf_counter() - start
    sensor = Sensor(**ENCODINGS[case.encoding]).validate()
    stored = sensor.capture(render.image, np.random.default_rng(case.seed))
    if stored.dtype != np.float32:
        stored = stored.astype(np.float64) / float(np.iinfo(stored.dtype).max)
    return stored, sensor, render, render_s


def _angle_deg(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    cosine = np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))


def _clean_psnr(data, render, floating):
    """PSNR of the fitted model against Mitsuba's noise-free radiance, on the sphere's pixels
    (1 px inside the silhouette) that the sensor does not clip; peak: their largest value."""
    surface = sphere_surface(
        render.camera, render.geometry["centre_camera"], render.geometry["radius"]
    )
    clean = surface.values(render.image).astype(np.float64)
    keep = np.ones(len(clean), bool) if floating else np.all(clean < 1.0, axis=1)
    model = fitted_colour(data)(surface.normals, surface.view)
    rmse = float(np.sqrt(np.mean((model[keep] - clean[keep]) ** 2)))
    return float(20 * np.log10(clean[keep].max() / rmse)) if rmse > 0 else float("inf")


def run_case(case: MitsubaCase) -> dict[str, Any]:
    """Fit one case with each of its models; a JSON-ready row."""
    stored, sensor, render, render_s = _capture(case)
    row = {
        "case": case.name,
        "bsdf": render.truth["bsdf"],
        "encoding": case.encoding,
        "projection": case.projection,
        "size": case.size,
        "render_s": render_s,
    }
    floating = sensor.bit_depth == 32
    for model in case.models:
        start = time.perf_counter()
        result = fit(
            stored,
            render.camera,
            render.geometry,
            model=model,
            tone_curve=sensor.tone_curve,
            saturation=None if floating else 0.95,
            ior=case.bsdf.get("int_ior"),  # the coating's index, given (None: 1.49)
        )
        fit_s = time.perf_counter() - start
        if not result:
            row[model] = {"success": False, "message": result.message}
            continue
        data = result.data
        entry = {
            "success": True,
            "chosen": data["model"],
            "light_error_deg": _angle_deg(data["light"]["direction"], case.light),
            "psnr_db": data["metrics"]["psnr_db"],
            "fit_s": fit_s,
            "bic": {name: c["bic"] for name, c in data["model_selection"]["candidates"].items()},
        }
        entry["clean_psnr_db"] = _clean_psnr(data, render, floating)
        if "sigma" in data.get("roughness", {}):  # Oren-Nayar
            entry["sigma"] = data["roughness"]["sigma"]
        elif "roughness" in data:
            entry["alpha"] = data["roughness"]["alpha"]
            if "alpha" in case.bsdf:
                entry["alpha_error_pct"] = float(
                    100 * (data["roughness"]["alpha"] / case.bsdf["alpha"] - 1)
                )
        equivalent = render.truth["notes_model_equivalent"]
        if equivalent is not None:
            fitted = np.asarray(data["diffuse_rgb"]["value"])
            truth = np.asarray(equivalent["rho"])
            entry["albedo_error_pct"] = float(100 * np.max(np.abs(fitted / truth - 1)))
        row[model] = entry
    return row


def run_mitsuba_check(
    cases: Sequence[MitsubaCase] | None = None,
    on_row: Callable[[dict[str, Any]], Any] | None = None,
) -> list[dict[str, Any]]:
    """Run the cases (default :func:`standard_cases`); returns the rows."""
    rows = []
    for case in standard_cases() if cases is None else cases:
        rows.append(run_case(case))
        if on_row is not None:
            on_row(rows[-1])
    return rows


def _cell(entry, key, digits):
    if not entry or not entry.get("success"):
        return "failed" if entry else "-"
    value = entry.get(key)
    return "-" if value is None else f"{value:.{digits}f}"


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """A Markdown table of the rows."""
    lines = [
        "| case | encoding | projection | model chosen | light error ° | Lambert light "
        "error ° | albedo error % | PSNR dB | clean PSNR dB | alpha | alpha error % |",
        "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        main = row.get("auto") or row.get("lambert")
        lambert = row.get("lambert")
        chosen = main.get("chosen", "failed") if main else "-"
        lines.append(
            f"| {row['case']} | {row['encoding']} | {row['projection'][:5]} | {chosen} "
            f"| {_cell(main, 'light_error_deg', 4)} "
            f"| {_cell(lambert, 'light_error_deg', 4)} "
            f"| {_cell(main, 'albedo_error_pct', 3)} | {_cell(main, 'psnr_db', 1)} "
            f"| {_cell(main, 'clean_psnr_db', 1)} | {_cell(main, 'alpha', 4)} "
            f"| {_cell(main, 'alpha_error_pct', 1)} |"
        )
    return "\n".join(lines)
