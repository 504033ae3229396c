"""The host's compiled form of :func:`pipeline.packing.contacts._clip_terms` (numba).

The NumPy form of the clipping makes ~27 passes over (pairs, edges, half-planes) arrays and
was two thirds of a curved-shape DEM pack on the CPU. This loop does it in one pass, with
the same floating-point operations in the same order, so its results are bit for bit those
of the NumPy form (``tests/test_packing_dem.py`` checks it): a pack from a seed is the same
with or without numba. The sums over edges follow NumPy's pairwise summation (eight
accumulators from eight terms up), for the same reason.

Imported only when a DEM runs on the host (:func:`~pipeline.packing.contacts._compiled_clip`),
so commands that never run one do not import numba. Module-level functions, so that
``cache=True`` keeps the compiled code on disk between processes (~1 s to compile once).
"""

import math

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def pairwise_sum(v, n):
    """NumPy's pairwise sum of ``v[:n]`` for n <= 128 (one block)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += v[i]
        return res
    r0, r1, r2, r3 = v[0], v[1], v[2], v[3]
    r4, r5, r6, r7 = v[4], v[5], v[6], v[7]
    i = 8
    while i < n - (n % 8):
        r0 += v[i]
        r1 += v[i + 1]
        r2 += v[i + 2]
        r3 += v[i + 3]
        r4 += v[i + 4]
        r5 += v[i + 5]
        r6 += v[i + 6]
        r7 += v[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += v[i]
        i += 1
    return res


@numba.njit(cache=True)
def clip_terms_loop(ax, ay, bx, by, hnx, hny, hc):
    """``_clip_terms`` for C-contiguous float64 arrays, W <= 128 (the pairwise-sum block)."""
    B, W = ax.shape
    H = hnx.shape[1]
    cross = np.empty((B, W))
    smx = np.empty((B, W))
    smy = np.empty((B, W))
    gx = np.empty(B)
    gy = np.empty(B)
    tx = np.empty(W)
    ty = np.empty(W)
    for b in range(B):
        for w in range(W):
            a_x, a_y = ax[b, w], ay[b, w]
            ddx = bx[b, w] - a_x
            ddy = by[b, w] - a_y
            scale = 0.0
            for h in range(H):
                d = abs(ddx * hnx[b, h] + ddy * hny[b, h])
                if d > scale:
                    scale = d
            scale = scale + 1e-300
            t_hi = math.inf
            t_lo = -math.inf
            blocked = False
            for h in range(H):
                num = hc[b, h] - (a_x * hnx[b, h] + a_y * hny[b, h])
                den = ddx * hnx[b, h] + ddy * hny[b, h]
                if abs(den) <= 1e-13 * scale:       # parallel to the half-plane
                    if num < 0.0:
                        blocked = True
                else:
                    ratio = num / den
                    if den > 0.0:
                        if ratio < t_hi:
                            t_hi = ratio
                    elif ratio > t_lo:
                        t_lo = ratio
            t0 = max(t_lo, 0.0)
            t1 = min(t_hi, 1.0)
            ok = t1 > t0 and not blocked
            sx = a_x + t0 * ddx
            sy = a_y + t0 * ddy
            ex = a_x + t1 * ddx
            ey = a_y + t1 * ddy
            cross[b, w] = sx * ey - sy * ex if ok else 0.0
            smx[b, w] = sx + ex
            smy[b, w] = sy + ey
            tx[w] = ey - sy if ok else 0.0
            ty[w] = sx - ex if ok else 0.0
        gx[b] = pairwise_sum(tx, W)
        gy[b] = pairwise_sum(ty, W)
    return cross, smx, smy, gx, gy
