"""The registry's numba dispatch: a lobe by its mode, for the fitter's kernels.

A fitter mode packs a specular and a diffuse lobe, ``mode = specular + 8 * diffuse``
(:func:`fitter_mode`); 0 is the notes' Lambert alone. Specular modes: 1 Phong, 2 Blinn-Phong,
3 GGX, 4 Beckmann, 5 glTF (pyrender's GGX); diffuse modes: 0 Lambert, 1 coated, 2 Oren-Nayar
(``param`` is the fitter's slot 1/sigma), 3 rough-coated (``param`` is the
specular lobe's slot 1/alpha, its distribution the specular mode's).
"""

from __future__ import annotations

from numba import njit

from . import beckmann, blinn, coated, ggx, gltf, lambert, oren_nayar, phong, rough_coated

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
        return phong.value_and_derivatives(
            lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, slot
        )
    if m == 2:
        return blinn.value_and_derivatives(
            lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, slot
        )
    if m == 3:
        return ggx.value_and_derivatives(
            lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, slot
        )
    if m == 4:
        return beckmann.value_and_derivatives(
            lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, slot
        )
    if m == 5:
        return gltf.value_and_derivatives(
            lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, slot
        )
    return 0.0, 0.0, 0.0, 0.0


@njit(cache=True, inline="always")
def diffuse_lobe(lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, param, mode):
    """``(d, dd/de1, dd/de2, dd/dlog slot)`` of the diffuse lobe of ``mode`` (the last is 0 but
    for the rough-coated lobe, whose alpha is the specular slot's, and Oren-Nayar's)."""
    m = mode // DIFFUSE_STRIDE
    if m == 1:
        d, d1, d2 = coated.value_and_derivatives(
            lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2
        )
        return d, d1, d2, 0.0
    if m == 2:
        sigma = 1.0 / param  # the slot q = 1/sigma: dd/dlog q = -sigma dd/dsigma
        d, d1, d2, dsigma = oren_nayar.value_and_derivatives(
            lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2, sigma
        )
        return d, d1, d2, -sigma * dsigma
    if m == 3:
        return rough_coated.value_and_derivatives(
            lx,
            ly,
            lz,
            nx,
            ny,
            nz,
            vx,
            vy,
            vz,
            tn1,
            tn2,
            vt1,
            vt2,
            param,
            0 if mode % DIFFUSE_STRIDE == 3 else 1,
        )
    d, d1, d2 = lambert.value_and_derivatives(
        lx, ly, lz, nx, ny, nz, vx, vy, vz, tn1, tn2, vt1, vt2
    )
    return d, d1, d2, 0.0
