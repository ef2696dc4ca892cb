r"""A camera as a real one: optics, sensor and image processing, applied to linear radiance.

The stages, in order (each recorded in the capture's sidecar), for linear scene RGB :math:`x`:

1. **exposure** :math:`e` and **vignetting**: :math:`x \leftarrow e\,g_v(r)\,x` with the radial
   gain :math:`g_v(r) = 1 - v\,r^2` (:math:`r` the distance from the image centre over the
   half diagonal, 1 at the corners; :math:`v` = ``vignetting``, the fall-off at the corners,
   up to 0.5);
2. **colour mixing** by the 3x3 matrix :math:`M` (the camera's own primaries), then the per-channel
   **gains** :math:`g` (a white-balance error): :math:`x \leftarrow g \odot (M x)`;
3. **noise** (Poisson-Gaussian): with a full well of :math:`F` electrons and a read noise of
   :math:`\sigma` electrons, :math:`x \leftarrow \mathrm{Poisson}(F x)/F + \mathcal{N}(0,
   (\sigma/F)^2)`, so :math:`\mathrm{Var}[x] = x/F + (\sigma/F)^2`;
4. **black level** :math:`b` and **saturation**: :math:`d = \mathrm{clip}(b + x, 0, 1)`; pixels
   at 1 are saturated;
5. **tone curve**: sRGB, a gamma, a camera-like ``response`` curve, or linear (see
   :data:`SENSOR_TONE_CURVES`);
6. **quantisation** to 8 or 16 bits, and optionally **JPEG** at a chosen quality (the caller
   writes the file).

Randomness comes only from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..calibrate.tone import decode, encode
from ..calibrate.vignetting import radial_distance2
from ..errors import PhotofitError, check_choice

__all__ = ["SENSOR_TONE_CURVES", "Sensor", "response_encode", "response_decode", "vignetting_gain"]

#: Tone curves a synthetic sensor can apply.
SENSOR_TONE_CURVES = ("srgb", "gamma", "response", "linear")


def response_encode(x: ArrayLike, strength: float = 4.0) -> np.ndarray:
    r"""A camera-like response with a shoulder: :math:`f(y) = (1 + a)\,y / (y + a)`, y = x^(1/2.2).

    Monotone, :math:`f(0) = 0`, :math:`f(1) = 1`, with a shoulder controlled by
    :math:`a` = ``1 / strength``. Stands in for a measured camera response curve.
    """
    a = 1.0 / strength
    y = encode(x, "gamma", 2.2)
    return (1.0 + a) * y / (y + a)


def response_decode(e: ArrayLike, strength: float = 4.0) -> np.ndarray:
    """Inverse of :func:`response_encode`."""
    a = 1.0 / strength
    e = np.clip(np.asarray(e, np.float64), 0.0, 1.0)
    y = a * e / (1.0 + a - e)
    return decode(y, "gamma", 2.2)


def vignetting_gain(height: int, width: int, falloff: float) -> np.ndarray:
    """Radial gain :math:`1 - v r^2`, r the distance from the image centre over the half
    diagonal (0 at the centre, 1 at the corners)."""
    return 1.0 - falloff * radial_distance2((height, width))


@dataclass(frozen=True)
class Sensor:
    """Parameters of the synthetic camera (defaults: an ideal linear float camera).

    Parameters
    ----------
    exposure : float
        Scale of the scene radiance (> 0).
    gains : (3,) sequence of float
        Per-channel gains (white-balance error), > 0.
    colour_matrix : (3, 3) nested sequence
        Camera colour mixing; identity by default.
    vignetting : float
        Fall-off at the corners, 0 to 0.5.
    full_well : float or None
        Electrons at saturation; None turns noise off.
    read_noise : float
        Read noise in electrons (standard deviation).
    black_level : float
        Offset added before clipping, as a fraction of the range (0 to 0.5).
    tone_curve : {"srgb", "gamma", "response", "linear"}
    gamma : float
        Used by the "gamma" tone curve.
    bit_depth : {8, 16, 32}
        32 keeps float values (no quantisation; EXR).
    jpeg_quality : int or None
        Write a JPEG at this quality (8-bit only); None for a PNG.
    """

    exposure: float = 1.0
    gains: tuple = (1.0, 1.0, 1.0)
    colour_matrix: tuple = field(default=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)))
    vignetting: float = 0.0
    full_well: float | None = None
    read_noise: float = 0.0
    black_level: float = 0.0
    tone_curve: str = "linear"
    gamma: float = 2.2
    bit_depth: int = 32
    jpeg_quality: int | None = None

    def validate(self) -> Sensor:
        """Raise :class:`PhotofitError` naming the first parameter out of range."""

        def check(name, ok):
            if not ok:
                raise PhotofitError(f"sensor {name}: out of range ({getattr(self, name)!r})")

        check("exposure", np.isfinite(self.exposure) and self.exposure > 0)
        gains = np.asarray(self.gains, float)
        check("gains", gains.shape == (3,) and np.all(np.isfinite(gains)) and np.all(gains > 0))
        matrix = np.asarray(self.colour_matrix, float)
        check("colour_matrix", matrix.shape == (3, 3) and np.all(np.isfinite(matrix)))
        check("vignetting", 0.0 <= self.vignetting <= 0.5)
        check(
            "full_well",
            self.full_well is None or (np.isfinite(self.full_well) and self.full_well >= 1),
        )
        check("read_noise", np.isfinite(self.read_noise) and self.read_noise >= 0)
        check("black_level", 0.0 <= self.black_level <= 0.5)
        check(
            "jpeg_quality",
            self.jpeg_quality is None
            or (int(self.jpeg_quality) == self.jpeg_quality and 1 <= self.jpeg_quality <= 100),
        )
        check_choice("sensor tone_curve", self.tone_curve, SENSOR_TONE_CURVES)
        check("gamma", np.isfinite(self.gamma) and self.gamma > 0)
        check("bit_depth", self.bit_depth in (8, 16, 32))
        check(
            "jpeg_quality",
            self.jpeg_quality is None or (self.bit_depth == 8 and 1 <= self.jpeg_quality <= 100),
        )
        check("tone_curve", not (self.bit_depth == 32 and self.tone_curve != "linear"))
        return self

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (stable field names)."""
        data = asdict(self)
        data["gains"] = [float(g) for g in self.gains]
        data["colour_matrix"] = [[float(v) for v in row] for row in self.colour_matrix]
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Sensor:
        data = dict(data)
        data["gains"] = tuple(data.get("gains", (1.0, 1.0, 1.0)))
        if "colour_matrix" in data:
            data["colour_matrix"] = tuple(tuple(row) for row in data["colour_matrix"])
        return cls(**data).validate()

    # ---- the pipeline ----------------------------------------------------------------------

    def expose(self, radiance: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Stages 1-4: linear radiance (H, W, 3) -> sensor values d in [0, 1] (float64)."""
        self.validate()
        x = np.asarray(radiance, np.float64) * self.exposure
        if self.vignetting:
            x = x * vignetting_gain(x.shape[0], x.shape[1], self.vignetting)[..., None]
        x = x @ np.asarray(self.colour_matrix, float).T
        x = x * np.asarray(self.gains, float)
        if self.full_well is not None:
            electrons = rng.poisson(np.clip(x, 0.0, None) * self.full_well)
            x = electrons / self.full_well
            if self.read_noise:
                x = x + rng.normal(0.0, self.read_noise / self.full_well, size=x.shape)
        if self.bit_depth == 32:
            return x + self.black_level  # float captures keep values above 1
        return np.clip(self.black_level + x, 0.0, 1.0)

    def encode(self, values: ArrayLike) -> np.ndarray:
        """Stage 5: the tone curve."""
        if self.tone_curve == "response":
            return response_encode(values)
        return encode(values, self.tone_curve, self.gamma)

    def decode(self, encoded: ArrayLike) -> np.ndarray:
        """Inverse of :meth:`encode` (for tests and for the benchmark's known-sensor runs)."""
        if self.tone_curve == "response":
            return response_decode(encoded)
        return decode(encoded, self.tone_curve, self.gamma)

    def linearize(
        self, stored: np.ndarray, saturation: float = 0.99
    ) -> tuple[np.ndarray, np.ndarray]:
        """Undo the known sensor on stored values in [0, 1] (for benchmarks with known truth).

        Decodes the tone curve, subtracts the black level and divides out the vignetting (not
        the gains or the colour matrix: those stay in the identifiable products). Returns the
        linear values and the mask of pixels clipped in any channel.
        """
        stored = np.asarray(stored, np.float64)
        clipped = (
            np.any(stored >= saturation, axis=-1)
            if self.bit_depth != 32
            else np.zeros(stored.shape[:-1], bool)
        )
        values = stored if self.bit_depth == 32 else self.decode(stored)
        values = values - self.black_level
        if self.vignetting:
            values = (
                values
                / vignetting_gain(stored.shape[0], stored.shape[1], self.vignetting)[..., None]
            )
        return values, clipped

    def quantise(self, encoded: ArrayLike) -> np.ndarray:
        """Stage 6: integer codes (uint8 / uint16), or float32 for bit_depth 32."""
        if self.bit_depth == 32:
            return np.asarray(encoded, np.float32)
        top = 2**self.bit_depth - 1
        dtype = np.uint8 if self.bit_depth == 8 else np.uint16
        return np.rint(np.clip(encoded, 0.0, 1.0) * top).astype(dtype)

    def capture(self, radiance: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """All stages: radiance -> stored pixel values (uint8, uint16 or float32), (H, W, 3)."""
        sensor_values = self.expose(radiance, rng)
        if self.bit_depth == 32:
            return self.quantise(sensor_values)
        return self.quantise(self.encode(sensor_values))
