r"""The sphere's limb to a fraction of a pixel: a fit of the brightness profile across it.

Given a first circle and the sectors of its rim where the limb is seen
(:mod:`photofit.detect`), the brightness of every pixel within a few pixels of those sectors
is fitted with the limb's own profile. At signed distance :math:`d` inside a limb of radius
:math:`R` a sphere's normal has :math:`N_z \approx \sqrt{2d/R}` and
:math:`|N_{xy}| = 1 - d/R`, so a shading linear in N is
:math:`I(d) \approx A (1 - d/R) + S\sqrt{d}` inside and the background :math:`B` outside.
A pixel (a unit square, the box filter of a sensor) sees the mean of that over the square's
projection on the limb's normal: for the normal :math:`(\cos\phi, \sin\phi)` that
projection is the sum of two uniform variables of widths :math:`p = |\cos\phi|` and
:math:`q = |\sin\phi|`, and for a profile :math:`f` with second antiderivative :math:`F`
its mean is

.. math::

    \bar f(d) = \frac{F(d + s) - F(d + t) - F(d - t) + F(d - s)}{p\,q},
    \quad s = \tfrac{p + q}{2},\ t = \tfrac{p - q}{2}.

With :math:`F = y_+^2/2` (the step), :math:`\tfrac{4}{15} y_+^{5/2}` (:math:`\sqrt{y}`) and
:math:`y_+^3/6` (:math:`y`) the model is linear in :math:`B, A, S`, solved in closed form
per 4° sector of the rim; the centre and radius are the nonlinear least-squares minimum of
what is left (variable projection).

A plastic's diffuse fades toward the limb as its Fresnel transmission does
(:math:`I \approx A'\sqrt{d} + T d`), which the tied ramp cannot follow: a sector gets a free
ramp :math:`T` (the column :math:`y_+^3/6`) where it pays for itself by AIC.
"""

from __future__ import annotations

import numpy as np

__all__ = ["refine_limb", "SECTOR_DEG"]

#: Width of the sectors of the rim with their own linear coefficients.
SECTOR_DEG = 4.0


def _box_mean(d, p, q, antiderivative):
    """Mean of a profile over a unit pixel whose centre is at distance ``d`` (see module)."""
    q = np.maximum(q, 1e-3)  # a pixel square to the limb: the limit of a thin trapezoid
    s, t = 0.5 * (p + q), 0.5 * (p - q)
    return (
        antiderivative(d + s)
        - antiderivative(d + t)
        - antiderivative(d - t)
        + antiderivative(d - s)
    ) / (p * q)


def _profile_design(d, p, q, radius, free_ramp=False):
    """(n, 3) columns of the limb model (B, A, S) at signed distance ``d`` inside the limb, and
    with ``free_ramp`` a fourth, a ramp :math:`T d` of its own (see :func:`refine_limb`)."""
    step = _box_mean(d, p, q, lambda y: 0.5 * np.maximum(y, 0.0) ** 2)
    root = _box_mean(d, p, q, lambda y: (4.0 / 15.0) * np.maximum(y, 0.0) ** 2.5)
    ramp = _box_mean(d, p, q, lambda y: np.maximum(y, 0.0) ** 3 / 6.0)
    return np.column_stack([1.0 - step, step - ramp / radius, root] + [ramp] * free_ramp)


def _sector_solve(design, values, sector, sectors, coefficients_too=False):
    """Per-sector linear least squares; returns the residuals (n,) (and the coefficients)."""
    k = design.shape[1]
    gram = np.zeros((sectors, k, k))
    rhs = np.zeros((sectors, k))
    for a in range(k):
        rhs[:, a] = np.bincount(sector, design[:, a] * values, sectors)
        for b in range(a, k):
            gram[:, a, b] = gram[:, b, a] = np.bincount(
                sector, design[:, a] * design[:, b], sectors
            )
    scale = np.trace(gram, axis1=1, axis2=2)[:, None, None] / k + 1e-12
    coefficients = np.linalg.solve(gram + 1e-6 * scale * np.eye(k), rhs[..., None])[..., 0]
    residual = values - np.einsum("nk,nk->n", design, coefficients[sector])
    return (residual, coefficients) if coefficients_too else residual


def _profile_pixels(brightness, centre, radius, used_bins, band):
    """Pixels within ``band`` of the circle in the used sectors: u, v, value, 4° sector."""
    height, width = brightness.shape
    top, bottom = max(int(centre[1] - radius - band), 0), int(centre[1] + radius + band) + 1
    left, right = max(int(centre[0] - radius - band), 0), int(centre[0] + radius + band) + 1
    rows, cols = np.mgrid[top : min(bottom, height), left : min(right, width)]
    u, v = cols.ravel() + 0.5, rows.ravel() + 0.5
    values = brightness[top:bottom, left:right].ravel()
    near = np.abs(np.hypot(u - centre[0], v - centre[1]) - radius) < band
    u, v, values = u[near], v[near], values[near]
    turn = (np.arctan2(v - centre[1], u - centre[0]) + np.pi) / (2 * np.pi)
    keep = used_bins[(turn * len(used_bins)).astype(int) % len(used_bins)]
    sectors = int(round(360 / SECTOR_DEG))
    return u[keep], v[keep], values[keep], (turn[keep] * sectors).astype(int) % sectors


def _profile_residuals(u, v, values, sector, sectors, free_ramp):
    """The residual function of the limb model over (centre u, v, radius); ``free_ramp``:
    a bool, or a (sectors,) bool array of the sectors with a free ramp."""
    per_sector = np.ndim(free_ramp) > 0

    def residuals(x, coefficients_too=False):
        du, dv = u - x[0], v - x[1]
        r = np.hypot(du, dv)
        p, q = np.abs(du) / r, np.abs(dv) / r
        design = _profile_design(
            x[2] - r, np.maximum(p, q), np.minimum(p, q), x[2], bool(np.any(free_ramp))
        )
        if per_sector and design.shape[1] == 4:
            design[:, 3] *= free_ramp[sector]
        return _sector_solve(design, values, sector, sectors, coefficients_too)

    return residuals


def refine_limb(
    brightness: np.ndarray,
    centre: np.ndarray,
    radius: float,
    used_bins: np.ndarray,
    band: float = 4.0,
    passes: int = 2,
) -> tuple[np.ndarray, float, float]:
    """Centre and radius from the limb's brightness profile in the used sectors (see module).

    Each pass takes the pixels within ``band`` of the current circle, scans the radius in
    half pixels (the cost is flat beside the minimum when the start is a pixel or two
    inside a soft limb), then minimises over centre and radius (Levenberg-Marquardt).
    Returns centre, radius and the rms of what is left (in units of the rim's brightness).
    """
    from scipy.optimize import least_squares  # start-up cost: SciPy loads only when used

    centre, rms = np.asarray(centre, float), 0.0
    sectors = int(round(360 / SECTOR_DEG))
    for _ in range(passes):
        u, v, values, sector = _profile_pixels(brightness, centre, radius, used_bins, band)
        if len(values) < 30:
            break
        values = values / max(np.percentile(np.abs(values), 99), 1e-12)

        residuals = _profile_residuals(u, v, values, sector, sectors, False)
        offsets = np.arange(-2.0, 2.01, 0.5)
        costs = [np.sum(residuals([*centre, radius + o]) ** 2) for o in offsets]
        start = np.array([*centre, radius + offsets[int(np.argmin(costs))]])
        # a free ramp in the sectors where it pays for itself (AIC): the diffuse of a plastic
        # fades toward the limb as its Fresnel transmission does; the tied model cannot follow
        counts = np.bincount(sector, None, sectors)
        rss = [
            np.bincount(
                sector, _profile_residuals(u, v, values, sector, sectors, free)(start) ** 2, sectors
            )
            + 1e-300
            for free in (False, True)
        ]
        ramp = (counts > 0) & (counts * np.log(rss[1] / rss[0]) + 2.0 < 0)
        residuals = _profile_residuals(u, v, values, sector, sectors, ramp)
        solution = least_squares(residuals, start, diff_step=1e-4, method="lm")
        x = solution.x
        if (
            not np.all(np.isfinite(x))
            or np.hypot(*(x[:2] - centre)) > 2.0
            or abs(x[2] - radius) > 2.5
        ):
            break
        centre, radius = x[:2], float(x[2])
        rms = float(np.sqrt(np.mean(solution.fun**2)))
    return centre, radius, rms
