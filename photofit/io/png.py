r"""A fast path for the PNG files light sets are made of: inflate with libdeflate, unfilter.

A 612x512 16-bit RGB PNG of noisy sphere shading takes OpenCV (libpng over zlib 1.2) about
17.6 CPU-ms to decode, 15 of them in zlib's inflate; libdeflate inflates the same stream in
6.2 ms. :func:`decode_png` reads the file's chunks itself, checks each one's CRC-32, inflates
the image data with libdeflate (through ``ctypes``, which releases the GIL, so a set's thread
pool decodes on every core) and undoes PNG's five row filters in a numba loop:

.. math::

    x_i = f_i + \begin{cases} 0 & \text{None}\\ a & \text{Sub}\\ b & \text{Up}\\
    \lfloor (a + b)/2 \rfloor & \text{Average}\\ \operatorname{paeth}(a, b, c) & \text{Paeth}
    \end{cases} \pmod{256},

with a, b, c the decoded bytes to the left (one pixel back), above, and above-left. The result
is the array ``cv2.imread(path, cv2.IMREAD_UNCHANGED)`` gives (BGR(A) order, uint8 or
big-endian-swapped uint16; a test compares them byte for byte).

Only the common case is decoded here: 8- or 16-bit grey, RGB or RGBA, not interlaced, with no
chunk that changes what OpenCV returns (a palette, transparency, significant bits, EXIF).
Anything else, a file that does not parse or whose CRC or data is wrong, or a machine without
``libdeflate.so.0``, gives None, and the caller decodes with OpenCV as before (its messages
for bad files stay the same).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import struct
import zlib

import numpy as np
from numba import njit

__all__ = ["decode_png", "available"]

_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: Chunks that do not change OpenCV's decoded array (text, times, colour-space tags).
_IGNORED = {b"tEXt", b"zTXt", b"iTXt", b"pHYs", b"tIME", b"gAMA", b"cHRM", b"sRGB", b"iCCP"}
_CHANNELS = {0: 1, 2: 3, 6: 4}  # PNG colour type -> samples per pixel
_library: list = []


def _libdeflate():
    """libdeflate through ctypes, or None where it is not installed (loaded once)."""
    if not _library:
        name = ctypes.util.find_library("deflate") or "libdeflate.so.0"
        try:
            lib = ctypes.CDLL(name)
            lib.libdeflate_alloc_decompressor.restype = ctypes.c_void_p
            lib.libdeflate_free_decompressor.argtypes = [ctypes.c_void_p]
            lib.libdeflate_zlib_decompress.argtypes = [
                ctypes.c_void_p,
                ctypes.c_char_p,
                ctypes.c_size_t,
                ctypes.c_void_p,
                ctypes.c_size_t,
                ctypes.c_void_p,
            ]
            lib.libdeflate_zlib_decompress.restype = ctypes.c_int
        except (OSError, AttributeError):
            lib = None
        _library.append(lib)
    return _library[0]


def available() -> bool:
    """Whether the fast path can run here (libdeflate is installed)."""
    return _libdeflate() is not None


@njit(cache=True, nogil=True)
def _unfilter(raw, height, stride, bpp, out):
    """Undo the row filters of ``raw`` ((height, 1 + stride) uint8) into ``out``; False on
    an unknown filter type. One loop per row and filter (a row's type is its first byte);
    the row above the first is zeros, as are the bytes left of a row's first pixel."""
    for y in range(height):
        kind = raw[y, 0]
        if kind > 4:
            return False
        up = max(y - 1, 0)
        first = y == 0
        for i in range(stride):
            x = np.int32(raw[y, 1 + i])
            a = np.int32(out[y, i - bpp]) if i >= bpp else 0
            if kind == 1:
                x += a
            elif kind >= 2:
                b = 0 if first else np.int32(out[up, i])
                if kind == 2:
                    x += b
                elif kind == 3:
                    x += (a + b) >> 1
                else:
                    c = np.int32(out[up, i - bpp]) if (i >= bpp and not first) else 0
                    pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                    if pa <= pb and pa <= pc:
                        x += a
                    elif pb <= pc:
                        x += b
                    else:
                        x += c
            out[y, i] = np.uint8(x & 255)
    return True


def _chunks(data):
    """(type, body) of each chunk up to IEND, or None where the file does not parse or a CRC
    is wrong."""
    if not data.startswith(_SIGNATURE):
        return None
    chunks, pos = [], len(_SIGNATURE)
    while pos + 12 <= len(data):
        (length,) = struct.unpack_from(">I", data, pos)
        kind = data[pos + 4 : pos + 8]
        end = pos + 8 + length
        if end + 4 > len(data):
            return None
        body = memoryview(data)[pos + 8 : end]
        (crc,) = struct.unpack_from(">I", data, end)
        if zlib.crc32(body, zlib.crc32(kind)) != crc:
            return None
        chunks.append((kind, body))
        if kind == b"IEND":
            return chunks
        pos = end + 4
    return None


def decode_png(path: str) -> np.ndarray | None:
    """The array OpenCV's ``imread(path, IMREAD_UNCHANGED)`` gives, or None (module docstring).

    Returns
    -------
    (H, W) or (H, W, 3 | 4) uint8 or uint16 array in BGR(A) order, or None
    """
    lib = _libdeflate()
    if lib is None:
        return None
    try:
        with open(path, "rb") as handle:
            data = handle.read()
    except OSError:  # OpenCV's turn (and its message)
        return None
    chunks = _chunks(data)
    if not chunks or chunks[0][0] != b"IHDR" or len(chunks[0][1]) != 13:
        return None
    width, height, depth, colour, method, filtering, interlace = struct.unpack(
        ">IIBBBBB", chunks[0][1]
    )
    if (
        depth not in (8, 16)
        or colour not in _CHANNELS
        or (method, filtering, interlace) != (0, 0, 0)
        or width == 0
        or height == 0
    ):
        return None
    kinds = [kind for kind, _ in chunks[1:-1]]
    if not all(kind == b"IDAT" or kind in _IGNORED for kind in kinds) or b"IDAT" not in kinds:
        return None
    channels = _CHANNELS[colour]
    bpp = channels * depth // 8
    stride = width * bpp
    size = height * (1 + stride)
    stream = b"".join(bytes(body) for kind, body in chunks if kind == b"IDAT")
    raw = np.empty((height, 1 + stride), np.uint8)
    decompressor = lib.libdeflate_alloc_decompressor()
    if not decompressor:
        return None
    try:  # the exact size or nothing (libdeflate: 0 is success, without trailing bytes)
        status = lib.libdeflate_zlib_decompress(
            decompressor, stream, len(stream), raw.ctypes.data, size, None
        )
    finally:
        lib.libdeflate_free_decompressor(decompressor)
    if status != 0:
        return None
    out = np.empty((height, stride), np.uint8)
    if not _unfilter(raw, height, stride, bpp, out):
        return None
    samples = out.view(">u2").astype(np.uint16) if depth == 16 else out
    image = samples.reshape(height, width, channels)
    if channels == 1:
        return image[..., 0]
    return image[..., ::-1] if channels == 3 else image[..., [2, 1, 0, 3]]
