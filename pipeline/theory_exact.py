"""Exact S2 of one configuration of non-overlapping particles (the FFT estimator's oracle).

For particles that do not overlap, ``I = Σ_i 1_{K_i}`` and

    S2(r) = (1/L²) Σ_{i,j} (1/2π) ∮ |K_i ∩ (K_j - r e_ψ)| dψ
          = (1/L²) [ N γ̄(r) + Σ_{i≠j, images} ḡ_ij(r) ]

over all ordered pairs and periodic images. The self terms are the orientation-averaged
covariogram (:func:`pipeline.theory.covariogram`, exact); the cross terms are computed by
convex polygon clipping (:func:`pipeline.geometry.convex_overlap`) on the uniform angle grid
``ψ_k = 2π (k + 1/2)/M``, visiting only the (pair, r, ψ) whose circumscribed circles can meet.
``ḡ_ij = ḡ_ji`` (the ring average is even), so unordered pairs count twice.

Accuracy: polygons are exact up to the angular midpoint rule. Its integrand is continuous
in ψ with derivative jumps at vertex-edge events; each jump contributes an error of random
sign of order ``J r Δψ²/(24 π L²)``, so that 512 angles give ~1e-6 (checked against 1024 in the
tests). Curved shapes are clipped through their ``n_vertices`` area-preserving polygonization
(the self term stays exact); its error is reported by :func:`polygonization_effect`.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidParameter
from .geometry import convex_overlap, transform

__all__ = ["exact_s2", "pair_list"]


def pair_list(x, y, box: float, reach: float):
    """Ordered-once pairs (i <= j) with all periodic images closer than ``reach``.

    Returns
    -------
    i, j : int arrays (P,)
    dx, dy : float arrays (P,)
        Centre offset of j's image from i (box units); self images (i == j) have m != 0.
    weight : float array (P,)
        2 for i < j (the pair and its reverse), 1 for a particle's own images.
    """
    n = len(x)
    ii, jj = np.triu_indices(n)
    ddx = x[jj] - x[ii]
    ddy = y[jj] - y[ii]
    ddx -= box * np.round(ddx / box)
    ddy -= box * np.round(ddy / box)
    out = []
    k = int(math.ceil(reach / box)) + 1
    for mx in range(-k, k + 1):
        for my in range(-k, k + 1):
            ex, ey = ddx + mx * box, ddy + my * box
            near = np.hypot(ex, ey) < reach
            near &= ~((ii == jj) & (mx == 0) & (my == 0))
            out.append((ii[near], jj[near], ex[near], ey[near]))
    i = np.concatenate([o[0] for o in out])
    j = np.concatenate([o[1] for o in out])
    dx = np.concatenate([o[2] for o in out])
    dy = np.concatenate([o[3] for o in out])
    weight = np.where(i < j, 2.0, 1.0)
    return i, j, dx, dy, weight


def _arc_points(dist, alpha, r, reach, M):
    """Indices of the grid angles within the arc where ``|d - r e_ψ| < reach`` (ragged).

    Returns (row, k): row indexes the (pair, r) combination, k the angle in [0, M).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        c = (dist**2 + r**2 - reach**2) / (2.0 * dist * r)
    c = np.where((dist == 0) | (r == 0), np.where(np.abs(dist - r) < reach, -1.0, 2.0), c)
    half = np.arccos(np.clip(c, -1.0, 1.0))
    half = np.where(c > 1.0, -1.0, half)                     # empty arc
    full = c <= -1.0
    k_lo = np.ceil((alpha - half) * M / (2 * np.pi) - 0.5).astype(np.int64)
    k_hi = np.floor((alpha + half) * M / (2 * np.pi) - 0.5).astype(np.int64)
    k_lo = np.where(full, 0, k_lo)
    k_hi = np.where(full, M - 1, np.minimum(k_hi, k_lo + M - 1))
    count = np.maximum(k_hi - k_lo + 1, 0)
    row = np.repeat(np.arange(count.shape[0]), count)
    start = np.repeat(np.cumsum(count) - count, count)
    k = (np.repeat(k_lo, count) + np.arange(row.shape[0]) - start) % M
    return row, k


def exact_s2(pack, r, n_angles: int = 512, n_vertices: int = 64, chunk: int | None = None,
             overlap_tol: float = 1e-6):
    """Exact orientation-averaged S2 of a configuration of non-overlapping particles.

    ``S2(r) = (1/L²) Σ_{i,j,images} (1/2π) ∮ |K_i ∩ (K_j - r e_ψ)| dψ``.

    Parameters
    ----------
    pack : Packing
        Particles that do not overlap (the formula counts doubly covered area twice).
    r : array_like (K,)
        Distances (box units), ``0 <= r <= box/2``.
    n_angles : int
        Uniform angles for the cross terms (midpoint rule over [0, 2π)).
    n_vertices : int
        Polygonization of curved shapes for the cross terms (polygons use their vertices).
    chunk : int, optional
        Polygon pairs per clipping call (default: ~4 M edge pairs per call).
    overlap_tol : float
        Largest accepted total pair overlap, as a fraction of the particle area ``N A``;
        overlapping particles would be counted twice (S2(0) = Σ|K_i|/L² > φ).

    Raises
    ------
    InvalidParameter
        ``pack`` when the particles overlap by more than ``overlap_tol``; ``r`` for
        distances outside ``[0, box/2]``.

    Returns
    -------
    ndarray (K,) float64
    """
    from .theory import covariogram  # noqa: PLC0415  (theory imports this module)

    shape, box = pack.shape, pack.box
    r = np.atleast_1d(np.asarray(r, dtype=np.float64))
    if np.any(r < 0) or np.any(r > box / 2 + 1e-12) or not np.all(np.isfinite(r)):
        raise InvalidParameter("r", r, "must be distances within [0, box/2]")
    N = pack.n_particles
    self_term = N * covariogram(shape, r)
    if N < 1:
        return self_term / box**2
    poly = shape.polygon(n_vertices, "area")
    if chunk is None:
        chunk = max(1000, 4_000_000 // len(poly) ** 2)
    reach = 2.0 * shape.circumradius * (1.0 + 1e-9)
    i, j, dx, dy, w = pair_list(pack.x, pack.y, box, reach + float(r.max()))
    dist = np.hypot(dx, dy)
    alpha = np.arctan2(dy, dx)
    # r = 0: the pair overlaps themselves, which must vanish
    close = np.nonzero(dist < reach)[0]
    zero = np.zeros(len(close))
    overlap = convex_overlap(np, transform(np, poly, zero, zero, pack.angle[i[close]]),
                             transform(np, poly, dx[close], dy[close], pack.angle[j[close]]))[0]
    total = float((w[close] * overlap).sum()) / 2.0
    if total > overlap_tol * N * shape.area:
        raise InvalidParameter(
            "pack", repr(pack), f"particles overlap (total area {total:.4g}); exact_s2 "
            "holds for non-overlapping particles only")
    # every (pair, r > 0) combination, then the grid angles of its arc
    P_, K_ = len(i), len(r)
    positive = np.nonzero(r > 0)[0]
    comb_p = np.repeat(np.arange(P_), len(positive))
    comb_r = np.tile(positive, P_)
    row, k = _arc_points(dist[comb_p], alpha[comb_p], r[comb_r], reach, n_angles)
    pair_of, r_of = comb_p[row], comb_r[row]
    psi = 2.0 * np.pi * (k + 0.5) / n_angles
    # exact necessary condition for overlap along the centre line t = d - r e_psi:
    # |t| <= h_i(t/|t|) + h_j(-t/|t|) (support functions); drops most circumcircle false hits
    tx = dx[pair_of] - r[r_of] * np.cos(psi)
    ty = dy[pair_of] - r[r_of] * np.sin(psi)
    tn = np.hypot(tx, ty)
    ux, uy = tx / np.where(tn > 0, tn, 1.0), ty / np.where(tn > 0, tn, 1.0)
    reach_t = (shape.support(np, ux, uy, pack.angle[i[pair_of]])
               + shape.support(np, -ux, -uy, pack.angle[j[pair_of]]))
    keep = tn < reach_t
    pair_of, r_of, psi = pair_of[keep], r_of[keep], psi[keep]
    cross = np.zeros(K_)
    zeros = np.zeros(1)
    for s in range(0, pair_of.shape[0], chunk):
        p = pair_of[s : s + chunk]
        rr = r[r_of[s : s + chunk]]
        ps = psi[s : s + chunk]
        # K_i at the origin, K_j - r e_psi at the image offset d - r e_psi
        Pi = transform(np, poly, zeros.repeat(len(p)), zeros.repeat(len(p)), pack.angle[i[p]])
        Qj = transform(np, poly, dx[p] - rr * np.cos(ps), dy[p] - rr * np.sin(ps), pack.angle[j[p]])
        area = convex_overlap(np, Pi, Qj)[0]
        cross += np.bincount(r_of[s : s + chunk], weights=w[p] * area, minlength=K_)
    cross = cross / n_angles
    cross[r == 0] = 2.0 * total
    return (self_term + cross) / box**2


def polygonization_effect(pack, r, n_vertices=(32, 64), n_angles: int = 256):
    """Max change of :func:`exact_s2` between two polygonizations (curved shapes' error scale)."""
    a = exact_s2(pack, r, n_angles, n_vertices[0])
    b = exact_s2(pack, r, n_angles, n_vertices[1])
    return float(np.abs(a - b).max())
