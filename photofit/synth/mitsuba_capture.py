"""Mitsuba captures: a Mitsuba render through photofit's sensor, with the usual sidecar.

The capture is the same :class:`photofit.synth.capture.Capture` as the other renderers make
(same sensor stages, same ``camera``, ``geometry`` and ``image`` blocks, written by
:func:`photofit.synth.capture.write_capture`); only its ``truth`` block differs: it is in
Mitsuba's terms (:func:`photofit.synth.mitsuba_render.mitsuba_truth`) plus the sensor and seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError
from ..model import Light
from .capture import sensor_capture
from .chart import draw_chart
from .mitsuba_render import mitsuba_truth, render_mitsuba

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from .capture import Capture
    from .scene import Scene
    from .sensor import Sensor

__all__ = ["synthesize_mitsuba"]


def synthesize_mitsuba(
    scene: Scene,
    bsdf: dict[str, Any] | str,
    sensor: Sensor,
    irradiance: ArrayLike = np.pi,
    ambient: ArrayLike | None = None,
    spp: int = 1,
    seed: int = 0,
    bracket: Sequence[float] = (),
    flat_field: bool = False,
    normals: bool = False,
    dark_frame: bool = False,
    ambient_spp: int = 16,
    chart: bool = False,
) -> Capture:
    r"""Render a scene's geometry with a Mitsuba BSDF and pass it through a sensor.

    Parameters
    ----------
    scene : photofit.synth.scene.Scene
        Geometry, camera and light direction (its notes-model material is not used).
    bsdf : dict or str
        See :func:`photofit.synth.mitsuba_render.check_bsdf`.
    sensor : photofit.synth.sensor.Sensor
    irradiance, ambient, spp, ambient_spp
        See :func:`photofit.synth.mitsuba_render.render_mitsuba`.
    seed : int
        Seeds Mitsuba's sampler (``spp > 1``) and the sensor noise.
    bracket, flat_field, normals, dark_frame
        As :func:`photofit.synth.capture.synthesize`.
    chart : bool
        Paint a ColorChecker facing the camera in a free corner
        (:func:`photofit.synth.chart.draw_chart`), Lambertian under the same light: irradiance
        ``E`` and environment ``L_e`` give it the notes' :math:`I_i = E/\pi`, :math:`I_a = L_e`.

    Returns
    -------
    photofit.synth.capture.Capture
    """
    sensor.validate()
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise PhotofitError(f"seed: must be a whole number >= 0, got {seed!r}")
    radiance, coverage = render_mitsuba(
        scene, bsdf, irradiance, ambient, spp, int(seed), ambient_spp
    )
    chart_truth = None
    if chart:
        light = Light(
            scene.light.direction,
            np.broadcast_to(np.asarray(irradiance, float), (3,)) / np.pi,
            np.zeros(3) if ambient is None else np.broadcast_to(np.asarray(ambient, float), (3,)),
        )
        chart_truth = draw_chart(radiance, coverage, light.validate())
        if chart_truth is None:
            raise PhotofitError("chart: no free corner for the chart (use a wider framing)")
    truth = mitsuba_truth(scene, bsdf, irradiance, ambient, spp, ambient_spp)
    truth["sensor"] = sensor.to_dict()
    truth["seed"] = int(seed)
    return sensor_capture(
        scene,
        sensor,
        radiance,
        coverage,
        truth,
        seed,
        chart_truth,
        bracket,
        flat_field,
        dark_frame,
        normals,
    )
