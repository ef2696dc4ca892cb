"""Single-pass numba kernels for the Lambert estimator's full-resolution steps.

Each visits the pixels once and keeps only small sums, instead of building (P, k) design
matrices: the Gram matrix of ``[N, 1, I]`` over the used pixels, the Gram matrix of
``[N.L, 1, I]``, and the selection of lit, non-outlier pixels.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["normal_gram", "cosine_gram", "select_lit_inliers"]


@njit(cache=True)
def normal_gram(normals, values, used):
    """Gram matrix (7, 7) of the rows [nx, ny, nz, 1, I_r, I_g, I_b] of the used pixels."""
    gram = np.zeros((7, 7))
    row = np.empty(7)
    for p in range(normals.shape[0]):
        if not used[p]:
            continue
        row[0], row[1], row[2], row[3] = normals[p, 0], normals[p, 1], normals[p, 2], 1.0
        row[4], row[5], row[6] = values[p, 0], values[p, 1], values[p, 2]
        for i in range(7):
            for j in range(i, 7):
                gram[i, j] += row[i] * row[j]
    for i in range(7):
        for j in range(i):
            gram[i, j] = gram[j, i]
    return gram


@njit(cache=True)
def cosine_gram(normals, values, used, light):
    """Gram matrix (5, 5) of the rows [N.L, 1, I_r, I_g, I_b] of the used pixels."""
    gram = np.zeros((5, 5))
    row = np.empty(5)
    for p in range(normals.shape[0]):
        if not used[p]:
            continue
        row[0] = normals[p, 0] * light[0] + normals[p, 1] * light[1] + normals[p, 2] * light[2]
        row[1] = 1.0
        row[2], row[3], row[4] = values[p, 0], values[p, 1], values[p, 2]
        for i in range(5):
            for j in range(i, 5):
                gram[i, j] += row[i] * row[j]
    for i in range(5):
        for j in range(i):
            gram[i, j] = gram[j, i]
    return gram


@njit(cache=True)
def select_lit_inliers(normals, values, valid, light, rho, alpha, tolerance, lit_threshold,
                       out):
    """out[p] = valid, lit (N.L > lit_threshold) and |I - (rho N.L + alpha)| <= tolerance."""
    count = 0
    for p in range(normals.shape[0]):
        keep = valid[p]
        if keep:
            cos = normals[p, 0] * light[0] + normals[p, 1] * light[1] + normals[p, 2] * light[2]
            keep = cos > lit_threshold
            if keep:
                for c in range(3):
                    if abs(values[p, c] - (rho[c] * cos + alpha[c])) > tolerance[c]:
                        keep = False
                        break
        out[p] = keep
        count += keep
    return count
