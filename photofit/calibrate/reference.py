"""The ColorChecker's layout and reference values, shared by the chart detector
(:mod:`.chart`), the colour correction (:mod:`.colour`) and the synthetic chart.

Each of the 24 patches' reflectance spectrum ("ColorChecker N Ohta", measured, from
colour-science) is integrated under CIE illuminant D65 to XYZ and converted to linear sRGB: the
patch's albedo.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError

__all__ = [
    "BRIGHT_NEUTRALS",
    "CHART_COLUMNS",
    "CHART_PATCHES",
    "CHART_ROWS",
    "NEUTRALS",
    "chart_albedos",
    "chart_names",
    "chart_reference",
]

CHART_ROWS, CHART_COLUMNS, CHART_PATCHES = 4, 6, 24
#: Indices of the neutral patches (white, neutral 8, 6.5, 5, 3.5, black).
NEUTRALS = tuple(range(18, 24))
#: The bright neutrals the light is measured on (white .. neutral 5).
BRIGHT_NEUTRALS = tuple(range(18, 22))


@functools.cache
def chart_albedos() -> tuple[np.ndarray, tuple[str, ...]]:
    """Linear sRGB albedo of the 24 patches, row by row, (24, 3), and their names."""
    import colour  # start-up cost: colour-science (~1 s) loads only here, once (cached)

    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    shape = colour.SpectralShape(400, 700, 10)  # where the chart's spectra are measured
    cmfs = cmfs.copy().align(shape)
    illuminant = colour.SDS_ILLUMINANTS["D65"].copy().align(shape)
    checker = colour.SDS_COLOURCHECKERS["ColorChecker N Ohta"]
    names = list(checker.keys())
    white = colour.sd_ones(shape)
    white_y = colour.sd_to_XYZ(white, cmfs, illuminant, method="Integration")[1]
    albedos = []
    for name in names:
        xyz = (
            colour.sd_to_XYZ(
                checker[name].copy().align(shape), cmfs, illuminant, method="Integration"
            )
            / white_y
        )
        albedos.append(colour.XYZ_to_sRGB(xyz, apply_cctf_encoding=False))
    return np.clip(np.array(albedos), 0.0, 1.0), tuple(names)


def chart_names() -> tuple[str, ...]:
    """The 24 patch names, row by row (dark skin .. black)."""
    return chart_albedos()[1]


def chart_reference(reference: ArrayLike | None = None) -> np.ndarray:
    """(24, 3) reference linear sRGB albedos: ``reference`` checked, or the chart's own
    (:func:`chart_albedos`) when None."""
    if reference is None:
        return np.array(chart_albedos()[0], float)
    reference = np.asarray(reference, float)
    if (
        reference.shape != (CHART_PATCHES, 3)
        or not np.all(np.isfinite(reference))
        or np.any(reference < 0)
        or np.any(reference[list(NEUTRALS)] <= 0)
    ):
        raise PhotofitError(
            f"reference: must be (24, 3) finite albedos >= 0 (neutrals > 0), "
            f"got shape {reference.shape}"
        )
    return reference
