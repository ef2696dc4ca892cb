"""photofit.io.png: the libdeflate fast path gives OpenCV's arrays, byte for byte, or None."""

import zlib

import cv2
import numpy as np
import pytest
from PIL import Image

from photofit.io.images import read_image, read_stored
from photofit.io.png import available, decode_png

needs_libdeflate = pytest.mark.skipif(not available(), reason="libdeflate.so.0 not installed")


def _images(rng):
    """Noise and smooth shading, 8 and 16 bits, grey, RGB and RGBA (37x53: odd strides)."""
    rows, cols = np.mgrid[0:37, 0:53]
    smooth = (np.sin(cols / 7.0) * np.cos(rows / 5.0))[..., None] * [1.0, 0.7, 0.4] + 1.0
    for top, dtype in ((255, np.uint8), (65535, np.uint16)):
        for base in (rng.integers(0, top + 1, (37, 53, 3)), np.round(smooth / 2 * top)):
            rgb = base.astype(dtype)
            yield rgb[..., 0]
            yield rgb
            yield np.dstack([rgb, rgb[..., :1]])


@needs_libdeflate
def test_every_filter_and_layout_decodes_as_opencv_does(tmp_path):
    rng = np.random.default_rng(3)
    paths = []
    for k, image in enumerate(_images(rng)):
        for strategy in (0, 1, 3, 4):  # zlib strategies: OpenCV then picks other filters
            path = tmp_path / f"cv{k}_{strategy}.png"
            cv2.imwrite(str(path), image, [cv2.IMWRITE_PNG_STRATEGY, strategy])
            paths.append(path)
        if image.dtype == np.uint8:  # Pillow's optimiser tries every filter, Paeth included
            path = tmp_path / f"pil{k}.png"
            Image.fromarray(image[..., ::-1] if image.ndim == 3 else image).save(
                path, optimize=True
            )
            paths.append(path)
    filters = set()
    for path in paths:
        expected = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        got = decode_png(path)
        assert got is not None, path
        assert got.dtype == expected.dtype and got.shape == expected.shape, path
        assert np.array_equal(got, expected), path
        filters |= _filter_types(path)
    assert filters == {0, 1, 2, 3, 4}  # all five row filters were decoded


def _filter_types(path):
    data = path.read_bytes()
    stream, pos = b"", 8
    while pos < len(data):
        length = int.from_bytes(data[pos : pos + 4], "big")
        if data[pos + 4 : pos + 8] == b"IDAT":
            stream += data[pos + 8 : pos + 8 + length]
        pos += 12 + length
    width, height = (int.from_bytes(data[16 + 4 * i : 20 + 4 * i], "big") for i in range(2))
    raw = np.frombuffer(zlib.decompress(stream), np.uint8)
    return set(raw.reshape(height, -1)[:, 0].tolist())


@needs_libdeflate
def test_files_the_fast_path_does_not_take_are_left_to_opencv(tmp_path):
    image = np.random.default_rng(1).integers(0, 256, (20, 30, 3)).astype(np.uint8)
    good = tmp_path / "good.png"
    cv2.imwrite(str(good), image)
    data = good.read_bytes()
    (tmp_path / "truncated.png").write_bytes(data[: len(data) // 2])
    broken = bytearray(data)
    broken[45] ^= 0xFF  # inside the image data: its CRC no longer matches
    (tmp_path / "crc.png").write_bytes(bytes(broken))
    Image.fromarray(image).convert("P").save(tmp_path / "palette.png")
    header = bytearray(data[:33])  # IHDR with the interlace byte set (Adam7), its CRC anew
    header[28] = 1
    header[29:33] = zlib.crc32(bytes(header[12:29])).to_bytes(4, "big")
    (tmp_path / "interlaced.png").write_bytes(bytes(header) + data[33:])
    for name in ("truncated", "crc", "palette", "interlaced"):
        assert decode_png(tmp_path / f"{name}.png") is None, name
    # through read_image: OpenCV decodes the palette file
    values, depth = read_image(tmp_path / "palette.png")
    assert depth == 8 and values.shape == (20, 30, 3)
    # (OpenCV wrote the array as BGR; read_image gives RGB)
    np.testing.assert_array_equal(read_image(good)[0], image[..., ::-1] / np.float32(255))
    np.testing.assert_array_equal(read_stored(good, fast_png=True).data, image[..., ::-1])
