"""The result record of the refinement (:func:`photofit.fit.refine.refine`): the light, the
exponent and the coefficients, their covariance and the fit's figures; and the model's values
from the coefficients (:func:`predicted_values`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ShadingFit", "predicted_values"]


@dataclass(frozen=True)
class ShadingFit:
    """Result of :func:`refine`.

    Attributes
    ----------
    light_direction : (3,) unit vector
    shininess : float or None
        n (None for Lambert).
    diffuse, ambient : (3,) rho_c and alpha_c
    specular : (3,) or None
        sigma_c = I_i k_sp t_c per channel.
    covariance : (p, p) array
        Of ``[delta_1, delta_2, (log n), then per channel (rho_c, alpha_c, (sigma_c))]``.
    rss : float
        Weighted residual sum of squares (the robust fit's objective).
    plain_rss : float
        Unweighted residual sum of squares at the solution (for comparing models); NaN when
        not asked for (``refine(..., plain_rss=False)``) and the fit was weighted.
    observations : int
        Number of residuals (3 per pixel).
    iterations : int
    converged : bool
    bound : (p,) int8 array
        Per parameter: -1 at its lower bound (a coefficient at 0, n at 1), +1 at its upper
        bound (n at 1000), 0 inside, 2 for n when the specular term is 0 (undetermined). A
        held parameter is not free: its covariance row is 0 but for the diagonal, the
        variance it would have if free (for a one-sided interval).
    bound_z : (p,) array
        For a held parameter, the unbounded optimum's distance past the bound in its standard
        errors (one Gauss-Newton step without the bounds); 0 for the others.
    """

    light_direction: np.ndarray
    shininess: float | None
    diffuse: np.ndarray
    ambient: np.ndarray
    specular: np.ndarray | None
    covariance: np.ndarray
    rss: float
    plain_rss: float
    observations: int
    iterations: int
    converged: bool
    bound: np.ndarray | None = None
    bound_z: np.ndarray | None = None

    @property
    def parameters(self) -> int:
        """Free parameters (those at a bound are not): what the information criterion counts."""
        total = (
            2
            + (1 if self.shininess is not None else 0)
            + 3 * (3 if self.specular is not None else 2)
        )
        return total - (0 if self.bound is None else int(np.count_nonzero(self.bound)))

    @property
    def light_angle_std_deg(self) -> float:
        """RMS angular standard error of L, in degrees: sqrt(var(delta_1) + var(delta_2))."""
        return float(np.degrees(np.sqrt(max(np.trace(self.covariance[:2, :2]), 0.0))))


def predicted_values(d: np.ndarray, s: np.ndarray | None, coefficients: np.ndarray) -> np.ndarray:
    """The fitted model's pixel values, :math:`m_c = \\rho_c d + \\alpha_c + \\sigma_c s`.

    ``coefficients`` is (2, 3) [rho, alpha] or (3, 3) [rho, alpha, sigma]; ``s`` may be None.
    """
    model = np.outer(d, coefficients[0]) + coefficients[1]
    if s is not None:
        model = model + np.outer(s, coefficients[2])
    return model
