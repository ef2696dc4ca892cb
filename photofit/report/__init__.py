"""The re-render report: the fit shaded by the scanline shader in flat, Gouraud and Phong
shading, its error against the capture, figures, and one self-contained HTML page.

* :mod:`.fit_data` — what the report reads of a fit, checked field by field;
* :mod:`.rerender` — the fitted products as a colour function for the scanline shader;
* :mod:`.metrics` — RMSE, PSNR, SSIM, CIEDE2000 on the object's pixels;
* :mod:`.figures` — matplotlib figures as PNG bytes;
* :mod:`.build` — :func:`build_report` and :func:`write_report`;
* :mod:`.html` — the self-contained HTML page.
"""

from .build import MODES, Report, build_report, write_report
from .metrics import METRIC_NAMES, psnr
from .rerender import REPORT_SUBDIVISIONS, rerender, rerender_modes, rerender_phong

__all__ = [
    "METRIC_NAMES",
    "MODES",
    "REPORT_SUBDIVISIONS",
    "Report",
    "build_report",
    "psnr",
    "rerender",
    "rerender_modes",
    "rerender_phong",
    "write_report",
]
