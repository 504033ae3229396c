"""Incremental row coverage: the particle fraction on fixed horizontal lines, one move at a time.

The penetrable sampler moves one particle at a time and must know, for each proposed pose,
how much new area the particle would add to the union of the others. This module keeps the
union of all particles on ``n_rows`` fixed horizontal lines ``y_j = (j + 1/2) h`` of the
periodic box (``h = box / n_rows``) as exact 1-D interval unions, so that

``E(config) = h * sum_j |union of the chords on line j| / box^2``

(exact in x, midpoint rule in y) changes by ``(u_new - u_old) / box^2`` when one particle
moves, where ``u`` is the particle's *own* area on the lines: the part of its chords not
covered by any other particle. ``u`` of a pose costs one bounding box of rows, and the
structure stays consistent to round-off however many moves are made (it is the estimator
``E`` of the current configuration, not an accumulation of approximate increments).

Data layout (all arrays in the namespace ``xp``; ``C`` slots per row, grown on demand):

- ``start[n_rows, C]``, ``length[n_rows, C]``: the raw chords (start wrapped into
  ``[0, box)``; an empty slot has length 0 and owner -1);
- ``table[n_rows, U, 3]``: per row, the union as sorted disjoint pieces (start, length, covered
  length before the piece), compacted to the front; a piece starting at 0 opens every row and
  padding pieces start at ``box`` with the row total as prefix, so that one flat
  ``searchsorted`` over ``keys = row * W + start`` finds the piece of any query.

The covered length of ``[0, x)`` on row j is ``F_j(x) = prefix[k] + clip(x - start[k], 0,
length[k])`` with k the last piece starting at or before x; a chord ``[a, a + L)`` (any a, wrapped
periodically) is covered over ``F_j(a' + L) - F_j(a')`` with ``a' = a mod box`` and ``F`` extended
by ``F_j(x + box) = F_j(x) + F_j(box)``.
"""

from __future__ import annotations

import math

import numpy as np

from ..shapes import Shape

__all__ = ["RowCoverage", "polygon_chord"]


def _cummax(xp, a):
    """Inclusive running maximum along the last axis by doubling (portable to CuPy)."""
    n = a.shape[-1]
    s = 1
    while s < n:
        a = xp.concatenate([a[..., :s], xp.maximum(a[..., s:], a[..., :-s])], axis=-1)
        s *= 2
    return a


class RowCoverage:
    """Exact interval unions of the particles on the fixed lines of a periodic box.

    Parameters
    ----------
    xp : module
        Array namespace.
    shape : Shape
    box : float
    n_rows : int
        Number of lines; ``h = box / n_rows``.
    chord : callable, optional
        ``chord(xp, dy, angle) -> (lo, hi)``; default ``shape.chord``. It must be a fixed
        function of its arguments: the structure's consistency relies on recomputing the same
        chords when a particle is removed.

    Notes
    -----
    Mutable state; one instance belongs to one sampler run.
    """

    def __init__(self, xp, shape: Shape, box: float, n_rows: int, chord=None):
        self.xp = xp
        self.shape = shape
        self.box = float(box)
        self.n_rows = int(n_rows)
        self.h = self.box / self.n_rows
        self.R = shape.circumradius
        self.K = int(math.ceil(2.0 * self.R / self.h)) + 2
        if self.K >= self.n_rows:
            raise ValueError("box too small for the row structure")
        self.W = 4.0 * self.box
        self._dirty = []
        self.chord = chord if chord is not None else shape.chord
        self._kk = xp.arange(self.K, dtype=xp.int64)

    # --- chords of poses --------------------------------------------------------------
    def pose_chords(self, x, y, angle):
        """Chords of poses on the rows they reach.

        Parameters
        ----------
        x, y, angle : arrays (B,) in ``xp`` (float64)

        Returns
        -------
        rows : int64 (B, K)
            Row indices (periodic).
        a : float64 (B, K)
            Chord starts wrapped into ``[0, box)``.
        L : float64 (B, K)
            Chord lengths (0 where the row misses the particle).
        """
        xp = self.xp
        ys = y / self.h
        j0 = xp.ceil(ys - self.R / self.h - 0.5)
        dy = (j0[:, None] - ys[:, None] + self._kk[None, :] + 0.5) * self.h
        lo, hi = self.chord(xp, dy, angle[:, None])
        L = xp.maximum(hi - lo, 0.0)
        a = xp.mod(x[:, None] + lo, self.box)
        a = xp.where(L > 0, a, 0.0)
        rows = (j0.astype(xp.int64)[:, None] + self._kk[None, :]) % self.n_rows
        return rows, a, L

    # --- building ---------------------------------------------------------------------
    def build(self, x, y, angle, capacity_factor: float = 1.2):
        """Insert all particles (poses as host or device arrays of shape (N,))."""
        xp = self.xp
        x = xp.asarray(x, dtype=xp.float64)
        y = xp.asarray(y, dtype=xp.float64)
        angle = xp.asarray(angle, dtype=xp.float64)
        N = int(x.shape[0])
        rows, a, L = self.pose_chords(x, y, angle)
        counts = xp.bincount(rows.reshape(-1), minlength=self.n_rows)
        C = int(max(8, math.ceil(capacity_factor * float(counts.max())) + 8))
        self.C = C
        self.start = xp.zeros((self.n_rows, C), dtype=xp.float64)
        self.length = xp.zeros((self.n_rows, C), dtype=xp.float64)
        self.owner = xp.full((self.n_rows, C), -1, dtype=xp.int64)
        # slot of (particle, k): rank of the entry within its row, by a stable sort on rows
        flat_rows = rows.reshape(-1)
        order = xp.argsort(flat_rows, kind="stable") if xp is np else xp.argsort(flat_rows)
        sorted_rows = flat_rows[order]
        first = xp.searchsorted(sorted_rows, sorted_rows, side="left")
        rank = xp.arange(flat_rows.shape[0], dtype=xp.int64) - first
        slot = xp.empty_like(rank)
        slot[order] = rank
        self.start[flat_rows, slot] = a.reshape(-1)
        self.length[flat_rows, slot] = L.reshape(-1)
        self.owner[flat_rows, slot] = xp.repeat(xp.arange(N, dtype=xp.int64), self.K)
        self.prow = rows.copy()                     # (N, K) rows of each particle
        self.pslot = slot.reshape(N, self.K)        # (N, K) its slot in each row
        self.U = 16
        self.table = xp.zeros((self.n_rows, self.U, 3), dtype=xp.float64)
        self.table[:, :, 0] = self.box
        self.keys = xp.zeros((self.n_rows, self.U), dtype=xp.float64)
        self.total = xp.zeros(self.n_rows, dtype=xp.float64)
        self._rebuild(xp.arange(self.n_rows, dtype=xp.int64))

    def _rebuild(self, rows):
        """Recompute the unions of the given rows (int64 array without duplicates).

        The union pieces are compacted to the front of each row (empty pieces go last with
        start = box), which keeps the searched key array small.
        """
        xp = self.xp
        box = self.box
        s = self.start[rows]
        e = s + self.length[rows]
        wrap = e > box
        s2 = xp.where(wrap, 0.0, box)
        e2 = xp.where(wrap, e - box, box)
        e1 = xp.minimum(e, box)
        zero = xp.zeros((rows.shape[0], 1), dtype=xp.float64)
        S = xp.concatenate([zero, s, s2], axis=1)
        E = xp.concatenate([zero, e1, e2], axis=1)
        order = xp.argsort(S, axis=1) + (xp.arange(S.shape[0]) * S.shape[1])[:, None]
        S = S.reshape(-1)[order]
        E = E.reshape(-1)[order]
        run = _cummax(xp, E)
        prev = xp.concatenate([zero, run[:, :-1]], axis=1)
        ns = xp.maximum(S, prev)
        nl = xp.maximum(E, prev) - ns
        csum = xp.cumsum(nl, axis=1)
        prefix = csum - nl
        # compact: the sentinel (column 0) and the non-empty pieces, in order
        keep = nl > 0
        keep[:, 0] = True
        rank = xp.cumsum(keep, axis=1) - 1
        count = int(rank[:, -1].max()) + 1
        if count > self.U:
            self._resize_union(max(2 * self.U, count + 8))
        U = self.U
        r_idx, c_idx = xp.nonzero(keep)
        dest = rank[r_idx, c_idx]
        rr = rows[r_idx]
        # padding pieces start at box with the row total as prefix, so F(box) = total
        self.table[rows] = 0.0
        self.table[rows, :, 0] = box
        self.table[rows, :, 2] = csum[:, -1:]
        self.table[rr, dest, 0] = ns[r_idx, c_idx]
        self.table[rr, dest, 1] = nl[r_idx, c_idx]
        self.table[rr, dest, 2] = prefix[r_idx, c_idx]
        self.total[rows] = csum[:, -1]
        self.keys[rows] = rows.astype(xp.float64)[:, None] * self.W + self.table[rows, :U, 0]

    def _resize_union(self, U: int):
        xp = self.xp
        old_U = self.U
        table = xp.zeros((self.n_rows, U, 3), dtype=xp.float64)
        table[:, :, 0] = self.box
        table[:, :old_U] = self.table
        keys = xp.arange(self.n_rows, dtype=xp.float64)[:, None] * self.W + table[:, :, 0]
        self.table, self.keys, self.U = table, keys, U

    # --- queries ----------------------------------------------------------------------
    def covered(self, rows, a, L):
        """Covered length of the chords ``[a, a + L)`` (a in [0, box), L < box), any shape."""
        self.flush()
        xp = self.xp
        box = self.box
        b = a + L
        over = b > box
        br = xp.where(over, b - box, b)
        rf = rows.astype(xp.float64) * self.W
        q = xp.concatenate([(rf + a).reshape(-1), (rf + br).reshape(-1)])
        idx = xp.searchsorted(self.keys.reshape(-1), q, side="right") - 1
        t = self.table.reshape(-1, 3)[idx]
        xq = xp.concatenate([a.reshape(-1), br.reshape(-1)])
        F = t[:, 2] + xp.clip(xq - t[:, 0], 0.0, t[:, 1])
        n = a.size
        Fa = F[:n].reshape(a.shape)
        Fb = F[n:].reshape(a.shape) + xp.where(over, self.total[rows], 0.0)
        return Fb - Fa

    def own_area(self, rows, a, L):
        """Area of chords not covered by the structure: ``h * sum_k (L - covered)``.

        Parameters
        ----------
        rows, a, L : arrays (B, K) from :meth:`pose_chords`

        Returns
        -------
        float64 array (B,): the poses' own areas on the lines (box units squared).
        """
        xp = self.xp
        own = xp.where(L > 0, L - self.covered(rows, a, L), 0.0)
        return self.h * own.sum(axis=1)

    def fraction(self) -> float:
        """The estimator ``E`` of the current configuration."""
        self.flush()
        return float(self.total.sum()) * self.h / self.box**2

    # --- moves ------------------------------------------------------------------------
    def remove(self, i: int):
        """Take particle i out of its rows.

        Returns
        -------
        rows, a, L : arrays (1, K)
            Its chords, as :meth:`pose_chords` gives them (to evaluate or re-insert it).
        """
        r, sl = self.prow[i], self.pslot[i]
        a, L = self.start[r, sl].copy(), self.length[r, sl].copy()
        self.length[r, sl] = 0.0
        self.owner[r, sl] = -1
        self._dirty.append(r)
        return r[None, :].copy(), a[None, :], L[None, :]

    def insert(self, i: int, rows, a, L):
        """Put particle i back with chords ``rows, a, L`` of shape (K,)."""
        xp = self.xp
        free = self.owner[rows] < 0
        if not bool(free.any(axis=1).all()):
            self._grow()
            free = self.owner[rows] < 0
        slot = xp.argmax(free.astype(xp.int8), axis=1)
        self.start[rows, slot] = a
        self.length[rows, slot] = L
        self.owner[rows, slot] = i
        self.prow[i] = rows
        self.pslot[i] = slot
        self._dirty.append(rows)

    def flush(self):
        """Rebuild the unions of the rows changed since the last query (one batched call)."""
        if self._dirty:
            rows = self.xp.unique(self.xp.concatenate(self._dirty))
            self._dirty = []
            self._rebuild(rows)

    def _grow(self):
        """Add slots to every row (rare: a row became more crowded than ever before)."""
        xp = self.xp
        C = max(8, self.C // 4)
        pad = lambda a, v: xp.concatenate(  # noqa: E731
            [a, xp.full((self.n_rows, C), v, dtype=a.dtype)], axis=1
        )
        self.start = pad(self.start, 0.0)
        self.length = pad(self.length, 0.0)
        self.owner = pad(self.owner, -1)
        self.C = self.C + C


def polygon_chord(poly_local: np.ndarray):
    """Chord function of a convex polygon (exact for it), vectorized over poses.

    For each pose the rotated ring is split at its lowest and highest vertices into the
    right chain (y increasing, counter-clockwise) and the left chain; the chord ends on a
    row are found by one flat ``searchsorted`` per chain over all poses and linear
    interpolation along the crossing edge. Cost O(V + K log V) per pose instead of O(V K)
    half-plane tests, which makes curved shapes (through their area-preserving polygon)
    as cheap as polygons.

    Parameters
    ----------
    poly_local : ndarray (V, 2)
        Counter-clockwise vertices in the particle frame.

    Returns
    -------
    callable ``chord(xp, dy, angle) -> (lo, hi)`` with ``dy`` of shape (B, K) and ``angle`` of
    shape (B, 1); empty chords have ``lo > hi``.
    """
    poly_local = np.asarray(poly_local, dtype=np.float64)
    V = poly_local.shape[0]
    reach = float(np.hypot(poly_local[:, 0], poly_local[:, 1]).max())
    Wk = 4.0 * reach + 1.0

    cache = {}

    def chord(xp, dy, angle):
        if xp not in cache:                      # one host-to-device copy per namespace
            cache[xp] = (xp.asarray(poly_local[:, 0]), xp.asarray(poly_local[:, 1]))
        vx, vy = cache[xp]
        th = angle[:, 0]
        c, s = xp.cos(th)[:, None], xp.sin(th)[:, None]
        px = c * vx[None, :] - s * vy[None, :]
        py = s * vx[None, :] + c * vy[None, :]
        B = px.shape[0]
        ib = xp.argmin(py, axis=1)
        it = xp.argmax(py, axis=1)
        k = xp.arange(V + 1)
        rowbase = (xp.arange(B) * V)[:, None]
        idx = rowbase + (ib[:, None] + k[None, :]) % V          # ring from the bottom vertex
        rx = px.reshape(-1)[idx]
        ry = py.reshape(-1)[idx]
        pt = ((it - ib) % V)[:, None]                           # position of the top vertex
        ring = (xp.arange(B) * (V + 1))[:, None]
        y_top = ry.reshape(-1)[ring + pt]
        y_bot = ry[:, :1]
        # right chain: ring positions 0..pt (y non-decreasing), padded with the top;
        # left chain: ring positions V, V-1, ..., pt (y non-decreasing), padded
        rev = xp.maximum(V - k[None, :], pt)
        yr = xp.where(k[None, :] <= pt, ry, y_top)
        yl = ry.reshape(-1)[ring + rev]
        xl = rx.reshape(-1)[ring + rev]
        off = (xp.arange(B, dtype=xp.float64) * Wk)[:, None]
        q = (off + dy).reshape(-1)
        ends = []
        for keys, xs, last in ((yr, rx, pt), (yl, xl, V - pt)):
            j = xp.searchsorted((off + keys).reshape(-1), q, side="right").reshape(dy.shape)
            j = xp.clip(j - 1 - ring, 0, xp.maximum(last - 1, 0)) + ring
            kf, xf = keys.reshape(-1), xs.reshape(-1)
            y0, y1 = kf[j], kf[j + 1]
            x0, x1 = xf[j], xf[j + 1]
            dyy = y1 - y0
            t = xp.clip((dy - y0) / xp.where(dyy > 0, dyy, 1.0), 0.0, 1.0)
            ends.append(x0 + t * (x1 - x0))
        hi, lo = ends
        inside = (dy >= y_bot) & (dy <= y_top)
        big = 4.0 * reach
        return xp.where(inside, lo, big), xp.where(inside, hi, -big)

    return chord
