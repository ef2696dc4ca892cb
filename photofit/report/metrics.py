r"""Image-error metrics of a re-render against a capture, on the object's pixels.

Both images are linear RGB in the sensor's units, full scale 1 (the capture decoded with its
tone curve). The metric names are fixed (:data:`METRIC_NAMES`):

* ``rmse`` — :math:`\sqrt{\frac{1}{3P}\sum_{p,c} (r_{pc} - x_{pc})^2}` over the P masked pixels;
* ``psnr_db`` — :math:`10 \log_{10}(1 / \mathrm{MSE})`, peak 1 (full scale);
* ``ssim`` — the structural similarity of Wang et al. (2004) as scikit-image's
  ``structural_similarity`` computes it with its Gaussian window (sigma 1.5, truncated at 3.5
  sigma, reflected at the border, :math:`K_1 = 0.01`, :math:`K_2 = 0.03`, data range 1, the
  population covariance) per channel,

  .. math:: S = \frac{(2\mu_x\mu_y + C_1)(2\sigma_{xy} + C_2)}
                      {(\mu_x^2 + \mu_y^2 + C_1)(\sigma_x^2 + \sigma_y^2 + C_2)},

  its map averaged over the masked pixels and the channels; pixels outside the mask are set to
  0 in both images first, so windows at the silhouette compare the object only. The filter is
  OpenCV's separable one (scikit-image's import of scipy.ndimage costs a quarter of a second);
  a test holds the two to 1e-9;
* ``delta_e2000_mean``, ``delta_e2000_p95`` — CIEDE2000 colour differences between the two
  images read as linear sRGB, per pixel, by the calibration's
  :func:`photofit.calibrate.colour.delta_e_2000` (linear sRGB to CIE XYZ to CIELAB relative to
  D65 with Y = 1, so RGB = 1, 1, 1 is L* = 100): their mean and 95th percentile.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["METRIC_NAMES", "SSIM_SIGMA", "rmse", "psnr", "ssim", "ssim_map", "image_metrics"]

#: The metrics of each shading mode, by their fixed names.
METRIC_NAMES = ("rmse", "psnr_db", "ssim", "delta_e2000_mean", "delta_e2000_p95")


def rmse(reference: ArrayLike, test: ArrayLike) -> float:
    """Root-mean-square difference over every element."""
    difference = np.asarray(test, float) - np.asarray(reference, float)
    return float(np.sqrt(np.mean(difference**2)))


def psnr(reference: ArrayLike, test: ArrayLike, peak: float = 1.0) -> float:
    """Peak signal-to-noise ratio in dB, :math:`10\\log_{10}(peak^2/MSE)` (inf if identical)."""
    mse = float(np.mean((np.asarray(reference, float) - np.asarray(test, float)) ** 2))
    return float("inf") if mse == 0 else float(10.0 * np.log10(peak**2 / mse))


#: The Gaussian window of SSIM: sigma, and its radius int(3.5 sigma + 0.5) (scikit-image's).
SSIM_SIGMA = 1.5
SSIM_RADIUS = int(3.5 * SSIM_SIGMA + 0.5)


def _gaussian(image):
    """scipy.ndimage.gaussian_filter(image, 1.5, truncate=3.5, mode="reflect") per channel."""
    import cv2  # start-up cost: OpenCV loads only when used

    x = np.arange(-SSIM_RADIUS, SSIM_RADIUS + 1, dtype=np.float64)
    kernel = np.exp(-0.5 * (x / SSIM_SIGMA) ** 2)
    kernel /= kernel.sum()
    return cv2.sepFilter2D(
        np.ascontiguousarray(image, np.float64),
        cv2.CV_64F,
        kernel,
        kernel,
        borderType=cv2.BORDER_REFLECT,
    )


def ssim_map(reference: ArrayLike, test: ArrayLike, data_range: float = 1.0) -> np.ndarray:
    """The SSIM map of two ``(H, W, 3)`` float images (module docstring), ``(H, W, 3)``."""
    c1, c2 = (0.01 * data_range) ** 2, (0.03 * data_range) ** 2
    x, y = np.asarray(reference, np.float64), np.asarray(test, np.float64)
    mu_x, mu_y = _gaussian(x), _gaussian(y)
    var_x = _gaussian(x * x) - mu_x * mu_x
    var_y = _gaussian(y * y) - mu_y * mu_y
    cov = _gaussian(x * y) - mu_x * mu_y
    return (
        (2 * mu_x * mu_y + c1)
        * (2 * cov + c2)
        / ((mu_x * mu_x + mu_y * mu_y + c1) * (var_x + var_y + c2))
    )


def ssim(reference: ArrayLike, test: ArrayLike, mask: ArrayLike, data_range: float = 1.0) -> float:
    """Mean SSIM over the masked pixels of two ``(H, W, 3)`` images (module docstring)."""
    mask = np.asarray(mask, bool)
    reference = np.where(mask[..., None], np.asarray(reference, np.float64), 0.0)
    test = np.where(mask[..., None], np.asarray(test, np.float64), 0.0)
    return float(np.mean(ssim_map(reference, test, data_range)[mask]))


def image_metrics(
    reference: ArrayLike,
    test: ArrayLike,
    mask: ArrayLike,
    reference_lab: np.ndarray | None = None,
) -> dict[str, float]:
    """Every metric of :data:`METRIC_NAMES` for ``test`` against ``reference`` on ``mask``.

    Parameters
    ----------
    reference, test : (H, W, 3) array
        Linear RGB, full scale 1.
    mask : (H, W) bool array
    reference_lab : (P, 3) array, optional
        CIE Lab of ``reference[mask]`` (:func:`photofit.calibrate.colour.linear_srgb_to_lab`),
        when several images are compared with one reference.

    Returns
    -------
    dict
        Metric name -> float.
    """
    # start-up cost (~0.1 s): the photofit.calibrate package loads only when used
    from ..calibrate.colour import delta_e_2000

    mask = np.asarray(mask, bool)
    reference = np.asarray(reference, np.float64)
    test = np.asarray(test, np.float64)
    inside_ref, inside_test = reference[mask], test[mask]
    differences = delta_e_2000(inside_test, inside_ref, reference_lab)
    return {
        "rmse": rmse(inside_ref, inside_test),
        "psnr_db": psnr(inside_ref, inside_test),
        "ssim": ssim(reference, test, mask),
        "delta_e2000_mean": float(np.mean(differences)),
        "delta_e2000_p95": float(np.percentile(differences, 95)),
    }
