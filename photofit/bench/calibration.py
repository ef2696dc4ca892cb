r"""The benchmark's calibrations: a case's stored pixels to linear values and a clipped mask.

Step 2 of a case (:mod:`photofit.bench.case`), **calibrate**: stored values to linear values
and a clipped-pixel mask, by a method in :data:`CALIBRATIONS`; the mask's regions are grown
once, by :data:`CLIP_MARGIN_PX`, and the fit and the score leave out the same pixels:

* ``known-sensor``: :meth:`photofit.synth.sensor.Sensor.linearize` undoes the tone curve,
  black level and vignetting of the known sensor;
* ``profile``: a :class:`~photofit.calibrate.CalibrationProfile` *measured* by
  :func:`photofit.calibrate.make_profile` from synthetic calibration frames of the case's
  sensor (same sensor and noise, same image size; see :func:`measured_profile`): the black
  level from a dark frame, the vignetting from a flat field, white balance and a 3x3 colour
  correction from a ColorChecker; only the tone curve is given (the sensor's own), since
  estimating it is tested elsewhere. Made once per process per (sensor, noise, size).

``capture_values`` turns a capture's stored pixels into the values in [0, 1] a reader returns,
and :func:`camera_scale` says what camera scale the calibrated values keep (the truth the
score compares with).
"""

from __future__ import annotations

import functools
import hashlib
import json
from typing import TYPE_CHECKING, Any

import numpy as np

from ..calibrate import grow_mask, make_profile
from ..clip import DEFAULT_CLIP
from ..errors import PhotofitError
from ..io.codec import round_trip
from ..model import Light, Material
from ..synth.sensor import Sensor
from .matrix import canonical_json

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from ..calibrate.profile import CalibrationProfile

__all__ = [
    "CALIBRATIONS",
    "CHART_FRAME_MIN_SIZE",
    "CHART_LIGHT",
    "CLIP_MARGIN_PX",
    "calibration_record",
    "camera_scale",
    "capture_values",
    "known_sensor",
    "measured_profile",
    "profile_calibration",
]


def capture_values(pixels: np.ndarray, sensor: Sensor) -> np.ndarray:
    """Stored pixels (uint8, uint16 or float32) as the values in [0, 1] a reader returns;
    a JPEG sensor's 8-bit pixels go through an in-memory JPEG first
    (:func:`photofit.io.codec.round_trip`, the codec calls of photofit's image files)."""
    if pixels.dtype == np.float32:
        return pixels.astype(np.float64)
    if sensor.jpeg_quality:
        pixels = round_trip(pixels, int(sensor.jpeg_quality), where="JPEG capture")
    return pixels / float(np.iinfo(pixels.dtype).max)


def _renderer_clamped(linear, sensor):
    r"""Pixels at or above 0.999 of the level radiance 1 reaches through the known sensor,
    :math:`e\,g \odot (M \mathbf{1})`, in ``linear`` values with the known sensor undone."""
    top = sensor.exposure * np.asarray(sensor.gains) * np.sum(sensor.colour_matrix, axis=1)
    return np.any(linear >= 0.999 * top, axis=-1)


#: Clipped regions grow by this many pixels before they are left out (the default of
#: :func:`photofit.fit.fit` and of a calibration profile): noise lets pixels just below the clip
#: through next to a clipped region. Each calibration grows its mask once, by this margin
#: (:data:`photofit.clip.DEFAULT_CLIP`'s, as its saturation level is the known sensor's).
CLIP_MARGIN_PX = DEFAULT_CLIP.margin_px


def known_sensor(
    stored: np.ndarray, sensor: Sensor, clamp_radiance: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """The ``known-sensor`` calibration: :meth:`Sensor.linearize` (saturation 0.95), its
    clipped regions grown by :data:`CLIP_MARGIN_PX`.

    With ``clamp_radiance`` (a renderer that clips its radiance at 1), pixels at or above 0.999
    of the level radiance 1 reaches, :math:`e\\,g \\odot (M \\mathbf{1})`, are marked clipped too
    (and grown alike).
    """
    saturation = DEFAULT_CLIP.saturation
    assert saturation is not None  # the default policy has a saturation level (0.95)
    linear, clipped = sensor.linearize(stored, saturation=saturation)
    if clamp_radiance:
        clipped = clipped | _renderer_clamped(linear, sensor)
    return linear, grow_mask(clipped, CLIP_MARGIN_PX)


#: The calibration frames of :func:`measured_profile`: the chart is lit head-on by a white
#: light of this intensity (no ambient light), so that its white patch (albedo 0.9) stays below
#: the saturation level through the standard sensors; the flat field is radiance 0.5
#: (:func:`photofit.synth.capture.synthesize`).
CHART_LIGHT = 0.75
#: The smallest chart frame (pixels, square): narrower frames take their colour from a second
#: set of frames of this size. The chart is 0.36 of the width (six patches across, 70% of each
#: sampled). Measured on the standard JPEG sensor (8 seeds, high noise; worst channel of the
#: standard materials' colours after correction): 256 px (patches 11 px) median 1.5%, max
#: 2.9%; 384 px 1.4% / 3.0%; 512 px 1.0% / 1.9%; noise free 1.4-1.5% at every size (the
#: JPEG's floor: 0.5% for an 8-bit PNG, 0 at 16 bits). At 192 px 2.8-3.5%, at 128 px 13-17%
#: (one seed): the chart is found, but its colours are not good enough.
CHART_FRAME_MIN_SIZE = 256


def _frame_seed(key, part):
    return int(hashlib.sha256(f"{key}/{part}".encode()).hexdigest()[:8], 16)


def _calibration_frames(sensor, width, height, seed, chart=True):
    """Stored values in [0, 1] of a dark frame, a flat field and (``chart``) a chart frame of
    ``sensor``.

    The chart frame is a sphere framed wide (``sphere_scene(..., margin=2.0)``, scanline
    rendered) with the ColorChecker in a free corner, lit by :data:`CHART_LIGHT`.
    """
    from ..synth.capture import synthesize  # start-up cost: loads the numba kernels
    from ..synth.scene import sphere_scene  # start-up cost: loads the numba kernels

    light = Light(direction=[0.0, 0.0, 1.0], colour=[CHART_LIGHT] * 3, ambient=[0.0] * 3)
    scene = sphere_scene(Material(), light, width, height, margin=2.0)
    capture = synthesize(
        scene, sensor, "scanline", seed=seed, chart=chart, flat_field=True, dark_frame=True
    )
    frames = {
        "flat": capture_values(capture.extras["flat"], sensor),
        "dark": capture_values(capture.extras["dark"], sensor),
    }
    if chart:
        frames["chart"] = capture_values(capture.pixels, sensor)
    return frames


def _profile_from_frames(sensor, frames, where):
    """:func:`photofit.calibrate.make_profile` with the sensor's tone curve given.

    A flat field that is exactly uniform (a camera without vignetting, and no noise) says
    there is no vignetting: the profile gets no vignetting stage (the fit of a radial gain
    would refuse it as clipped, a quarter of the frame being at its maximum).
    """
    flat = frames["flat"]
    if np.all(flat == flat.reshape(-1, 3)[0]):
        flat = None
    tone = sensor.tone_curve if sensor.bit_depth != 32 else "linear"
    labels = {
        "flat": f"{where}: flat field",
        "chart": f"{where}: chart frame",
        "dark": f"{where}: dark frame",
    }
    return make_profile(
        tone=tone,
        gamma=sensor.gamma if tone == "gamma" else None,
        dark=frames["dark"],
        flat=flat,
        chart=frames.get("chart"),
        bit_depth=sensor.bit_depth,
        labels=labels,
    )


@functools.lru_cache(maxsize=32)
def _cached_profile(key):
    """The profile of :func:`measured_profile` for a JSON key, or the one-line message of the
    :class:`PhotofitError` that making it raised (cached too: it would fail again)."""
    params = json.loads(key)
    sensor = Sensor.from_dict(params["sensor"])
    width, height = params["size"]
    small = width < CHART_FRAME_MIN_SIZE
    try:
        frames = _calibration_frames(
            sensor, width, height, _frame_seed(key, "frames"), chart=not small
        )
        profile = _profile_from_frames(sensor, frames, f"calibration 'profile' at {width}x{height}")
        if small:
            size = CHART_FRAME_MIN_SIZE
            chart = _profile_from_frames(
                sensor,
                _calibration_frames(sensor, size, size, _frame_seed(key, "chart")),
                f"calibration 'profile', chart at {size}x{size}",
            )
            quality = dict(
                profile.quality,
                chart_frame_px=[size, size],
                chart_delta_e2000=chart.quality["chart_delta_e2000"],
            )
            profile = profile.with_stage(colour=chart.colour, light=chart.light, quality=quality)
    except PhotofitError as exc:
        return str(exc)
    return profile


def measured_profile(sensor: Sensor, shape: tuple[int, ...]) -> CalibrationProfile:
    """The calibration profile measured for ``sensor`` and images of ``shape`` (H, W, ...).

    Synthetic calibration frames of the same sensor (noise included) at the same size: a dark
    frame, a flat field and a chart frame (:func:`_calibration_frames`), passed to
    :func:`photofit.calibrate.make_profile` with the sensor's own tone curve given (sRGB, a
    gamma, linear). When the frame is narrower than :data:`CHART_FRAME_MIN_SIZE`, the colour
    correction and the chart's light come from a second set of frames, square, of that size
    (their own dark frame and flat field linearise the chart), combined with
    :meth:`~photofit.calibrate.CalibrationProfile.with_stage`; the black level and vignetting
    stay those of the case's size. The frames' noise is seeded from SHA-256 of the parameters,
    so every process makes the same profile; each process makes it once (an LRU cache keyed
    on the JSON of the sensor and the size).

    Raises
    ------
    PhotofitError
        When the calibration fails (no chart found, a clipped flat field, a sensor whose tone
        curve a profile cannot be given: ``response``), naming the calibration.
    """
    if sensor.tone_curve == "response" and sensor.bit_depth != 32:
        raise PhotofitError(
            "calibration 'profile': a sensor with the 'response' tone curve "
            "needs a measured response curve (not given in the benchmark)"
        )
    key = canonical_json({"sensor": sensor.to_dict(), "size": [int(shape[1]), int(shape[0])]})
    profile = _cached_profile(key)
    if isinstance(profile, str):
        raise PhotofitError(profile)
    return profile


def profile_calibration(
    stored: np.ndarray, sensor: Sensor, clamp_radiance: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """The ``profile`` calibration: :meth:`CalibrationProfile.apply` of
    :func:`measured_profile` (saturation 0.95, clipped regions grown by the profile's
    ``clip_margin_px``, :data:`CLIP_MARGIN_PX`).

    With ``clamp_radiance`` the pixels the renderer clamped are marked clipped too, found as
    :func:`known_sensor` finds them (on the known sensor's linear values), grown by the same
    margin.
    """
    profile = measured_profile(sensor, stored.shape)
    linear, clipped = profile.apply(stored)
    if clamp_radiance:
        clamped = _renderer_clamped(sensor.linearize(stored)[0], sensor)
        clipped = clipped | grow_mask(clamped, profile.clip_margin_px)
    return linear, clipped


#: Calibrations between the stored values and the fit: name -> (stored, sensor, clamp) ->
#: (linear, clipped), the clipped regions already grown by :data:`CLIP_MARGIN_PX`.
CALIBRATIONS = {"known-sensor": known_sensor, "profile": profile_calibration}


def calibration_record(name: str) -> dict[str, Any]:
    """What the results file's header says about a calibration (JSON-ready)."""
    if name == "profile":
        return {
            "name": name,
            "tone_curve": "the sensor's own, given",
            "frames": "dark frame, flat field (radiance 0.5), chart frame "
            "(sphere_scene margin 2.0, scanline)",
            "chart_light": CHART_LIGHT,
            "chart_frame_min_size": CHART_FRAME_MIN_SIZE,
        }
    return {"name": name}


def camera_scale(calibration: str, sensor: Sensor) -> tuple[np.ndarray, np.ndarray]:
    r"""The camera scale left in calibrated values: (scale (3,), matrix (3, 3)) such that the
    calibrated value of linear sRGB radiance :math:`x` is :math:`\mathrm{scale} \odot
    (\mathrm{matrix}\,x)` for exact data.

    ``known-sensor``: :math:`(e\,g,\ M)`; ``profile``: :math:`(s\mathbf{1},\ I)` with
    :math:`s = e\,g_G\,(M\mathbf{1})_G` (see the module docstring).
    """
    gains = np.asarray(sensor.gains, float)
    matrix = np.asarray(sensor.colour_matrix, float)
    if calibration == "profile":
        green = sensor.exposure * gains[1] * float(np.sum(matrix[1]))
        return np.full(3, green), np.eye(3)
    return sensor.exposure * gains, matrix
