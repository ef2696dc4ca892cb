"""Photometric stereo on a photo set in the DiLiGenT layout, and its outputs on disk.

:func:`normals_from_folder` reads the set (``filenames.txt``, ``mask.png``, the images, the
lights: the set's own lists or another folder's, e.g. what ``photofit lights`` wrote), runs the
estimators of :mod:`photofit.stereo` and, when the folder has ``Normal_gt.png`` or
``Normal_gt.mat``, measures the angular error over the mask. :func:`write_outputs` writes the
DiLiGenT-style results: ``normal.png`` (16-bit (n+1)/2), ``normal.npy``, ``albedo.png``,
``normal_std_deg.npy``, ``depth.npy``, ``depth.ply``, ``stereo.json`` and, when asked,
``report.html`` (:mod:`photofit.report.normals_page`).
"""

from __future__ import annotations

import os
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from ..camera import OrthographicCamera, camera_from_dict
from ..errors import PhotofitError, check_choice
from ..fit.result import FitResult
from ..fit.tone_choice import ToneChoice, apply_tone_curve, decide_tone_curve
from ..io.diligent import read_light_set
from ..io.files import output_transaction, read_json_object, write_json, write_text
from ..io.images import read_image, read_mask, write_pixels
from ..io.normalmap import read_normal_map, write_normal_map
from ..stereo import METHODS, _subset, angular_errors, estimate_normals
from ..stereo.integrate import depth_mesh, integrate_normals
from ..stereo.material import material_with_jackknife
from . import read_set_images

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from ..raster.fragments import ImageCamera

__all__ = [
    "METHODS",
    "normals_from_folder",
    "write_outputs",
    "output_names",
    "angular_errors",
    "integrate_map",
    "report_page",
    "MATERIAL_PIXELS",
]

STEREO_SCHEMA_VERSION = 1


def _lights_folder(lights):
    """The folder of ``--lights``: the folder given, or the one its light list is in."""
    return lights if os.path.isdir(lights) else os.path.dirname(os.path.abspath(lights))


def _sidecar(folder):
    """A folder's ``photofit.json`` (its path, and its contents or {} where it has none)."""
    path = os.path.join(folder, "photofit.json")
    return path, (read_json_object(path) if os.path.exists(path) else {})


def _lights(light_set, lights):
    if lights is None:
        return light_set.directions, light_set.intensities

    other = read_light_set(_lights_folder(lights))
    if len(other.filenames) != len(light_set.filenames):
        raise PhotofitError(
            f"{lights}: lists {len(other.filenames)} lights for {len(light_set.filenames)} images"
        )
    if tuple(other.filenames) != tuple(light_set.filenames):
        raise PhotofitError(
            f"{lights}: its filenames.txt names other images than {light_set.folder}'s"
        )
    return other.directions, other.intensities


def _camera(light_set, shape):
    """The set's camera (its ``photofit.json``, else one unit per pixel, orthographic) and
    the sidecar's ``image`` block (the encoding), or None."""
    sidecar, data = _sidecar(light_set.folder)
    image = data.get("image") if isinstance(data.get("image"), dict) else None
    if "camera" in data:
        camera = camera_from_dict(data["camera"], where=f"{sidecar}: camera")
        if camera.shape != shape:
            raise PhotofitError(
                f"{sidecar}: camera is {camera.width}x{camera.height} but "
                f"the mask is {shape[1]}x{shape[0]}"
            )
        return camera, image
    return OrthographicCamera(shape[1], shape[0], 1.0, 1.0), image  # one unit per pixel


def _calibration_image(lights):
    """The ``image`` block of the light calibration's ``photofit.json`` (what ``photofit
    lights`` decided for the sphere's images: the same camera), and its path; else None."""
    path, data = _sidecar(_lights_folder(lights))
    image = data.get("image")
    known = isinstance(image, dict) and image.get("encoding") in ("srgb", "gamma", "linear")
    return (image if known else None), path


def _tone_choice(tone_curve, gamma, sidecar_image, lights=None):
    """The curve to undo: the one asked for, else the set's sidecar's, else the light
    calibration's (``lights``' photofit.json: the camera that took the sphere), else linear
    (DiLiGenT)."""
    if tone_curve == "auto":
        raise PhotofitError(
            "tone_curve: 'auto' estimates a gamma from a sphere (photofit "
            "lights); give srgb, gamma or linear"
        )
    choice = decide_tone_curve(tone_curve, sidecar_image, gamma)
    if choice.estimated and lights is not None:
        calibration, path = _calibration_image(lights)
        if calibration is not None:
            known = decide_tone_curve(None, calibration, gamma)
            return ToneChoice(
                known.curve, known.gamma, f"the light calibration's ({path}: image.encoding)"
            )
    if choice.estimated:
        return ToneChoice(
            "linear",
            None,
            "assumed (no photofit.json image.encoding: linear as DiLiGenT's 16-bit PNGs)",
        )
    return choice


def _read_stack(light_set, mask, choice, saturation):
    """The object's pixels of every image (decoded in threads: OpenCV releases the GIL)."""
    pixels = np.flatnonzero(mask.ravel())
    count = len(light_set.filenames)
    values = np.empty((count, len(pixels), 3), np.float32)
    observed = np.empty((len(pixels), count), bool)

    def pick(path, image, bit_depth):
        stored = image.reshape(-1, 3)[pixels]
        seen = ~np.any(stored >= saturation, axis=1) if bit_depth != 32 else True
        return apply_tone_curve(stored, choice), seen

    images = read_set_images(light_set, mask.shape, "the mask", pick, min(4, os.cpu_count() or 1))
    for k, (value, seen) in enumerate(
        tqdm(images, total=count, desc="images", unit="image", disable=None, leave=False)
    ):
        values[k] = value
        observed[:, k] = seen
    return pixels, values, observed


def normals_from_folder(
    folder: str,
    lights: str | None = None,
    method: str = "refined",
    ambient: str | bool = "auto",
    lobe: str = "phong",
    tone_curve: str | None = None,
    saturation: float = 0.99,
    integrate: str | None = "poisson",
    material: bool = False,
    gamma: float | None = None,
) -> dict[str, Any]:
    """Per-pixel normals, albedo and depth of the object of a DiLiGenT-layout folder.

    Parameters
    ----------
    folder : str
    lights : str, optional
        A folder (or its ``light_directions.txt``) with the lights to use instead of the set's
        own, e.g. the output of ``photofit lights``; its ``filenames.txt`` must match.
    method : {"woodham", "robust", "refined"}
    ambient : {"auto", True, False}
        Fit a per-pixel ambient term too; "auto" (default): when the data favour it
        (:func:`photofit.stereo.estimate_normals`; the choice and its reason in the summary's
        ``ambient_choice``).
    lobe : str
        The refinement's shared lobe (:data:`photofit.stereo.refine.LOBES`: Phong, Blinn or a
        registry family with a specular lobe), or "auto" (:mod:`photofit.stereo.choose`).
    tone_curve : {None, "linear", "srgb", "gamma"}
        None: the set's ``photofit.json`` ``image.encoding`` (what ``photofit synth`` and
        ``photofit lights`` write), else that of ``lights``' ``photofit.json`` (the curve
        ``photofit lights`` decided for the sphere, taken by the same camera), else linear
        (DiLiGenT's 16-bit PNGs).
    saturation : float
        Stored values at or above it are clipped observations, left out.
    integrate : {"poisson", "fft"} or None
    gamma : float, optional
        The exponent for ``tone_curve="gamma"`` (default 2.2).
    material : bool
        Also fit the notes' material jointly to the set on the estimated normals
        (:func:`photofit.fit.joint.fit_known_lights`, the observations the refinement kept, at
        most :data:`MATERIAL_PIXELS` pixels); needs ``method="refined"``.

    Returns
    -------
    dict
        ``summary`` (JSON-ready), and the arrays ``normals`` (H, W, 3), ``mask``, ``albedo``
        (H, W, 3), ``std_deg`` (H, W), ``depth`` (H, W) or None, and ``camera``; ``material``:
        the joint fit's :class:`~photofit.fit.result.FitResult` (``material.json``), or None.
    """
    check_choice("method", method, METHODS)
    if material and method != "refined":
        raise PhotofitError(
            "material: needs method 'refined' (the others leave the highlights out)"
        )
    start = time.perf_counter()
    light_set = read_light_set(folder, require_lights=lights is None)
    if light_set.mask_path is None:
        raise PhotofitError(f"{folder}: needs mask.png (the object's pixels)")
    mask = read_mask(light_set.mask_path)
    directions, intensities = _lights(light_set, lights)
    camera, sidecar_image = _camera(light_set, mask.shape)
    choice = _tone_choice(tone_curve, gamma, sidecar_image, lights)
    pixels, values, observed = _read_stack(light_set, mask, choice, saturation)
    read_s = time.perf_counter() - start
    _, rays = camera.pixel_rays()
    view = -rays.reshape(-1, 3)[pixels]
    result = estimate_normals(
        values, directions, intensities, view, method, ambient, lobe, observed, progress=True
    )
    solve_s = time.perf_counter() - start - read_s
    shape = mask.shape
    estimate = result["estimate"]
    measured = np.all(np.isfinite(estimate.normals), axis=1)  # lit in 3 images at least
    mask = mask.copy()
    mask.ravel()[pixels[~measured]] = False
    normals = np.zeros(shape + (3,))
    normals.reshape(-1, 3)[pixels[measured]] = estimate.normals[measured]
    albedo = np.zeros(shape + (3,))
    albedo.reshape(-1, 3)[pixels] = result["albedo_rgb"]
    std = np.full(shape, np.nan)
    std.ravel()[pixels] = result["estimate"].std_deg
    summary = {
        "schema": "photofit.stereo",
        "schema_version": STEREO_SCHEMA_VERSION,
        "folder": os.fspath(folder),
        "method": method,
        "images": len(directions),
        "pixels": int(len(pixels)),
        "lights": "own" if lights is None else lights,
        "tone_curve": {
            "curve": choice.curve,
            "source": choice.source,
            **({"gamma": choice.gamma} if choice.gamma else {}),
        },
        **result["summary"],
    }
    fitted = None
    if material:
        fitted = _material(
            values[:, measured],
            _subset(estimate, measured),
            view[measured],
            observed[measured],
            directions,
            intensities,
        )
        data = fitted.data
        summary["material_fit"] = {
            key: data[key]["value"] if isinstance(data[key], dict) else data[key]
            for key in ("model", "diffuse_rgb", "specular_rgb", "shininess")
        }
    depth = None
    if integrate is not None:
        depth = integrate_map(normals, mask, camera, integrate)
        summary["depth"] = {
            "integrator": integrate,
            "range": float(np.nanmax(depth) - np.nanmin(depth)),
        }
    truth = _ground_truth(light_set.folder, mask)
    error_map = None
    if truth is not None:
        gt, valid, name = truth
        both = valid.ravel()[pixels] & measured  # where the map has a normal, and we do
        errors = angular_errors(estimate.normals[both], gt.reshape(-1, 3)[pixels][both])
        error_map = np.full(shape, np.nan)
        error_map.ravel()[pixels[both]] = errors
        summary["angular_error_deg"] = {
            "against": name,
            "pixels": int(both.sum()),
            "mean": float(np.mean(errors)),
            "median": float(np.median(errors)),
            "p90": float(np.percentile(errors, 90)),
        }
    summary["time_s"] = {"read": read_s, "solve": solve_s, "total": time.perf_counter() - start}
    return {
        "summary": summary,
        "normals": normals,
        "mask": mask,
        "albedo": albedo,
        "std_deg": std,
        "depth": depth,
        "camera": camera,
        "error_deg": error_map,
        "directions": np.asarray(directions),
        "intensities": np.asarray(intensities),
        "images": [light_set.image_path(k) for k in range(len(directions))],
        "tone_curve": choice,
        "material": fitted,
    }


#: Most pixels the material fit on the estimated normals uses (an even subsample).
MATERIAL_PIXELS = 20000


def _material(values, estimate, view, observed, directions, intensities):
    """The joint fit on the estimated normals, as a :class:`~photofit.fit.result.FitResult`
    (its :meth:`~photofit.fit.result.FitResult.to_dict` is ``material.json``)."""
    every = max(1, values.shape[1] // MATERIAL_PIXELS)
    used = ((estimate.weights[::every] > 0.1) & observed[::every]).T
    fitted = material_with_jackknife(
        values[:, ::every],
        estimate.normals[::every],
        view[::every],
        directions,
        intensities,
        "auto",
        used,
    )
    message = (
        f"joint fit over {fitted['images']} images on the normals estimated by photometric stereo"
    )
    return FitResult(
        True,
        message,
        {
            **fitted,
            "assumed": {
                "normals": "estimated by photometric stereo (refined); their errors "
                "counted in the intervals by a jackknife over pixels",
                "pixels": f"every {every} of the object's",
                "observations": "those the refinement kept (cast shadows and outliers left out)",
            },
        },
    )


def integrate_map(
    normals: np.ndarray, mask: np.ndarray, camera: ImageCamera, method: str = "poisson"
) -> np.ndarray:
    """Depth (H, W) of a normal map seen by ``camera`` (pixel size ``1/fx, 1/fy``)."""
    return integrate_normals(normals, mask, (1.0 / camera.fx, 1.0 / camera.fy), method)


def _ground_truth(folder, mask):
    for name in ("Normal_gt.mat", "Normal_gt.png"):
        path = os.path.join(folder, name)
        if os.path.exists(path):
            normals, valid = read_normal_map(path, shape=mask.shape)
            return normals, valid, name
    return None


def output_names(depth: bool = True, report: bool = False, material: bool = False) -> list[str]:
    """The files :func:`write_outputs` writes."""
    names = ["normal.png", "normal.npy", "albedo.png", "normal_std_deg.npy", "stereo.json"]
    return (
        names
        + (["depth.npy", "depth.ply"] if depth else [])
        + (["material.json"] if material else [])
        + (["report.html"] if report else [])
    )


def report_page(result: dict[str, Any]) -> str:
    """The HTML report (:mod:`photofit.report.normals_page`) beside the capture whose light is
    nearest the view axis."""
    # the report package (above this layer), only for the report output
    from ..report.normals_page import normals_report_html

    index = int(np.argmax(result["directions"][:, 2]))
    image, _ = read_image(result["images"][index])
    image = apply_tone_curve(image, result["tone_curve"])
    return normals_report_html(
        result,
        image,
        index,
        result["directions"][index],
        result["intensities"][index],
        result["error_deg"],
    )


def write_outputs(
    result: dict[str, Any], folder: str, force: bool = False, report: bool = False
) -> list[str]:
    """Write a :func:`normals_from_folder` result into ``folder`` (and ``report.html`` with
    ``report``) as one transaction: every file, or none (nothing is replaced without
    ``force``, and every target is checked before the first file is written)."""
    import trimesh  # start-up cost: trimesh (about 2 s), only for the mesh output

    folder = os.fspath(folder)
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise PhotofitError(f"{folder}: exists and is not a folder")
    names = output_names(result["depth"] is not None, report, result["material"] is not None)
    paths = {name: os.path.join(folder, name) for name in names}
    page = report_page(result) if report else None  # built before anything is written
    created = not os.path.isdir(folder)
    os.makedirs(folder, exist_ok=True)
    mask = result["mask"]
    albedo = result["albedo"]
    peak = float(np.max(albedo)) if np.max(albedo) > 0 else 1.0
    result["summary"]["albedo_png_scale"] = peak
    try:
        with output_transaction(list(paths.values()), force) as staging:
            at = {name: staging[path] for name, path in paths.items()}
            write_normal_map(at["normal.png"], result["normals"], mask, True)
            write_normal_map(at["normal.npy"], result["normals"], mask, True)
            write_pixels(
                at["albedo.png"],
                np.rint(np.clip(albedo / peak, 0, 1) * 65535).astype(np.uint16),
                force=True,
            )
            with open(at["normal_std_deg.npy"], "wb") as handle:
                np.save(handle, result["std_deg"].astype(np.float32))
            if result["depth"] is not None:
                with open(at["depth.npy"], "wb") as handle:
                    np.save(handle, result["depth"].astype(np.float32))
                vertices, faces = depth_mesh(result["depth"], result["camera"])
                trimesh.Trimesh(vertices, faces, process=False).export(
                    at["depth.ply"], file_type="ply"
                )
            write_json(at["stereo.json"], result["summary"], True)
            if result["material"] is not None:
                write_json(at["material.json"], result["material"].to_dict(), True)
            if page is not None:
                write_text(at["report.html"], page, True)
    except BaseException:
        if created and os.path.isdir(folder) and not os.listdir(folder):
            os.rmdir(folder)
        raise
    return list(paths.values())
