r"""A fit re-rendered by photofit's scanline shader, in flat, Gouraud and Phong shading.

One image fixes the light direction L, the shininess n and, per channel, the products
:math:`\rho_c = I_i k_d C_{s,c}`, :math:`\alpha_c = I_a k_a C_{s,c}` and
:math:`\sigma_c = I_i k_{sp} t_c` (:mod:`photofit.fit`). Their colour at a surface point is the
fitter's own forward model,

.. math::

    m_c = \rho_c \max(L\cdot N, 0) + \alpha_c + \sigma_c \max(R\cdot V, 0)^n,

with the cosine terms from :func:`photofit.model.diffuse_factor` and
:func:`photofit.model.specular_factor` and the sum from
:func:`photofit.fit.refine.predicted_values`. That colour function is handed to
:func:`photofit.raster.shading.shade_fragments_with`, which evaluates it per face (flat), per
vertex with the colours interpolated (Gouraud), or per pixel at interpolated, renormalised
normals (Phong): the same three code paths that render a :class:`~photofit.model.Material`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import PhotofitError
from ..fit.refine import predicted_values
from ..lobes import FAMILIES, family_basis
from ..mesh import icosphere
from ..model import diffuse_factor, specular_factor
from ..raster import project_mesh, rasterize
from ..raster.shading import shade_fragments_with
from .fit_data import check_fit_data

__all__ = ["REPORT_SUBDIVISIONS", "FittedShading", "fitted_colour", "sphere_mesh", "rerender",
           "rerender_modes", "rerender_phong"]

#: Icosphere subdivisions for re-rendering a sphere: 1,280 faces, a few pixels to a dozen
#: across at 128-512 px. The notes' comparison needs facets that can be seen: on a fine
#: tessellation flat, Gouraud and Phong shading all converge to the same image.
REPORT_SUBDIVISIONS = 3


@dataclass(frozen=True)
class FittedShading:
    r"""A fit's light, products and lobe, evaluated at surface points (module docstring).

    Attributes
    ----------
    light : (3,) float64
        Fitted unit light direction L.
    coefficients : (2, 3) or (3, 3) float64
        Rows :math:`\rho, \alpha` and, with a highlight, :math:`\sigma`.
    shininess : float or None
        n (None for a Lambert fit).
    lobe : {"phong", "blinn"} or a family of :data:`photofit.lobes.FAMILIES`
        (``shininess`` then holds the fitter's slot, 1/alpha for a microfacet family).
    """

    light: np.ndarray
    coefficients: np.ndarray
    shininess: float | None
    lobe: str = "phong"

    @classmethod
    def from_fit(cls, data):
        """From a successful fit's ``FitResult.data`` (or its ``fit.json``)."""
        check_fit_data(data)
        rows = [data["diffuse_rgb"]["value"], data["ambient_rgb"]["value"]]
        shininess = None
        if "specular_rgb" in data:
            rows.append(data["specular_rgb"]["value"])
            shininess = float(data["shininess"]["value"])
        model = data.get("model")
        lobe = model if model in FAMILIES and model != "lambert" else "phong"
        return cls(np.asarray(data["light"]["direction"], float), np.array(rows, float),
                   shininess, lobe)

    @property
    def has_highlight(self):
        return self.shininess is not None

    def factors(self, normal, view):
        r""":math:`d = \max(L\cdot N, 0)` and the lobe :math:`s` (None without a highlight)."""
        normal = np.asarray(normal, np.float64)
        if self.has_highlight and self.lobe not in ("phong", "blinn"):  # a registry family
            view = np.broadcast_to(np.asarray(view, np.float64), normal.shape)
            d, s = family_basis(self.lobe, self.light, normal.reshape(-1, 3),
                                view.reshape(-1, 3), self.shininess)
            return d.reshape(normal.shape[:-1]), s.reshape(normal.shape[:-1])
        d = diffuse_factor(self.light, normal)
        if not self.has_highlight:
            return d, None
        view = np.broadcast_to(np.asarray(view, np.float64), normal.shape)
        return d, specular_factor(self.light, normal, view, self.shininess, self.lobe)

    def lobe_cosine(self, normal, view):
        r"""The highlight's cosine, :math:`\max(R\cdot V, 0)` (Blinn: :math:`\max(N\cdot H, 0)`),
        0 where :math:`L\cdot N \le 0`: the lobe with n = 1."""
        normal = np.asarray(normal, np.float64)
        view = np.broadcast_to(np.asarray(view, np.float64), normal.shape)
        return specular_factor(self.light, normal, view, 1.0, self.lobe)

    def colour(self, normal, view):
        r""":math:`m_c = \rho_c d + \alpha_c + \sigma_c s`, ``(P, 3)``: the colour function
        that :func:`~photofit.raster.shading.shade_fragments_with` shades."""
        d, s = self.factors(normal, view)
        return predicted_values(d, s, self.coefficients)

    def parts(self, normal, view):
        r"""The diffuse-and-ambient part :math:`\rho_c d + \alpha_c` and the highlight
        :math:`\sigma_c s` (None without one), each ``(P, 3)``."""
        d, s = self.factors(normal, view)
        diffuse = predicted_values(d, None, self.coefficients[:2])
        return diffuse, None if s is None else predicted_values(d, s, self.coefficients) - diffuse


def fitted_colour(data):
    """The fit's colour function ``colour_at(normal, view) -> (P, 3)`` (module docstring)."""
    return FittedShading.from_fit(data).colour


def sphere_mesh(camera, centre_camera, radius, subdivisions=REPORT_SUBDIVISIONS):
    """An icosphere at a capture's sphere, in world coordinates.

    The camera's pose is camera-to-world, so the centre is
    :math:`c_w = R\\, c_{cam} + t` with ``pose = [[R, t], [0, 1]]``.
    """
    pose = camera.pose
    centre_world = pose[:3, :3] @ np.asarray(centre_camera, float) + pose[:3, 3]
    return icosphere(subdivisions, float(radius), centre_world)


def rerender_modes(data, mesh, camera, modes=("flat", "gouraud", "phong")):
    """The fit shaded in each mode; the mesh is rasterized once.

    Returns
    -------
    images : dict
        Mode name -> ``(H, W, 3)`` float32 linear RGB, 0 outside the mesh.
    mask : (H, W) bool
        Pixels the mesh covers.
    """
    colour_at = fitted_colour(data)
    screen = project_mesh(mesh, camera)
    fragments = rasterize(screen, camera)
    images = {mode: shade_fragments_with(fragments, screen, camera, colour_at, mode)
              for mode in modes}
    return images, fragments.mask.copy()


def rerender(data, mesh, camera, mode="phong"):
    """The fit shaded in one mode: ``(image, mask)`` as in :func:`rerender_modes`."""
    images, mask = rerender_modes(data, mesh, camera, (mode,))
    return images[mode], mask


def rerender_phong(data, mesh, camera):
    """The fitted model, Phong-shaded by the scanline shader at the capture's camera.

    Parameters
    ----------
    data : dict
        A successful fit's ``FitResult.data``.
    mesh : photofit.mesh.TriangleMesh
    camera : photofit.camera.Camera

    Returns
    -------
    image : (H, W, 3) float32, mask : (H, W) bool
    """
    if "light" not in data:
        raise PhotofitError("rerender: the fit did not succeed")
    return rerender(data, mesh, camera, "phong")
