r"""One benchmark case: synthesise, calibrate, fit, score, in memory.

1. **synthesise**: the scene rendered (cached per process: cases that differ only in sensor,
   noise or seed share one render, see :attr:`photofit.bench.matrix.Case.render_key`) and passed
   through the simulated camera with the case's seed, exactly as
   :func:`photofit.synth.capture.synthesize` does; a JPEG sensor's bytes are encoded and decoded
   in memory (:mod:`photofit.io.codec`). The result is the stored values in [0, 1] a file would
   hold.
2. **calibrate**: stored values to linear values and a clipped-pixel mask, by a method in
   :data:`CALIBRATIONS`; the mask's regions are grown once, by :data:`CLIP_MARGIN_PX`, and the
   fit and the score leave out the same pixels:

   * ``known-sensor``: :meth:`photofit.synth.sensor.Sensor.linearize` undoes the tone curve,
     black level and vignetting of the known sensor;
   * ``profile``: a :class:`~photofit.calibrate.CalibrationProfile` *measured* by
     :func:`photofit.calibrate.make_profile` from synthetic calibration frames of the case's
     sensor (same sensor and noise, same image size; see :func:`measured_profile`): the black
     level from a dark frame, the vignetting from a flat field, white balance and a 3x3 colour
     correction from a ColorChecker; only the tone curve is given (the sensor's own), since
     estimating it is tested elsewhere. Made once per process per (sensor, noise, size).
3. **fit**: :func:`photofit.fit.fit` with the capture's camera and geometry (and the mask,
   not grown again: ``DEFAULT_CLIP.known_mask()``, margin 0).
4. **score** against the truth. What one image determines are products, and what camera
   scale stays in them depends on the calibration. After the known sensor is undone the
   camera's exposure :math:`e`, gains :math:`g` and colour matrix :math:`M` remain, so the
   truth compared with is, per channel :math:`c`,

   .. math::

       \rho_c = e\,g_c\,[M (I_i \odot k_d C_s)]_c,\quad
       \alpha_c = e\,g_c\,[M (I_a \odot k_a C_s)]_c,\quad
       \sigma_c = e\,g_c\,[M (I_i \odot k_{sp} t)]_c

   (``t`` white or :math:`C_s`). After a profile, the colour correction maps the camera's
   values back to linear sRGB but keeps the camera's green scale (white-balance gains with
   green = 1, matrix rows summing to 1): for exact data the corrected value of radiance
   :math:`x` is :math:`s\,x` with :math:`s = e\,g_G\,(M\mathbf{1})_G` (the green row of the
   camera, :math:`e\,g_G` when M's rows sum to 1), so :math:`\rho = s\,I_i \odot k_d C_s`, and
   likewise for :math:`\alpha` and :math:`\sigma` (:func:`camera_scale`).
   Relative errors are :math:`\hat p / p - 1` (None where the
   truth is 0, and for n where :math:`k_{sp} = 0`); the light's error is the angle between the
   fitted and true directions. The fitted model is re-rendered with
   :func:`photofit.report.rerender_phong` and compared (PSNR, peak 1) with the calibrated
   capture (``rerender_psnr_db``) and with the noise-free calibrated radiance
   (``rerender_clean_psnr_db``, the radiance through the same camera scale) on the fully
   covered pixels outside the grown clipped regions (those the fit used).

``pyrender-pbr`` is the model-mismatch case: its truth products are the nominal ones of the
material it was made from, and it clamps radiance at 1 (those pixels are marked clipped, from
the known sensor in either calibration: the clamp is the renderer's, not the camera's, and no
camera profile can know it). ``mitsuba`` renders with Mitsuba 3's own BSDFs standing in for
the notes material (:mod:`photofit.synth.mitsuba_notes`): the notes' Lambert exactly for
``ks = 0``, a GGX rough plastic of nominal truth for ``ks > 0``.

A row's ``timing`` block holds every clock reading; everything else in it is a deterministic
function of the case.
"""

from __future__ import annotations

import functools
import os
import time
from dataclasses import dataclass

import numpy as np

from ..clip import DEFAULT_CLIP
from ..errors import PhotofitError, check_choice
from ..io.codec import round_trip

__all__ = ["CALIBRATIONS", "CLIP_MARGIN_PX", "CHART_LIGHT", "CHART_FRAME_MIN_SIZE", "Synthetic",
           "synthesise_case", "run_case", "warm_up", "capture_values", "known_sensor",
           "measured_profile", "profile_calibration", "calibration_record", "camera_scale"]

_RENDER_CACHE_SIZE = 2


@functools.lru_cache(maxsize=8)
def _base_scene(geometry_json, mesh_path, size, projection):
    """The scene's mesh and camera (material and light set per case)."""
    import json

    from ..mesh import icosphere
    from ..model import Light, Material
    from ..synth.scene import mesh_scene, pose_matrix, sphere_scene

    geometry = json.loads(geometry_json)
    material, light = Material(), Light()
    if geometry["kind"] == "sphere":
        return sphere_scene(material, light, size, size, projection=projection)
    pose = pose_matrix(geometry["rotate_deg"])
    if geometry["kind"] == "icosphere":
        from dataclasses import replace

        scene = sphere_scene(material, light, size, size, projection=projection)
        mesh = icosphere(geometry["subdivisions"]).transformed(pose)
        return replace(scene, mesh=mesh, geometry={"kind": "mesh", "path": geometry["name"]})
    return mesh_scene(mesh_path, material, light, size, size, pose=pose, projection=projection)


def _scene(case):
    from ..model import Light, Material
    from .matrix import canonical_json

    params = case.params
    base = _base_scene(canonical_json(params["geometry"]), case.mesh_path, params["size"],
                       params["projection"])
    material = {k: v for k, v in params["material"].items() if k != "name"}
    return base.with_material(Material(**material)).with_light(
        Light(direction=params["light"]["direction"]))


class _RenderCache:
    """The last few renders of this process, keyed by the case's render key."""

    def __init__(self, size=_RENDER_CACHE_SIZE):
        self.size = size
        self.entries = {}

    def get(self, key, render):
        if key in self.entries:
            return self.entries[key], True
        value = render()
        if len(self.entries) >= self.size:
            self.entries.pop(next(iter(self.entries)))
        self.entries[key] = value
        return value, False


_RENDERS = _RenderCache()


def _sensor(params):
    from ..synth.sensor import Sensor

    fields = {k: v for k, v in params["sensor"].items() if k != "name"}
    fields.update(full_well=params["noise"]["full_well"], read_noise=params["noise"]["read_noise"])
    return Sensor.from_dict(fields)


@dataclass(frozen=True)
class Synthetic:
    """A case's capture in memory (see :func:`synthesise_case`)."""

    scene: object
    sensor: object
    radiance: np.ndarray
    coverage: np.ndarray
    pixels: np.ndarray
    cached: bool
    render_s: float


def _render(scene, renderer, shading):
    if renderer == "mitsuba":  # Mitsuba's BSDFs standing in for the notes material
        from ..synth.mitsuba_notes import render_mitsuba_notes

        return render_mitsuba_notes(scene)
    from ..synth.capture import render_scene

    return render_scene(scene, renderer, shading)


def synthesise_case(case):
    """Render (or reuse this process's render of) the case's scene and capture it.

    The pixels are those of ``synthesize(scene, sensor, renderer, shading, seed=case.seed)``
    (:func:`photofit.synth.capture.synthesize`), which renders anew each time.
    """
    params = case.params
    start = time.perf_counter()
    scene = _scene(case)
    sensor = _sensor(params).validate()
    (radiance, coverage), cached = _RENDERS.get(case.render_key, lambda: _render(
        scene, params["renderer"], params["shading"]))
    render_s = time.perf_counter() - start
    radiance = np.array(radiance, np.float32)  # as synthesize() does
    pixels = sensor.capture(radiance, np.random.default_rng(case.seed))
    return Synthetic(scene, sensor, radiance, np.asarray(coverage, np.float32), pixels, cached,
                     render_s)


def capture_values(pixels, sensor):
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


def known_sensor(stored, sensor, clamp_radiance=False):
    """The ``known-sensor`` calibration: :meth:`Sensor.linearize` (saturation 0.95), its
    clipped regions grown by :data:`CLIP_MARGIN_PX`.

    With ``clamp_radiance`` (a renderer that clips its radiance at 1), pixels at or above 0.999
    of the level radiance 1 reaches, :math:`e\\,g \\odot (M \\mathbf{1})`, are marked clipped too
    (and grown alike).
    """
    from ..calibrate import grow_mask

    linear, clipped = sensor.linearize(stored, saturation=DEFAULT_CLIP.saturation)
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
    import hashlib

    return int(hashlib.sha256(f"{key}/{part}".encode()).hexdigest()[:8], 16)


def _calibration_frames(sensor, width, height, seed, chart=True):
    """Stored values in [0, 1] of a dark frame, a flat field and (``chart``) a chart frame of
    ``sensor``.

    The chart frame is a sphere framed wide (``sphere_scene(..., margin=2.0)``, scanline
    rendered) with the ColorChecker in a free corner, lit by :data:`CHART_LIGHT`.
    """
    from ..model import Light, Material
    from ..synth.capture import synthesize
    from ..synth.scene import sphere_scene

    light = Light(direction=[0.0, 0.0, 1.0], colour=[CHART_LIGHT] * 3, ambient=[0.0] * 3)
    scene = sphere_scene(Material(), light, width, height, margin=2.0)
    capture = synthesize(scene, sensor, "scanline", seed=seed, chart=chart, flat_field=True,
                         dark_frame=True)
    frames = {"flat": capture_values(capture.extras["flat"], sensor),
              "dark": capture_values(capture.extras["dark"], sensor)}
    if chart:
        frames["chart"] = capture_values(capture.pixels, sensor)
    return frames


def _profile_from_frames(sensor, frames, where):
    """:func:`photofit.calibrate.make_profile` with the sensor's tone curve given.

    A flat field that is exactly uniform (a camera without vignetting, and no noise) says
    there is no vignetting: the profile gets no vignetting stage (the fit of a radial gain
    would refuse it as clipped, a quarter of the frame being at its maximum).
    """
    from ..calibrate import make_profile

    flat = frames["flat"]
    if np.all(flat == flat.reshape(-1, 3)[0]):
        flat = None
    tone = sensor.tone_curve if sensor.bit_depth != 32 else "linear"
    labels = {"flat": f"{where}: flat field", "chart": f"{where}: chart frame",
              "dark": f"{where}: dark frame"}
    return make_profile(tone=tone, gamma=sensor.gamma if tone == "gamma" else None,
                        dark=frames["dark"], flat=flat, chart=frames.get("chart"),
                        bit_depth=sensor.bit_depth, labels=labels)


@functools.lru_cache(maxsize=32)
def _cached_profile(key):
    """The profile of :func:`measured_profile` for a JSON key, or the one-line message of the
    :class:`PhotofitError` that making it raised (cached too: it would fail again)."""
    import json

    from ..synth.sensor import Sensor

    params = json.loads(key)
    sensor = Sensor.from_dict(params["sensor"])
    width, height = params["size"]
    small = width < CHART_FRAME_MIN_SIZE
    try:
        frames = _calibration_frames(sensor, width, height, _frame_seed(key, "frames"),
                                     chart=not small)
        profile = _profile_from_frames(sensor, frames,
                                       f"calibration 'profile' at {width}x{height}")
        if small:
            size = CHART_FRAME_MIN_SIZE
            chart = _profile_from_frames(
                sensor, _calibration_frames(sensor, size, size, _frame_seed(key, "chart")),
                f"calibration 'profile', chart at {size}x{size}")
            quality = dict(profile.quality, chart_frame_px=[size, size],
                           chart_delta_e2000=chart.quality["chart_delta_e2000"])
            profile = profile.with_stage(colour=chart.colour, light=chart.light, quality=quality)
    except PhotofitError as exc:
        return str(exc)
    return profile


def measured_profile(sensor, shape):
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
    from .matrix import canonical_json

    if sensor.tone_curve == "response" and sensor.bit_depth != 32:
        raise PhotofitError("calibration 'profile': a sensor with the 'response' tone curve "
                            "needs a measured response curve (not given in the benchmark)")
    key = canonical_json({"sensor": sensor.to_dict(),
                          "size": [int(shape[1]), int(shape[0])]})
    profile = _cached_profile(key)
    if isinstance(profile, str):
        raise PhotofitError(profile)
    return profile


def profile_calibration(stored, sensor, clamp_radiance=False):
    """The ``profile`` calibration: :meth:`CalibrationProfile.apply` of
    :func:`measured_profile` (saturation 0.95, clipped regions grown by the profile's
    ``clip_margin_px``, :data:`CLIP_MARGIN_PX`).

    With ``clamp_radiance`` the pixels the renderer clamped are marked clipped too, found as
    :func:`known_sensor` finds them (on the known sensor's linear values), grown by the same
    margin.
    """
    from ..calibrate import grow_mask

    profile = measured_profile(sensor, stored.shape)
    linear, clipped = profile.apply(stored)
    if clamp_radiance:
        clamped = _renderer_clamped(sensor.linearize(stored)[0], sensor)
        clipped = clipped | grow_mask(clamped, profile.clip_margin_px)
    return linear, clipped


#: Calibrations between the stored values and the fit: name -> (stored, sensor, clamp) ->
#: (linear, clipped), the clipped regions already grown by :data:`CLIP_MARGIN_PX`.
CALIBRATIONS = {"known-sensor": known_sensor, "profile": profile_calibration}


def calibration_record(name):
    """What the results file's header says about a calibration (JSON-ready)."""
    if name == "profile":
        return {"name": name, "tone_curve": "the sensor's own, given",
                "frames": "dark frame, flat field (radiance 0.5), chart frame "
                          "(sphere_scene margin 2.0, scanline)",
                "chart_light": CHART_LIGHT, "chart_frame_min_size": CHART_FRAME_MIN_SIZE}
    return {"name": name}


def camera_scale(calibration, sensor):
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


def _truth_products(params, sensor):
    material = params["material"]
    light_colour = np.ones(3)  # the matrix's lights are white, I_i = I_a = 1
    colour = np.asarray(material["surface_colour"], float)
    tint = np.ones(3) if material["specular_tint"] == "white" else colour
    camera, matrix = camera_scale(params["calibration"], sensor)
    return {"diffuse": camera * (matrix @ (light_colour * material["kd"] * colour)),
            "ambient": camera * (matrix @ (light_colour * material["ka"] * colour)),
            "specular": camera * (matrix @ (light_colour * material["ks"] * tint))}


def _relative(fitted, truth):
    out = {}
    for channel, f, t in zip("rgb", fitted, truth, strict=True):
        out[channel] = float(f / t - 1.0) if t > 0 else None
    known = [abs(v) for v in out.values() if v is not None]
    out["max"] = max(known) if known else None
    return out


def _finite(value):
    return value if value is None or np.isfinite(value) else None


def _score(params, sensor, data, scene, linear, clipped, radiance, coverage):
    from ..report import psnr, rerender_phong

    truth = _truth_products(params, sensor)
    light = np.asarray(params["light"]["direction"], float)
    fitted = np.asarray(data["light"]["direction"], float)
    angle = float(np.degrees(np.arccos(np.clip(np.dot(fitted, light), -1.0, 1.0))))
    truth_model = "lambert" if params["material"]["ks"] == 0 else "phong"
    errors = {}
    for key, block in (("diffuse", "diffuse_rgb"), ("ambient", "ambient_rgb"),
                       ("specular", "specular_rgb")):
        if block in data:
            for channel, value in _relative(data[block]["value"], truth[key]).items():
                errors[f"{key}_{channel}"] = value
    if "shininess" in data and params["material"]["ks"] > 0:  # n means nothing without ks
        errors["shininess"] = float(data["shininess"]["value"] / params["material"]["shininess"]
                                    - 1.0)
    rendered, mask = rerender_phong(data, scene.mesh, scene.camera)
    inside = mask & (coverage >= 1.0) & ~clipped
    scale, matrix = camera_scale(params["calibration"], sensor)
    clean = scale * (radiance.astype(np.float64) @ matrix.T)
    metrics = {"model": data["model"], "model_correct": data["model"] == truth_model,
               "angle_error_deg": angle, "light_cone95_deg": data["light"]["cone95_deg"],
               "light_in_cone95": angle <= data["light"]["cone95_deg"],
               "rel_error": errors,
               "rerender_psnr_db": _finite(psnr(linear[inside], rendered[inside])),
               "rerender_clean_psnr_db": _finite(psnr(clean[inside], rendered[inside])),
               "pixels_used": data["metrics"]["pixels_used"],
               "pixels_saturated": data["metrics"].get("pixels_saturated", 0)}
    return metrics


def _fit_geometry(scene):
    if scene.geometry["kind"] == "sphere":
        return scene.geometry
    return {"kind": "mesh", "mesh": scene.mesh}


def run_case(case, benchmark):
    """Run one case; returns its result row (a JSON-ready dict, see the module docstring).

    A fit that fails (a :class:`~photofit.fit.FitResult` that tests false, or a
    :class:`PhotofitError` from the fitter or the calibration) is a row with ``success`` false
    and the message;
    any other exception is a bug or a broken set-up, and propagates.
    """
    from ..fit import fit

    params = case.params
    clock = time.perf_counter
    start = clock()
    synthetic = synthesise_case(case)
    scene, sensor, radiance, coverage = (synthetic.scene, synthetic.sensor, synthetic.radiance,
                                         synthetic.coverage)
    stored = capture_values(synthetic.pixels, sensor)
    synthesised = clock()
    calibrate = CALIBRATIONS[check_choice("calibration", params["calibration"], CALIBRATIONS)]
    try:
        linear, clipped = calibrate(stored, sensor,
                                    clamp_radiance=params["renderer"] == "pyrender-pbr")
    except PhotofitError as exc:  # the calibration frames could not be calibrated
        linear, message = None, str(exc)
    calibrated = clock()
    try:
        if linear is None:
            raise PhotofitError(message)
        result = fit(linear, scene.camera, _fit_geometry(scene), model=params["fit_model"],
                     clipped=clipped, clip=DEFAULT_CLIP.known_mask())  # grown once already
    except PhotofitError as exc:
        result = None
        message = str(exc)
    fitted = clock()
    row = {"record": "case", "benchmark": benchmark, "case_id": case.case_id,
           "case": dict(case.labels), "success": bool(result),
           "message": result.message if result is not None else message}
    if result:
        row["metrics"] = _score(params, sensor, result.data, scene, linear, clipped,
                                radiance, coverage)
    scored = clock()
    row["timing"] = {"render_s": synthetic.render_s, "render_cached": synthetic.cached,
                     "synthesise_s": synthesised - start, "calibrate_s": calibrated - synthesised,
                     "fit_s": fitted - calibrated, "score_s": scored - fitted,
                     "case_s": scored - start, "worker": os.getpid()}
    return row


def warm_up(renderers):
    """Load the numba kernels and open the OpenGL platform once in this process (a 48-pixel
    case per renderer); returns the seconds it took."""
    from .matrix import parse_definition

    start = time.perf_counter()
    tiny = parse_definition({"name": "warm-up", "settings": {"size": 48},
                             "axes": {"renderer": list(renderers)}}, "warm-up")
    for case in tiny.cases:
        run_case(case, "warm-up")
    _RENDERS.entries.clear()
    return time.perf_counter() - start
