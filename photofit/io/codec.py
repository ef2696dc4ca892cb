"""In-memory image codecs: integer pixels to a file format's bytes and back, in RGB order.

OpenCV's codecs work in BGR order; these two functions hide it, as :mod:`photofit.io.images`
does for files. The benchmark's JPEG sensors go through :func:`round_trip` (a capture stored as
a JPEG, without writing one), so its pixels are those a written and re-read JPEG of the same
quality holds: :func:`photofit.io.images.write_pixels` encodes with the same OpenCV call and
parameters, and :func:`photofit.io.images.read_image` decodes with ``IMREAD_UNCHANGED``.
"""

from __future__ import annotations

import numpy as np

from ..errors import PhotofitError

__all__ = ["decode_pixels", "encode_pixels", "round_trip"]


def encode_pixels(
    pixels: np.ndarray, suffix: str = ".jpg", jpeg_quality: int | None = None, where: str = "pixels"
) -> bytes:
    """The bytes of a file of format ``suffix`` (``".jpg"``, ``".png"``, ...) holding ``pixels``.

    Parameters
    ----------
    pixels : (H, W) or (H, W, 3) uint8 or uint16 array
        RGB (or grey) integer samples, stored as they are (no tone curve).
    suffix : str
        The format, as a file suffix.
    jpeg_quality : int, optional
        0..100, for JPEG (OpenCV's default, 95, when None).
    where : str
        Names the pixels in error messages.
    """
    import cv2  # start-up cost: OpenCV only when something is encoded

    pixels = np.asarray(pixels)
    if pixels.dtype not in (np.uint8, np.uint16) or pixels.ndim not in (2, 3):
        raise PhotofitError(
            f"{where}: pixels must be uint8/uint16 (H, W) or (H, W, 3), got "
            f"{pixels.dtype} {pixels.shape}"
        )
    bgr = np.ascontiguousarray(pixels[..., ::-1] if pixels.ndim == 3 else pixels)
    params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)] if jpeg_quality else []
    ok, encoded = cv2.imencode(suffix if suffix != ".tiff" else ".tif", bgr, params)
    if not ok:
        raise PhotofitError(f"{where}: OpenCV could not encode the image as {suffix}")
    return encoded.tobytes()


def decode_pixels(data: bytes, where: str = "pixels") -> np.ndarray:
    """The samples of an encoded image, as stored: (H, W) grey or (H, W, 3) RGB, its own dtype.

    The inverse of :func:`encode_pixels` (exact for lossless formats).
    """
    import cv2  # start-up cost, as above

    decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if decoded is None:
        raise PhotofitError(f"{where}: not an image OpenCV can decode")
    if decoded.ndim == 3 and decoded.shape[2] >= 3:
        decoded = decoded[..., 2::-1]  # BGR(A) -> RGB
    return decoded


def round_trip(pixels: np.ndarray, jpeg_quality: int, where: str = "pixels") -> np.ndarray:
    """``pixels`` stored as a JPEG of quality ``jpeg_quality`` and decoded again, in memory."""
    return decode_pixels(encode_pixels(pixels, ".jpg", jpeg_quality, where), where)
