"""The ColorChecker's reference values, shared by the chart detector and the synthetic chart.

Each of the 24 patches' reflectance spectrum ("ColorChecker N Ohta", measured, from
colour-science) is integrated under CIE illuminant D65 to XYZ and converted to linear sRGB: the
patch's albedo.
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["chart_albedos"]


@functools.cache
def chart_albedos():
    """Linear sRGB albedo of the 24 patches, row by row, (24, 3), and their names."""
    import colour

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
        xyz = colour.sd_to_XYZ(checker[name].copy().align(shape), cmfs, illuminant,
                               method="Integration") / white_y
        albedos.append(colour.XYZ_to_sRGB(xyz, apply_cctf_encoding=False))
    return np.clip(np.array(albedos), 0.0, 1.0), tuple(names)
