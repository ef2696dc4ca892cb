"""The registry's numba dispatch: a lobe by its mode, for the fitter's kernels.

A fitter mode packs a specular and a diffuse lobe, ``mode = specular + 8 * diffuse``
(:func:`fitter_mode`); 0 is the notes' Lambert alone. Specular modes: 1 Phong, 2 Blinn-Phong,
3 GGX, 4 Beckmann; diffuse modes: 0 Lambert, 1 coated, 2 Oren-Nayar (its sigma is passed
separately; the fitter passes none).
"""

from __future__ import annotations

from numba import njit

from . import beckmann, blinn, coated, ggx, lambert, oren_nayar, phong

__all__ = ["specular_lobe", "diffuse_lobe", "specular_mode", "diffuse_mode", "DIFFUSE_STRIDE"]

#: mode = specular + DIFFUSE_STRIDE * diffuse.
DIFFUSE_STRIDE = 8


@njit(cache=True, inline="always")
def specular_mode(mode):
    return mode % DIFFUSE_STRIDE


@njit(cache=True, inline="always")
def diffuse_mode(mode):
    return mode // DIFFUSE_STRIDE


@njit(cache=True, inline="always")
def specular_lobe(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, slot, mode):
    """``(s, ds/de1, ds/de2, ds/dlog slot)`` of the specular lobe of ``mode`` (0: none)."""
    m = mode % DIFFUSE_STRIDE
    if m == 1:
        return phong.value_and_derivatives(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1,
                                           vt2, slot)
    if m == 2:
        return blinn.value_and_derivatives(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1,
                                           vt2, slot)
    if m == 3:
        return ggx.value_and_derivatives(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1,
                                         vt2, slot)
    if m == 4:
        return beckmann.value_and_derivatives(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2,
                                              vt1, vt2, slot)
    return 0.0, 0.0, 0.0, 0.0


@njit(cache=True, inline="always")
def diffuse_lobe(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, sigma, mode):
    """``(d, dd/de1, dd/de2)`` of the diffuse lobe of ``mode``."""
    m = mode // DIFFUSE_STRIDE
    if m == 1:
        return coated.value_and_derivatives(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1,
                                            vt2)
    if m == 2:
        d, d1, d2, _ = oren_nayar.value_and_derivatives(lx, ly, lz, nx, ny, nz, vx, vy, vz,
                                                        tn1, tn2, vt1, vt2, sigma)
        return d, d1, d2
    return lambert.value_and_derivatives(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2)
