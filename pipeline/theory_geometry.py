"""Exact geometric kernels behind :mod:`pipeline.theory` (NumPy or CuPy through ``xp``).

- :func:`clip_convex`: batched Sutherland-Hodgman clipping of convex polygons by convex
  polygons (the polygon itself, not only its area: three translates need two clips);
- :func:`polygon_area`: shoelace area of variable-count polygons;
- :func:`disk_triple_area`: closed-form area of the intersection of three equal disks
  (Green's theorem over the boundary arcs);
- :func:`chord_covariogram`: ``γ(r u) = ∫ (ℓ_u(s) - r)_+ ds`` for any convex shape from its
  exact chords ``ℓ_u(s)`` (lines parallel to ``u`` meet a convex set in one interval, which
  its translate along ``u`` shortens by r).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "clip_convex",
    "polygon_area",
    "disk_lens_area",
    "disk_triple_area",
    "chord_covariogram",
    "regular_period",
]


def _next_index(xp, V: int, cnt):
    """Index of the next vertex, cyclic within each row's ``cnt`` valid vertices (B, V)."""
    idx = xp.arange(V)[None, :]
    return xp.where(idx + 1 < cnt[:, None], idx + 1, 0)


def _clip_halfplane(xp, P, cnt, nx, ny, c):
    """Clip polygons ``P`` (B, V, 2) with ``cnt`` (B,) valid vertices to ``nx x + ny y <= c``.

    Each input edge k (vertex k to its successor) emits vertex k if it is inside and the
    crossing point if the edge crosses the line; emissions are scattered to their prefix-sum
    positions. A convex polygon gains at most one vertex, so the output has V + 1 slots.
    """
    B, V, _ = P.shape
    valid = xp.arange(V)[None, :] < cnt[:, None]
    nxt = _next_index(xp, V, cnt)
    Q = xp.take_along_axis(P, nxt[..., None], axis=1)
    d0 = nx[:, None] * P[..., 0] + ny[:, None] * P[..., 1] - c[:, None]
    d1 = nx[:, None] * Q[..., 0] + ny[:, None] * Q[..., 1] - c[:, None]
    in0, in1 = d0 <= 0, d1 <= 0
    keep = valid & in0
    cross = valid & (in0 != in1)
    t = d0 / xp.where(cross, d0 - d1, 1.0)
    X = P + t[..., None] * (Q - P)
    emit = keep.astype(xp.int64) + cross.astype(xp.int64)
    pos = xp.cumsum(emit, axis=1) - emit
    out = xp.zeros((B, V + 1, 2), dtype=P.dtype)
    rows = xp.broadcast_to(xp.arange(B)[:, None], (B, V))
    flat = out.reshape(-1, 2)
    base = rows * (V + 1) + pos
    flat[base[keep]] = P[keep]
    flat[(base + keep)[cross]] = X[cross]
    return out, emit.sum(axis=1)


def clip_convex(xp, P, cnt, Q):
    """Intersection of convex polygons ``P`` (B, V, 2; ``cnt`` valid vertices) with ``Q``.

    Parameters
    ----------
    P : array (B, V, 2)
        Counter-clockwise convex polygons, valid vertices first.
    cnt : int array (B,)
        Valid vertices of each P (0 for empty).
    Q : array (B, m, 2)
        Counter-clockwise convex polygons (all m vertices valid).

    Returns
    -------
    P', cnt' : the clipped polygons, trimmed to the largest count + 1 slots.
    """
    m = Q.shape[1]
    for k in range(m):
        a = Q[:, k]
        b = Q[:, (k + 1) % m]
        nx, ny = b[:, 1] - a[:, 1], a[:, 0] - b[:, 0]          # outward normal of a CCW edge
        c = nx * a[:, 0] + ny * a[:, 1]
        P, cnt = _clip_halfplane(xp, P, cnt, nx, ny, c)
        top = int(cnt.max()) if cnt.shape[0] else 0
        P = P[:, : max(top, 1) + 1]
    return P, cnt


def polygon_area(xp, P, cnt):
    """Shoelace area of polygons (B, V, 2) with ``cnt`` valid vertices (0 when cnt < 3)."""
    V = P.shape[1]
    nxt = _next_index(xp, V, cnt)
    Q = xp.take_along_axis(P, nxt[..., None], axis=1)
    valid = xp.arange(V)[None, :] < cnt[:, None]
    cross = P[..., 0] * Q[..., 1] - P[..., 1] * Q[..., 0]
    area = 0.5 * xp.where(valid, cross, 0.0).sum(axis=1)
    return xp.where(cnt >= 3, xp.maximum(area, 0.0), 0.0)


# ----------------------------------------------------------------------------- disks
def disk_lens_area(R: float, d):
    """``|D ∩ (D + d)| = 2R² acos(d/2R) - (d/2) sqrt(4R² - d²)`` for equal disks, 0 if d >= 2R."""
    d = np.minimum(np.abs(np.asarray(d, dtype=np.float64)), 2.0 * R)
    return 2.0 * R * R * np.arccos(d / (2.0 * R)) - 0.5 * d * np.sqrt(4.0 * R * R - d * d)


def disk_triple_area(R: float, a, b):
    """Area of ``D ∩ (D + a) ∩ (D + b)`` for disks of radius R (closed form).

    The boundary of the intersection consists of the arcs of each circle that lie inside the
    other two disks. On the circle of centre o, disk j (centre o_j at distance d_j, direction
    φ_j) contains the arc ``|t - φ_j| <= acos(d_j / 2R)`` (an arc of at most π, so the two
    constraints intersect in one arc). Green's theorem over an arc ``t1 -> t2`` gives
    ``(1/2)[R²(t2 - t1) + R(o_x (sin t2 - sin t1) - o_y (cos t2 - cos t1))]``. Coinciding
    centres reduce to a lens (or the disk) first.

    Parameters
    ----------
    R : float
    a, b : arrays (..., 2)
        Translations of the second and third disk.

    Returns
    -------
    ndarray (...)
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a, b = np.broadcast_arrays(a, b)
    centres = np.stack([np.zeros_like(a), a, b], axis=-2)              # (..., 3, 2)
    total = np.zeros(a.shape[:-1])
    for c in range(3):
        o = centres[..., c, :]
        j1, j2 = [k for k in range(3) if k != c]
        v1 = centres[..., j1, :] - o
        v2 = centres[..., j2, :] - o
        d1, d2 = np.hypot(v1[..., 0], v1[..., 1]), np.hypot(v2[..., 0], v2[..., 1])
        b1 = np.arccos(np.clip(d1 / (2 * R), -1.0, 1.0))
        b2 = np.arccos(np.clip(d2 / (2 * R), -1.0, 1.0))
        p1 = np.arctan2(v1[..., 1], v1[..., 0])
        delta = np.angle(np.exp(1j * (np.arctan2(v2[..., 1], v2[..., 0]) - p1)))
        lo = np.maximum(-b1, delta - b2)
        hi = np.minimum(b1, delta + b2)
        ok = (hi > lo) & (d1 < 2 * R) & (d2 < 2 * R)
        t1, t2 = p1 + lo, p1 + hi
        arc = 0.5 * (R * R * (t2 - t1) + R * (o[..., 0] * (np.sin(t2) - np.sin(t1))
                                              - o[..., 1] * (np.cos(t2) - np.cos(t1))))
        total = total + np.where(ok, arc, 0.0)
    # coinciding centres: the formula would count a shared circle twice
    tol = 1e-12 * R
    na, nb = np.hypot(a[..., 0], a[..., 1]), np.hypot(b[..., 0], b[..., 1])
    nab = np.hypot(a[..., 0] - b[..., 0], a[..., 1] - b[..., 1])
    total = np.where(nab <= tol, disk_lens_area(R, na), total)
    total = np.where(nb <= tol, disk_lens_area(R, na), total)
    total = np.where(na <= tol, disk_lens_area(R, nb), total)
    return total


# ----------------------------------------------------------------------------- chords
def chord_covariogram(shape, r, psi, n_lines: int = 4096, xp=np):
    """Directional covariogram ``γ(r e_ψ) = ∫ (ℓ_ψ(s) - r)_+ ds`` from exact chords.

    Parameters
    ----------
    shape : Shape
    r : array (K,)
        Distances.
    psi : array (M,)
        Directions (radians) of the translation in the particle frame.
    n_lines : int
        Lines across the particle's extent ``[y_min, y_max]`` perpendicular to ``e_ψ``, at
        offsets ``s = y_min + (y_max - y_min)(1 - cos τ)/2`` for midpoints τ in (0, π): the
        substitution clusters lines at the tangent lines, where the chord of a curved shape
        grows like ``sqrt(s - y_min)``, and makes the integrand smooth there (the plain
        midpoint rule in s would be O(ds^1.5)). Elsewhere the integrand is continuous with
        kinks (polygon vertices, ``ℓ = r``): O(n_lines⁻²).

    Returns
    -------
    ndarray (M, K)
    """
    psi = np.asarray(psi, dtype=np.float64).reshape(-1)
    r = np.asarray(r, dtype=np.float64)
    tau = (np.arange(n_lines) + 0.5) * (np.pi / n_lines)
    out = np.empty((len(psi), len(r)))
    block = max(1, 1_000_000 // n_lines)
    for k in range(0, len(psi), block):
        # lines parallel to e_psi are horizontal for the particle rotated by -psi
        ang = -psi[k : k + block, None]
        _, _, y0, y1 = (np.asarray(e) for e in shape.half_extents(np, ang))
        s = y0 + (y1 - y0) * 0.5 * (1.0 - np.cos(tau))[None, :]            # (b, n_lines)
        w = (y1 - y0) * 0.5 * np.sin(tau)[None, :] * (np.pi / n_lines)      # ds
        lo, hi = shape.chord(xp, xp.asarray(s), xp.asarray(ang))
        ell = hi - lo
        ell = np.maximum(ell if xp is np else ell.get(), 0.0)               # (b, n_lines)
        out[k : k + block] = (np.maximum(ell[:, None, :] - r[None, :, None], 0.0)
                              * w[:, None, :]).sum(-1)
    return out


def regular_period(shape) -> float:
    """Angular period of the covariogram γ(r e_ψ) in ψ (always even, so at most π).

    A regular n-gon's covariogram is invariant under rotation by 2π/n and, being even, by π:
    the period is π/n for odd n and 2π/n for even n. Ellipses and general super-ellipses:
    π/2 with the reflection symmetry about the axes folded in (their covariogram is even and
    symmetric about both axes, so averaging over [0, π/2] is the full average).
    """
    fam = getattr(shape, "family", "")
    if fam == "polygon":
        n = shape.sides
        return math.pi / n if n % 2 else 2.0 * math.pi / n
    return 0.5 * math.pi
