"""Image files: one reader and one writer that hide OpenCV's BGR order and codec gaps.

Inside photofit an image is float32, shape (H, W, 3), RGB. On disk:

===========  ==========================  ==============================================
suffix       bit depth                   values
===========  ==========================  ==============================================
.png         8 (default) or 16           8-bit: sRGB-encoded; 16-bit: linear by default
.tga         8 (read only, via Pillow)   as stored
.jpg .jpeg   8                           sRGB-encoded
.tif .tiff   16                          linear by default
.exr         32-bit float (``openexr``)  linear, unclipped
.dng .cr2 …  16 (read only, via rawpy)   linear, camera colour (see :mod:`.raw`)
===========  ==========================  ==============================================

OpenCV's PyPI wheel has no EXR codec, so EXR goes through the ``openexr`` package.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import warnings
import zlib
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from ..calibrate.tone import TONE_CURVES, encode
from ..errors import PhotofitError, check_choice
from .codec import encode_pixels
from .files import atomic_output, check_output_path, write_bytes
from .raw import is_raw, raw_size, read_raw

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from numpy.typing import ArrayLike

__all__ = [
    "IMAGE_WRITE_SUFFIXES",
    "DEFAULT_MAX_PIXELS",
    "set_max_pixels",
    "max_pixels",
    "image_size",
    "write_image",
    "write_pixels",
    "read_image",
    "read_stored",
    "StoredImage",
    "read_mask",
]

#: Images claiming more pixels than this are refused before decoding (``photofit --max-pixels``).
DEFAULT_MAX_PIXELS = 100_000_000
_limits = {"max_pixels": DEFAULT_MAX_PIXELS}


def set_max_pixels(count: int) -> None:
    """Set the largest image (width x height) :func:`read_image` will decode."""
    if int(count) != count or count < 1:
        raise PhotofitError(f"max_pixels: must be a whole number >= 1, got {count}")
    _limits["max_pixels"] = int(count)


def max_pixels() -> int:
    """The largest image (width x height) photofit decodes now (:func:`set_max_pixels`)."""
    return _limits["max_pixels"]


def _png_size(path: str) -> tuple[int, int] | None:
    """(width, height) of a PNG with a sound header (signature, IHDR, its CRC) within the pixel
    limit, read here; None otherwise: Pillow then reads it and words its errors (Pillow's PNG
    plugin is 14 ms of CPU to import, on the path of every ``photofit fit`` of a PNG)."""
    try:
        with open(path, "rb") as file:
            head = file.read(33)
    except OSError:
        return None
    if len(head) < 33 or head[:16] != b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR":
        return None
    width, height = int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    sound = zlib.crc32(head[12:29]) == int.from_bytes(head[29:33], "big")
    return (width, height) if sound and 0 < width * height <= _limits["max_pixels"] else None


def image_size(path: str | os.PathLike[str]) -> tuple[int, int]:
    """(width, height) from the file's header, without decoding the pixels."""
    path = os.fspath(path)
    if _suffix(path) == ".png" and (size := _png_size(path)) is not None:
        return size
    from PIL import Image, UnidentifiedImageError  # start-up cost: Pillow, only for TGA files

    if is_raw(path):
        return raw_size(path)
    if _suffix(path) == ".exr":
        import OpenEXR  # start-up cost: OpenEXR, only for .exr files

        try:
            with OpenEXR.File(path, header_only=True) as exr:
                (x0, y0), (x1, y1) = exr.header()["dataWindow"]
        except Exception as exc:
            raise PhotofitError(f"{path}: not a readable EXR file ({exc})") from None
        return int(x1 - x0 + 1), int(y1 - y0 + 1)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as header:
                return header.size
    except Image.DecompressionBombError:
        # Pillow refuses above twice its own limit before telling the size: that is enough
        # Pillow raises it only with a limit set: MAX_IMAGE_PIXELS is not None here
        claimed = 2 * Image.MAX_IMAGE_PIXELS  # type: ignore[operator]
        if claimed <= _limits["max_pixels"]:
            raise PhotofitError(
                f"{path}: claims more than {claimed:,} pixels, more than photofit can decode"
            ) from None
        raise PhotofitError(
            f"{path}: claims more than {claimed:,} pixels, more than the limit "
            f"of {_limits['max_pixels']:,} (max_pixels)"
        ) from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError):
        raise PhotofitError(
            f"{path}: not an image file photofit can read (truncated or of an unknown type)"
        ) from None


#: Suffix -> (allowed bit depths, default bit depth).
IMAGE_WRITE_SUFFIXES = {
    ".png": ((8, 16), 8),
    ".jpg": ((8,), 8),
    ".jpeg": ((8,), 8),
    ".tif": ((16,), 16),
    ".tiff": ((16,), 16),
    ".exr": ((32,), 32),
}


def _suffix(path):
    return os.path.splitext(os.fspath(path))[1].lower()


#: The most pixels one byte of a PNG or JPEG file can hold: deflate expands at most about
#: 1,032 times and a grey 8-bit PNG has a byte a pixel; a JPEG's uniform 8x8 block takes at
#: least a few bits. A file claiming more (a 629-byte JPEG whose header says 9999x9999) is
#: truncated or a decompression bomb, and is refused before OpenCV allocates for it.
MAX_PIXELS_PER_BYTE = 1100


_SILENCE_LOCK = threading.Lock()
_silence: dict[str, Any] = {"depth": 0, "saved": None, "devnull": None}


@contextlib.contextmanager
def library_output_silenced() -> Iterator[None]:
    """File descriptor 2 sent to /dev/null while a C library decodes (libpng, libjpeg, LibRaw
    and OpenEXR write their warnings straight to it): photofit's own error is then the only
    line on stderr, and it says what matters.

    Safe across threads (a set's images are decoded by a thread pool): the first thread in
    saves the real stderr and redirects it, the last one out restores it. (Each thread saving
    its own copy would let one save the /dev/null another had put there, and restore it for
    good: a later error message would then vanish.)
    """
    with _SILENCE_LOCK:
        if _silence["depth"] == 0:
            try:
                sys.stderr.flush()
                saved = os.dup(2)
            except (OSError, ValueError):  # no usable stderr: nothing to protect
                saved = None
            if saved is not None:
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, 2)
                _silence.update(saved=saved, devnull=devnull)
        _silence["depth"] += 1
    try:
        yield
    finally:
        with _SILENCE_LOCK:
            _silence["depth"] -= 1
            if _silence["depth"] == 0 and _silence["saved"] is not None:
                os.dup2(_silence["saved"], 2)
                os.close(_silence["saved"])
                os.close(_silence["devnull"])
                _silence.update(saved=None, devnull=None)


def _check_claim(path, width, height):
    """Refuse a compressed file whose header claims far more pixels than its bytes can hold."""
    if _suffix(path) not in (".png", ".jpg", ".jpeg"):
        return
    size = os.path.getsize(path)
    if width * height > MAX_PIXELS_PER_BYTE * size:
        raise PhotofitError(
            f"{path}: the header claims {width}x{height} pixels but the file has "
            f"only {size:,} bytes (truncated, or a decompression bomb)"
        )


def write_image(
    path: str | os.PathLike[str],
    image: ArrayLike,
    *,
    bit_depth: int | None = None,
    encoding: str | None = None,
    jpeg_quality: int = 95,
    force: bool = False,
) -> None:
    """Write a linear RGB image.

    Parameters
    ----------
    path : str or os.PathLike
        Output file; its suffix picks the format (see the module docstring).
    image : (H, W, 3) array_like
        Linear RGB values (1.0 is the sensor's white).
    bit_depth : int, optional
        8 or 16 for PNG; the format's default otherwise.
    encoding : {"srgb", "gamma", "linear"}, optional
        Tone curve applied before quantisation; sRGB for 8-bit files, linear for 16-bit and EXR
        by default. EXR is always linear.
    jpeg_quality : int
        0..100, for JPEG.
    force : bool
        Replace an existing file.
    """

    path = check_output_path(path, force)
    suffix = _suffix(path)
    if suffix not in IMAGE_WRITE_SUFFIXES:
        raise PhotofitError(
            f"{path}: cannot write this image type (valid: {', '.join(IMAGE_WRITE_SUFFIXES)})"
        )
    depths, default_depth = IMAGE_WRITE_SUFFIXES[suffix]
    bit_depth = default_depth if bit_depth is None else int(bit_depth)
    if bit_depth not in depths:
        raise PhotofitError(
            f"{path}: bit depth {bit_depth} is not available for {suffix} "
            f"(valid: {', '.join(map(str, depths))})"
        )
    if encoding is None:
        encoding = "srgb" if bit_depth == 8 else "linear"
    check_choice("encoding", encoding, TONE_CURVES)
    if suffix == ".exr" and encoding != "linear":
        raise PhotofitError(f"{path}: EXR files hold linear values (encoding must be linear)")
    image = np.asarray(image, dtype=np.float32)
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] == 0 or image.shape[1] == 0:
        raise PhotofitError(f"{path}: image must have shape (H, W, 3), got {image.shape}")
    if not np.all(np.isfinite(image)):
        raise PhotofitError(f"{path}: image has NaN or infinite values")

    if suffix == ".exr":
        with atomic_output(path, force) as temporary:
            _write_exr(temporary, image, path)
        return
    top = 2**bit_depth - 1
    coded = np.rint(encode(image, encoding) * top).astype(np.uint8 if bit_depth == 8 else np.uint16)
    write_pixels(path, coded, jpeg_quality if suffix in (".jpg", ".jpeg") else None, force)


def write_pixels(
    path: str | os.PathLike[str],
    pixels: np.ndarray,
    jpeg_quality: int | None = None,
    force: bool = False,
) -> None:
    """Write integer pixels as they are: (H, W) grey or (H, W, 3) RGB, uint8 or uint16.

    No tone curve is applied (``write_image`` applies one, then calls this). Atomic, and never
    over an existing file without ``force``.
    """
    # encoded in memory and written by photofit: OpenCV's imwrite can report success on a
    # full disk and leave an undecodable file
    encoded = encode_pixels(pixels, _suffix(path), jpeg_quality, where=str(path))
    with atomic_output(path, force) as temporary:
        write_bytes(temporary, encoded)


def _write_exr(path, image, where=None):
    import OpenEXR  # start-up cost: OpenEXR, only for .exr files

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    try:
        with OpenEXR.File(header, {"RGB": np.ascontiguousarray(image)}) as exr:
            exr.write(path)
    except RuntimeError as exc:  # OpenEXR's error for a full disk, an unwritable file
        raise PhotofitError(f"{where or path}: could not write the EXR file ({exc})") from None


def read_image(
    path: str | os.PathLike[str], pixels: np.ndarray | None = None
) -> tuple[np.ndarray, int]:
    """Read an image file as float32 (H, W, 3) RGB values in [0, 1] (EXR: as stored).

    Values are returned as stored (sRGB-encoded files stay encoded); undoing the tone curve is
    calibration's job. Grey images are repeated to three channels; an alpha channel is dropped.

    Parameters
    ----------
    path : str or os.PathLike
    pixels : (P,) int array, optional
        Flat indices (``row * width + column``) of the only pixels wanted: their (P, 3) values
        are returned, the same numbers as ``read_image(path)[0].reshape(-1, 3)[pixels]``
        (see :func:`read_stored`).

    Returns
    -------
    image : (H, W, 3) float32, or (P, 3) with ``pixels``
    bit_depth : int
        8, 16 or 32 (float); 16 for camera RAW files, which are linear.
    """
    stored = read_stored(path)
    return stored.values(pixels), stored.bit_depth


class StoredImage:
    """A decoded image as the file stores it: RGB order, (H, W, 3) of its own sample type.

    :meth:`values` converts to float32 in [0, 1], :math:`v = s / (2^b - 1)` for a stored
    integer :math:`s` of :math:`b` bits (float files as stored). The conversion works sample by
    sample, so converting only the pixels a caller keeps (a light set's sampled sphere pixels)
    gives exactly the values the whole frame would have there, without converting the frame.
    """

    __slots__ = ("data", "bit_depth", "levels")

    def __init__(self, data: np.ndarray, bit_depth: int, levels: int | None) -> None:
        self.data, self.bit_depth, self.levels = data, bit_depth, levels

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width)."""
        return self.data.shape[:2]

    def values(self, pixels: np.ndarray | None = None) -> np.ndarray:
        """float32 (H, W, 3), or (P, 3) at the flat pixel indices ``pixels``."""
        data = self.data if pixels is None else self.data.reshape(-1, 3)[pixels]
        if self.levels is not None:  # an integer sample type: s / (2^b - 1), in float32
            data = data.astype(np.float32) / self.levels
        return np.ascontiguousarray(data, dtype=np.float32)


def read_stored(path: str | os.PathLike[str], fast_png: bool = False) -> StoredImage:
    """Decode an image file into a :class:`StoredImage` (checks of :func:`read_image`).

    ``fast_png`` decodes a PNG with :func:`photofit.io.png.decode_png` (libdeflate, where it
    is installed: the same array in 0.6x OpenCV's CPU), else OpenCV; it imports numba, so
    only a reader that loads numba anyway asks for it (a light set's).
    """
    import cv2  # start-up cost: OpenCV, only when a file is decoded

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise PhotofitError(f"{path}: no such file")
    if os.path.getsize(path) == 0:
        raise PhotofitError(f"{path}: the file is empty")
    width, height = image_size(path)
    if width * height > _limits["max_pixels"]:
        raise PhotofitError(
            f"{path}: claims {width}x{height} pixels, more than the limit of "
            f"{_limits['max_pixels']:,} (max_pixels)"
        )
    _check_claim(path, width, height)
    if width < 2 or height < 2:
        raise PhotofitError(f"{path}: image of {width}x{height} pixels is too small")

    levels = None  # float data (values as they are) unless the decoder gives integers
    if is_raw(path):  # linear counts over the white level; 16 bits as LibRaw develops them
        with library_output_silenced():
            data, bit_depth = read_raw(path)[0], 16
    elif _suffix(path) == ".exr":
        with library_output_silenced():
            data = _read_exr(path)
        bit_depth = 32
    elif _suffix(path) == ".tga":  # OpenCV has no TGA codec; Pillow has
        data, bit_depth = _read_tga(path), 8
    else:
        decoded = None
        if fast_png and _suffix(path) == ".png":
            from .png import decode_png  # start-up cost: numba, only for a light set's PNGs

            decoded = decode_png(path)
        if decoded is None:  # every other file, and every PNG the fast path leaves to OpenCV
            with library_output_silenced():
                decoded = cv2.imread(path, cv2.IMREAD_UNCHANGED)
        if decoded is None:
            raise PhotofitError(f"{path}: not an image OpenCV can decode (truncated or unknown)")
        data = decoded
        if data.dtype == np.uint8:
            bit_depth = 8
        elif data.dtype == np.uint16:
            bit_depth = 16
        else:
            raise PhotofitError(f"{path}: unsupported sample type {data.dtype}")
        levels = 2**bit_depth - 1
        if data.ndim == 3 and data.shape[2] >= 3:
            data = data[..., 2::-1]  # OpenCV's BGR(A) -> RGB
    if data.ndim == 3 and data.shape[2] in (1, 2):  # grey, grey + alpha
        data = data[..., 0]
    if data.ndim == 2:
        data = np.repeat(data[..., None], 3, axis=2)
    if data.ndim != 3 or data.shape[2] not in (3, 4):
        raise PhotofitError(f"{path}: expected a grey, RGB or RGBA image, got shape {data.shape}")
    if levels is None and not np.all(np.isfinite(data[..., :3])):  # integers are finite
        raise PhotofitError(f"{path}: the image has NaN or infinite values")
    return StoredImage(data[..., :3], bit_depth, levels)


def read_mask(path: str | os.PathLike[str]) -> np.ndarray:
    """A mask image (white = inside) as an (H, W) bool array, through :func:`read_image`."""
    image, _ = read_image(path)
    mask = image.max(axis=2) > 0.5
    if not mask.any():
        raise PhotofitError(f"{path}: the mask is empty (no white pixels)")
    return mask


def _read_tga(path):
    from PIL import Image, UnidentifiedImageError  # start-up cost: Pillow, only for TGA files

    try:
        with Image.open(path) as tga:
            rgb = np.asarray(tga.convert("RGB"))
    except (UnidentifiedImageError, OSError) as exc:
        raise PhotofitError(f"{path}: not a readable TGA file ({exc})") from None
    return rgb.astype(np.float32) / 255.0


def _read_exr(path):
    import OpenEXR  # start-up cost: OpenEXR, only for .exr files

    try:
        with OpenEXR.File(path) as exr:
            channels = exr.channels()
            if "RGB" in channels:
                return np.asarray(channels["RGB"].pixels, np.float32)
            if "RGBA" in channels:
                return np.asarray(channels["RGBA"].pixels, np.float32)
            if all(c in channels for c in "RGB"):
                return np.stack([channels[c].pixels for c in "RGB"], -1).astype(np.float32)
            if "Y" in channels:
                return np.asarray(channels["Y"].pixels, np.float32)
    except Exception as exc:
        raise PhotofitError(f"{path}: not a readable EXR file ({exc})") from None
    raise PhotofitError(f"{path}: EXR file has no R, G, B or Y channels")
