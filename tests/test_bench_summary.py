"""``photofit bench summary`` summarises every lobe parameter the rows hold (n, alpha, ...), not
only Phong's n (#13)."""

import pytest

from photofit.bench.matrix import parse_definition
from photofit.bench.results import load_results
from photofit.bench.runner import run_benchmark
from photofit.bench.summary import SUMMARY_METRICS, format_markdown, summary_metrics, summary_table

#: A Phong and a GGX material, exact scanline captures, 64 px: 2 cases.
LOBED = {
    "name": "lobed",
    "settings": {"size": 64},
    "axes": {
        "renderer": ["scanline"],
        "material": [
            {"name": "glossy"},
            {
                "name": "ggx",
                "ks": 0.4,
                "diffuse_lobe": "rough-coated",
                "specular_lobe": "ggx",
                "lobe_parameters": {"alpha": 0.15},
            },
        ],
    },
}


def test_the_lobe_parameters_present_get_columns():
    columns = [
        "metrics.rel_error.diffuse_max",
        "metrics.rel_error.diffuse_r",
        "metrics.rel_error.specular_b",
        "metrics.rel_error.alpha",
        "metrics.rel_error.sigma",
        "metrics.rel_error.shininess",
    ]
    metrics = summary_metrics(columns)
    names = list(metrics)
    lobe = [c for c in metrics if c not in SUMMARY_METRICS]
    assert set(lobe) == {"metrics.rel_error.alpha", "metrics.rel_error.sigma"}
    # right after n's column, in the order of the table
    start = names.index("metrics.rel_error.shininess") + 1
    assert names[start : start + 2] == lobe
    assert metrics["metrics.rel_error.alpha"] == ("alpha_rel", "alpha rel.", "relative")
    assert summary_metrics(["metrics.rel_error.diffuse_max"]) == SUMMARY_METRICS


@pytest.fixture(scope="module")
def lobed(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lobed")
    run_benchmark(parse_definition(LOBED, "lobed.json"), folder, workers=1, quiet=True)
    return folder


@pytest.mark.slow  # 7 s CPU measured, most of it the benchmark's first case and the plots
def test_summary_reads_alpha_beside_n(lobed):
    frame = load_results(lobed / "results.jsonl")
    assert frame["success"].all()
    table = summary_table(frame)
    row = table[table["axis"] == "all"].iloc[0]
    # each case's own lobe parameter: n on the Phong one, alpha on the GGX one (exact captures)
    glossy = table[(table["axis"] == "material") & (table["value"] == "glossy")].iloc[0]
    ggx = table[(table["axis"] == "material") & (table["value"] == "ggx")].iloc[0]
    assert glossy["shininess_rel_median"] < 1e-3 and ggx["alpha_rel_median"] < 1e-2
    assert row["alpha_rel_median"] == ggx["alpha_rel_median"]  # only the GGX case has alpha
    markdown = format_markdown(table)
    assert "alpha rel. (median / p95)" in markdown and "n rel. (median / p95)" in markdown
    assert (lobed / "plots" / "error_vs_shininess.png").is_file()
    written = (lobed / "summary.md").read_text()
    assert "alpha rel." in written
