"""The geometry of a light set of any object given by its normal map (``photofit fit DIR
--normals MAP``): the set's images with their listed lights, on the map's normals, to the joint
material fit (:func:`photofit.pipeline.lightset.fit_light_set`).

The map is read by :func:`photofit.io.normalmap.read_normal_map` (16-bit PNG or EXR of
:math:`(n+1)/2` codes, ``.npy`` or ``.mat``) at the images' size; the object's pixels are those
where the map has a normal, within the set's ``mask.png`` when it has one (or the mask given).
The camera is the set's ``photofit.json`` camera, else orthographic with one unit per pixel,
and each pixel's view vector is :func:`photofit.geometry_normals.normal_map_surface`'s.
The material's intervals come from a jackknife over pixels
(:func:`photofit.stereo.material.material_with_jackknife`), so that the errors of a map that is
itself an estimate (``photofit normals``' ``normal.npy``) are counted.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from ..camera import OrthographicCamera, camera_from_dict
from ..errors import PhotofitError
from ..geometry_normals import normal_map_surface
from ..io.files import read_json_object
from ..io.images import read_image, read_mask
from ..io.normalmap import read_normal_map
from .set_samples import SetGeometry

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from ..geometry import Surface
    from ..io.diligent import LightSet

__all__ = ["map_geometry"]


def map_geometry(light_set: LightSet, normals_path: str) -> tuple[SetGeometry, Surface]:
    """The set's camera and the map's surface: ``(SetGeometry, Surface)``.

    Parameters
    ----------
    light_set : photofit.io.diligent.LightSet
    normals_path : str
        The normal map (of the images' size).

    Returns
    -------
    geometry : photofit.pipeline.lightset.SetGeometry
        ``centre`` and ``radius`` None; ``source`` names the map.
    surface : photofit.geometry.Surface
    """
    sidecar_path = os.path.join(light_set.folder, "photofit.json")
    sidecar = read_json_object(sidecar_path) if os.path.exists(sidecar_path) else {}
    if "camera" in sidecar:
        camera = camera_from_dict(sidecar["camera"], where=f"{sidecar_path}: camera")
    else:
        first, _ = read_image(light_set.image_path(0))
        camera = OrthographicCamera(first.shape[1], first.shape[0], 1.0, 1.0)
    normals, valid = read_normal_map(normals_path, shape=camera.shape)
    mask = None
    if light_set.mask_path:
        mask = read_mask(light_set.mask_path)
        if mask.shape != camera.shape:
            raise PhotofitError(
                f"{light_set.mask_path}: mask is {mask.shape[1]}x"
                f"{mask.shape[0]}, the images {camera.width}x{camera.height}"
            )
        valid = valid & mask
    if not valid.any():
        raise PhotofitError(f"{normals_path}: no pixel of the map is inside {light_set.mask_path}")
    surface = normal_map_surface(np.where(valid[..., None], normals, 0.0), camera, valid)
    image = sidecar.get("image")
    return SetGeometry(
        camera,
        None,
        None,
        f"normal map {os.path.basename(normals_path)} (the intervals by a jackknife over pixels)",
        mask,
        {"image": image} if isinstance(image, dict) else None,
    ), surface
