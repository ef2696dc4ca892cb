r"""The sphere of a light set as three parameters of its joint fit (centre and radius).

A sphere found in the images (its limb, or a mask's outline) is known to a few hundredths of a
pixel, and at a radius of 215 px 0.05 px is 0.013 degrees of every normal: on a 96-light set
that is the larger part of the light error. Every image's shading depends on where the sphere
is, so the joint fit (:func:`photofit.fit.lightset.fit_set`) refines it from all of them. The
parameters :math:`q = (\delta u, \delta v, \delta r)` are in pixels, from the sphere first
given:

* orthographic: the centre moves by :math:`(\delta u / f_x, -\delta v / f_y, 0)` (image v
  grows downward, camera y upward) and the radius by :math:`\delta r / f_y`;
* perspective: a silhouette fixes a sphere only up to scale, so the radius stays and the centre
  moves by :math:`(\delta u, -\delta v, 0)\,d/f` (d its depth) and then along its line of sight
  by the factor :math:`r_0 / (r_0 + \delta r)` (:math:`r_0` the silhouette's radius in pixels):
  nearer spheres look larger.

The normals at the fixed pixels are :func:`photofit.geometry.sphere_normals` of the moved
sphere (the view vectors of a pixel do not depend on the sphere) and their derivatives
:math:`\partial N_p/\partial q_j` central differences of it (step 1e-3 px: the truncation error
is about 1e-7 of the derivative). The steps are bounded to :data:`BOUND_PX` pixels: the pixels
were chosen 1.5 px inside the first sphere's silhouette, and beyond that they may not be on
the sphere. A refined sphere more than :data:`TRUSTED_PX` from the one found (in any of the
three) is not used: the limb fixes the sphere better than that (the detection's target is 0.5
px; it measures 0.04 px median), so the shading is pulling it for another reason, a lobe that
is not the material's (a Mitsuba GGX set under the Phong/Blinn lobes: the radius went to the
1 px bound and the lights from 0.12 to 0.30 degrees).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from numpy.typing import ArrayLike

    from ..raster.fragments import ImageCamera

__all__ = ["SphereModel", "BOUND_PX", "TRUSTED_PX"]

#: The largest move of the centre (each image axis) and of the radius, in pixels.
BOUND_PX = 1.0
#: The largest move of a refined sphere that is used (see the module docstring), in pixels.
TRUSTED_PX = 0.5
_STEP_PX = 1e-3


class SphereModel:
    """Normals of a sphere at fixed pixels as a function of q (see the module docstring).

    Parameters
    ----------
    camera : photofit.camera.Camera
    centre : (3,) array_like
        The sphere first given, in camera space.
    radius : float
    pixels : (P,) int array
        Flat (row-major) pixel indices, as in :class:`photofit.geometry.Surface`.
    """

    def __init__(
        self,
        camera: ImageCamera,
        centre: ArrayLike,
        radius: float,
        pixels: ArrayLike,
        _rays: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        self.camera = camera
        self.centre = np.asarray(centre, float)
        self.radius = float(radius)
        self.pixels = np.asarray(pixels, np.int64)
        if _rays is None:
            origins, directions = camera.pixel_rays()
            _rays = (
                np.ascontiguousarray(origins.reshape(-1, 3)[self.pixels]),
                np.ascontiguousarray(directions.reshape(-1, 3)[self.pixels]),
            )
        self.origins, self.directions = _rays
        depth = max(-self.centre[2], 1e-12)
        self.units_per_px = depth / camera.fy if camera.is_perspective else 1.0 / camera.fy
        self.radius_px = self.radius / self.units_per_px

    def take(self, index: np.ndarray | slice) -> SphereModel:
        """The same sphere at a subset of its pixels (an index or a slice)."""
        return SphereModel(
            self.camera,
            self.centre,
            self.radius,
            self.pixels[index],
            (self.origins[index], self.directions[index]),
        )

    def sphere(self, q: ArrayLike) -> tuple[np.ndarray, float]:
        """``(centre, radius)`` of the sphere moved by q."""
        du, dv, dr = np.asarray(q, float)
        scale = self.units_per_px
        centre = self.centre + np.array(
            [du * scale * self.camera.fy / self.camera.fx, -dv * scale, 0.0]
        )
        if self.camera.is_perspective:
            return centre * (self.radius_px / (self.radius_px + dr)), self.radius
        return centre, self.radius + dr * scale

    def circle(self, q: np.ndarray) -> tuple[float, float, float]:
        """The moved sphere's silhouette ``(u, v, radius)`` in pixels (orthographic exact;
        perspective to first order)."""
        centre, _ = self.sphere(q)
        u, v, _ = self.camera.project(centre)
        return float(u), float(v), float(self.radius_px + q[2])

    def normals(self, q: ArrayLike) -> np.ndarray:
        """(P, 3) unit normals of the sphere moved by q."""
        # start-up cost: photofit.geometry (the sphere detection); `import photofit.fit` stays light
        from ..geometry import sphere_normals

        return sphere_normals(self.origins, self.directions, *self.sphere(q))

    def jacobian(self, q: ArrayLike) -> np.ndarray:
        """(P, 3, 3) :math:`\\partial N_p / \\partial q_j` as ``[p, j, component]``."""
        q = np.asarray(q, float)
        out = np.empty((len(self.pixels), 3, 3))
        for j in range(3):
            step = np.zeros(3)
            step[j] = _STEP_PX
            out[:, j] = (self.normals(q + step) - self.normals(q - step)) / (2 * _STEP_PX)
        return out
