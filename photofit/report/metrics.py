r"""Image-error metrics of a re-render against a capture, on the object's pixels.

Both images are linear RGB in the sensor's units, full scale 1 (the capture decoded with its
tone curve). The metric names are fixed (:data:`METRIC_NAMES`):

* ``rmse`` — :math:`\sqrt{\frac{1}{3P}\sum_{p,c} (r_{pc} - x_{pc})^2}` over the P masked pixels;
* ``psnr_db`` — :math:`10 \log_{10}(1 / \mathrm{MSE})`, peak 1 (full scale);
* ``ssim`` — the structural similarity of Wang et al. (2004), scikit-image's
  ``structural_similarity`` with its Gaussian window (sigma 1.5, :math:`K_1 = 0.01`,
  :math:`K_2 = 0.03`, data range 1) per channel, its map averaged over the masked pixels and the
  channels; pixels outside the mask are set to 0 in both images first, so windows at the
  silhouette compare the object only;
* ``delta_e2000_mean``, ``delta_e2000_p95`` — CIEDE2000 colour differences between the two
  images read as linear sRGB, per pixel, by the calibration's
  :func:`photofit.calibrate.colour.delta_e_2000` (linear sRGB to CIE XYZ to CIELAB relative to
  D65 with Y = 1, so RGB = 1, 1, 1 is L* = 100): their mean and 95th percentile.
"""

from __future__ import annotations

import numpy as np

__all__ = ["METRIC_NAMES", "rmse", "psnr", "ssim", "image_metrics"]

#: The metrics of each shading mode, by their fixed names.
METRIC_NAMES = ("rmse", "psnr_db", "ssim", "delta_e2000_mean", "delta_e2000_p95")


def rmse(reference, test):
    """Root-mean-square difference over every element."""
    difference = np.asarray(test, float) - np.asarray(reference, float)
    return float(np.sqrt(np.mean(difference**2)))


def psnr(reference, test, peak=1.0):
    """Peak signal-to-noise ratio in dB, :math:`10\\log_{10}(peak^2/MSE)` (inf if identical)."""
    mse = float(np.mean((np.asarray(reference, float) - np.asarray(test, float)) ** 2))
    return float("inf") if mse == 0 else float(10.0 * np.log10(peak**2 / mse))


def ssim(reference, test, mask, data_range=1.0):
    """Mean SSIM over the masked pixels of two ``(H, W, 3)`` images (module docstring)."""
    from skimage.metrics import structural_similarity

    mask = np.asarray(mask, bool)
    reference = np.where(mask[..., None], np.asarray(reference, np.float64), 0.0)
    test = np.where(mask[..., None], np.asarray(test, np.float64), 0.0)
    _, ssim_map = structural_similarity(reference, test, channel_axis=2, data_range=data_range,
                                        gaussian_weights=True, sigma=1.5,
                                        use_sample_covariance=False, full=True)
    return float(np.mean(ssim_map[mask]))


def image_metrics(reference, test, mask):
    """Every metric of :data:`METRIC_NAMES` for ``test`` against ``reference`` on ``mask``.

    Parameters
    ----------
    reference, test : (H, W, 3) array
        Linear RGB, full scale 1.
    mask : (H, W) bool array

    Returns
    -------
    dict
        Metric name -> float.
    """
    from ..calibrate.colour import delta_e_2000

    mask = np.asarray(mask, bool)
    reference = np.asarray(reference, np.float64)
    test = np.asarray(test, np.float64)
    inside_ref, inside_test = reference[mask], test[mask]
    differences = delta_e_2000(inside_test, inside_ref)
    return {"rmse": rmse(inside_ref, inside_test), "psnr_db": psnr(inside_ref, inside_test),
            "ssim": ssim(reference, test, mask),
            "delta_e2000_mean": float(np.mean(differences)),
            "delta_e2000_p95": float(np.percentile(differences, 95))}
