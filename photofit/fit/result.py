"""What a fit returns: :class:`FitResult` and its JSON form (``schema`` ``photofit.fit``).

The single-image fitter (:func:`photofit.fit.fit_surface`, :func:`photofit.fit.fit`) and the
file-level entry points of :mod:`photofit.pipeline.capture` all return one; the JSON it writes
(:meth:`FitResult.to_dict`) is what ``photofit fit`` saves and ``photofit report`` reads.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["FIT_SCHEMA_VERSION", "FitResult"]

#: Version of the ``photofit.fit`` JSON written by :meth:`FitResult.to_dict`.
FIT_SCHEMA_VERSION = 1


@dataclass
class FitResult:
    """What a fit found, or why it could not.

    ``bool(result)`` is ``result.success``. ``data`` holds the JSON-ready result (see
    :meth:`to_dict` and the README's description of ``fit.json``).
    """

    success: bool
    message: str
    data: dict = field(default_factory=dict)

    def __bool__(self) -> bool:
        return self.success

    def to_dict(self) -> dict:
        """The ``photofit.fit`` JSON object: schema, version, success, message and ``data``."""
        return {
            "schema": "photofit.fit",
            "schema_version": FIT_SCHEMA_VERSION,
            "success": self.success,
            "message": self.message,
            **self.data,
        }

    @property
    def light_direction(self) -> np.ndarray | None:
        """The fitted unit light vector L (camera space), or None when the fit failed."""
        return np.array(self.data["light"]["direction"]) if self.success else None
