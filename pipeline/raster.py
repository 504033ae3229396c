"""Indicator function of the particle phase: periodic rasters, exact row sums, point tests.

Three views of the same set ``P = union of particles`` in the periodic box:

- :func:`coverage` / :func:`indicator`: how many particles cover each pixel centre of an
  ``n x n`` periodic grid. Each particle contributes one *span* of pixels per row, from the
  exact chord of the row's centre line (``Shape.chord``); spans go into a difference array
  (``+1`` at the first pixel, ``-1`` after the last, split at the periodic seam) that one
  cumulative sum turns into counts. Work is O(N K) for N particles of K rows each plus one
  pass over the image: only each particle's own rows are touched, never all pixels against
  all particles.
- :func:`row_fraction`: S1 from exact union lengths of ``n_rows`` horizontal lines (midpoint
  rule in y only); its error is far below pixel counting at equal cost (see its docstring).
- :func:`points_inside`: exact inside test of arbitrary points, through a cell index in which
  every particle is listed in each cell its bounding box touches.

Coordinates far from the origin (box 10^4) keep their precision: every per-particle base
(``floor(x / h)``) is taken in float64 and only offsets below one particle size are carried in
the working dtype, which may be float32 on a GPU.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidParameter
from .shapes import Shape

__all__ = [
    "grid_size",
    "coverage",
    "indicator",
    "row_fraction",
    "area_fraction",
    "points_inside",
]


def grid_size(box: float, d_eq: float, resolution: float) -> int:
    """Pixels per side for ``resolution`` pixels per ``d_eq``: ``round(box resolution / d_eq)``."""
    if not resolution > 0:
        raise InvalidParameter("resolution", resolution, "must be > 0 pixels per d_eq")
    return max(1, int(round(box * resolution / d_eq)))


def _as_xp(xp, a, dtype=np.float64):
    return xp.asarray(np.asarray(a, dtype=np.float64)).astype(dtype, copy=False)


def _row_chords(xp, shape: Shape, x, y, angle, box: float, n_rows: int, dtype):
    """Chords of every particle on every pixel-centre row it can reach.

    Returns
    -------
    rows : int64 array (N, K)
        Row index in ``[0, n_rows)`` (periodic).
    lo, hi : dtype arrays (N, K)
        Chord ends as offsets from the particle centre along x (empty: ``lo > hi``).
    """
    h = box / n_rows
    R = shape.circumradius
    K = int(math.ceil(2.0 * R / h)) + 2
    ys = _as_xp(xp, y) / h  # float64
    j0 = xp.ceil(ys - R / h - 0.5)  # first reachable row
    base = (j0 - ys).astype(dtype)  # in [-R/h - 1.5, -R/h - 0.5]
    k = xp.arange(K, dtype=dtype)
    dy = (base[:, None] + k[None, :] + 0.5) * h  # Python float: keeps the working dtype
    ang = _as_xp(xp, angle, dtype)[:, None]
    lo, hi = shape.chord(xp, dy, ang)
    rows = (j0.astype(xp.int64)[:, None] + xp.arange(K, dtype=xp.int64)[None, :]) % n_rows
    return rows, lo, hi


def coverage(xp, shape: Shape, x, y, angle, box: float, n: int, dtype=np.float64, chunk=None,
             layer=None, layers: int = 1):
    """Number of particles covering each pixel centre of the periodic ``n x n`` grid.

    Pixel ``[j, i]`` (row j along y, column i along x) has its centre at
    ``((i + 0.5) h, (j + 0.5) h)`` with ``h = box / n``.

    Parameters
    ----------
    xp : module
        Array namespace (NumPy or CuPy).
    shape : Shape
    x, y, angle : array_like, shape (N,)
        Poses (box units, radians).
    box : float
    n : int
        Pixels per side.
    dtype : numpy dtype
        Working precision of the per-row arithmetic (float64, or float32 on a GPU).
    chunk : int, optional
        Particles per batch (bounds the (chunk, K) temporaries); default all at once up to
        ~4 M rows.
    layer : int array_like (N,), optional
        Raster a stack: particle k goes into image ``layer[k]`` of ``layers`` independent
        images (one pass for several configurations, e.g. the shifted copies of S3: on a GPU
        one launch sequence instead of one per image).
    layers : int
        Number of images of the stack (with ``layer``).

    Returns
    -------
    int32 array (n, n), or (layers, n, n) with ``layer``, in the namespace ``xp``.
    """
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    N = x.shape[0]
    y = np.asarray(y, dtype=np.float64).reshape(-1)
    angle = np.asarray(angle, dtype=np.float64).reshape(-1)
    h = box / n
    K = int(math.ceil(2.0 * shape.circumradius / h)) + 2
    if chunk is None:
        chunk = max(1, 4_000_000 // K)
    width = n + 1  # one spare column takes the "-1 after the last pixel"
    stack = layer is not None
    if stack:
        layer = np.asarray(layer, dtype=np.int64).reshape(-1)
        layers = int(layers)
    else:
        layers = 1
    size = layers * n * width
    diff = xp.zeros(size, dtype=xp.int64)
    for start in range(0, N, chunk):
        sl = slice(start, start + chunk)
        rows, lo, hi = _row_chords(xp, shape, x[sl], y[sl], angle[sl], box, n, dtype)
        xs = _as_xp(xp, x[sl]) / h  # float64
        xi = xp.floor(xs)
        fx = (xs - xi).astype(dtype)[:, None]
        first = xp.ceil(fx + lo / h - 0.5).astype(xp.int64)  # relative to xi
        last = xp.floor(fx + hi / h - 0.5).astype(xp.int64)
        length = xp.clip(last - first + 1, 0, n)
        keep = length > 0
        a = ((xi.astype(xp.int64)[:, None] + first) % n)[keep]
        L = length[keep]
        if stack:  # image k occupies [k n width, (k + 1) n width) of the difference array
            rows = rows + xp.asarray(layer[sl] * n)[:, None]
        r = rows[keep] * width
        end = a + L
        wrap = end > n
        plus = xp.concatenate([r + a, r[wrap]])  # +1 at a (and at 0)
        minus = xp.concatenate([r + xp.minimum(end, n), r[wrap] + (end[wrap] - n)])
        diff += xp.bincount(plus, minlength=size)[:size]
        diff -= xp.bincount(minus, minlength=size)[:size]
    cov = xp.cumsum(diff.reshape(layers * n, width), axis=1)[:, :n]
    if stack:
        cov = cov.reshape(layers, n, n)
    return cov.astype(xp.int32)


def indicator(xp, shape: Shape, x, y, angle, box: float, n: int, dtype=np.float64):
    """Boolean particle-phase image (n, n): pixel centres inside at least one particle."""
    return coverage(xp, shape, x, y, angle, box, n, dtype) > 0


def coverage_bruteforce(xp, shape: Shape, x, y, angle, box: float, n: int):
    """Reference for :func:`coverage`: test every pixel of each particle's bounding square.

    O(N K^2) inside tests with the shape's exact ``contains``; used by tests to check the
    span kernel, and handy for shapes without a ``chord``.
    """
    h = box / n
    R = shape.circumradius
    K = int(math.ceil(2.0 * R / h)) + 2
    cov = xp.zeros((n, n), dtype=xp.int32)
    k = xp.arange(K)
    for xc, yc, a in zip(
        np.asarray(x, float), np.asarray(y, float), np.asarray(angle, float), strict=True
    ):
        i0 = math.ceil(xc / h - R / h - 0.5)
        j0 = math.ceil(yc / h - R / h - 0.5)
        ii = i0 + k
        jj = j0 + k
        dx = (ii + 0.5) * h - xc
        dy = (jj + 0.5) * h - yc
        inside = shape.contains(xp, dx[None, :], dy[:, None], a)
        jw, iw = xp.meshgrid(jj % n, ii % n, indexing="ij")
        np.add.at(cov, (jw[inside], iw[inside]), 1) if xp is np else xp.add.at(
            cov, (jw[inside], iw[inside]), 1
        )
    return cov


def row_fraction(xp, shape: Shape, x, y, angle, box: float, n_rows: int, dtype=np.float64):
    """Particle fraction from the exact union length on ``n_rows`` horizontal lines.

    On each line ``y_j = (j + 1/2) box / n_rows`` the particles' chords are exact intervals;
    their union length is found by sorting the interval ends and sweeping a coverage count.
    The fraction is the midpoint rule in y of the union length, so the only error is that
    quadrature: O(h^2) per vertex for polygons and O(h^1.5) per top/bottom tangency for curved
    shapes, with random signs. At box 100, d_eq 5 and ``n_rows = 20000`` (h = d_eq/1000) it is
    below 1e-6 (measured against exact polygon unions in the tests).

    Returns
    -------
    float
    """
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    rows, lo, hi = _row_chords(xp, shape, x, y, angle, box, n_rows, dtype)
    keep = hi > lo
    xc = _as_xp(xp, x)[:, None] + 0.0 * lo.astype(np.float64)
    start = xp.mod(xc[keep] + lo[keep].astype(np.float64), box)
    length = (hi[keep] - lo[keep]).astype(np.float64)
    r = rows[keep]
    stop = start + length
    wrap = stop > box
    # split intervals at the seam: [start, box) + [0, stop - box)
    s_all = xp.concatenate([start, xp.zeros(int(wrap.sum()), dtype=np.float64)])
    e_all = xp.concatenate([xp.minimum(stop, box), stop[wrap] - box])
    r_all = xp.concatenate([r, r[wrap]])
    pos = xp.concatenate([s_all, e_all])
    delta = xp.concatenate([xp.ones_like(s_all), -xp.ones_like(e_all)])
    rr = xp.concatenate([r_all, r_all])
    order = xp.lexsort(xp.stack([pos, rr]))
    pos, delta, rr = pos[order], delta[order], rr[order]
    count = xp.cumsum(delta)
    # each row's events sum to 0, so the gap between rows has count 0 and adds nothing
    seg = (pos[1:] - pos[:-1]) * (count[:-1] > 0.5)
    total = float(seg.sum())
    return total * (box / n_rows) / box**2


def area_fraction(shape: Shape, x, y, angle, box: float, rows_per_d_eq: int = 1000, xp=np) -> float:
    """Particle fraction S1 of a configuration by :func:`row_fraction` (default h = d_eq/1000).

    Error below 1e-6 for the shapes and sizes of the paper (see :func:`row_fraction`).
    """
    n_rows = grid_size(box, shape.d_eq, rows_per_d_eq)
    if len(np.asarray(x).reshape(-1)) == 0:
        return 0.0
    return row_fraction(xp, shape, x, y, angle, box, n_rows)


# ---------------------------------------------------------------------------------------
def _cell_index(xp, shape: Shape, x, y, angle, box: float):
    """Cells of side ~R/2 listing every particle whose bounding square touches them (CSR)."""
    R = shape.circumradius
    nc = max(1, int(box // max(R / 2.0, 1e-12)))
    cs = box / nc
    span = int(math.ceil(2.0 * R / cs)) + 1
    x = _as_xp(xp, x)
    y = _as_xp(xp, y)
    c0x = xp.floor((x - R) / cs).astype(xp.int64)
    c0y = xp.floor((y - R) / cs).astype(xp.int64)
    k = xp.arange(span, dtype=xp.int64)
    cx = (c0x[:, None, None] + k[None, None, :]) % nc
    cy = (c0y[:, None, None] + k[None, :, None]) % nc
    cell = (cy * nc + cx).reshape(-1)
    pid = xp.repeat(xp.arange(x.shape[0], dtype=xp.int64), span * span)
    order = xp.argsort(cell, kind="stable") if xp is np else xp.argsort(cell)
    cell, pid = cell[order], pid[order]
    counts = xp.bincount(cell, minlength=nc * nc)
    offsets = xp.concatenate([xp.zeros(1, dtype=xp.int64), xp.cumsum(counts)])
    return nc, cs, pid, counts, offsets


def points_inside(xp, shape: Shape, x, y, angle, box: float, px, py, chunk: int = 2_000_000):
    """Exact test of points against the union of particles (periodic).

    Parameters
    ----------
    xp : module
    shape : Shape
    x, y, angle : array_like, shape (N,)
    box : float
    px, py : arrays, shape (M,)
        Query points (any real coordinates; wrapped periodically), in namespace ``xp``.
    chunk : int
        Points per batch.

    Returns
    -------
    bool array (M,) in ``xp``.
    """
    px = xp.asarray(px, dtype=xp.float64).reshape(-1)
    py = xp.asarray(py, dtype=xp.float64).reshape(-1)
    out = xp.zeros(px.shape[0], dtype=bool)
    if np.asarray(x).size == 0:
        return out
    nc, cs, pid, counts, offsets = _cell_index(xp, shape, x, y, angle, box)
    X, Y, A = (_as_xp(xp, a) for a in (x, y, angle))
    cmax = int(counts.max())
    slots = xp.arange(cmax, dtype=xp.int64)
    for s in range(0, px.shape[0], chunk):
        qx = xp.mod(px[s : s + chunk], box)
        qy = xp.mod(py[s : s + chunk], box)
        c = xp.minimum((qy // cs).astype(xp.int64), nc - 1) * nc + xp.minimum(
            (qx // cs).astype(xp.int64), nc - 1
        )
        cnt = counts[c]
        idx = offsets[c][:, None] + slots[None, :]
        valid = slots[None, :] < cnt[:, None]
        cand = pid[xp.where(valid, idx, 0)]
        dx = qx[:, None] - X[cand]
        dy = qy[:, None] - Y[cand]
        dx -= box * xp.round(dx / box)  # minimum image: particles are smaller than box/2
        dy -= box * xp.round(dy / box)
        hit = shape.contains(xp, dx, dy, A[cand]) & valid
        out[s : s + chunk] = hit.any(axis=1)
    return out
