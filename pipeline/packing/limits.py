"""Upper limits of the particle fraction of impenetrable packings (what pack() refuses).

``max_fraction(shape)`` is the fraction above which no packing of congruent copies of the
shape is known to exist, so that a request above it is impossible rather than merely hard:

- regular polygons that tile (triangle, square, hexagon): 1;
- the disk and every ellipse (affine images of the disk packing): ``pi / sqrt(12) = 0.9069``;
- the regular pentagon: ``(5 - sqrt 5) / 3 = 0.9213`` (the double-lattice packing, proven
  densest by Hales & Kusner 2016);
- the regular heptagon: 0.8926 (densest known, double lattice);
- other centrally symmetric shapes (super-ellipses, even polygons): ``A / h(K)``, ``h(K)`` the
  least area of a centrally symmetric hexagon containing the shape: the densest *lattice*
  packing (Reinhardt–Mahler) and, by L. Fejes Tóth's theorem, the densest packing of
  translates; computed from the exact support function;
- odd polygons with 9 or more sides: 1 (no estimate; only phi >= 1 is refused).

The DEM reaches much less than these from random starts (random jamming, ~0.84 for disks);
requests between its reach and this limit fail with PackingError (budget or jamming), with
a message saying so. See the highest-fraction table in docs/packing.md.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ..shapes import RegularPolygon, Shape, SuperEllipse

__all__ = ["max_fraction", "hexagon_bound"]



def _sym_hexagon_areas(shape: Shape, t1, t2, t3) -> np.ndarray:
    """Areas of the centrally symmetric hexagons with edge normals ``t1 < t2 < t3 < t1 + pi``
    (and their opposites) supporting the shape; arrays of any common shape."""
    t = np.stack([t1, t2, t3, t1 + np.pi, t2 + np.pi, t3 + np.pi], axis=-1)
    nx, ny = np.cos(t), np.sin(t)
    h = shape.support_local(np, nx, ny)
    nx1, ny1, h1 = (np.roll(a, -1, axis=-1) for a in (nx, ny, h))
    det = nx * ny1 - ny * nx1
    vx = (h * ny1 - h1 * ny) / det
    vy = (nx * h1 - nx1 * h) / det
    return 0.5 * np.sum(vx * np.roll(vy, -1, axis=-1) - np.roll(vx, -1, axis=-1) * vy, axis=-1)


def hexagon_bound(shape: Shape, n: int = 48) -> float:
    """``A / h(K)`` for a centrally symmetric shape, ``h(K)`` the least area of a centrally
    symmetric hexagon containing it (= the densest lattice packing, Reinhardt–Mahler).

    A grid over the three normal angles, then Nelder–Mead from the best grid point.
    """
    from scipy.optimize import minimize  # noqa: PLC0415

    g = np.linspace(0.0, np.pi, n, endpoint=False)
    t1, a, b = np.meshgrid(g, g[1:], g[1:], indexing="ij")
    ok = a + b < np.pi - 1e-9
    t1, a, b = t1[ok], a[ok], b[ok]
    areas = _sym_hexagon_areas(shape, t1, t1 + a, t1 + a + b)
    k = int(np.argmin(areas))

    def f(p):
        t1_, a_, b_ = p
        if a_ <= 1e-9 or b_ <= 1e-9 or a_ + b_ >= np.pi - 1e-9:
            return np.inf
        return float(_sym_hexagon_areas(shape, np.array(t1_), np.array(t1_ + a_),
                                        np.array(t1_ + a_ + b_)))

    res = minimize(f, [t1[k], a[k], b[k]], method="Nelder-Mead",
                   options={"xatol": 1e-12, "fatol": 1e-14, "maxiter": 4000})
    return min(1.0, shape.area / min(float(res.fun), float(areas[k])))


@functools.lru_cache(maxsize=256)
def max_fraction(shape: Shape) -> float:
    """Densest known packing fraction of congruent copies of ``shape`` (see module docstring)."""
    if isinstance(shape, RegularPolygon):
        known = {3: 1.0, 4: 1.0, 5: (5.0 - math.sqrt(5.0)) / 3.0, 6: 1.0, 7: 0.8926}
        if shape.sides in known:
            return known[shape.sides]
        if shape.sides % 2:
            return 1.0                      # odd, not centrally symmetric: no estimate here
    if isinstance(shape, SuperEllipse) and shape.m == 1.0:
        return math.pi / math.sqrt(12.0)
    return hexagon_bound(shape)
