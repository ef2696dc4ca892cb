r"""Build the re-render report of a fit: re-renders, metrics per shading mode, figures.

:func:`build_report` reads the capture the fit was made from, decodes it to linear values with
the tone curve the fit assumed, places the geometry (a sphere as an icosphere of
:data:`~photofit.report.rerender.REPORT_SUBDIVISIONS` subdivisions at the sidecar's centre and
radius; a mesh at its pose), re-renders the fit in flat, Gouraud and Phong shading, and scores
each mode against the capture (:mod:`photofit.report.metrics`) on the object's pixels that the
re-rendered mesh covers and that are not clipped. :func:`write_report` writes the HTML page
(:mod:`photofit.report.html`).

Clipped pixels are left out as the fit left them out: the calibration profile's mask
(:meth:`~photofit.calibrate.profile.CalibrationProfile.clipped`), else the mask a sidecar lists
under ``files.clipped``, else the stored values at or above the fit's saturation level
(``assumed.saturation``, 0.95 by default; none for float images) grown by
:data:`CLIP_MARGIN_PX` (:func:`photofit.calibrate.levels.clipped_mask`). A clipped pixel's value
says only that the exposure was at least that much, so no model can be scored on it. Without a
profile the re-renders are also clipped at 1, the camera's full scale in decoded values; with a
profile they are not: full scale there is :math:`C(g \odot (1 - b))/v`, which differs per pixel
and channel, and the clipped pixels are out of the comparison anyway.
"""

from __future__ import annotations

import itertools
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..camera import OrthographicCamera
from ..clip import DEFAULT_CLIP
from ..errors import PhotofitError
from ..geometry import Circle, mesh_surface, sphere_from_circle, sphere_surface
from ..model import dot
from .figures import comparison_figure, cosine_figure, highlight_figure, luminance
from .html import report_html
from .metrics import image_metrics, rmse

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from ..calibrate.profile import CalibrationProfile
    from ..fit.result import FitResult
    from ..mesh import TriangleMesh
    from ..raster.fragments import ImageCamera

    #: A normal map and its mask: ``(H, W, 3)`` float and ``(H, W)`` bool arrays.
    NormalMap = tuple[np.ndarray, np.ndarray]

from .rerender import (
    REPORT_SUBDIVISIONS,
    FittedShading,
    check_fit_data,
    rerender_modes,
    sphere_mesh,
)

__all__ = [
    "MODES",
    "CLIP_MARGIN_PX",
    "Report",
    "CaptureView",
    "load_capture_view",
    "build_report",
    "write_report",
]

#: The shading modes compared, in the notes' order.
MODES = ("flat", "gouraud", "phong")

#: Growth of the clipped pixels found from the saturation level, as in :func:`photofit.fit.fit`
#: (:data:`photofit.clip.DEFAULT_CLIP`).
CLIP_MARGIN_PX = DEFAULT_CLIP.margin_px

#: The fit's saturation level when its data does not say (:func:`photofit.pipeline.capture.
#: fit_capture`).
DEFAULT_SATURATION = DEFAULT_CLIP.saturation


@dataclass(frozen=True)
class Report:
    """A fit's re-render report.

    Attributes
    ----------
    title : str
    fit : dict
        The fit's data (``FitResult.data`` or ``fit.json``).
    metrics : dict
        Mode -> metric name -> float (:data:`photofit.report.metrics.METRIC_NAMES`, plus
        ``highlight_rmse``: the RMSE inside the enlarged highlight window).
    figures : dict
        Figure name -> PNG bytes: ``comparison``, ``cosine``, ``highlight``.
    details : dict
        What was compared: capture, mesh, faces, pixels, tone curve, the highlight window.
    """

    title: str
    fit: dict[str, Any]
    metrics: dict[str, dict[str, float]]
    figures: dict[str, bytes]
    details: dict[str, Any] = field(default_factory=dict)

    def html(self) -> str:
        """The self-contained HTML page (figures embedded as data URIs)."""
        return report_html(self)


@dataclass(frozen=True)
class CaptureView:
    """A capture as the report needs it: linear values, clipped pixels, camera, geometry, mesh.

    ``clips`` says whether the linear values clip at 1 (decoded without a profile, not float);
    ``clipped`` is the (H, W) mask of the pixels the fit left out as clipped.
    """

    name: str
    linear: np.ndarray
    clips: bool
    clipped: np.ndarray
    camera: ImageCamera
    geometry: dict[str, Any]
    mesh: TriangleMesh
    tone_curve: str


def _decode(stored, curve, gamma, where):
    # start-up cost (~0.1 s): the photofit.calibrate package loads only when used
    from ..calibrate.tone import decode

    if curve not in ("srgb", "gamma", "linear"):
        raise PhotofitError(f"{where}: tone curve {curve!r} cannot be undone without a calibration")
    return np.asarray(stored, np.float64) if curve == "linear" else decode(stored, curve, gamma)


def _saturation_clipped(stored, bit_depth, assumed):
    """The stored values at or above the fit's saturation level, grown (module docstring)."""
    # start-up cost (~0.1 s): the photofit.calibrate package loads only when used
    from ..calibrate.levels import clipped_mask

    level = assumed.get("saturation", None if bit_depth == 32 else DEFAULT_SATURATION)
    if level is None:
        return np.zeros(stored.shape[:2], bool)
    return clipped_mask(stored, level, CLIP_MARGIN_PX)


def load_capture_view(
    capture_path: str | os.PathLike[str],
    data: dict[str, Any],
    subdivisions: int = REPORT_SUBDIVISIONS,
    profile: CalibrationProfile | None = None,
    normals: NormalMap | None = None,
) -> CaptureView:
    """Read the capture of a fit, with its sidecar or as the fit detected its sphere, and
    linearise it as the fit did: with the calibration ``profile``, or the fit's tone curve;
    its clipped pixels as the fit found them (module docstring). ``normals``: the ``(map,
    mask)`` the fit was made on (``photofit fit --normals``), in place of the sidecar's
    geometry (a capture without a sidecar: orthographic, one unit per pixel, as the fit)."""
    # start-up cost (~0.4 s): the capture pipeline (photofit.io, detection) loads only here
    from ..pipeline.capture import capture_scene, clipped_beside

    capture_path = os.fspath(capture_path)
    recorded: dict[str, Any] = data["capture"] if isinstance(data.get("capture"), dict) else {}
    assumed: dict[str, Any] = data["assumed"] if isinstance(data.get("assumed"), dict) else {}
    if assumed.get("calibration") is not None and profile is None:
        raise PhotofitError(
            f"{capture_path}: the fit corrected it with a calibration profile; "
            "give the same profile (profile=...)"
        )
    if recorded.get("normals") is not None and normals is None:
        raise PhotofitError(
            f"{capture_path}: the fit was made on the normal map "
            f"{recorded['normals']!r}; give it (normals=...)"
        )
    curve = assumed.get("tone_curve")
    gamma = 2.2
    listed = None
    if normals is not None and recorded.get("sidecar") is None:
        # start-up cost (~0.13 s): the photofit.io package loads only when a file is read/written
        from ..io.images import read_image

        stored, bit_depth = read_image(capture_path)
        image_path = capture_path
        camera: ImageCamera = OrthographicCamera(stored.shape[1], stored.shape[0], 1.0, 1.0)
        curve = curve or ("srgb" if bit_depth == 8 else "linear")
        gamma = float(assumed.get("gamma", gamma))
    elif recorded.get("detected_sphere_px") is not None and recorded.get("sidecar") is None:
        # start-up cost (~0.13 s): the photofit.io package loads only when a file is read/written
        from ..io.images import read_image

        stored, bit_depth = read_image(capture_path)
        image_path = capture_path
        height, width = stored.shape[:2]
        camera = OrthographicCamera(width, height, 1.0, 1.0)
        px = recorded["detected_sphere_px"]
        centre, radius = sphere_from_circle(camera, Circle(px["u"], px["v"], px["radius"], 0))
        geometry: dict[str, Any] = {
            "kind": "sphere",
            "centre_camera": [float(c) for c in centre],
            "radius": float(radius),
        }
        curve = curve or ("srgb" if bit_depth == 8 else "linear")
        gamma = float(assumed.get("gamma", gamma))  # the fit's, estimated from the sphere
    else:
        stored, bit_depth, sidecar, camera, geometry, image_path, sidecar_path = capture_scene(
            capture_path
        )
        image_block = sidecar.get("image", {})
        curve = curve or image_block.get("encoding", "linear")
        gamma = float(assumed.get("gamma", image_block.get("gamma", gamma)))
        if stored.shape[:2] != camera.shape:
            raise PhotofitError(
                f"{image_path}: size {stored.shape[1]}x{stored.shape[0]} differs "
                f"from its sidecar camera's {camera.width}x{camera.height}"
            )
        if profile is None:
            listed = clipped_beside(sidecar, sidecar_path)
    name = os.path.basename(image_path)
    fitted_name = recorded.get("image")
    if isinstance(fitted_name, str) and fitted_name != name:
        raise PhotofitError(
            f"{capture_path}: the fit was made from {fitted_name!r}, not from this capture"
        )
    if normals is not None:
        if np.shape(normals[0])[:2] != camera.shape:
            raise PhotofitError(
                f"normals: the map is {np.shape(normals[0])[1]}x"
                f"{np.shape(normals[0])[0]} but {name} is {camera.width}x"
                f"{camera.height}"
            )
        geometry = {"kind": "normals", "normals": normals[0], "mask": normals[1]}
    if geometry["kind"] == "sphere":
        mesh = sphere_mesh(camera, geometry["centre_camera"], geometry["radius"], subdivisions)
    elif geometry["kind"] == "normals":  # the map's own mesh: its normals are the G-buffer's
        # start-up cost: photofit.stereo loads only for a fit on a normal map
        from ..stereo.integrate import normal_map_mesh

        mesh = normal_map_mesh(geometry["normals"], geometry["mask"], camera)
    else:
        mesh = geometry["mesh"]
    if profile is not None:
        linear, clipped = profile.apply(stored, where=image_path)
        curve = "calibration profile"
    else:
        linear = _decode(stored, curve, gamma, image_path)
        clipped = listed if listed is not None else _saturation_clipped(stored, bit_depth, assumed)
    clips = profile is None and bit_depth != 32
    return CaptureView(name, linear, clips, clipped, camera, geometry, mesh, curve)


def _surface(view):
    geometry = view.geometry
    if geometry["kind"] == "sphere":
        return sphere_surface(view.camera, geometry["centre_camera"], geometry["radius"])
    if geometry["kind"] == "normals":
        # start-up cost (~50 ms): loaded only for a fit on a normal map
        from ..geometry_normals import normal_map_surface

        return normal_map_surface(geometry["normals"], view.camera, geometry["mask"])
    return mesh_surface(geometry["mesh"], view.camera)


def _highlight_window(surface, diffuse, specular, shape):
    """Centre (row, col) and half size of the window around the brightest fitted highlight
    (the brightest fitted diffuse point when there is none)."""
    brightest = luminance(specular if specular is not None and np.max(specular) > 0 else diffuse)
    row, col = divmod(int(surface.pixels[int(np.argmax(brightest))]), shape[1])
    radius_px = np.sqrt(len(surface.pixels) / np.pi)
    return (row, col), max(6, int(round(0.22 * radius_px)))


def _window(compared, centre, half):
    """The compared pixels inside the square of side ``2 half + 1`` around ``centre``."""
    window = np.zeros(compared.shape, bool)
    window[
        max(centre[0] - half, 0) : centre[0] + half + 1,
        max(centre[1] - half, 0) : centre[1] + half + 1,
    ] = True
    return window & compared


def _score(linear, renders, compared, window):
    """Each mode's metrics on the compared pixels, and the RMSE inside the highlight window
    (NaN when every pixel there is clipped), as one task per mode (:func:`_run_tasks`); each
    mode's numbers are computed alone, the same for any number of threads."""
    # start-up cost (~0.1 s): the photofit.calibrate package loads only when used
    from ..calibrate.colour import linear_srgb_to_lab

    reference_lab = linear_srgb_to_lab(np.asarray(linear, np.float64)[compared])  # once

    def one(image):
        metrics = image_metrics(linear, image, compared, reference_lab)
        metrics["highlight_rmse"] = (
            rmse(linear[window], image[window]) if window.any() else float("nan")
        )
        return metrics

    return {mode: (lambda image=image: one(image)) for mode, image in renders.items()}


def _run_tasks(tasks, threads):
    """The results of ``tasks`` (name -> callable), shared among ``threads`` threads, this one
    among them: each takes the next task not taken yet, in the order given (the largest
    first balances them). NumPy's, OpenCV's and Pillow's loops release the GIL, so the figures
    and the modes' metrics run at once. Which thread runs a task varies, never its result."""
    names = list(tasks)
    if threads <= 1 or len(names) <= 1:
        return {name: tasks[name]() for name in names}
    results, errors = {}, []
    taken = itertools.count()  # next() on it is atomic under the GIL

    def drain():
        try:
            while not errors:
                index = next(taken)
                if index >= len(names):
                    return
                results[names[index]] = tasks[names[index]]()
        except BaseException as exc:  # raised in this thread, below
            errors.append(exc)

    with ThreadPoolExecutor(min(threads, len(names)) - 1) as pool:
        futures = [pool.submit(drain) for _ in range(pool._max_workers)]
        drain()
        for future in futures:
            future.result()  # drain keeps its errors: this only waits
    if errors:
        raise errors[0]
    return {name: results[name] for name in names}


def report_threads(jobs: int | None = None) -> int:
    """Threads a report is built with: ``jobs``, or the cores this process may run on."""
    if jobs is not None:
        return max(1, int(jobs))
    affinity = getattr(os, "sched_getaffinity", None)
    return len(affinity(0)) if affinity else (os.cpu_count() or 1)


def build_report(
    capture_path: str | os.PathLike[str],
    fit_data: dict[str, Any] | FitResult,
    subdivisions: int = REPORT_SUBDIVISIONS,
    profile: CalibrationProfile | None = None,
    normals: NormalMap | None = None,
    jobs: int | None = None,
) -> Report:
    """Re-render a fit in flat, Gouraud and Phong shading and score it against its capture.

    Parameters
    ----------
    capture_path : str or path
        The capture the fit was made from (image or sidecar; for a ``--detect-sphere`` fit,
        the image).
    fit_data : dict or FitResult
        A successful fit: ``FitResult`` (or its ``data``) or the ``fit.json`` object.
    subdivisions : int
        Icosphere subdivisions for a sphere (``20 * 4**subdivisions`` faces). Coarse on
        purpose: the notes' differences between the modes show on facets that can be seen.
    profile : photofit.calibrate.profile.CalibrationProfile, optional
        The calibration the fit corrected the capture with (``photofit fit --calib``); without
        one the capture is decoded with the fit's tone curve.
    normals : ((H, W, 3) array, (H, W) bool array), optional
        The normal map and its mask the fit was made on (``photofit fit --normals``): the
        re-renders are of the map's own mesh (:func:`photofit.stereo.integrate.normal_map_mesh`).
    jobs : int, optional
        Threads (:func:`report_threads`; default the cores there are): the three figures and
        the modes' metrics are shared among them (:func:`_run_tasks`). The report is the same
        for any number.

    Returns
    -------
    Report
    """
    data = fit_data.to_dict() if hasattr(fit_data, "to_dict") else fit_data
    check_fit_data(data)
    view = load_capture_view(capture_path, data, subdivisions, profile, normals)
    linear = view.linear
    shading = FittedShading.from_fit(data)
    renders, covered = rerender_modes(data, view.mesh, view.camera, MODES)
    if view.clips:  # the camera saturates at full scale: so does what it is compared with
        renders = {mode: np.clip(image, 0.0, 1.0) for mode, image in renders.items()}
    surface = _surface(view)
    overlap = surface.mask & covered
    if overlap.sum() < 16:
        raise PhotofitError(
            f"{capture_path}: the re-rendered object covers only "
            f"{int(overlap.sum())} of the capture's object pixels"
        )
    compared = overlap & ~view.clipped
    if compared.sum() < 16:
        raise PhotofitError(
            f"{capture_path}: only {int(compared.sum())} of the "
            f"{int(overlap.sum())} object pixels the re-render covers are not "
            "clipped"
        )
    values = surface.values(linear)
    diffuse, specular = shading.parts(surface.normals, surface.view)
    centre, half = _highlight_window(surface, diffuse, specular, linear.shape)
    window = _window(compared, centre, half)
    highlight = None
    if shading.has_highlight and specular is not None:  # a highlight has its part
        label = "cos β = R·V" if shading.lobe == "phong" else "N·H (Blinn-Phong)"
        highlight = (shading.lobe_cosine(surface.normals, surface.view), specular, label)
    light_cosine = dot(shading.light, surface.normals)
    kept = ~view.clipped.ravel()[surface.pixels]
    scores = _score(linear, renders, compared, window)
    tasks = {  # the largest first (_run_tasks)
        "comparison": lambda: comparison_figure(linear, renders, compared),
        **{f"metrics {mode}": task for mode, task in scores.items()},
        "cosine": lambda: cosine_figure(values, light_cosine, diffuse, highlight, kept=kept),
        "highlight": lambda: highlight_figure(linear, renders, centre, half),
    }
    done = _run_tasks(tasks, report_threads(jobs))
    figures = {name: done[name] for name in ("comparison", "cosine", "highlight")}
    metrics = {mode: done[f"metrics {mode}"] for mode in renders}
    faces = len(view.mesh.faces)
    details = {
        "capture": view.name,
        "geometry": view.geometry["kind"],
        "mesh": (
            f"icosphere, {subdivisions} subdivisions"
            if view.geometry["kind"] == "sphere"
            else os.path.basename(view.mesh.name)
        ),
        "subdivisions": subdivisions if view.geometry["kind"] == "sphere" else None,
        "faces": faces,
        "image_size": [int(view.camera.width), int(view.camera.height)],
        "tone_curve": view.tone_curve,
        "pixels_compared": int(compared.sum()),
        "pixels_clipped": int((overlap & view.clipped).sum()),
        "object_pixels_not_covered": int((surface.mask & ~covered).sum()),
        "rerender_clipped_at_full_scale": bool(view.clips),
        "highlight_window": {
            "centre_row_col": list(centre),
            "size_px": 2 * half + 1,
            "pixels_compared": int(window.sum()),
        },
    }
    return Report(f"photofit report: {view.name}", data, metrics, figures, details)


def write_report(report: Report, path: str | os.PathLike[str], force: bool = False) -> None:
    """Write the report's HTML page to ``path`` (atomically; an existing file needs ``force``)."""
    # start-up cost (~0.13 s): the photofit.io package loads only when a file is read/written
    from ..io.files import write_text

    write_text(path, report.html(), force)
