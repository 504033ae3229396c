"""The paper's sampling estimators of S1, S2 and S3 (§3, Figure 6b,c).

- points: a uniformly arrayed ``k x k`` grid of sampling points (random offset), each tested
  exactly against the union of particles (:func:`pipeline.raster.points_inside`);
- lines (S2): segments of length r starting on the arrayed points, in a uniformly random
  direction; ``S2(r) = mean I(start) I(end)``;
- triangles (S3): the common vertex A on the arrayed points, a random orientation ψ,
  ``B = A + r1 e_ψ``, ``C = A + r2 e_{ψ+θ}``; ``S3 = mean I(A) I(B) I(C)``.

Every estimate is a mean of n Bernoulli variables, and its standard error is the binomial
``sqrt(S (1 - S) / n)``. With arrayed starts (systematic sampling) the true error is at most
about that (stratification lowers it); it is exact for random starts. Random numbers come from
a NumPy Generator on the host and are moved to the device once, so CPU and GPU runs of the
same seed sample the same points.
"""

from __future__ import annotations

import math

import numpy as np

from .raster import points_inside

__all__ = ["arrayed_points", "inside", "s2_lines", "s3_triangles"]

#: Points per call of the exact point test (bounds its (points, candidates) temporaries).
CHUNK = 1_000_000
#: The same on NumPy: the (points, candidates) temporaries of 2^16 points stay in cache,
#: 1.3-1.7x faster than 10^6 on 2 CPU cores (pipeline bench, s1 points); a GPU wants
#: large batches (fewer launches), so CuPy keeps CHUNK.
CPU_CHUNK = 65_536


def arrayed_points(xp, rng: np.random.Generator, n: int, box: float):
    """A ``k x k`` uniformly arrayed grid (``k = ceil(sqrt(n))``) at a uniform random offset.

    Returns
    -------
    px, py : xp arrays (k*k,)
        Points in ``[0, box)``; the estimators use all ``k²`` (>= n) of them.
    """
    k = int(math.ceil(math.sqrt(n)))
    off = rng.uniform(0.0, 1.0, size=2)
    g = (np.arange(k) + off[0]) * (box / k)
    gy = (np.arange(k) + off[1]) * (box / k)
    px, py = np.meshgrid(g, gy, indexing="xy")
    return xp.asarray(px.reshape(-1)), xp.asarray(py.reshape(-1))


def inside(xp, pack, px, py, phase: str = "particle"):
    """Indicator of ``phase`` at points (xp bool array), by the exact point-in-union test."""
    hit = points_inside(xp, pack.shape, pack.x, pack.y, pack.angle, pack.box, px, py,
                        chunk=CPU_CHUNK if xp is np else CHUNK)
    return ~hit if phase == "matrix" else hit


def _binomial_se(xp, p, n: int):
    return xp.sqrt(xp.maximum(p * (1.0 - p), 0.0) / n)


def s2_lines(xp, pack, r: np.ndarray, n_lines: int, rng: np.random.Generator,
             phase: str = "particle"):
    """Random-segment S2 and its binomial standard error (xp arrays, len r).

    Every distance gets its own random directions; the start points (and their indicator)
    are shared by all distances.
    """
    px, py = arrayed_points(xp, rng, n_lines, pack.box)
    n = px.shape[0]
    start = inside(xp, pack, px, py, phase).astype(xp.float64)
    vals = []
    per_call = max(1, CHUNK // n)
    for s in range(0, r.shape[0], per_call):
        rr = r[s : s + per_call]
        ang = rng.uniform(0.0, 2.0 * np.pi, size=(rr.shape[0], n))
        ex = xp.asarray(rr[:, None] * np.cos(ang))
        ey = xp.asarray(rr[:, None] * np.sin(ang))
        end = inside(xp, pack, (px[None, :] + ex).reshape(-1), (py[None, :] + ey).reshape(-1),
                     phase)
        vals.append((end.reshape(rr.shape[0], n).astype(xp.float64) * start[None, :]).mean(axis=1))
    val = xp.concatenate(vals)
    return val, _binomial_se(xp, val, n)


def s3_triangles(xp, pack, r1: np.ndarray, r2: np.ndarray, theta_deg: np.ndarray,
                 n_triangles: int, rng: np.random.Generator, phase: str = "particle"):
    """Random-triangle S3 and its binomial standard error (xp arrays (len r1, len r2, len θ)).

    One family of ``k²`` triangles (vertex A arrayed, orientation ψ random) serves every
    (r1, r2, θ): I(A) is tested once, I(B) once per r1 and I(C) once per (r2, θ); the counts
    ``Σ I(A) I(B) I(C)`` of all combinations are one matrix product.
    """
    px, py = arrayed_points(xp, rng, n_triangles, pack.box)
    n = px.shape[0]
    psi = rng.uniform(0.0, 2.0 * np.pi, size=n)
    ia = inside(xp, pack, px, py, phase).astype(xp.float64)
    th = np.radians(theta_deg)

    def at(length, ang):
        """Indicator at A + length e_ang for arrays length (L,), ang (L, n) (host)."""
        ex = xp.asarray(length[:, None] * np.cos(ang))
        ey = xp.asarray(length[:, None] * np.sin(ang))
        hit = inside(xp, pack, (px[None, :] + ex).reshape(-1), (py[None, :] + ey).reshape(-1),
                     phase)
        return hit.reshape(length.shape[0], n).astype(xp.float64)

    ab = at(r1, np.broadcast_to(psi, (r1.shape[0], n))) * ia[None, :]      # (a, n)
    counts = xp.zeros((r1.shape[0], r2.shape[0] * th.shape[0]), dtype=xp.float64)
    for k, t in enumerate(th):
        ic = at(r2, np.broadcast_to(psi + t, (r2.shape[0], n)))             # (b, n)
        counts[:, k :: th.shape[0]] = ab @ ic.T        # integer counts, exact in float64
    val = (counts / n).reshape(r1.shape[0], r2.shape[0], th.shape[0])
    return val, _binomial_se(xp, val, n)
