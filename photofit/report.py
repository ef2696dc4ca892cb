"""Re-rendering a fit with photofit's scanline shader, and the error against the capture.

(The full report, with flat/Gouraud/Phong comparisons, figures and HTML, grows here.)
"""

from __future__ import annotations

import numpy as np

from .errors import PhotofitError
from .fit.refine import predicted_values
from .model import diffuse_factor, specular_factor

__all__ = ["rerender_phong", "psnr"]


def rerender_phong(data, mesh, camera):
    """The fitted model, Phong-shaded by the scanline shader at the capture's camera.

    Per pixel of the mesh's G-buffer (interpolated, renormalised normals):
    :math:`m_c = \\rho_c d + \\alpha_c + \\sigma_c s` with the fitted products, ``d`` and ``s``
    from :mod:`photofit.model`.

    Parameters
    ----------
    data : dict
        A successful fit's ``FitResult.data``.
    mesh : photofit.mesh.TriangleMesh
    camera : photofit.camera.Camera

    Returns
    -------
    image : (H, W, 3) float64, mask : (H, W) bool
    """
    from .raster import gbuffer, project_mesh, rasterize

    if "light" not in data:
        raise PhotofitError("rerender: the fit did not succeed")
    screen = project_mesh(mesh, camera)
    geometry = gbuffer(rasterize(screen, camera), screen)
    normals = geometry.normal.astype(np.float64)
    view = camera.view_dirs(geometry.position.astype(np.float64))
    light = np.asarray(data["light"]["direction"], float)
    rows = [data["diffuse_rgb"]["value"], data["ambient_rgb"]["value"]]
    s = None
    if "specular_rgb" in data:
        rows.append(data["specular_rgb"]["value"])
        lobe = "blinn" if data.get("model") == "blinn" else "phong"
        s = specular_factor(light, normals, view, data["shininess"]["value"], lobe)
    values = predicted_values(diffuse_factor(light, normals), s, np.array(rows, float))
    image = geometry.to_image(values)
    return image, geometry.mask


def psnr(reference, test, peak=1.0):
    """Peak signal-to-noise ratio in dB (inf for identical inputs)."""
    mse = float(np.mean((np.asarray(reference, float) - np.asarray(test, float)) ** 2))
    return float("inf") if mse == 0 else float(10.0 * np.log10(peak**2 / mse))
