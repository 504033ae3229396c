"""Bond-orientational (hexatic) order of particle centres in the periodic box.

For particle j with Delaunay neighbours k (periodic: the triangulation of the centres and
their images), the local hexatic order is

    psi6_j = (1 / n_j) sum_k exp(6 i theta_jk),

theta_jk the angle of the bond from j to k. The global order is the modulus of the mean,

    |psi6| = | (1 / N) sum_j psi6_j |,

about 1/sqrt(N) for a fluid (random phases) and near 1 for a single hexagonal crystal
(``psi6_local`` = mean of ``|psi6_j|`` detects polycrystals and hexatic patches too). In 2D
hard disks melt around phi = 0.70-0.72 (Bernard & Krauth 2011), so dense packs may order.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["psi6", "psi6_local", "psi6_field"]


def psi6_field(x, y, box: float) -> np.ndarray:
    """Local complex hexatic order ``psi6_j`` of periodic points (N,) -> complex (N,)."""
    from scipy.spatial import Delaunay  # noqa: PLC0415

    x = np.mod(np.asarray(x, dtype=float).reshape(-1), box)
    y = np.mod(np.asarray(y, dtype=float).reshape(-1), box)
    N = x.shape[0]
    if N < 3:
        return np.full(N, np.nan + 0j)
    # images: the full 3 x 3 tiling for small N, else a band wide enough for Delaunay edges
    spacing = box / math.sqrt(N)
    band = box if N <= 2000 else min(box, 6.0 * spacing)
    px, py, owner = [x], [y], [np.arange(N)]
    for sx in (-1, 0, 1):
        for sy in (-1, 0, 1):
            if sx == 0 and sy == 0:
                continue
            qx, qy = x + sx * box, y + sy * box
            keep = (qx > -band) & (qx < box + band) & (qy > -band) & (qy < box + band)
            px.append(qx[keep])
            py.append(qy[keep])
            owner.append(np.nonzero(keep)[0])
    P = np.stack([np.concatenate(px), np.concatenate(py)], axis=1)
    tri = Delaunay(P)
    indptr, indices = tri.vertex_neighbor_vertices
    out = np.empty(N, dtype=complex)
    starts, stops = indptr[:N], indptr[1:N + 1]
    counts = stops - starts
    nb = indices[np.concatenate([np.arange(a, b) for a, b in zip(starts, stops, strict=True)])]
    me = np.repeat(np.arange(N), counts)
    theta = np.arctan2(P[nb, 1] - P[me, 1], P[nb, 0] - P[me, 0])
    z = np.exp(6j * theta)
    out[:] = np.bincount(me, weights=z.real, minlength=N) / counts
    out += 1j * np.bincount(me, weights=z.imag, minlength=N) / counts
    return out


def psi6(pack) -> float:
    """Global hexatic order ``|<psi6_j>|`` of a :class:`~pipeline.configuration.Packing`."""
    f = psi6_field(pack.x, pack.y, pack.box)
    return float(abs(f.mean())) if f.size else math.nan


def psi6_local(pack) -> float:
    """Mean modulus ``<|psi6_j|>`` of the local hexatic order (1 for perfect local order)."""
    f = psi6_field(pack.x, pack.y, pack.box)
    return float(np.abs(f).mean()) if f.size else math.nan
