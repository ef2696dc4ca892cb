"""The report as one self-contained HTML page: styles inline, figures as base64 data URIs.

The page names no other file and no address: it opens from disk, offline, as it is.
"""

from __future__ import annotations

import base64
import html
from typing import TYPE_CHECKING

from .figures import MODE_NAMES

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from .build import Report

__all__ = ["report_html"]

_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 60rem; margin: 2rem auto; padding: 0 1rem;
       color: #222; line-height: 1.45; }
h1 { font-size: 1.5rem; } h2 { font-size: 1.2rem; margin-top: 2rem; }
table { border-collapse: collapse; margin: 0.5rem 0 1rem; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.6rem; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
th { background: #f3f3f3; }
figure { margin: 1rem 0; } figure img { max-width: 100%; height: auto; }
figcaption, .note { color: #555; font-size: 0.92rem; }
"""

_METRIC_COLUMNS = (
    ("rmse", "RMSE", "{:.4g}"),
    ("psnr_db", "PSNR (dB)", "{:.2f}"),
    ("ssim", "SSIM", "{:.4f}"),
    ("delta_e2000_mean", "ΔE2000 mean", "{:.3f}"),
    ("delta_e2000_p95", "ΔE2000 95th pct.", "{:.3f}"),
    ("highlight_rmse", "RMSE in the highlight window", "{:.4g}"),
)

_COMPARISON = (
    "The notes' comparison of the three shading modes, on the same mesh and the same fitted "
    "model: <b>flat</b> shading evaluates the model once per face, with the face normal, so "
    "every face has one constant colour and the facets show; <b>Gouraud</b> shading evaluates "
    "it at the vertices and interpolates the colours across each face, which is smooth but "
    "loses (or smears) a highlight that falls inside a face, away from its vertices; "
    "<b>Phong</b> shading interpolates the normals, renormalises them and evaluates the model "
    "at every pixel, so it keeps the highlight. The table and the enlarged highlight region "
    "show it."
)


def _e(value):
    return html.escape(str(value), quote=True)


def _numbers(values, fmt="{:.4f}"):
    return ", ".join(fmt.format(v) for v in values)


def _number(value, fmt):
    """A number as ``fmt``; "—" for one not given (missing, null) or undefined (NaN)."""
    return "—" if value is None or value != value else fmt.format(value)


def _interval(pair, fmt="{:.4f}"):
    return f"{_number(pair[0], fmt)} to {_number(pair[1], fmt)}"


def _interval_row(name, block):
    values = block["value"]
    intervals = "; ".join(_interval(pair) for pair in block["ci95"]) if "ci95" in block else "—"
    return (
        f"<tr><th>{_e(name)}</th><td class=num>{_e(_numbers(values))}</td>"
        f"<td>{_e(intervals)}</td></tr>"
    )


def _summary(fit):
    """The fit's table: what :func:`~photofit.report.fit_data.check_fit_data` requires, and
    the optional fields it checked where the fit has them."""
    light = fit["light"]
    note = fit.get("model_selection", {}).get("note")
    rows = [
        f"<tr><th>model</th><td colspan=2>{_e(fit.get('model', '?'))}"
        + (f" <span class=note>({_e(note)})</span>" if note else "")
        + "</td></tr>",
        f"<tr><th>light direction L</th><td class=num>{_e(_numbers(light['direction']))}"
        f"</td><td>± {_number(light.get('angle_std_deg'), '{:.3g}')}° (1 s.d.), 95% cone "
        f"{_number(light.get('cone95_deg'), '{:.3g}')}°</td></tr>",
        _interval_row("diffuse ρ = I_i k_d C_s (R, G, B)", fit["diffuse_rgb"]),
        _interval_row("ambient α = I_a k_a C_s", fit["ambient_rgb"]),
    ]
    if "specular_rgb" in fit:
        rows.append(_interval_row("specular σ = I_i k_sp t", fit["specular_rgb"]))
        n = fit["shininess"]
        interval = _interval(n["ci95"], "{:.3f}") if "ci95" in n else "—"
        rows.append(
            f"<tr><th>shininess n</th><td class=num>{n['value']:.3f}</td>"
            f"<td>{_e(interval)}</td></tr>"
        )
    coefficients = fit.get("coefficients", {})
    if coefficients:
        derived = [
            f"k_d {coefficients['kd']:.4f}",
            f"k_a {coefficients['ka']:.4f}",
            "C_s " + _numbers(coefficients["surface_colour"], "{:.3f}"),
        ]
        if "ks" in coefficients:
            derived.append(f"k_sp {coefficients['ks']:.4f}")
        rows.append(
            f"<tr><th>the notes' coefficients</th><td colspan=2>{_e(', '.join(derived))}"
            f" <span class=note>(scale: {_e(coefficients.get('scale', ''))})</span>"
            "</td></tr>"
        )
    metrics = fit.get("metrics", {})
    if metrics.get("residual_rmse") is not None:
        rows.append(
            f"<tr><th>fit residual (exact geometry)</th><td colspan=2>RMSE "
            f"{metrics['residual_rmse']:.4g}, PSNR "
            f"{_number(metrics.get('psnr_db'), '{:.2f}')} dB over "
            f"{_number(metrics.get('pixels_used'), '{:,.0f}')} pixels</td></tr>"
        )
    head = "<tr><th></th><th>value</th><th>95% interval</th></tr>"
    return f"<table>{head}{''.join(rows)}</table>"


def _metrics_table(metrics):
    head = (
        "<tr><th>shading</th>"
        + "".join(f"<th>{_e(title)}</th>" for _, title, _ in _METRIC_COLUMNS)
        + "</tr>"
    )
    rows = []
    for mode, values in metrics.items():
        cells = "".join(
            f"<td class=num>{_e(_number(values[key], fmt))}</td>" for key, _, fmt in _METRIC_COLUMNS
        )
        rows.append(f"<tr><th>{_e(MODE_NAMES.get(mode, mode))}</th>{cells}</tr>")
    return f"<table>{head}{''.join(rows)}</table>"


def _figure(png, alt, caption):
    data = base64.b64encode(png).decode("ascii")
    return (
        f'<figure><img src="data:image/png;base64,{data}" alt="{_e(alt)}">'
        f"<figcaption>{caption}</figcaption></figure>"
    )


def report_html(report: Report) -> str:
    """The page of a :class:`~photofit.report.build.Report`, as a string."""
    details = report.details
    mesh = _e(details.get("mesh", ""))
    faces = details.get("faces", 0)
    if details.get("subdivisions") is not None:
        tessellation = (
            f"The sphere is re-rendered as an {mesh} ({faces:,} faces), coarse on "
            "purpose: on a fine tessellation the three modes converge to one image, "
            "and the notes' differences between them disappear."
        )
    else:
        tessellation = f"The capture's mesh ({mesh}, {faces:,} faces) at its pose."
    curve = details.get("tone_curve", "")
    linearised = (
        "corrected by its calibration profile"
        if curve == "calibration profile"
        else f"decoded with the tone curve '{_e(curve)}'"
    )
    compared = (
        f"{details.get('pixels_compared', 0):,} object pixels compared (the capture's "
        "object that the re-rendered mesh covers; "
        f"{details.get('object_pixels_not_covered', 0):,} silhouette pixels outside the "
        f"mesh and {details.get('pixels_clipped', 0):,} clipped pixels, as the fit found "
        f"them, left out), in linear values: the capture {linearised}"
    )
    if details.get("rerender_clipped_at_full_scale"):
        compared += ", the re-renders clipped at full scale as the camera clips"
    compared += ". PSNR has peak 1 (full scale); ΔE2000 reads the values as linear sRGB (D65)."
    window = details.get("highlight_window", {})
    if window.get("pixels_compared") == 0:
        compared += (
            " Every pixel of the highlight window is clipped: it has no RMSE (—), and "
            "the highlight cannot be scored."
        )
    figures = [
        _figure(
            report.figures["comparison"],
            "capture, re-render and error per shading mode",
            "Capture | re-render | signed luminance error (re-render − capture, linear, "
            "the same symmetric scale for every mode), for flat, Gouraud and Phong shading. "
            "Images are shown sRGB-encoded.",
        ),
        _figure(
            report.figures["cosine"],
            "capture values against the cosines",
            "Left: the capture's linear values (clipped pixels left out) against cos α = "
            "L·N (fitted L), with the fitted ρ max(cos α, 0) + α; points above the lines "
            "are the highlight. Right (with a highlight): what is left after the diffuse "
            "and ambient parts, against the highlight's cosine, with the fitted "
            "σ max(cos β, 0)^n.",
        ),
        _figure(
            report.figures["highlight"],
            "the highlight region enlarged",
            f"The highlight region enlarged ({window.get('size_px', '?')} px square around "
            "the brightest fitted highlight, one display scale): the capture, then the flat, "
            "Gouraud and Phong re-renders.",
        ),
    ]
    return "\n".join(
        [
            "<!DOCTYPE html>",
            '<html lang="en"><head><meta charset="utf-8">',
            f"<title>{_e(report.title)}</title>",
            f"<style>{_STYLE}</style></head><body>",
            f"<h1>{_e(report.title)}</h1>",
            f"<p class=note>Capture {_e(details.get('capture', ''))}, "
            f"{details.get('image_size', ['?', '?'])[0]}×{details.get('image_size', ['?', '?'])[1]}"
            f" px, {_e(details.get('geometry', ''))}; fit: "
            f"{_e(report.fit.get('message', ''))}.</p>",
            "<h2>The fit</h2>",
            _summary(report.fit),
            "<p class=note>One image fixes L, n and the products ρ, α, σ; k_d, k_a, k_sp follow "
            "only with the light's intensity known.</p>",
            "<h2>Re-render by the scanline shader</h2>",
            f"<p>{tessellation}</p>",
            _metrics_table(report.metrics),
            f"<p class=note>{compared}</p>",
            f"<p>{_COMPARISON}</p>",
            "<h2>Figures</h2>",
            *figures,
            "</body></html>",
            "",
        ]
    )
