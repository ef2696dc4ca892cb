"""Benchmarks: comparisons with a peer run in the same process (``speed``, ``fit_speed``), and
the benchmark matrix of synthetic cases at scale (``matrix``, ``case``, ``runner``, ``results``,
``summary``; ``photofit bench run``).

:func:`load_results` reads any results file as a pandas DataFrame, for notebooks.
"""

__all__ = ["load_results", "load_definition", "run_benchmark"]


def __getattr__(name):  # imported on first use: pandas and the runners are heavy
    if name == "load_results":
        # lazy package attribute: import photofit.bench stays light
        from .results import load_results

        return load_results
    if name == "load_definition":
        # lazy package attribute: import photofit.bench stays light
        from .matrix import load_definition

        return load_definition
    if name == "run_benchmark":
        # lazy package attribute: import photofit.bench stays light
        from .runner import run_benchmark

        return run_benchmark
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
