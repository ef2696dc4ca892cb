r"""The misfit part of a fit's uncertainty, taken per group of parameters.

On top of the noise part :math:`C_\text{noise}` (:mod:`photofit.fit.covariance`), the misfit
part is

.. math::

    M = W\,(C_\text{coarse} - C_\text{noise})_+\,W, \qquad M \leftarrow M + (E - M)_+,
    \qquad E = D\,C_\text{noise}\,D, \quad D = \mathrm{diag}\sqrt{(\rho^2 - 1)_+},

:math:`W` the diagonal of :math:`\sqrt{w}`, :math:`w` the misfit weight
(:func:`photofit.fit.diagnostics.misfit_weight`: how clearly block means exceed what noise
leaves in them), :math:`\rho` the residuals' RMS over a noise floor measured in the image
(:func:`photofit.fit.covariance.lack_of_fit_covariance`). The two groups of parameters take
:math:`w` and :math:`\rho` from different floors (:mod:`photofit.fit.noise`):

* the **shared** parameters (the light, n or alpha) are unchanged by a gain or an offset of one
  colour channel over the whole image. They take :math:`\rho` over all the channels and
  :math:`w`'s block ratio at the noise part's scale: divided by the square roots of the
  noise's correlation factors (:func:`photofit.fit.noise.correlation_factors`, ``ratio_lagged``
  and ``block_noise_ratio`` of :func:`photofit.fit.diagnostics.residual_structure`), so that
  noise correlated inside the noise part's clusters (JPEG's 8x8 blocks) is noise, held once,
  by the noise part. Against the adjacent-pixel floor it counted as misfit, twice, and made
  JPEG's light cone 1.94 times the spread of the estimates (coverage 1.000, 200 seeds at
  128x128), where the noise part alone is 0.77 of it (80 seeds);
* the **channel coefficients** (rho_c, alpha_c and the specular one of each channel) absorb
  exactly any such gain or offset, which leaves no residual at all: on JPEG (quality 92)
  captures of the exact model each channel's mean over the object moves by up to 0.3% of the
  signal (5 seeds), and kd's RMS error is 5-7 times the own model's (10 seeds), still 3-4
  times with 4:4:4 chroma (12 seeds). For them :math:`\rho_c` (per channel: JPEG's subsampled
  chroma misfits R and B more than G) and :math:`w` stay against the adjacent-pixel floor,
  which a format that quantised the noise's high frequencies away reveals. That is the
  calibrated rule of :data:`photofit.fit.diagnostics.MISFIT_INFLATION`, not a model of the
  quantisation (whose steps a JPEG file holds).

For white noise the correlation factors are 1, and both groups get what one rule gives.
"""

from __future__ import annotations

import numpy as np

from .covariance import _determined, lack_of_fit_covariance, positive_part
from .diagnostics import misfit_weight

__all__ = ["misfit_covariance"]


def misfit_covariance(
    noise: np.ndarray, coarse: np.ndarray, structure: dict | None, specular: bool
) -> tuple[np.ndarray, tuple[float, float]]:
    r"""The misfit part :math:`M` (module docstring) and its weights :math:`(w_\text{shared},
    w_\text{coefficients})`.

    Parameters
    ----------
    noise, coarse : (p, p) arrays
        The noise covariance and the coarse blocks' sandwich, parameters ``[delta_1, delta_2,
        (log n), then per channel (rho_c, alpha_c, (sigma_c))]``.
    structure : dict or None
        :func:`photofit.fit.diagnostics.residual_structure`; None gives no misfit.
    specular : bool
        Whether the third parameter is shared (n, alpha or sigma).

    An undetermined (held) parameter gets no misfit.
    """
    shared = 3 if specular else 2
    weights = (misfit_weight(structure, "block_noise_ratio"), misfit_weight(structure))
    scale = np.sqrt(np.repeat(weights, [shared, len(noise) - shared]))
    determined = _determined(noise)
    keep = np.outer(determined, determined)
    excess = np.where(keep, positive_part(coarse - noise), 0.0)
    misfit = np.where(keep, excess * np.outer(scale, scale), 0.0)
    lack = lack_of_fit_covariance(noise, structure, specular)
    return misfit + positive_part(lack - misfit), weights
