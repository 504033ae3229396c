"""The paper's point-sampled overlap (§2.1.2): area and centroid of each touching pair.

For every pair a uniform grid of ``n x n`` points (``n = ceil(sqrt(sample_points))``) covers
the rectangle where the two particles can overlap: the intersection of their axis-aligned
bounding boxes (the paper's rectangle covers both particles; the overlap lies in the
intersection, so the same number of points samples it more finely). Each point is tested
against both *true* shapes (``Shape.contains``); the overlap area is the count times the cell
area and the centroid is the mean of the points inside both. All pairs of a chunk are one
array operation (the paper's one-kernel-per-step GPU design); chunks bound the memory to
``chunk_points`` points at a time.

The estimate is what the paper uses for the force only: whether a pair overlaps, and the final
"no overlap" guarantee, are decided on the true shapes (:mod:`.contacts`).
"""

from __future__ import annotations

import math

__all__ = ["sampled_overlap"]


def sampled_overlap(xp, shape, scale: float, ai, aj, dx, dy, sample_points: int,
                    chunk_points: int = 8_000_000):
    """Overlap area and centroid of pairs by point sampling.

    Parameters
    ----------
    xp : module
    shape : Shape
    scale : float
        Both particles are the shape scaled by ``scale`` about their centres (the DEM's
        contact margin; 1 for the bare shape).
    ai, aj : arrays (B,)
        Angles of particles i and j.
    dx, dy : arrays (B,)
        Offset of j's centre from i's (minimum image).
    sample_points : int
        Points per pair (the paper uses >= 10^6).
    chunk_points : int
        Points held in memory at once.

    Returns
    -------
    area : array (B,)
    cx, cy : arrays (B,)
        Centroid relative to particle i's centre (0 where no point is inside both).
    """
    n = max(2, int(math.ceil(math.sqrt(sample_points))))
    B = int(ai.shape[0])
    area = xp.zeros(B, dtype=xp.float64)
    cx = xp.zeros(B, dtype=xp.float64)
    cy = xp.zeros(B, dtype=xp.float64)
    if B == 0:
        return area, cx, cy
    xi0, xi1, yi0, yi1 = (scale * h for h in shape.half_extents(xp, ai))
    xj0, xj1, yj0, yj1 = (scale * h for h in shape.half_extents(xp, aj))
    x0 = xp.maximum(xi0, dx + xj0)
    x1 = xp.minimum(xi1, dx + xj1)
    y0 = xp.maximum(yi0, dy + yj0)
    y1 = xp.minimum(yi1, dy + yj1)
    wx = xp.maximum(x1 - x0, 0.0)
    wy = xp.maximum(y1 - y0, 0.0)
    u = (xp.arange(n, dtype=xp.float64) + 0.5) / n          # cell centres in [0, 1]
    inv = 1.0 / scale
    per = max(1, chunk_points // (n * n))
    for s in range(0, B, per):
        sl = slice(s, s + per)
        px = x0[sl, None, None] + wx[sl, None, None] * u[None, None, :]
        py = y0[sl, None, None] + wy[sl, None, None] * u[None, :, None]
        a_i = ai[sl, None, None]
        a_j = aj[sl, None, None]
        inside = shape.contains(xp, px * inv, py * inv, a_i) & shape.contains(
            xp, (px - dx[sl, None, None]) * inv, (py - dy[sl, None, None]) * inv, a_j
        )
        cnt = inside.sum(axis=(1, 2)).astype(xp.float64)
        sx = xp.where(inside, px, 0.0).sum(axis=(1, 2))
        sy = xp.where(inside, py, 0.0).sum(axis=(1, 2))
        ok = cnt > 0
        safe = xp.where(ok, cnt, 1.0)
        area[sl] = cnt * wx[sl] * wy[sl] / (n * n)
        cx[sl] = xp.where(ok, sx / safe, 0.0)
        cy[sl] = xp.where(ok, sy / safe, 0.0)
    return area, cx, cy
