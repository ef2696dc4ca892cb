"""Mitsuba 3 renders of photofit's unit sphere: one image (:func:`render_mitsuba_sphere`) or a
light set in memory (:func:`render_mitsuba_light_set`), framed as
:func:`photofit.synth.scene.sphere_scene` frames a sphere and rendered by
:func:`photofit.synth.mitsuba_render.render_mitsuba` (see its module docstring for the scene,
the BSDFs and the sampling). :mod:`photofit.synth.mitsuba_render` gives these names too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError
from .mitsuba_render import mitsuba_truth, render_mitsuba

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from ..raster.fragments import ImageCamera
    from .scene import Scene

__all__ = ["MitsubaSphere", "render_mitsuba_sphere", "render_mitsuba_light_set"]


@dataclass(frozen=True)
class MitsubaSphere:
    """A Mitsuba sphere render in memory (linear radiance, no sensor).

    Attributes
    ----------
    image : (H, W, 3) float32
        Linear radiance.
    mask : (H, W) bool
        Pixels whose coverage is above one half.
    coverage : (H, W) float32
    camera : photofit.camera.Camera
    geometry : dict
        ``{"kind": "sphere", "centre_camera": [...], "radius": ...}`` as :func:`photofit.fit.fit`
        takes it.
    truth : dict
        See :func:`mitsuba_truth`.
    scene : photofit.synth.scene.Scene
        For another light: ``render_mitsuba(result.scene.with_light(...), ...)``.
    """

    image: np.ndarray
    mask: np.ndarray
    coverage: np.ndarray
    camera: ImageCamera
    geometry: dict[str, Any]
    truth: dict[str, Any]
    scene: Scene


def render_mitsuba_sphere(
    bsdf: dict[str, Any] | str = "diffuse",
    light_direction: ArrayLike = (0.3, 0.5, 0.8),
    size: int | tuple[int, int] = 128,
    projection: str = "orthographic",
    fov_y_deg: float = 30.0,
    margin: float = 1.1,
    irradiance: ArrayLike = np.pi,
    ambient: ArrayLike | None = None,
    spp: int = 1,
    seed: int = 0,
    ambient_spp: int = 16,
) -> MitsubaSphere:
    """A unit sphere framed as :func:`photofit.synth.scene.sphere_scene` frames it, by Mitsuba.

    ``size`` is ``W`` or ``(W, H)``; the other arguments are those of :func:`render_mitsuba`
    and :func:`photofit.camera.framing_camera`.
    """
    # start-up cost: photofit.model loads the numba kernels; check_bsdf needs neither
    from ..model import Light, Material
    from .scene import sphere_scene  # start-up cost: photofit.synth.scene loads the numba kernels

    if np.ndim(size) == 0:
        width = height = cast(int, size)
    else:
        width, height = cast(tuple[int, int], size)
    light = Light(direction=np.asarray(light_direction, float)).validate()
    scene = sphere_scene(
        Material(),
        light,
        int(width),
        int(height),
        projection=projection,
        fov_y_deg=fov_y_deg,
        margin=margin,
        subdivisions=0,
    )
    image, coverage = render_mitsuba(scene, bsdf, irradiance, ambient, spp, seed, ambient_spp)
    truth = mitsuba_truth(scene, bsdf, irradiance, ambient, spp, ambient_spp)
    return MitsubaSphere(
        image, coverage > 0.5, coverage, scene.camera, scene.geometry, truth, scene
    )


def render_mitsuba_light_set(
    bsdf: dict[str, Any] | str,
    directions: ArrayLike,
    irradiances: Sequence[ArrayLike] | None = None,
    size: int | tuple[int, int] = 128,
    projection: str = "orthographic",
    fov_y_deg: float = 30.0,
    margin: float = 1.1,
    ambient: ArrayLike | None = None,
    spp: int = 1,
    seed: int = 0,
) -> tuple[np.ndarray, MitsubaSphere, list[dict[str, Any]]]:
    """One Mitsuba sphere image per light: a light set in memory (no sensor).

    Parameters
    ----------
    directions : (K, 3) array_like
        Camera-space directions toward each light (normalised here).
    irradiances : sequence of K floats or RGB triples, optional
        Irradiance of each light (default :math:`\\pi` each).
    Other parameters as :func:`render_mitsuba_sphere`.

    Returns
    -------
    images : (K, H, W, 3) float32
    first : MitsubaSphere
        The first light's render (mask, camera, geometry, scene; its truth names the first
        light only).
    truths : list of dict
        :func:`mitsuba_truth` of each light.
    """
    directions = np.asarray(directions, float)
    if directions.ndim != 2 or directions.shape[1] != 3 or len(directions) < 1:
        raise PhotofitError(f"directions: expected shape (K, 3), got {directions.shape}")
    irradiances = [np.pi] * len(directions) if irradiances is None else list(irradiances)
    if len(irradiances) != len(directions):
        raise PhotofitError(f"irradiances: {len(irradiances)} values for {len(directions)} lights")
    from ..model import Light  # start-up cost: photofit.model loads the numba kernels

    first = render_mitsuba_sphere(
        bsdf, directions[0], size, projection, fov_y_deg, margin, irradiances[0], ambient, spp, seed
    )
    images, truths = [first.image], [first.truth]
    for k in range(1, len(directions)):
        scene = first.scene.with_light(Light(direction=directions[k]).validate())
        image, _ = render_mitsuba(scene, bsdf, irradiances[k], ambient, spp, seed + k)
        images.append(image)
        truths.append(mitsuba_truth(scene, bsdf, irradiances[k], ambient, spp))
    return np.stack(images), first, truths
