"""Contacts of congruent convex particles in a periodic box: broad phase, overlap, separation.

- :func:`neighbor_pairs`: periodic cell list (cells of side >= the cutoff, half-shell of 5
  neighbour cells), all in array operations: every pair closer than the cutoff once.
- :func:`slab_overlap`: area and centroid of the intersection of two convex polygons, touching
  only the edges that matter. With ``n`` the unit vector between the centres, the
  intersection lies in the slab ``T`` between Q's back supporting line and P's front one;
  inside ``T`` each polygon equals ``T`` cut by the half-planes of its edges that meet ``T``
  (a segment from a point of ``P ∩ T`` to any point of ``T`` leaves P through such an edge).
  So each edge of P that meets ``T`` is clipped (Cyrus–Beck) by the two slab lines and the
  half-planes of Q's edges that meet ``T``, and vice versa; Green's theorem over the clipped
  pieces gives the area and centroid exactly. For a shallow contact of two 64-gons ``T`` holds
  a handful of edges, so the cost is O(w^2) per pair instead of O(V^2).
- :func:`polygons_separated` (separating-axis theorem on the exact vertices) and
  :func:`superellipses_separated` (a separating direction of the true curves, found on the
  support functions and certified by their exact values): the tests that decide "no
  overlap" on the true shapes.

All functions take the array namespace ``xp`` and arrays on its device.
"""

from __future__ import annotations

import functools
import math
import os

import numpy as np

__all__ = [
    "neighbor_pairs",
    "best_axis",
    "slab_overlap",
    "windowed_overlap",
    "normal_angles",
    "window_sizes",
    "polygons_separated",
    "superellipses_separated",
    "min_image",
]


def min_image(xp, dx, box: float):
    """Minimum-image offsets in the periodic box."""
    return dx - box * xp.round(dx / box)


def neighbor_pairs(xp, x, y, box: float, cutoff: float):
    """All pairs with minimum-image centre distance below ``cutoff``.

    Parameters
    ----------
    xp : module
    x, y : arrays (N,)
        Centres in ``[0, box)`` (box units).
    box, cutoff : float

    Returns
    -------
    i, j : int64 arrays (P,)
        Pairs with ``i != j``, each unordered pair once.
    dx, dy : float64 arrays (P,)
        Minimum-image offset of j from i.
    """
    N = int(x.shape[0])
    nc = int(box // cutoff)
    if nc < 3 or N < 64:
        # small systems: all pairs (the cell list needs >= 3 cells per side to avoid
        # counting a pair through two different neighbour cells)
        ii, jj = np.triu_indices(N, 1)
        i = xp.asarray(ii.astype(np.int64))
        j = xp.asarray(jj.astype(np.int64))
    else:
        cs = box / nc
        cx = xp.clip(xp.floor(x / cs).astype(xp.int64), 0, nc - 1)
        cy = xp.clip(xp.floor(y / cs).astype(xp.int64), 0, nc - 1)
        cell = cy * nc + cx
        order = xp.argsort(cell)
        counts = xp.bincount(cell, minlength=nc * nc)
        first = xp.cumsum(counts) - counts
        occ = int(counts.max())
        k = xp.arange(occ, dtype=xp.int64)
        ii, jj = [], []
        # half shell: the own cell (pairs i < j) and 4 of the 8 neighbours
        for ox, oy in ((0, 0), (1, 0), (1, 1), (0, 1), (-1, 1)):
            nb = ((cy + oy) % nc) * nc + (cx + ox) % nc
            n_nb = counts[nb]
            slot = first[nb][:, None] + k[None, :]
            valid = k[None, :] < n_nb[:, None]
            cand = order[xp.where(valid, slot, 0)]
            me = xp.arange(N, dtype=xp.int64)[:, None] + 0 * cand   # a real array, not a view
            if ox == 0 and oy == 0:
                valid = valid & (cand > me)
            ii.append(me[valid])
            jj.append(cand[valid])
        i = xp.concatenate(ii)
        j = xp.concatenate(jj)
    dx = min_image(xp, x[j] - x[i], box)
    dy = min_image(xp, y[j] - y[i], box)
    near = dx * dx + dy * dy < cutoff * cutoff
    return i[near], j[near], dx[near], dy[near]


def _rotate(xp, poly, angle):
    """Local polygon (V, 2) rotated to the angles (B,): offsets from the centre (B, V, 2)."""
    c = xp.cos(angle)[:, None]
    s = xp.sin(angle)[:, None]
    px = c * poly[None, :, 0] - s * poly[None, :, 1]
    py = s * poly[None, :, 0] + c * poly[None, :, 1]
    return px, py


def _slab(xp, Px, Py, Qx, Qy, dx, dy, axis=None):
    """Slab containing ``P ∩ Q``: unit normal n, P's and Q's projections on it (from P's
    centre), t0 (Q's back) and t1 (P's front).

    ``axis = (nx, ny, t0, t1)`` gives the slab directly (any slab containing the overlap is
    valid, e.g. from support-function bounds); by default it is the centre line with the
    polygons' own extreme projections.
    """
    if axis is None:
        dist = xp.sqrt(dx * dx + dy * dy)
        safe = xp.where(dist > 0, dist, 1.0)
        nx = xp.where(dist > 0, dx / safe, 1.0)
        ny = xp.where(dist > 0, dy / safe, 0.0)
    else:
        nx, ny = axis[0], axis[1]
    pp = Px * nx[:, None] + Py * ny[:, None]             # P's projections (from c_P)
    qp = Qx * nx[:, None] + Qy * ny[:, None] + (dx * nx + dy * ny)[:, None]
    if axis is None:
        return nx, ny, pp, qp, qp.min(axis=1), pp.max(axis=1)
    return nx, ny, pp, qp, axis[2], axis[3]


def best_axis(xp, shape, sigma: float, ai, aj, dx, dy, n_dir: int = 13, spread: float = 1.2):
    """A thin slab around the contact of two contact shapes, from the true support function.

    The contact polygons lie inside ``sigma`` times the true shapes, so along any unit n the
    slab ``t0 <= n . p <= t1`` with ``t0 = d . n - sigma h_j(-n)`` and ``t1 = sigma h_i(n)``
    contains their intersection. Among ``n_dir`` directions within ``spread`` radians of the
    centre line the thinnest slab is taken (``t0 > t1``: the pair is certainly apart): for a
    shallow contact it is about the penetration depth, so only a few edges meet it.

    Returns
    -------
    nx, ny, t0, t1 : arrays (B,)
    """
    base = xp.arctan2(dy, dx)
    grid = xp.linspace(-spread, spread, n_dir)
    th = base[:, None] + grid[None, :]
    nx, ny = xp.cos(th), xp.sin(th)
    t1 = sigma * shape.support(xp, nx, ny, ai[:, None])
    t0 = dx[:, None] * nx + dy[:, None] * ny - sigma * shape.support(xp, -nx, -ny, aj[:, None])
    k = xp.argmax(t0 - t1, axis=1)[:, None]
    take = lambda a: xp.take_along_axis(a, k, axis=1)[:, 0]  # noqa: E731
    return take(nx), take(ny), take(t0), take(t1)


def window_sizes(xp, poly, ai, aj, dx, dy, axis=None):
    """Edges of each polygon that meet the contact slab (the window each pair needs).

    Returns
    -------
    w : int64 array (B,)
        ``max`` over the two polygons of the number of edges meeting the slab (0 if the
        slab is empty: the pair is apart).
    """
    Px, Py = _rotate(xp, poly, ai)
    Qx, Qy = _rotate(xp, poly, aj)
    _, _, pp, qp, t0, t1 = _slab(xp, Px, Py, Qx, Qy, dx, dy, axis)
    mp = xp.maximum(pp, xp.roll(pp, -1, axis=1)) >= t0[:, None]
    mq = xp.minimum(qp, xp.roll(qp, -1, axis=1)) <= t1[:, None]
    w = xp.maximum(mp.sum(axis=1), mq.sum(axis=1))
    return xp.where(t0 < t1, w, 0)


def _window(xp, mask, W: int):
    """Start index of the cyclic run of True in each row of ``mask`` (B, V); W edges from it."""
    B, V = mask.shape
    prev = xp.roll(mask, 1, axis=1)
    begin = mask & ~prev
    has = begin.any(axis=1)
    start = xp.where(has, xp.argmax(begin.astype(xp.int8), axis=1), 0)
    return (start[:, None] + xp.arange(W)[None, :]) % V


def _clip_terms(xp, ax, ay, bx, by, hnx, hny, hc):
    """Green's terms of segments a->b clipped by half-planes ``hn . p <= hc``.

    ax, ay, bx, by : (B, W) segment ends; hnx, hny, hc : (B, H) half-planes.
    Returns cross (B, W) = s x e and the sums s + e, for the clipped pieces, and (B,) the sum
    over the pieces of their outward normal times their length.

    On NumPy the compiled loop of :mod:`._clip_kernel` does it (the same results bit for bit,
    4-6x faster); :func:`_clip_terms_xp` runs on CuPy, or without numba.
    """
    if xp is np and ax.shape[1] <= 128 and (loop := _compiled_clip()) is not None:
        c = np.ascontiguousarray
        return loop(*(c(v, np.float64) for v in (ax, ay, bx, by, hnx, hny, hc)))
    return _clip_terms_xp(xp, ax, ay, bx, by, hnx, hny, hc)


@functools.cache
def _compiled_clip():
    """The numba loop of :mod:`._clip_kernel`, or None (numba missing, ``PIPELINE_NUMBA=0``)."""
    if os.environ.get("PIPELINE_NUMBA", "1") == "0":
        return None
    try:
        from ._clip_kernel import clip_terms_loop  # noqa: PLC0415 - only when a DEM runs
    except ImportError:  # pragma: no cover - numba is a dependency; kept optional
        return None
    return clip_terms_loop


def _clip_terms_xp(xp, ax, ay, bx, by, hnx, hny, hc):
    """:func:`_clip_terms` in array operations of ``xp`` (CuPy, or NumPy without numba)."""
    ddx = bx - ax
    ddy = by - ay
    num = hc[:, None, :] - (ax[:, :, None] * hnx[:, None, :] + ay[:, :, None] * hny[:, None, :])
    den = ddx[:, :, None] * hnx[:, None, :] + ddy[:, :, None] * hny[:, None, :]
    scale = xp.abs(den).max(axis=-1, keepdims=True) + 1e-300
    par = xp.abs(den) <= 1e-13 * scale
    ratio = num / xp.where(par, 1.0, den)
    t_hi = xp.where(~par & (den > 0), ratio, xp.inf).min(axis=-1)
    t_lo = xp.where(~par & (den < 0), ratio, -xp.inf).max(axis=-1)
    blocked = (par & (num < 0)).any(axis=-1)
    t0 = xp.maximum(t_lo, 0.0)
    t1 = xp.minimum(t_hi, 1.0)
    ok = (t1 > t0) & ~blocked
    sx, sy = ax + t0 * ddx, ay + t0 * ddy
    ex, ey = ax + t1 * ddx, ay + t1 * ddy
    cross = xp.where(ok, sx * ey - sy * ex, 0.0)
    # the pieces' outward normals times their lengths (for the area-gradient normal)
    gx = xp.where(ok, ey - sy, 0.0).sum(axis=1)
    gy = xp.where(ok, sx - ex, 0.0).sum(axis=1)
    return cross, sx + ex, sy + ey, gx, gy


def _edge_overlap(xp, pa, pb, qa, qb, nx, ny, t0, t1):
    """Overlap terms of two edge sets restricted to the slab ``t0 <= n.p <= t1``.

    ``pa, pb`` (and ``qa, qb``) are ``(ax, ay)`` / ``(bx, by)`` tuples of (B, E) arrays: the
    edges of P (of Q) that can meet the other polygon. Each edge is clipped to the other
    polygon's window half-planes and the slab (Green's theorem, as in pipeline.geometry).

    Returns
    -------
    area, cx, cy, gx, gy : arrays (B,)
        Overlap area, centroid and area gradient; 0 where ``valid`` is False.
    valid : bool array (B,)
    """
    pax, pay = pa
    pbx, pby = pb
    qax, qay = qa
    qbx, qby = qb
    # half-planes n . p <= c of the window edges (outward normal of a CCW edge: (ey, -ex))
    pnx, pny = pby - pay, -(pbx - pax)
    qnx, qny = qby - qay, -(qbx - qax)
    pc = pnx * pax + pny * pay
    qc = qnx * qax + qny * qay
    # the slab: t0 <= n . p <= t1, i.e. (-n) . p <= -t0 and n . p <= t1
    snx = xp.stack([-nx, nx], axis=1)
    sny = xp.stack([-ny, ny], axis=1)
    sc = xp.stack([-t0, t1], axis=1)
    c1, sx1, sy1, g1x, g1y = _clip_terms(
        xp, pax, pay, pbx, pby, xp.concatenate([qnx, snx], 1), xp.concatenate([qny, sny], 1),
        xp.concatenate([qc, sc], 1))
    c2, sx2, sy2, g2x, g2y = _clip_terms(
        xp, qax, qay, qbx, qby, xp.concatenate([pnx, snx], 1), xp.concatenate([pny, sny], 1),
        xp.concatenate([pc, sc], 1))
    area = 0.5 * (c1.sum(1) + c2.sum(1))
    mx = ((sx1 * c1).sum(1) + (sx2 * c2).sum(1)) / 6.0
    my = ((sy1 * c1).sum(1) + (sy2 * c2).sum(1)) / 6.0
    pos = (area > 0) & (t0 < t1)
    safe = xp.where(pos, area, 1.0)
    z = lambda v: xp.where(pos, v, 0.0)  # noqa: E731
    return z(area), z(mx / safe), z(my / safe), z(g1x - g2x), z(g1y - g2y), pos


def slab_overlap(xp, poly, ai, aj, dx, dy, W: int, axis=None):
    """Intersection area and centroid of pairs of congruent convex polygons.

    Parameters
    ----------
    xp : module
    poly : array (V, 2)
        Counter-clockwise vertices in the particle frame (the force shape).
    ai, aj : arrays (B,)
        Angles of the two particles of each pair.
    dx, dy : arrays (B,)
        Offset of particle j's centre from particle i's.
    W : int
        Edges per polygon in the window, ``>=`` :func:`window_sizes` of every pair (``V``
        is always enough).
    axis : tuple of arrays (B,), optional
        ``(nx, ny, t0, t1)``: the slab (e.g. from :func:`best_axis`); default the centre
        line.

    Returns
    -------
    area : array (B,)
        ``|P_i ∩ P_j|`` (0 for disjoint pairs).
    cx, cy : arrays (B,)
        Centroid of the intersection relative to particle i's centre (0 where area is 0).
    gx, gy : arrays (B,)
        ``-2 dS/dd`` (S the overlap area, d the offset of j): the sum over the intersection's
        boundary pieces from P of their outward normals times lengths, minus that over Q's
        pieces (each sum is ``-dS/dd``, the chord between the two crossings turned by 90
        degrees). Its direction is the area-based contact normal from i to j.
    """
    V = poly.shape[0]
    W = min(int(W), V)
    Px, Py = _rotate(xp, poly, ai)
    Qx, Qy = _rotate(xp, poly, aj)
    Qx = Qx + dx[:, None]
    Qy = Qy + dy[:, None]
    nx, ny, pp, qp, t0, t1 = _slab(xp, Px, Py, Qx - dx[:, None], Qy - dy[:, None], dx, dy,
                                   axis)
    mp = xp.maximum(pp, xp.roll(pp, -1, axis=1)) >= t0[:, None]
    mq = xp.minimum(qp, xp.roll(qp, -1, axis=1)) <= t1[:, None]
    B = Px.shape[0]
    base = (xp.arange(B) * V)[:, None]
    ip = _window(xp, mp, W) + base
    iq = _window(xp, mq, W) + base
    nxt = lambda idx: (idx - base + 1) % V + base  # noqa: E731
    fPx, fPy, fQx, fQy = Px.reshape(-1), Py.reshape(-1), Qx.reshape(-1), Qy.reshape(-1)
    pax, pay, pbx, pby = fPx[ip], fPy[ip], fPx[nxt(ip)], fPy[nxt(ip)]
    qax, qay, qbx, qby = fQx[iq], fQy[iq], fQx[nxt(iq)], fQy[nxt(iq)]
    return _edge_overlap(xp, (pax, pay), (pbx, pby), (qax, qay), (qbx, qby), nx, ny, t0, t1)[:5]


def polygons_separated(xp, poly, ai, aj, dx, dy):
    """Separating-axis theorem for congruent convex polygons (exact vertices).

    Returns
    -------
    separated : bool array (B,)
        True when an edge normal of either polygon separates their projections
        (touching counts as separated: the interiors do not overlap).
    gap : array (B,)
        The largest separation along those normals (negative: the smallest penetration).
    """
    Px, Py = _rotate(xp, poly, ai)
    Qx, Qy = _rotate(xp, poly, aj)
    Qx = Qx + dx[:, None]
    Qy = Qy + dy[:, None]
    best = None
    for Ax, Ay, Bx, By in ((Px, Py, Qx, Qy), (Qx, Qy, Px, Py)):
        ex = xp.roll(Ax, -1, axis=1) - Ax
        ey = xp.roll(Ay, -1, axis=1) - Ay
        L = xp.sqrt(ex * ex + ey * ey)
        nx, ny = ey / L, -ex / L                                            # (B, V)
        a_max = (Ax * nx + Ay * ny)                                        # edge line offset
        b_min = (Bx[:, None, :] * nx[:, :, None] + By[:, None, :] * ny[:, :, None]).min(-1)
        g = (b_min - a_max).max(axis=1)
        best = g if best is None else xp.maximum(best, g)
    return best >= 0.0, best


def superellipses_separated(xp, shape, ai, aj, dx, dy, n_dir: int = 33, iterations: int = 40):
    """Certified separation of two true super-ellipses (or disks) by their support functions.

    Two convex bodies are disjoint iff some unit direction n has
    ``g(n) = d . n - h_i(n) - h_j(-n) > 0`` (d the offset of j from i, h the support
    function). g is evaluated on ``n_dir`` directions within 90 degrees of d and maximized by
    golden-section search around the best one; the value returned is g at the final
    direction, computed from the exact support function, so ``g > 0`` certifies separation
    (up to round-off, guarded by a relative margin of 1e-12). A pair that is not certified
    is treated as overlapping (the safe side).

    Returns
    -------
    separated : bool array (B,)
    gap : array (B,)
        The best ``g`` found (a lower bound on the distance of separated pairs).
    """
    def g(theta):
        nx, ny = xp.cos(theta), xp.sin(theta)
        return (dx[:, None] * nx + dy[:, None] * ny
                - shape.support(xp, nx, ny, ai[:, None])
                - shape.support(xp, -nx, -ny, aj[:, None]))

    base = xp.arctan2(dy, dx)
    grid = xp.linspace(-0.5 * math.pi, 0.5 * math.pi, n_dir)
    th = base[:, None] + grid[None, :]
    vals = g(th)
    k = xp.argmax(vals, axis=1)
    step = math.pi / (n_dir - 1)
    centre = base + grid[k]
    lo, hi = centre - step, centre + step
    r = 0.5 * (math.sqrt(5.0) - 1.0)
    c1 = hi - r * (hi - lo)
    c2 = lo + r * (hi - lo)
    f1 = g(c1[:, None])[:, 0]
    f2 = g(c2[:, None])[:, 0]
    for _ in range(iterations):
        left = f1 > f2                         # the maximum lies in [lo, c2]
        hi = xp.where(left, c2, hi)
        lo = xp.where(left, lo, c1)
        n1 = xp.where(left, hi - r * (hi - lo), c2)
        n2 = xp.where(left, c1, lo + r * (hi - lo))
        fe = g(xp.where(left, n1, n2)[:, None])[:, 0]
        f1, f2 = xp.where(left, fe, f2), xp.where(left, f1, fe)
        c1, c2 = n1, n2
    best = xp.maximum(vals.max(axis=1), xp.maximum(f1, f2))
    guard = 1e-12 * (xp.sqrt(dx * dx + dy * dy) + 2.0 * shape.circumradius)
    return best > guard, best



def normal_angles(poly: np.ndarray) -> np.ndarray:
    """Outward normal angles of the edges of a CCW convex polygon, unwrapped increasing (V,)."""
    e = np.roll(poly, -1, axis=0) - poly
    a = np.arctan2(-e[:, 0], e[:, 1])                 # angle of (e_y, -e_x)
    return a[0] + np.mod(a - a[0], 2.0 * np.pi)


def windowed_overlap(xp, poly, alpha, ai, aj, dx, dy, axis, W: int):
    """Intersection of congruent convex polygons through a window of W edges per polygon.

    Like :func:`slab_overlap`, but the window is placed around each polygon's extreme vertex
    along the slab normal (found from the edge normal angles, no full rotation), and only its
    ``W + 1`` vertices are placed: the cost is O(W^2) per pair whatever V.

    Parameters
    ----------
    poly : array (V, 2)
        Local CCW vertices.
    alpha : array (V,)
        :func:`normal_angles` of ``poly``.
    ai, aj, dx, dy : arrays (B,)
    axis : tuple (nx, ny, t0, t1) of arrays (B,)
        A slab containing the intersection (e.g. :func:`best_axis`).
    W : int
        Edges per window (``W >= V`` takes the whole polygons).

    Returns
    -------
    area, cx, cy, gx, gy : arrays (B,)
        As :func:`slab_overlap`.
    ok : bool array (B,)
        False where the edges meeting the slab do not fit in the window: redo those pairs
        with a larger W.
    """
    V = poly.shape[0]
    nx, ny, t0, t1 = axis
    full = W >= V
    W = min(W, V)
    half = W // 2
    two_pi = 2.0 * math.pi
    k = xp.arange(W + 1)

    def place(theta, ux, uy, shift_x, shift_y):
        # extreme vertex of the polygon at angle theta in the world direction (ux, uy)
        phi = xp.arctan2(uy, ux) - theta
        phi = alpha[0] + xp.mod(phi - alpha[0], two_pi)
        kstar = xp.searchsorted(alpha, phi, side="right") % V
        first = kstar - half if not full else xp.zeros_like(kstar)
        idx = (first[:, None] + k[None, :]) % V
        lx, ly = poly[idx, 0], poly[idx, 1]
        c, s = xp.cos(theta)[:, None], xp.sin(theta)[:, None]
        return c * lx - s * ly + shift_x[:, None], s * lx + c * ly + shift_y[:, None]

    zero = xp.zeros_like(dx)
    Px, Py = place(ai, nx, ny, zero, zero)
    Qx, Qy = place(aj, -nx, -ny, dx, dy)
    pp = Px * nx[:, None] + Py * ny[:, None]
    qp = Qx * nx[:, None] + Qy * ny[:, None]
    mp = xp.maximum(pp[:, :-1], pp[:, 1:]) >= t0[:, None]          # P edges meeting the cap
    mq = xp.minimum(qp[:, :-1], qp[:, 1:]) <= t1[:, None]          # Q edges meeting the cap
    if full:
        ok = xp.ones(dx.shape, dtype=bool)
    else:
        ok = ~mp[:, 0] & ~mp[:, -1] & ~mq[:, 0] & ~mq[:, -1]
    area, cx, cy, gx, gy = (xp.zeros(dx.shape, dtype=xp.float64) for _ in range(5))
    sel = xp.nonzero(ok & mp.any(axis=1) & mq.any(axis=1))[0]   # clip only what fits
    if sel.shape[0] == 0:
        return area, cx, cy, gx, gy, ok
    Px, Py, Qx, Qy = Px[sel], Py[sel], Qx[sel], Qy[sel]
    nx, ny, t0, t1 = nx[sel], ny[sel], t0[sel], t1[sel]
    pax, pay, pbx, pby = Px[:, :-1], Py[:, :-1], Px[:, 1:], Py[:, 1:]
    qax, qay, qbx, qby = Qx[:, :-1], Qy[:, :-1], Qx[:, 1:], Qy[:, 1:]
    terms = _edge_overlap(xp, (pax, pay), (pbx, pby), (qax, qay), (qbx, qby), nx, ny, t0, t1)
    for out, v in zip((area, cx, cy, gx, gy), terms[:5], strict=True):
        out[sel] = v
    return area, cx, cy, gx, gy, ok
