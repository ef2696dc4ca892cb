"""Summaries of a results file: tables of medians and tails per group, and plots.

For each axis of the matrix (and for all cases together) the cases are grouped by the axis's
value; each group gets its case count, the share of fits that succeeded and that chose the true
model (Lambert for ``ks = 0``, else Phong; pyrender-pbr's dielectric has a highlight even at
``ks = 0``, so Phong is the better pick there and counts as a miss), and for each metric of
:data:`SUMMARY_METRICS` the median and the 95th percentile over the successful fits. For the
re-render PSNR, where low is bad, the tail given is the 5th percentile. Relative errors are
taken as absolute values (the largest channel's for the per-channel products). Every lobe
parameter whose relative error the rows hold (``rel_error.<name>``, the registry's parameter
name: ``shininess`` for n, ``alpha``, ``sigma``, ...) gets its own column
(:func:`summary_metrics`), so a microfacet case's roughness is summarised like Phong's n.

Written into the benchmark's folder: ``summary.csv`` (one row per group), ``summary.md`` (one
table per axis that has more than one value, in the definition's order) and
``plots/error_vs_noise.png``, ``error_vs_light_angle.png``, ``error_vs_shininess.png``
(median solid, 95th percentile dashed, one colour per renderer; a panel per lobe parameter).
They are derived from ``results.jsonl`` and rewritten from it on every run.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..lobes import LOBES
from .results import load_results, read_rows

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    import pandas as pd

__all__ = [
    "SUMMARY_METRICS",
    "summary_metrics",
    "GROUP_AXES",
    "summary_table",
    "format_markdown",
    "write_summaries",
    "write_plots",
]

#: Column of :func:`photofit.bench.load_results` -> (short name, heading, kind): the metrics
#: every summary has (:func:`summary_metrics` adds the lobe parameters beside n).
SUMMARY_METRICS = {
    "metrics.angle_error_deg": ("angle_error_deg", "light error °", "error"),
    "metrics.rel_error.diffuse_max": ("diffuse_rel", "diffuse rel.", "relative"),
    "metrics.rel_error.ambient_max": ("ambient_rel", "ambient rel.", "relative"),
    "metrics.rel_error.specular_max": ("specular_rel", "specular rel.", "relative"),
    "metrics.rel_error.shininess": ("shininess_rel", "n rel.", "relative"),
    "metrics.rerender_psnr_db": ("rerender_psnr_db", "re-render PSNR dB", "psnr"),
    "timing.fit_s": ("fit_s", "fit ms", "time"),
}
_REL = "metrics.rel_error."
_PRODUCTS = ("diffuse_", "ambient_", "specular_")
#: The registry's lobe parameter names, in registration order (n's column is "shininess").
_PARAMETERS = list(
    dict.fromkeys(
        "shininess" if p.name == "n" else p.name for lobe in LOBES.values() for p in lobe.parameters
    )
)
#: Columns the tables group by (the axes' readable labels).
GROUP_AXES = ("renderer", "geometry", "material", "light", "sensor", "noise")


def summary_metrics(columns: Sequence[str]) -> dict[str, tuple[str, str, str]]:
    """:data:`SUMMARY_METRICS` with a column for every lobe parameter's relative error among
    ``columns`` (``metrics.rel_error.<name>`` other than the per-channel products), after n's:
    the registry's parameters in its order, any other name after them.
    """
    present = [
        c[len(_REL) :]
        for c in columns
        if c.startswith(_REL) and not c[len(_REL) :].startswith(_PRODUCTS)
    ]
    names = [n for n in _PARAMETERS if n in present and n != "shininess"]
    names += sorted(n for n in present if n not in names and n != "shininess")
    out = {}
    for column, spec in SUMMARY_METRICS.items():
        out[column] = spec
        if column == _REL + "shininess":
            out.update({_REL + n: (f"{n}_rel", f"{n} rel.", "relative") for n in names})
    return out


def _table_metrics(table):
    """The metrics a :func:`summary_table` has columns for."""
    shorts = {short for short, _, _ in SUMMARY_METRICS.values()}
    names = [
        c[: -len("_rel_median")]
        for c in table.columns
        if c.endswith("_rel_median") and c[: -len("_median")] not in shorts
    ]
    return summary_metrics([_REL + n for n in names])


def _tail(kind):
    return 5 if kind == "psnr" else 95


def summary_table(frame: pd.DataFrame, order: dict[str, list[str]] | None = None) -> pd.DataFrame:
    """One row per (axis, value) group: counts, rates, medians and tails (a DataFrame).

    ``order`` maps an axis to its value names in the order wanted (the definition's); other
    values follow in the order they appear.
    """
    import pandas as pd  # start-up cost: pandas loads only for tables

    order = order or {}
    metrics = summary_metrics(frame.columns)

    frame = frame.copy()
    for column in metrics:
        if column not in frame:
            frame[column] = np.nan
        frame[column] = pd.to_numeric(frame[column], errors="coerce")
        if metrics[column][2] == "relative":
            frame[column] = frame[column].abs()
    ok = frame["success"].astype(bool)
    frame["_ok"] = ok
    correct = frame["metrics.model_correct"] if "metrics.model_correct" in frame else False
    frame["_correct"] = pd.Series(correct, index=frame.index).fillna(False).astype(bool) & ok
    groups = [("all", "all cases", frame)]
    for axis in GROUP_AXES:
        column = f"case.{axis}"
        if column in frame:
            present = list(pd.unique(frame[column]))
            wanted = [v for v in order.get(axis, []) if v in present]
            for value in wanted + [v for v in present if v not in wanted]:
                groups.append((axis, value, frame[frame[column] == value]))
    rows = []
    for axis, value, part in groups:
        good = part[part["_ok"]]
        row = {
            "axis": axis,
            "value": value,
            "cases": len(part),
            "success_rate": float(part["_ok"].mean()) if len(part) else np.nan,
            "model_correct_rate": float(part["_correct"].mean()) if len(part) else np.nan,
        }
        for column, (short, _, kind) in metrics.items():
            values = good[column].dropna().to_numpy(float)
            values = values[np.isfinite(values)]
            median = float(np.median(values)) if len(values) else np.nan
            tail = float(np.percentile(values, _tail(kind))) if len(values) else np.nan
            row[f"{short}_median"] = median
            row[f"{short}_p{_tail(kind)}"] = tail
        rows.append(row)
    return pd.DataFrame(rows)


def _cell(value, kind):
    if value is None or not np.isfinite(value):
        return ""
    if kind == "relative":
        return f"{100 * value:.3g}%"
    if kind == "time":
        return f"{1000 * value:.0f}"
    if kind == "psnr":
        return f"{value:.1f}"
    return f"{value:.3g}"


def format_markdown(table: pd.DataFrame, title: str | None = None) -> str:
    """The summary as Markdown: one table per axis (median / tail in each metric's cell)."""
    lines = [f"# {title}", ""] if title else []
    metrics = _table_metrics(table)
    heads = ["cases", "fit ok", "model ok"] + [
        f"{heading} (median / p{_tail(kind)})" for _, heading, kind in metrics.values()
    ]
    for axis in dict.fromkeys(table["axis"]):
        part = table[table["axis"] == axis]
        if axis != "all" and len(part) < 2:
            continue  # one value: the same numbers as all cases
        lines += [
            f"## by {axis}" if axis != "all" else "## all cases",
            "",
            f"| {axis if axis != 'all' else ''} | " + " | ".join(heads) + " |",
            "|---|" + "---:|" * len(heads),
        ]
        for _, row in part.iterrows():
            cells = [
                str(row["value"]),
                f"{row['cases']}",
                _cell(row["success_rate"], "relative"),
                _cell(row["model_correct_rate"], "relative"),
            ]
            for short, _, kind in metrics.values():
                median = _cell(row[f"{short}_median"], kind)
                tail = _cell(row[f"{short}_p{_tail(kind)}"], kind)
                cells.append(f"{median} / {tail}" if median else "")
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def _save(figure, path):
    # start-up cost: matplotlib loads only to plot
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    # start-up cost: the photofit.io package loads the image codecs
    from ..io.files import atomic_output

    FigureCanvasAgg(figure)
    with atomic_output(path, force=True) as temporary:
        figure.savefig(temporary, format="png", dpi=110)


_PLOT_PANELS = (
    ("metrics.angle_error_deg", "light error (°)"),
    ("metrics.rel_error.diffuse_max", "diffuse |rel. error|"),
    ("metrics.rel_error.shininess", "n |rel. error|"),
)


def _plot_panels(columns):
    """:data:`_PLOT_PANELS`, then a panel per other lobe parameter (:func:`summary_metrics`)."""
    extra = [c for c in summary_metrics(columns) if c not in SUMMARY_METRICS]
    return _PLOT_PANELS + tuple((c, f"{c[len(_REL) :]} |rel. error|") for c in extra)


def _plot(frame, x_column, x_label, path):
    import pandas as pd  # start-up cost: pandas loads only for tables
    from matplotlib.figure import Figure  # start-up cost: matplotlib loads only to plot

    panels = _plot_panels(frame.columns)
    figure = Figure(figsize=(4 * len(panels), 3.6), layout="constrained")
    axes = figure.subplots(1, len(panels))
    good = frame[frame["success"].astype(bool)]
    for ax, (column, label) in zip(axes, panels, strict=True):
        if column not in good:
            continue
        for index, (renderer, part) in enumerate(good.groupby("case.renderer", sort=True)):
            values = pd.to_numeric(part[column], errors="coerce").abs()
            by_x = values.groupby(part[x_column]).agg(
                [
                    ("median", "median"),
                    ("p95", lambda v: np.nanpercentile(v, 95) if v.notna().any() else np.nan),
                ]
            )
            colour = f"C{index}"
            floor = 1e-6  # exact fits give errors of 0, which a log axis cannot show
            ax.plot(
                by_x.index,
                np.maximum(by_x["median"], floor),
                "o-",
                color=colour,
                label=f"{renderer} median",
            )
            ax.plot(
                by_x.index,
                np.maximum(by_x["p95"], floor),
                "s--",
                color=colour,
                alpha=0.7,
                label=f"{renderer} p95",
            )
        ax.set_yscale("log")
        ax.set_xlabel(x_label)
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    _save(figure, path)


def write_plots(frame: pd.DataFrame, folder: str | os.PathLike[str]) -> list[str]:
    """Error against noise level, light angle and shininess; returns the paths written."""
    os.makedirs(folder, exist_ok=True)
    plots = {
        "error_vs_noise.png": ("case.noise_level", "noise std at mid-grey (linear units)"),
        "error_vs_light_angle.png": ("case.light_angle_deg", "light angle from the view axis (°)"),
        "error_vs_shininess.png": ("case.shininess", "shininess n (materials with ks > 0)"),
    }
    paths = []
    for name, (column, label) in plots.items():
        if column not in frame or frame.empty:
            continue
        part = frame[frame["case.ks"] > 0] if name == "error_vs_shininess.png" else frame
        if part.empty:
            continue
        path = os.path.join(folder, name)
        _plot(part, column, label, path)
        paths.append(path)
    return paths


def write_summaries(
    folder: str | os.PathLike[str], frame: pd.DataFrame | None = None, title: str | None = None
) -> str:
    """Write ``summary.csv``, ``summary.md`` and the plots into a benchmark folder.

    Returns the Markdown text.
    """
    # start-up cost: the photofit.io package loads the image codecs
    from ..io.files import write_text

    header, _ = read_rows(os.path.join(folder, "results.jsonl"))
    if frame is None:
        frame = load_results(os.path.join(folder, "results.jsonl"))
    axes = header.get("definition", {}).get("axes", {})
    order = {
        axis: [v["name"] if isinstance(v, dict) else v for v in values]
        for axis, values in axes.items()
    }
    table = summary_table(frame, order)
    write_text(os.path.join(folder, "summary.csv"), table.to_csv(index=False), force=True)
    markdown = format_markdown(table, title)
    write_text(os.path.join(folder, "summary.md"), markdown + "\n", force=True)
    write_plots(frame, os.path.join(folder, "plots"))
    return markdown
