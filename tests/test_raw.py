"""Camera RAW input through rawpy: a synthetic DNG is read back as linear data."""

import numpy as np
import pytest

from photofit import PhotofitError
from photofit.io.images import image_size, read_image
from photofit.io.raw import read_raw
from photofit.synth.dng import DNG_BLACK, DNG_WHITE, mosaic, write_dng


def smooth_values(height=64, width=96):
    rows, cols = np.mgrid[0:height, 0:width]
    return np.stack([0.1 + 0.8 * cols / width, 0.5 + 0.2 * np.sin(rows / 9.0),
                     0.05 + 0.9 * rows / height], axis=-1)


def test_mosaic_keeps_the_rggb_channel():
    values = np.arange(2 * 2 * 3).reshape(2, 2, 3)
    assert mosaic(values).tolist() == [[0, 4], [7, 11]]


def test_dng_reads_back_linear(tmp_path):
    """Counts (c - black) / (white - black): the developed image is the linear values."""
    values = smooth_values()
    path = tmp_path / "capture.dng"
    write_dng(path, values)
    image, metadata = read_raw(path)
    assert image.shape == values.shape and image.dtype == np.float32
    assert metadata["white_level"] == DNG_WHITE
    assert metadata["black_level"] == [DNG_BLACK] * 4
    inner = (slice(2, -2), slice(2, -2))  # demosaicing is one-sided at the border
    error = np.abs(image[inner] - values[inner])
    # a smooth image demosaics to within the 14-bit step and the interpolation of the ramps
    assert np.max(error) < 5e-3, np.max(error)
    stored, bit_depth = read_image(path)
    assert bit_depth == 16 and np.array_equal(stored, image)
    assert image_size(path) == (96, 64)


def test_clipped_raw_stays_at_one(tmp_path):
    values = smooth_values()
    values[20:40, 30:60] = 1.7  # over the white level
    write_dng(tmp_path / "clipped.dng", values)
    image, _ = read_raw(tmp_path / "clipped.dng")
    assert np.allclose(image[25:35, 35:55], 1.0, atol=1e-4)


def test_not_a_raw_file(tmp_path):
    path = tmp_path / "fake.nef"
    path.write_bytes(b"this is not a raw file" * 10)
    with pytest.raises(PhotofitError, match="fake.nef: not a camera RAW file"):
        read_image(path)
