r"""The scanline rasterizer: triangle setup, edge walking, span filling and the z-buffer.

This is the rasterizer of the lecture notes. For each triangle, in screen space:

1. **setup** — sort the three vertices by image row (v grows downward), reject triangles that
   are degenerate, culled or cross the near plane;
2. **edge walking** — for every scanline through pixel centres :math:`y_c = row + \tfrac12`
   with :math:`y_0 \le y_c < y_2`, find where it crosses the long edge :math:`v_0 v_2` and the
   short edge (:math:`v_0 v_1` above :math:`y_1`, :math:`v_1 v_2` below) with the notes'
   :math:`P(t) = (1 - t)\,p_0 + t\,p_1`, carrying every attribute along;
3. **span filling** — walk the pixel centres :math:`x_c` with :math:`x_l \le x_c < x_r` of the
   scanline, interpolating again with :math:`P(s) = (1 - s)\,p_l + s\,p_r`;
4. **z-buffer** — keep the fragment nearest the camera.

The attribute carried along edges and spans is the barycentric weight of each vertex divided by
the vertex's depth :math:`w` (its weight :math:`q = 1/w`), together with :math:`q` itself: these
are linear in screen space, so dividing one by the other at a pixel gives
perspective-correct barycentric coordinates. Any vertex attribute (normal, position, colour)
interpolated with them is the same as that attribute walked along the edges and spans.

Fill rule: a pixel belongs to a triangle when its centre satisfies :math:`y_0 \le y_c < y_2`
and :math:`x_l \le x_c < x_r` (top-left rule). An edge shared by two triangles is crossed at
bit-identical positions by both (the same formula on the same two endpoints, ordered the same
way), so a closed mesh covers each pixel of its silhouette exactly once per depth layer.

Kernels are compiled by numba on first use and cached on disk (``cache=True``), so later
processes load them instead of compiling again.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["CULL_MODES", "rasterize_kernel", "interpolate_kernel"]

#: Face culling: which faces are skipped. "back" draws front faces only (the default).
CULL_MODES = {"none": 0, "back": 1, "front": 2}


@njit(cache=True, inline="always")
def _lerp(a, b, t):
    """The notes' P(t) = (1 - t) p0 + t p1."""
    return (1.0 - t) * a + t * b


@njit(cache=True)
def rasterize_kernel(
    sx, sy, depth, weight, faces, cull, min_depth, face_index, barycentric, zbuffer, coverage
):
    """Rasterize all faces into caller-owned buffers.

    Parameters
    ----------
    sx, sy : (V,) float64
        Vertex image coordinates (u right, v down, pixel units).
    depth : (V,) float64
        Vertex depth d = -z in camera space.
    weight : (V,) float64
        Perspective weight q = 1/d (perspective camera) or 1 (orthographic).
    faces : (F, 3) int32
    cull : int
        0 none, 1 skip back faces, 2 skip front faces (see :data:`CULL_MODES`).
    min_depth : float
        Faces with a vertex at depth <= min_depth are skipped (the near plane).
    face_index : (H, W) int32
        Output; -1 where no face was drawn.
    barycentric : (H, W, 3) float32
        Output; perspective-correct barycentric coordinates of the visible face.
    zbuffer : (H, W) float64
        Depth of the visible fragment; initialise to +inf.
    coverage : (H, W) int32 or (0, 0) int32
        When non-empty, incremented for every fragment generated (before the depth test).
    """
    height, width = face_index.shape
    count_coverage = coverage.shape[0] > 0
    for f in range(faces.shape[0]):
        i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
        # ---- triangle setup ------------------------------------------------------------
        if depth[i0] <= min_depth or depth[i1] <= min_depth or depth[i2] <= min_depth:
            continue
        area2 = (sx[i1] - sx[i0]) * (sy[i2] - sy[i0]) - (sx[i2] - sx[i0]) * (sy[i1] - sy[i0])
        if not (area2 != 0.0 and math.isfinite(area2)):
            continue  # degenerate (zero area) or non-finite
        front = area2 < 0.0  # counter-clockwise in y-up camera space is clockwise with v down
        if (cull == 1 and not front) or (cull == 2 and front):
            continue
        # sort the corners by row: a (top), b (middle), c (bottom); each keeps its own index
        a, b, c = i0, i1, i2
        ka, kb, kc = 0, 1, 2
        if sy[b] < sy[a]:
            a, b = b, a
            ka, kb = kb, ka
        if sy[c] < sy[b]:
            b, c = c, b
            kb, kc = kc, kb
            if sy[b] < sy[a]:
                a, b = b, a
                ka, kb = kb, ka
        ya, yb, yc_ = sy[a], sy[b], sy[c]
        row_start = max(math.ceil(ya - 0.5), 0)
        row_end = min(math.ceil(yc_ - 0.5), height)
        # the attribute vector of a corner: q * (unit barycentric vector), and q itself
        qa, qb, qc = weight[a], weight[b], weight[c]
        for row in range(row_start, row_end):
            y = row + 0.5
            # ---- edge walking: long edge a->c, short edge a->b or b->c -------------------
            t_long = (y - ya) / (yc_ - ya)
            x_long = _lerp(sx[a], sx[c], t_long)
            long_a, long_c = qa * (1.0 - t_long), qc * t_long
            long_b = 0.0
            if y < yb:
                t_short = (y - ya) / (yb - ya)
                x_short = _lerp(sx[a], sx[b], t_short)
                short_a, short_b, short_c = qa * (1.0 - t_short), qb * t_short, 0.0
            else:
                t_short = (y - yb) / (yc_ - yb)
                x_short = _lerp(sx[b], sx[c], t_short)
                short_a, short_b, short_c = 0.0, qb * (1.0 - t_short), qc * t_short
            if x_long < x_short:
                xl, la, lb, lc = x_long, long_a, long_b, long_c
                xr, ra, rb, rc = x_short, short_a, short_b, short_c
            else:
                xl, la, lb, lc = x_short, short_a, short_b, short_c
                xr, ra, rb, rc = x_long, long_a, long_b, long_c
            col_start = max(math.ceil(xl - 0.5), 0)
            col_end = min(math.ceil(xr - 0.5), width)
            if col_end <= col_start:
                continue
            inv_span = 1.0 / (xr - xl)
            # ---- span filling ------------------------------------------------------------
            for col in range(col_start, col_end):
                s = (col + 0.5 - xl) * inv_span
                wa, wb, wc = _lerp(la, ra, s), _lerp(lb, rb, s), _lerp(lc, rc, s)
                total = wa + wb + wc
                wa, wb, wc = wa / total, wb / total, wc / total
                z = wa * depth[a] + wb * depth[b] + wc * depth[c]
                if count_coverage:
                    coverage[row, col] += 1
                # ---- z-buffer ------------------------------------------------------------
                if z < zbuffer[row, col]:
                    zbuffer[row, col] = z
                    face_index[row, col] = f
                    barycentric[row, col, ka] = wa
                    barycentric[row, col, kb] = wb
                    barycentric[row, col, kc] = wc


@njit(cache=True)
def interpolate_kernel(pixels, face_index, barycentric, faces, values, out):
    """Interpolate per-vertex values at covered pixels with their barycentric coordinates.

    Parameters
    ----------
    pixels : (P,) int64
        Flat indices of the covered pixels.
    face_index : (H*W,) int32
    barycentric : (H*W, 3) float32
    faces : (F, 3) int32
    values : (V, C) float32 or float64
    out : (P, C)
        Output, :math:`\\sum_k b_k\\, values[face_k]` for each pixel.
    """
    channels = values.shape[1]
    for p in range(pixels.shape[0]):
        pixel = pixels[p]
        f = face_index[pixel]
        v0, v1, v2 = faces[f, 0], faces[f, 1], faces[f, 2]
        b0, b1, b2 = barycentric[pixel, 0], barycentric[pixel, 1], barycentric[pixel, 2]
        for ch in range(channels):
            out[p, ch] = b0 * values[v0, ch] + b1 * values[v1, ch] + b2 * values[v2, ch]
