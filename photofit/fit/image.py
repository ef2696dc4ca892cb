"""The single-image estimator on an image: :func:`fit`, given its camera and geometry.

The image's pixels on the object (a sphere, a posed mesh or a normal map, :mod:`photofit.
geometry`) become per-pixel values, normals and view vectors; the tone curve is undone
(:mod:`photofit.calibrate.tone`), clipped channels are censored or left out, and
:func:`photofit.fit.surface.fit_surface` does the fit. A mesh that is not convex is fitted
again without the fitted light's cast shadows. No file is read here: reading a capture is
:mod:`photofit.pipeline.capture`'s.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..clip import DEFAULT_SATURATION, ClipPolicy
from ..coating import coating
from ..errors import PhotofitError
from ..model import Light
from .gain import gain_basis
from .result import FitResult
from .surface import fit_surface

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from numpy.typing import ArrayLike

    from ..raster.fragments import ImageCamera

__all__ = ["fit"]


def fit(
    image: ArrayLike,
    camera: ImageCamera,
    geometry: dict[str, Any],
    mask: ArrayLike | None = None,
    model: str = "auto",
    tone_curve: str = "linear",
    gamma: float = 2.2,
    saturation: float | None = DEFAULT_SATURATION,
    light_colour: ArrayLike | None = None,
    ambient_colour: ArrayLike | None = None,
    robust: bool = True,
    clipped: ArrayLike | None = None,
    clip_margin_px: int = 2,
    censor: bool = True,
    tone_curve_known: bool = True,
    clip: ClipPolicy | None = None,
    vignetting: bool = True,
    ior: float | None = None,
) -> FitResult:
    """Fit an image (encoded values in [0, 1]) of a sphere or mesh seen by ``camera``.

    Parameters
    ----------
    image : (H, W, 3) array
        As stored; ``tone_curve`` is undone here.
    camera : photofit.camera.Camera
    geometry : dict
        ``{"kind": "sphere", "centre_camera": [...], "radius": r}`` or
        ``{"kind": "mesh", "mesh": TriangleMesh}`` (already posed, world coordinates).
    mask : (H, W) bool array, optional
    saturation : float or None
        Stored channels at or above this are clipped; None for float images, which do not
        clip. With ``censor`` a clipped channel is a censored observation, "at least the
        saturation level" (decoded), and the pixel's other channels are used as they are;
        without, the pixels are left out with a margin of ``clip_margin_px``.
    clipped : (H, W) bool array, optional
        Clipped pixels known otherwise (a calibration profile's mask, or one beside the image):
        their value is unknown, so they are left out (grown by ``clip_margin_px``), and
        ``saturation`` is not used.
    clip_margin_px : int
        Left-out clipped regions grow by this many pixels (blooming).
    censor : bool
        Treat pixels at the saturation level as censored (default) rather than leave them out.
    tone_curve_known : bool
        False when ``tone_curve`` was assumed (adds a warning).
    clip : photofit.clip.ClipPolicy, optional
        The three above in one object (:mod:`photofit.clip`); when given it replaces
        ``saturation``, ``clip_margin_px`` and ``censor``.
    vignetting : bool
        Profile a radial gain about the image centre (vignetting not undone) and keep it where
        it is significant and explains the residuals (:mod:`photofit.fit.gain`); False for an
        image whose vignetting is known to be undone.
    ior : float, optional
        The coating's index of refraction (a given material constant, not fitted: one light
        hardly fixes it, :mod:`photofit.coating`), in [1.05, 3]: the dielectric Fresnel of the GGX
        and Beckmann families and their rough-coated diffuse's transmittance. Default: the
        current coating's (:func:`photofit.coating.coating`; 1.49, Mitsuba's plastic, unless set).
    """
    with coating(ior) as index:
        result = _fit(
            image,
            camera,
            geometry,
            mask,
            model,
            tone_curve,
            gamma,
            saturation,
            light_colour,
            ambient_colour,
            robust,
            clipped,
            clip_margin_px,
            censor,
            tone_curve_known,
            clip,
            vignetting,
        )
    if result:
        result.data["assumed"]["ior"] = index
    return result


SHADOW_ROUNDS = 3  # cast-shadow masks and refits of a non-convex mesh's fit, at most


def _fit(
    image,
    camera,
    geometry,
    mask,
    model,
    tone_curve,
    gamma,
    saturation,
    light_colour,
    ambient_colour,
    robust,
    clipped,
    clip_margin_px,
    censor,
    tone_curve_known,
    clip,
    vignetting,
):
    # start-up cost: photofit.calibrate's package imports scipy, photofit.geometry the
    # sphere detection; `import photofit.fit` stays light
    from ..calibrate.tone import decode
    from ..geometry import mesh_surface, sphere_surface

    image = np.asarray(image, np.float64)
    if image.ndim != 3 or image.shape[2] != 3:
        raise PhotofitError(f"image: expected shape (H, W, 3), got {image.shape}")
    if image.shape[:2] != camera.shape:
        raise PhotofitError(
            f"image: size {image.shape[1]}x{image.shape[0]} differs from the "
            f"camera's {camera.width}x{camera.height}"
        )
    if mask is not None and np.asarray(mask).shape != camera.shape:
        raise PhotofitError(
            f"mask: shape {np.asarray(mask).shape} differs from the image's {camera.shape}"
        )
    if not np.all(np.isfinite(image)):
        raise PhotofitError("image: has NaN or infinite values")
    if geometry.get("kind") == "sphere":
        surface = sphere_surface(camera, geometry["centre_camera"], geometry["radius"], mask)
    elif geometry.get("kind") == "normals":  # a per-pixel normal map (and its mask, if any)
        from ..geometry_normals import normal_map_surface  # start-up cost, as above

        surface = normal_map_surface(geometry["normals"], camera, geometry.get("mask"))
        if mask is not None:
            surface = surface.select(np.asarray(mask, bool).ravel()[surface.pixels])
    else:
        surface = mesh_surface(geometry["mesh"], camera, mask)
    stored = surface.values(image)
    if clip is None:
        clip = ClipPolicy(saturation, clip_margin_px, "censored" if censor else "dropped")
    censored = None
    if clipped is None and clip.saturation is not None and clip.censored:
        censored = stored >= clip.saturation
        dropped = np.zeros(len(stored), bool)
        if censored.all():
            return FitResult(False, "every object pixel is saturated")
    else:
        if clipped is None:
            clipped = clip.clipped(image)
        dropped = clip.grown(clipped).ravel()[surface.pixels]
        if dropped.all():
            return FitResult(False, "every object pixel is saturated")
    values = decode(stored, tone_curve, gamma) if tone_curve != "linear" else stored
    if censored is not None and censored.any():
        level = np.full(3, float(clip.saturation))
        level = decode(level[None], tone_curve, gamma)[0] if tone_curve != "linear" else level
        values = np.where(censored, level, values)
    rows, cols = np.divmod(surface.pixels, camera.width)
    gain = gain_basis(rows, cols, camera.height, camera.width) if vignetting else None
    result = fit_surface(
        values,
        surface.normals,
        surface.view,
        ~dropped,
        model,
        light_colour,
        ambient_colour,
        robust,
        censored=censored,
        pixel_rc=(rows, cols),
        tone_curve_known=tone_curve_known,
        dropped_clipped=int(dropped.sum()),
        gain_basis=gain,
    )
    shadowed = None
    if result and geometry.get("kind") == "mesh" and not _is_convex(geometry["mesh"]):
        # the fitted light's cast shadows hold only the ambient term: left out, and refitted;
        # the first light was fitted with the shadows in, so the mask is made again from each
        # refit's light until it no longer changes (SHADOW_ROUNDS at most): the pixels left out
        # are the final light's shadows (the rasterizer is imported only for meshes that need
        # it: start-up cost)
        from ..raster.shadows import cast_shadow_mask

        for round_index in range(SHADOW_ROUNDS):
            light = Light(direction=result.data["light"]["direction"])
            mask_now = cast_shadow_mask(geometry["mesh"], camera, light).ravel()[surface.pixels]
            if shadowed is not None and np.array_equal(mask_now, shadowed):
                break
            if np.sum(~dropped & ~mask_now) < 50:
                break
            shadowed = mask_now
            if round_index == 0 and not shadowed.any():
                break
            result = fit_surface(
                values,
                surface.normals,
                surface.view,
                ~dropped & ~shadowed,
                model,
                light_colour,
                ambient_colour,
                robust,
                censored=censored,
                pixel_rc=(rows, cols),
                tone_curve_known=tone_curve_known,
                dropped_clipped=int(dropped.sum()),
                gain_basis=gain,
            )
            if not result:
                break
    if result:
        if shadowed is not None:
            result.data["metrics"]["pixels_in_cast_shadow"] = int(shadowed.sum())
        # the clipped regions grown by the margin (what a comparison of values leaves out)
        result.data["metrics"]["pixels_saturated"] = (
            int(dropped.sum())
            if censored is None
            else int(clip.grown(clip.clipped(image)).ravel()[surface.pixels].sum())
        )
        result.data["assumed"] = {
            "tone_curve": tone_curve,
            "saturation": clip.saturation,
            "clipped": "censored (at least the saturation level)"
            if censored is not None
            else "left out",
            "geometry": geometry.get("kind"),
            "identifiability": "one image fixes L and the products "
            "I_i*kd*C_s, I_a*ka*C_s, I_i*ks and n",
        }
        if tone_curve == "gamma":
            result.data["assumed"]["gamma"] = float(gamma)
    return result


def _is_convex(mesh):
    """Whether a mesh is convex (it then casts no shadow on itself)."""
    from ..raster.shadows import is_convex  # start-up cost: only meshes need the rasterizer

    return is_convex(mesh)
