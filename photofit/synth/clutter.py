r"""Real-photo conditions for synthetic sphere captures: a stand in front, and a background.

A photograph of a calibration sphere is rarely a disc on black: a rod or clamp holds the sphere
and hides part of its rim, the room behind it is dark, textured, bright or cluttered, and with
no ambient light the unlit half of the sphere is as dark as the background. These functions add
that to a rendered sphere, in linear radiance, before the sensor
(:meth:`photofit.synth.sensor.Sensor.capture`):

* :func:`shade_sphere` -- a fast anti-aliased orthographic sphere under the exact model
  (:func:`photofit.model.shade`, supersampled), with its coverage;
* :func:`add_clutter` -- a background behind the sphere and a stand in front of it; returns the
  new radiance and the object mask (sphere pixels the stand does not hide).

Image coordinates are pixels with pixel ``(row, col)``'s centre at ``(col + 0.5, row + 0.5)``
(as :class:`photofit.geometry.Circle`). Everything is deterministic for a given ``seed``, so the
images of one light set share the same stand and background.

A stand covering a fraction :math:`f` of the rim crosses the limb with a width
:math:`w = 2 R \sin(\pi f)` (the chord that subtends the arc :math:`2\pi f`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError, check_choice

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from ..model import Light, Material

__all__ = [
    "BACKGROUNDS",
    "shade_sphere",
    "make_background",
    "draw_stand",
    "add_clutter",
    "stand_width_px",
]

#: Backgrounds :func:`make_background` draws.
BACKGROUNDS = ("black", "dark", "textured", "bright", "cluttered")


def shade_sphere(
    height: int,
    width: int,
    centre_px: Sequence[float] | np.ndarray,
    radius_px: float,
    material: Material,
    light: Light,
    supersample: int = 4,
) -> tuple[np.ndarray, np.ndarray]:
    r"""An orthographic sphere under the exact model, anti-aliased by supersampling.

    At image point :math:`(u, v)` inside the disc, with :math:`x = (u - u_0)/R` and
    :math:`y = -(v - v_0)/R`, the normal is :math:`N = (x, y, \sqrt{1 - x^2 - y^2})` and the view
    vector :math:`V = (0, 0, 1)`; the colour is :func:`photofit.model.shade` of them.

    Parameters
    ----------
    height, width : int
    centre_px : (2,) float
        Disc centre ``(u, v)`` in pixels.
    radius_px : float
    material : photofit.model.Material
    light : photofit.model.Light
    supersample : int
        Samples per pixel side (box filter) in the pixels the limb crosses; the others are
        shaded at their centre.

    Returns
    -------
    radiance : (H, W, 3) float32
        Linear radiance (0 outside the sphere).
    coverage : (H, W) float32
        Fraction of each pixel the sphere covers.
    """
    from ..model import shade  # start-up cost: photofit.model loads the numba kernels

    if not (np.isfinite(radius_px) and radius_px > 0):
        raise PhotofitError(f"radius_px: must be a finite number > 0, got {radius_px!r}")
    s = int(supersample)
    rows, cols = np.mgrid[0:height, 0:width]
    distance = np.hypot(cols + 0.5 - centre_px[0], rows + 0.5 - centre_px[1])
    interior = distance < radius_px - 0.75
    band = np.flatnonzero((np.abs(distance - radius_px) <= 0.75).ravel())
    # interior pixels: shaded at their centre; pixels the limb crosses: s x s samples each
    offsets = (np.arange(s) + 0.5) / s - 0.5
    du, dv = (a.ravel() for a in np.meshgrid(offsets, offsets))
    u = np.concatenate([cols[interior] + 0.5, ((cols.ravel()[band] + 0.5)[:, None] + du).ravel()])
    v = np.concatenate([rows[interior] + 0.5, ((rows.ravel()[band] + 0.5)[:, None] + dv).ravel()])
    x, y = (u - centre_px[0]) / radius_px, -(v - centre_px[1]) / radius_px
    r2 = x * x + y * y
    inside = r2 < 1.0
    normals = np.stack([x[inside], y[inside], np.sqrt(1.0 - r2[inside])], axis=-1)
    colour = np.zeros((len(u), 3))
    colour[inside] = shade(normals, np.array([0.0, 0.0, 1.0]), material, light)
    count = int(interior.sum())
    radiance = np.zeros((height * width, 3))
    coverage = np.zeros(height * width)
    radiance[np.flatnonzero(interior.ravel())] = colour[:count]
    coverage[np.flatnonzero(interior.ravel())] = 1.0
    radiance[band] = colour[count:].reshape(len(band), s * s, 3).mean(axis=1)
    coverage[band] = inside[count:].reshape(len(band), s * s).mean(axis=1)
    return (
        radiance.reshape(height, width, 3).astype(np.float32),
        coverage.reshape(height, width).astype(np.float32),
    )


def _smooth_noise(rng, height, width, scale_px):
    """Zero-mean, unit-variance Gaussian-filtered noise with a feature size of ``scale_px``."""
    from scipy import ndimage  # start-up cost: SciPy's ndimage

    noise = ndimage.gaussian_filter(rng.standard_normal((height, width)), scale_px)
    return noise / max(noise.std(), 1e-12)


def make_background(
    height: int, width: int, kind: str = "dark", seed: int = 0, level: float | None = None
) -> np.ndarray:
    """A background image (H, W, 3) float32 in linear radiance.

    Parameters
    ----------
    kind : {"black", "dark", "textured", "bright", "cluttered"}
        ``black``: zero; ``dark``: a dim uniform grey with a slight gradient; ``textured``: a
        dim grey with smooth noise at two scales (fabric, a wall); ``bright``: a light wall,
        0.5-0.9; ``cluttered``: a dim room with rectangles, bars and ellipses of other colours
        and brightness (no disc larger than a quarter of the image).
    seed : int
    level : float, optional
        Mean brightness (default per kind).
    """
    import cv2  # start-up cost: OpenCV

    check_choice("background", kind, BACKGROUNDS)
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:height, 0:width] / max(height, width)
    if kind == "black":
        return np.zeros((height, width, 3), np.float32)
    tint = rng.uniform(0.8, 1.2, 3)
    if kind == "bright":
        base = rng.uniform(0.5, 0.8) if level is None else level
    else:
        base = rng.uniform(0.01, 0.05) if level is None else level
    slope = rng.uniform(-0.5, 0.5, 2) * base
    grey = base + slope[0] * (cols - 0.5) + slope[1] * (rows - 0.5)
    if kind == "textured":
        grey = grey * (
            1.0
            + 0.35 * _smooth_noise(rng, height, width, 1.0)
            + 0.35 * _smooth_noise(rng, height, width, 6.0)
        )
    image = np.clip(grey, 0.0, None)[..., None] * tint
    if kind == "cluttered":
        image = np.ascontiguousarray(image)
        for _ in range(rng.integers(6, 12)):
            colour = tuple(float(c) for c in rng.uniform(0.0, 0.6) * rng.uniform(0.3, 1.0, 3))
            centre = (int(rng.integers(0, width)), int(rng.integers(0, height)))
            size = (
                int(rng.integers(4, max(width, height) // 4)),
                int(rng.integers(4, max(width, height) // 4)),
            )
            shape = rng.integers(0, 3)
            if shape == 0:
                corner = (centre[0] + size[0], centre[1] + size[1])
                cv2.rectangle(image, centre, corner, colour, -1, cv2.LINE_AA)
            elif shape == 1:
                end = (int(rng.integers(0, width)), int(rng.integers(0, height)))
                cv2.line(image, centre, end, colour, int(rng.integers(2, 6)), cv2.LINE_AA)
            else:
                cv2.ellipse(
                    image,
                    centre,
                    (size[0] // 2, size[1] // 2),
                    float(rng.uniform(0, 180)),
                    0,
                    360,
                    colour,
                    -1,
                    cv2.LINE_AA,
                )
    return image.astype(np.float32)


def stand_width_px(radius_px: float, rim_fraction: float) -> float:
    r"""Width of a stand that hides ``rim_fraction`` of the rim: :math:`2R\sin(\pi f)`."""
    if not 0.0 <= rim_fraction < 0.5:
        raise PhotofitError(f"rim_fraction: must be in [0, 0.5), got {rim_fraction!r}")
    return 2.0 * radius_px * np.sin(np.pi * rim_fraction)


def draw_stand(
    height: int,
    width: int,
    centre_px: Sequence[float] | np.ndarray,
    radius_px: float,
    rim_fraction: float = 0.15,
    angle_deg: float = 270.0,
    reach: float = 0.5,
    level: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Coverage and shading of a rod from the image border to the sphere, in front of it.

    The rod runs along the direction ``angle_deg`` from the sphere's centre (image angles:
    0 to the right, 90 up, 270 down) out past the image border; it starts ``reach`` radii from
    the centre (so it hides part of the disc, as a clamp's jaw does) and is
    :func:`stand_width_px` wide; its coverage of a pixel is the product of the pixel's overlaps
    across and along the rod (exact for a rod along a pixel axis). It is shaded as a cylinder
    lit from the camera: ``level * (0.4 + 0.6 cos)`` across its width.

    Returns
    -------
    coverage : (H, W) float32
    radiance : (H, W, 3) float32
        The rod's own radiance (to be composited over what is behind it with ``coverage``).
    """
    half = stand_width_px(radius_px, rim_fraction) / 2.0
    if half <= 0:
        return np.zeros((height, width), np.float32), np.zeros((height, width, 3), np.float32)
    rows, cols = np.mgrid[0:height, 0:width]
    u, v = cols + 0.5 - centre_px[0], rows + 0.5 - centre_px[1]
    angle = np.radians(angle_deg)
    along = u * np.cos(angle) - v * np.sin(angle)
    across = u * np.sin(angle) + v * np.cos(angle)
    # coverage: the product of the pixel's overlaps across and along the rod (a box filter)
    coverage = np.clip(half - np.abs(across) + 0.5, 0.0, 1.0) * np.clip(
        along - reach * radius_px + 0.5, 0.0, 1.0
    )
    shading = level * (0.4 + 0.6 * np.sqrt(np.clip(1.0 - (across / half) ** 2, 0.0, 1.0)))
    radiance = np.repeat((coverage * shading)[..., None], 3, axis=2)
    return coverage.astype(np.float32), radiance.astype(np.float32)


def add_clutter(
    radiance: ArrayLike,
    coverage: ArrayLike,
    centre_px: Sequence[float] | np.ndarray,
    radius_px: float,
    background: str = "dark",
    rim_fraction: float = 0.0,
    stand_angle_deg: float = 270.0,
    stand_level: float = 0.05,
    stand_reach: float = 0.5,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Put a sphere rendering in front of a background and behind a stand.

    Parameters
    ----------
    radiance : (H, W, 3) array
        Linear radiance of the sphere alone (e.g. :func:`shade_sphere`); its pixels are taken
        as ``coverage``-weighted already (a pixel half covered holds half the sphere's light).
    coverage : (H, W) array
        The sphere's coverage.
    centre_px, radius_px :
        The sphere's disc in the image (where the stand goes).
    background : str
        See :func:`make_background`.
    rim_fraction : float
        Fraction of the rim the stand hides (0: no stand).
    stand_angle_deg, stand_level, stand_reach :
        See :func:`draw_stand`.
    seed : int
        Seeds the background (the same for every image of a set).

    Returns
    -------
    radiance : (H, W, 3) float32
    mask : (H, W) bool
        Pixels at least half covered by the sphere and not hidden by the stand.
    """
    radiance = np.asarray(radiance, np.float64)
    coverage = np.asarray(coverage, np.float64)
    height, width = coverage.shape
    if radiance.shape != (height, width, 3):
        raise PhotofitError(
            f"radiance: shape {radiance.shape} is not coverage's {(height, width)} with 3 channels"
        )
    back = make_background(height, width, background, seed)
    image = radiance + (1.0 - coverage[..., None]) * back
    stand = np.zeros_like(coverage)
    if rim_fraction > 0:
        stand, stand_radiance = draw_stand(
            height,
            width,
            centre_px,
            radius_px,
            rim_fraction,
            stand_angle_deg,
            stand_reach,
            stand_level,
        )
        image = (1.0 - stand[..., None]) * image + stand_radiance
    mask = coverage * (1.0 - stand) >= 0.5
    return image.astype(np.float32), mask
