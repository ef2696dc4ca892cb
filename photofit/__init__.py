"""photofit: photometric calibration and shading fitter for real-style images.

The layers, from the bottom up: :mod:`photofit.model` (the notes' formulas), :mod:`photofit.camera`
(projections), :mod:`photofit.mesh` (triangle meshes and primitives), :mod:`photofit.raster` (the
scanline shader), :mod:`photofit.io` (files) and :mod:`photofit.bench` (benchmarks).
"""

from .errors import PhotofitError

__version__ = "0.1.0"

__all__ = ["PhotofitError", "Light", "Material", "__version__"]


def __getattr__(name):
    # Light and Material on first use: importing photofit (and so `photofit --help`) does not
    # compile the numba model
    if name in ("Light", "Material"):
        from . import model  # lazy package attribute (see above)

        return getattr(model, name)
    raise AttributeError(f"module 'photofit' has no attribute {name!r}")
