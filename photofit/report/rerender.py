r"""A fit re-rendered by photofit's scanline shader, in flat, Gouraud and Phong shading.

One image fixes the light direction L, the shininess n and, per channel, the products
:math:`\rho_c = I_i k_d C_{s,c}`, :math:`\alpha_c = I_a k_a C_{s,c}` and
:math:`\sigma_c = I_i k_{sp} t_c` (:mod:`photofit.fit`). Their colour at a surface point is the
fitter's own forward model,

.. math::

    m_c = \rho_c\, d(L, N, V) + \alpha_c + \sigma_c\, s(L, N, V),

the notes' :math:`d = \max(L\cdot N, 0)` and :math:`s = \max(R\cdot V, 0)^n`, or the fitted
family's registry lobes (:data:`photofit.lobes.FAMILIES`: a microfacet lobe at the fitted
alpha, a rough-coated diffuse), all by :func:`photofit.model.shading_factors` of the fit's
:class:`~photofit.material.Material` (:func:`photofit.material.material_from_fit`), and the
sum from :func:`photofit.fit.refine.predicted_values`. That colour function is handed to
:func:`photofit.raster.shading.shade_fragments_with`, which evaluates it per face (flat), per
vertex with the colours interpolated (Gouraud), or per pixel at interpolated, renormalised
normals (Phong): the same three code paths that render a :class:`~photofit.model.Material`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError
from ..fit.refine import predicted_values
from ..lobes import LOBES
from ..material import Material, lobes_from_fit
from ..mesh import icosphere
from ..model import shading_factors, specular_factor
from ..raster import project_mesh, rasterize
from ..raster.shading import shade_fragments_with
from .fit_data import check_fit_data

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from ..mesh import TriangleMesh
    from ..model import Light
    from ..raster.fragments import ImageCamera
    from ..raster.shading import ColourAt

__all__ = [
    "REPORT_SUBDIVISIONS",
    "FittedShading",
    "fitted_colour",
    "sphere_mesh",
    "rerender",
    "rerender_modes",
    "rerender_phong",
]

#: Icosphere subdivisions for re-rendering a sphere: 1,280 faces, a few pixels to a dozen
#: across at 128-512 px. The notes' comparison needs facets that can be seen: on a fine
#: tessellation flat, Gouraud and Phong shading all converge to the same image.
REPORT_SUBDIVISIONS = 3


@dataclass(frozen=True)
class FittedShading:
    r"""A fit's light, products and lobes, evaluated at surface points (module docstring).

    Attributes
    ----------
    light : (3,) float64
        Fitted unit light direction L.
    coefficients : (2, 3) or (3, 3) float64
        Rows :math:`\rho, \alpha` and, with a highlight, :math:`\sigma`.
    material : photofit.material.Material
        The lobes (registry names) and their parameters; its coefficients are not read here
        (the products above are the fit's).
    """

    light: np.ndarray
    coefficients: np.ndarray
    material: Material

    @classmethod
    def from_fit(cls, data: dict[str, Any]) -> FittedShading:
        """From a successful fit's ``FitResult.data`` (or its ``fit.json``)."""
        check_fit_data(data)
        rows = [data["diffuse_rgb"]["value"], data["ambient_rgb"]["value"]]
        if "specular_rgb" in data:
            rows.append(data["specular_rgb"]["value"])
        material = Material(**lobes_from_fit(data))
        return cls(np.asarray(data["light"]["direction"], float), np.array(rows, float), material)

    @classmethod
    def from_material(cls, material: Material, light: Light) -> FittedShading:
        r"""A material under a light: :math:`\rho = I_i k_d C_s`, :math:`\alpha = I_a k_a C_s`,
        :math:`\sigma = I_i k_{sp} t` (the products a fit of its image would find)."""
        material.validate()
        light.validate()
        colour = material.surface_colour
        rows = [light.colour * material.kd * colour, light.ambient * material.ka * colour]
        if material.ks != 0:
            rows.append(light.colour * material.ks * material.tint())
        return cls(np.asarray(light.direction, float), np.array(rows, float), material)

    @property
    def has_highlight(self) -> bool:
        return len(self.coefficients) == 3

    @property
    def lobe(self) -> str:
        """The specular lobe's registry name (``"phong"``, ``"ggx"``, ...)."""
        return self.material.specular_lobe

    @property
    def shininess(self) -> float | None:
        """The fitter's shape slot of the specular lobe (n, or 1/alpha); None without one."""
        if not self.has_highlight:
            return None
        shape = LOBES[self.lobe].shape
        return float(shape.to_slot(self.material.parameter(shape.name)))

    def factors(self, normal: ArrayLike, view: ArrayLike) -> tuple[np.ndarray, np.ndarray | None]:
        r"""The diffuse lobe :math:`d` and the specular lobe :math:`s` (None without a
        highlight), by :func:`photofit.model.shading_factors`: the same values the scanline
        shader renders a material with."""
        normal = np.asarray(normal, np.float64)
        # ks only says whether there is a highlight: the heights are the products' sigma
        material = replace(self.material, ks=1.0 if self.has_highlight else 0.0)
        d, s = shading_factors(material, self.light, normal, view)
        return d, (s if self.has_highlight else None)

    def lobe_cosine(self, normal: ArrayLike, view: ArrayLike) -> np.ndarray:
        r"""The highlight's cosine, :math:`\max(R\cdot V, 0)` for Phong, else
        :math:`\max(N\cdot H, 0)` (the argument of Blinn-Phong's and the microfacet
        distributions), 0 where :math:`L\cdot N \le 0`: the lobe with n = 1."""
        normal = np.asarray(normal, np.float64)
        view = np.broadcast_to(np.asarray(view, np.float64), normal.shape)
        return specular_factor(
            self.light, normal, view, 1.0, "phong" if self.lobe == "phong" else "blinn"
        )

    def colour(self, normal: ArrayLike, view: ArrayLike) -> np.ndarray:
        r""":math:`m_c = \rho_c d + \alpha_c + \sigma_c s`, ``(P, 3)``: the colour function
        that :func:`~photofit.raster.shading.shade_fragments_with` shades."""
        d, s = self.factors(normal, view)
        return predicted_values(d, s, self.coefficients)

    def parts(self, normal: ArrayLike, view: ArrayLike) -> tuple[np.ndarray, np.ndarray | None]:
        r"""The diffuse-and-ambient part :math:`\rho_c d + \alpha_c` and the highlight
        :math:`\sigma_c s` (None without one), each ``(P, 3)``."""
        d, s = self.factors(normal, view)
        diffuse = predicted_values(d, None, self.coefficients[:2])
        return diffuse, None if s is None else predicted_values(d, s, self.coefficients) - diffuse


def fitted_colour(data: dict[str, Any]) -> ColourAt:
    """The fit's colour function ``colour_at(normal, view) -> (P, 3)`` (module docstring)."""
    return FittedShading.from_fit(data).colour


def sphere_mesh(
    camera: ImageCamera,
    centre_camera: ArrayLike,
    radius: float,
    subdivisions: int = REPORT_SUBDIVISIONS,
) -> TriangleMesh:
    """An icosphere at a capture's sphere, in world coordinates.

    The camera's pose is camera-to-world, so the centre is
    :math:`c_w = R\\, c_{cam} + t` with ``pose = [[R, t], [0, 1]]``.
    """
    pose = camera.pose
    centre_world = pose[:3, :3] @ np.asarray(centre_camera, float) + pose[:3, 3]
    return icosphere(subdivisions, float(radius), centre_world)


def rerender_modes(
    data: dict[str, Any],
    mesh: TriangleMesh,
    camera: ImageCamera,
    modes: Sequence[str] = ("flat", "gouraud", "phong"),
) -> tuple[dict[str, np.ndarray], np.ndarray]:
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
    images = {
        mode: shade_fragments_with(fragments, screen, camera, colour_at, mode) for mode in modes
    }
    return images, fragments.mask.copy()


def rerender(
    data: dict[str, Any], mesh: TriangleMesh, camera: ImageCamera, mode: str = "phong"
) -> tuple[np.ndarray, np.ndarray]:
    """The fit shaded in one mode: ``(image, mask)`` as in :func:`rerender_modes`."""
    images, mask = rerender_modes(data, mesh, camera, (mode,))
    return images[mode], mask


def rerender_phong(
    data: dict[str, Any], mesh: TriangleMesh, camera: ImageCamera
) -> tuple[np.ndarray, np.ndarray]:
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
