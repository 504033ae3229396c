"""Batched exact geometry of convex polygons: intersection area and centroid, separation.

All functions take the array namespace ``xp`` and polygons as arrays of shape (B, V, 2) with
counter-clockwise vertices, one polygon pair per batch row; they never loop in Python over
pairs, so one call serves all contacts of a DEM step on a GPU.

Intersection area and centroid come from Green's theorem: the boundary of ``P ∩ Q`` is made of
the parts of P's edges inside Q and of Q's edges inside P. Each such part is a single segment
(the edge clipped to a convex polygon: Cyrus–Beck), and

    |P ∩ Q| = 1/2 Σ_segments (s × e),      c = 1/(6 |P ∩ Q|) Σ_segments (s + e)(s × e)

for segments from s to e (``×`` the 2D cross product). No vertex ordering or sorting is
needed, which is what makes the kernel batchable. Cost O(B n m).
"""

from __future__ import annotations

__all__ = ["convex_overlap", "sat_overlap", "transform", "polygon_area"]


def transform(xp, poly, x, y, angle):
    """Place a local polygon at poses.

    Parameters
    ----------
    poly : array (V, 2)
        Vertices in the particle frame.
    x, y, angle : arrays (B,)
        Poses (box units, radians).

    Returns
    -------
    array (B, V, 2)
    """
    poly = xp.asarray(poly)
    c = xp.cos(angle)[:, None]
    s = xp.sin(angle)[:, None]
    px = x[:, None] + c * poly[None, :, 0] - s * poly[None, :, 1]
    py = y[:, None] + s * poly[None, :, 0] + c * poly[None, :, 1]
    return xp.stack([px, py], axis=-1)


def polygon_area(xp, P):
    """Shoelace area of counter-clockwise polygons (B, V, 2) -> (B,)."""
    x, y = P[..., 0], P[..., 1]
    return 0.5 * (x * xp.roll(y, -1, axis=-1) - xp.roll(x, -1, axis=-1) * y).sum(axis=-1)


def _halfplanes(xp, Q):
    """Outward normals (B, m, 2) and offsets (B, m) of a CCW polygon: inside is n.x <= c."""
    e = xp.roll(Q, -1, axis=1) - Q
    n = xp.stack([e[..., 1], -e[..., 0]], axis=-1)
    c = (n * Q).sum(axis=-1)
    return n, c


def _clipped_edge_terms(xp, P, Q, second: bool = False):
    """Green's-theorem terms of P's edges clipped to Q.

    An edge of P lying on an edge line of Q is kept in the first pass; in the second pass
    (``second=True``, Q's edges against P) such an edge is dropped when it runs in the same
    direction as P's edge, so a boundary shared by both polygons counts once (identical
    polygons, the covariogram at r = 0), while oppositely oriented shared edges (touching
    polygons) still cancel.

    Returns
    -------
    cross : (B, n)   s × e of each clipped edge (0 where the edge misses Q)
    sx, sy : (B, n)  s + e components (for the centroid)
    """
    a = P
    d = xp.roll(P, -1, axis=1) - P  # (B, n, 2)
    nq, cq = _halfplanes(xp, Q)  # (B, m, 2), (B, m)
    # num[b, k, j] = c_j - n_j . a_k ; den[b, k, j] = n_j . d_k  (components written out:
    # a (B, n, m, 2) temporary would double the memory traffic of this hot loop)
    nx, ny = nq[:, None, :, 0], nq[:, None, :, 1]
    num = cq[:, None, :] - (a[:, :, None, 0] * nx + a[:, :, None, 1] * ny)
    den = d[:, :, None, 0] * nx + d[:, :, None, 1] * ny
    # Thresholds relative to the edge scale, so that an edge parallel to a half-plane's
    # boundary is treated as parallel instead of giving a huge ratio.
    scale = xp.abs(den).max(axis=-1, keepdims=True) + 1e-300
    par = xp.abs(den) <= 1e-13 * scale
    safe = xp.where(par, 1.0, den)
    ratio = num / safe
    inf = xp.inf
    t_hi = xp.where(~par & (den > 0), ratio, inf).min(axis=-1)
    t_lo = xp.where(~par & (den < 0), ratio, -inf).max(axis=-1)
    blocked_by = par & (num < 0)
    if second:
        size = xp.abs(P).max(axis=(1, 2))[:, None, None] + xp.abs(Q).max(axis=(1, 2))[:, None, None]
        nlen = xp.sqrt(nx * nx + ny * ny)
        on_line = par & (xp.abs(num) <= 1e-12 * nlen * size)
        same_dir = (-d[:, :, None, 0] * ny + d[:, :, None, 1] * nx) > 0
        blocked_by = blocked_by | (on_line & same_dir)
    blocked = blocked_by.any(axis=-1)
    t0 = xp.maximum(t_lo, 0.0)
    t1 = xp.minimum(t_hi, 1.0)
    ok = (t1 > t0) & ~blocked
    t0 = xp.where(ok, t0, 0.0)
    t1 = xp.where(ok, t1, 0.0)
    s = a + t0[..., None] * d
    e = a + t1[..., None] * d
    cross = s[..., 0] * e[..., 1] - s[..., 1] * e[..., 0]
    cross = xp.where(ok, cross, 0.0)
    return cross, s[..., 0] + e[..., 0], s[..., 1] + e[..., 1]


def convex_overlap(xp, P, Q, max_elements: int = 1 << 24):
    """Area and centroid of the intersection of convex polygons, pair by pair.

    ``A = |P ∩ Q|``, ``c = (1/A) ∫_{P∩Q} x dx`` (Green's theorem over clipped edges).

    Parameters
    ----------
    xp : module
        Array namespace.
    P : array (B, n, 2)
    Q : array (B, m, 2)
        Counter-clockwise convex polygons (box units); pair b is ``P[b], Q[b]``.
    max_elements : int
        Bound on ``B n m`` per pass: larger batches are split, so temporaries stay near
        ``max_elements`` x 8 bytes x a few (about 0.5 GB at the default).

    Returns
    -------
    area : array (B,)
        Intersection areas (0 for disjoint pairs).
    cx, cy : arrays (B,)
        Centroids (NaN where the area is 0).
    """
    per_pair = max(1, P.shape[1] * Q.shape[1])
    step = max(1, max_elements // per_pair)
    if P.shape[0] > step:
        parts = [
            _convex_overlap(xp, P[i : i + step], Q[i : i + step])
            for i in range(0, P.shape[0], step)
        ]
        return tuple(xp.concatenate([p[k] for p in parts]) for k in range(3))
    return _convex_overlap(xp, P, Q)


def _convex_overlap(xp, P, Q):
    # Work relative to P's first vertex: the cross products are then of local size and do
    # not lose digits when the box is large.
    ref = P[:, :1, :]
    P = P - ref
    Q = Q - ref
    c1, sx1, sy1 = _clipped_edge_terms(xp, P, Q)
    c2, sx2, sy2 = _clipped_edge_terms(xp, Q, P, second=True)
    area = 0.5 * (c1.sum(-1) + c2.sum(-1))
    mx = ((sx1 * c1).sum(-1) + (sx2 * c2).sum(-1)) / 6.0
    my = ((sy1 * c1).sum(-1) + (sy2 * c2).sum(-1)) / 6.0
    pos = area > 0
    safe = xp.where(pos, area, 1.0)
    cx = xp.where(pos, mx / safe + ref[:, 0, 0], xp.nan)
    cy = xp.where(pos, my / safe + ref[:, 0, 1], xp.nan)
    return xp.maximum(area, 0.0), cx, cy


def sat_overlap(xp, P, Q):
    """Separating-axis test: do the interiors of convex polygons overlap?

    For convex polygons a separating line exists iff one of the edge normals of P or Q
    separates their projections; touching (projections meeting at a point) is not overlap.

    Parameters
    ----------
    P : array (B, n, 2), Q : array (B, m, 2)
        Counter-clockwise convex polygons.

    Returns
    -------
    bool array (B,)
    """
    ref = P[:, :1, :]
    P = P - ref
    Q = Q - ref
    n_p, c_p = _halfplanes(xp, P)
    n_q, c_q = _halfplanes(xp, Q)
    # P's outward normal j separates if every vertex of Q lies on its outer side
    q_proj = (Q[:, None, :, 0] * n_p[:, :, None, 0] + Q[:, None, :, 1] * n_p[:, :, None, 1]).min(
        axis=-1
    )  # (B, n)
    p_proj = (P[:, None, :, 0] * n_q[:, :, None, 0] + P[:, None, :, 1] * n_q[:, :, None, 1]).min(
        axis=-1
    )  # (B, m)
    sep = (q_proj >= c_p).any(axis=-1) | (p_proj >= c_q).any(axis=-1)
    return ~sep
