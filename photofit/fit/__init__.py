"""Fit the light vector and the notes' material to an image whose geometry is known.

The fitter takes arrays, cameras and geometry, and never opens a file (reading a capture is
:mod:`photofit.pipeline.capture`'s: ``fit_capture``, ``fit_detected_sphere``):

* :func:`fit_surface` (:mod:`photofit.fit.surface`) does the work on per-pixel values, normals
  and view vectors;
* :func:`fit` (:mod:`photofit.fit.image`) takes an image, a camera and a sphere, mesh or normal
  map;
* the model is chosen by BIC in :mod:`photofit.fit.select`;
* both return a :class:`FitResult` (:mod:`photofit.fit.result`), which tests false and carries
  the reason when the input cannot determine the answer (too few object pixels, nothing lit,
  everything saturated, no shading variation) instead of returning a confident wrong number.

What one image determines (and so what is reported): the light direction L; per channel the
products rho_c = I_i k_d C_s (diffuse), alpha_c = I_a k_a C_s (ambient), sigma_c = I_i k_sp t_c
(specular); and n. With the light's intensity I_i (and the ambient's I_a) given, these become
absolute k_d C_s, k_a and k_sp; without them they are relative to the light (I_i = 1).
"""

from .image import fit
from .result import FIT_SCHEMA_VERSION, FitResult
from .select import MIN_LOBE_PIXELS, MODELS
from .surface import CLUSTER_PX, CLUSTER_SIDES, MISFIT_BLOCKS, fit_surface

__all__ = [
    "FIT_SCHEMA_VERSION",
    "MODELS",
    "FitResult",
    "fit_surface",
    "fit",
    "CLUSTER_PX",
    "CLUSTER_SIDES",
    "MISFIT_BLOCKS",
    "MIN_LOBE_PIXELS",
]
