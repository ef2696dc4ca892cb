"""Making a calibration profile from calibration frames (arrays; the files are read above).

The stages are estimated in the order each needs the previous ones:

1. the **tone curve**: given (sRGB, a gamma, linear), a gamma estimated from an exposure bracket,
   or a camera response curve from the bracket (Debevec or Robertson), with the stability of the
   curve over subsets of the bracket;
2. the **black level**: given, or from a dark frame; the **saturation level**: given, or where
   the bracket's brightest frame piles up, else just below the top code;
3. the **vignetting**: from a flat field, linearised by 1-2;
4. the **colour**: the chart found in its frame, its patches linearised by 1-3, white-balance
   gains and a 3x3 correction fitted to the chart's reference values (ΔE2000 reported);
5. the **light**: the irradiance on the chart's white patches (known albedo); its direction
   from a calibration sphere is the fitter's job
   (:func:`photofit.fit.lights.light_from_sphere`, on a frame corrected by 1-4).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PhotofitError
from . import response as response_module
from .chart import detect_chart, patch_values
from .colour import chart_light, fit_colour_correction
from .levels import black_level as find_black
from .levels import saturation_level as find_saturation
from .profile import CalibrationProfile
from .reference import NEUTRALS, chart_albedos
from .tone import decode, estimate_gamma, estimate_gamma_from_patches
from .vignetting import fit_vignetting

__all__ = ["FLAT_FIELD_MAX_RESIDUAL", "make_profile"]

#: A flat field whose relative residual about the fitted vignetting is above this is refused
#: (noisy 8-bit JPEG flat fields leave about 1.3%; a frame that is not flat, tens of percent).
FLAT_FIELD_MAX_RESIDUAL = 0.05


def _tone_stage(tone, gamma, bracket, times, response_method, quality):
    """The tone block of the profile (its quality record in ``quality``), and the black level
    when the curve's estimate fixed one (a gamma from the bracket), else None."""
    if tone in ("srgb", "linear"):
        return {"curve": tone, "source": "given"}, None
    if tone == "gamma" and gamma is not None:
        if not (np.isfinite(gamma) and gamma > 0):
            raise PhotofitError(f"gamma: must be a number > 0, got {gamma:g}")
        return {"curve": "gamma", "gamma": float(gamma), "source": "given"}, None
    if bracket is None:
        raise PhotofitError(
            f"tone: {tone!r} needs an exposure bracket (bracket) to estimate it"
            if tone == "response"
            else "tone: 'gamma' needs its gamma (gamma=...), or a bracket or a chart to estimate it"
        )

    if tone == "response":
        curve = response_module.fit_response(bracket, times, response_method)
        if len(bracket) >= 3:
            quality["response_stability"] = response_module.response_stability(
                bracket, times, response_method
            )
        else:
            quality["response_stability"] = {
                "checked": False,
                "reason": "a bracket of 2 has no subsets to compare (3 frames or more needed)",
            }
        return {
            "curve": "response",
            "response": curve.to_dict(),
            "source": f"{response_method} calibration from a bracket of {len(bracket)}",
        }, None

    estimate = estimate_gamma(bracket, times)
    quality["gamma"] = {
        key: float(value) for key, value in estimate.items() if isinstance(value, int | float)
    }
    return (
        {
            "curve": "gamma",
            "gamma": float(estimate["gamma"]),
            "source": f"estimated from a bracket of {len(bracket)}",
        },
        tuple(float(b) for b in np.broadcast_to(estimate["black_level"], 3)),
    )


def _gamma_from_chart(chart, flat, saturation, label, quality):
    r"""Gamma and black level from the chart's neutral patches, of known albedo :math:`a_n`.

    :math:`E_{nc} = (b_c + s_c\,v_n a_n)^{1/\gamma}` (:func:`.tone.estimate_gamma_from_patches`)
    with the vignetting gain :math:`v_n` at each patch; with a flat field, :math:`v` is fitted on
    the flat decoded with the current estimate, and the two are alternated three times.
    """
    detection = detect_chart(chart, where=label)
    neutrals = list(NEUTRALS)
    encoded = patch_values(np.asarray(chart, np.float64), detection)[neutrals]
    usable = np.all((encoded > 0) & (encoded < saturation), axis=1)

    albedo = chart_albedos()[0][neutrals]
    gain = np.ones(len(neutrals))
    for _ in range(3 if flat is not None else 1):
        estimate = estimate_gamma_from_patches(
            encoded[usable], (albedo * gain[:, None])[usable], where=f"{label}: neutral patches"
        )
        if flat is None:
            break
        black = np.asarray(estimate["black_level"], float)
        vignetting = fit_vignetting(decode(flat, "gamma", estimate["gamma"]) - black)
        u, v = detection.centres[neutrals].T
        shape = flat.shape[:2]
        gain = vignetting.gain(shape)[
            np.clip(v.astype(int), 0, shape[0] - 1), np.clip(u.astype(int), 0, shape[1] - 1)
        ]
    quality["gamma"] = {
        "gamma": float(estimate["gamma"]),
        "gamma_std": float(estimate["gamma_std"]),
        "source": "the chart's neutral patches",
    }
    return float(estimate["gamma"]), tuple(float(b) for b in estimate["black_level"])


def make_profile(
    tone: str = "srgb",
    gamma: float | None = None,
    bracket: Sequence[np.ndarray] | None = None,
    exposure_times: ArrayLike | None = None,
    response_method: str = "robertson",
    dark: np.ndarray | None = None,
    black_level: float | None = None,
    saturation_level: float | None = None,
    flat: np.ndarray | None = None,
    chart: np.ndarray | None = None,
    bit_depth: int = 8,
    inputs: dict[str, Any] | None = None,
    labels: dict[str, str] | None = None,
) -> CalibrationProfile:
    """Estimate a :class:`CalibrationProfile` from calibration frames.

    Parameters
    ----------
    tone : {"srgb", "gamma", "linear", "response"}
        "gamma" without ``gamma`` estimates it from the bracket; "response" fits the camera
        response curve to the bracket.
    gamma : float, optional
    bracket : list of (H, W, 3) uint8 arrays, optional
        The same scene at increasing exposure times ``exposure_times``.
    response_method : {"robertson", "debevec"}
    dark : (H, W, 3) array, optional
        Stored values of a frame with no light.
    black_level, saturation_level : float, optional
        Given levels (fractions of the range); they override the estimates.
    flat : (H, W, 3) array, optional
        Stored values of a uniformly lit white target.
    chart : (H, W, 3) array, optional
        Stored values of a frame with a ColorChecker.
    bit_depth : int
        Of the stored frames (8, 16, or 32 for float).
    inputs : dict, optional
        Names of the files, recorded in the profile.
    labels : dict, optional
        How error messages name the frames (``{"flat": "--flat f.png", ...}``).

    Returns
    -------
    CalibrationProfile
    """
    quality: dict[str, Any] = {}
    labels = {"flat": "flat field", "chart": "chart", "dark": "dark frame", **(labels or {})}
    estimated_black = None
    if tone == "gamma" and gamma is None and bracket is None and chart is not None:
        gamma, estimated_black = _gamma_from_chart(
            chart, flat, saturation_level or 0.95, labels["chart"], quality
        )
        tone_block = {
            "curve": "gamma",
            "gamma": gamma,
            "source": "estimated from the chart's neutral patches",
        }
    else:
        tone_block, estimated_black = _tone_stage(
            tone, gamma, bracket, exposure_times, response_method, quality
        )
    profile = CalibrationProfile(
        tone=tone_block,
        inputs=dict(inputs or {}),
        saturation_level=None if bit_depth == 32 else 0.95,
    )
    if saturation_level is not None:
        if not (np.isfinite(saturation_level) and 0 < saturation_level <= 1):
            raise PhotofitError(f"saturation_level: must be in (0, 1], got {saturation_level:g}")
        profile = profile.with_stage(saturation_level=float(saturation_level))
    elif bracket is not None:
        # where the bracket piles up, but never above 0.95: JPEG rings below the clip and a
        # tone curve's shoulder is not worth fitting
        level = min(float(find_saturation(bracket)), 0.95)
        profile = profile.with_stage(saturation_level=level)
    if black_level is not None:
        if not (np.isfinite(black_level) and 0 <= black_level < 0.5):
            raise PhotofitError(f"black_level: must be in [0, 0.5), got {black_level:g}")
        profile = profile.with_stage(black_level=(float(black_level),) * 3)
    elif dark is not None and tone_block["curve"] == "response":
        quality["black_level"] = (
            "dark frame not used: a response curve is measured above the "
            "black level, which it already removes"
        )
    elif dark is not None:
        linear_dark = profile.decode(dark)
        profile = profile.with_stage(
            black_level=tuple(float(b) for b in find_black(dark_frame=linear_dark))
        )
    if estimated_black is not None and black_level is None and dark is None:
        profile = profile.with_stage(black_level=estimated_black)  # the tone curve's own estimate
    frames = [
        (name, frame)
        for name, frame in (("flat", flat), ("chart", chart), ("dark", dark))
        if frame is not None
    ]
    if frames:
        first, shape = frames[0][0], frames[0][1].shape
        for name, frame in frames[1:]:
            if frame.shape[:2] != shape[:2]:
                raise PhotofitError(
                    f"{labels[name]}: frame is {frame.shape[1]}x"
                    f"{frame.shape[0]} but {labels[first]} is {shape[1]}x"
                    f"{shape[0]} (one camera setting for all frames)"
                )
        profile = profile.with_stage(image_size=(shape[1], shape[0]))
    if flat is not None:
        try:
            vignetting = fit_vignetting(profile.decode(flat))
        except PhotofitError as exc:
            raise PhotofitError(f"{labels['flat']}: {exc}") from None
        if vignetting.residual_rms > FLAT_FIELD_MAX_RESIDUAL:
            raise PhotofitError(
                f"{labels['flat']}: the radial vignetting model leaves a "
                f"{100 * vignetting.residual_rms:.0f}% residual: not a uniformly "
                "lit white frame?"
            )
        profile = profile.with_stage(vignetting=vignetting)
        quality["vignetting_residual_rms"] = vignetting.residual_rms
    if chart is not None:
        detection = detect_chart(chart, where=labels["chart"])
        linear = profile.decode(chart)
        if profile.vignetting is not None:
            linear = profile.vignetting.correct(linear)
        patches = patch_values(linear, detection, clipped=profile.clipped(chart))
        correction = fit_colour_correction(patches)
        profile = profile.with_stage(colour=correction)
        quality["chart_delta_e2000"] = {
            "mean": float(correction.delta_e_mean),
            "max": float(correction.delta_e_max),
        }
        light = chart_light(correction.apply(patches), correction)
        profile = profile.with_stage(
            light={
                "irradiance": [float(v) for v in np.broadcast_to(light["irradiance"], 3)],
                "source": "the chart's neutral patches (known albedo), facing the camera",
            }
        )
    return profile.with_stage(quality=quality)
