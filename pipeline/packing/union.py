"""Exact area fraction of a union of particles in the periodic box (the decision estimator).

Polygons are unioned exactly with shapely (GEOS) after adding the periodic images of the
particles that cross the box edges; the union is clipped to the box. For regular polygons the
polygons *are* the particles, so the fraction is exact to round-off (~1e-12). Curved shapes use
their area-preserving polygonization with ``vertices`` vertices; measured against a rigorous
bracket (union of inscribed and of circumscribed 4096-gons, width 1.7e-7) at box 100, N = 820,
phi = 0.8, the error of the 256-gon union is below 1.5e-7 (super-ellipses kappa 1.5 m 1.5 and
kappa 1 m 2): polygon corners outside and edge midpoints inside the curve cancel along every
exposed arc. :func:`union_bracket` gives the rigorous (slower) bracket instead.
"""

from __future__ import annotations

import numpy as np

from ..shapes import RegularPolygon, Shape

__all__ = ["union_fraction", "union_bracket", "periodic_polygons"]


def periodic_polygons(shape: Shape, x, y, angle, box: float, n: int, mode: str):
    """Shapely polygons of the particles plus the periodic images that reach into the box.

    Returns
    -------
    ndarray of shapely Polygons
    """
    import shapely  # noqa: PLC0415  (host-only check; kernels never need it)

    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    angle = np.asarray(angle, dtype=float)
    P = shape.world_polygons(x, y, angle, n=n, mode=mode)      # (N, V, 2)
    reach = float(np.abs(P - np.stack([x, y], -1)[:, None, :]).max()) if len(x) else 0.0
    parts = [P]
    for dx in (-box, 0.0, box):
        for dy in (-box, 0.0, box):
            if dx == 0.0 and dy == 0.0:
                continue
            sel = (x + dx > -reach) & (x + dx < box + reach) & (y + dy > -reach) & (
                y + dy < box + reach
            )
            if sel.any():
                parts.append(P[sel] + np.array([dx, dy]))
    return shapely.polygons(np.concatenate(parts))


def _union_area(polys, box: float) -> float:
    import shapely  # noqa: PLC0415

    u = shapely.union_all(polys)
    return float(shapely.area(shapely.intersection(u, shapely.box(0.0, 0.0, box, box))))


def union_fraction(shape: Shape, x, y, angle, box: float, vertices: int = 256):
    """Area fraction of the union of the particles, and its error bound.

    Parameters
    ----------
    shape : Shape
    x, y, angle : array_like (N,)
    box : float
    vertices : int
        Vertices of the area-preserving polygonization of curved shapes (ignored for
        polygons).

    Returns
    -------
    phi : float
    error : float
        Bound on ``|phi - true fraction|``: 1e-12 (round-off) for polygons; for curved shapes
        twice the measured polygonization error, ``1.04e-4 (d_eq/5)^2 (256/vertices)^2
        sqrt(N) / box^2`` (errors of independent arcs add in quadrature; 3e-7 at box 100,
        N = 820).
    """
    if len(np.asarray(x).reshape(-1)) == 0:
        return 0.0, 0.0
    polys = periodic_polygons(shape, x, y, angle, box, vertices, "area")
    phi = _union_area(polys, box) / box**2
    if isinstance(shape, RegularPolygon):
        return phi, 1e-12
    n = len(np.asarray(x).reshape(-1))
    # independent arcs: the area error is ~ e_arc sqrt(N); e_arc = 5.2e-5 (d_eq = 5, 256
    # vertices) from the measurement above, doubled for safety, scaled as d_eq^2 / vertices^2
    e_arc = 2.0 * 5.2e-5 * (shape.d_eq / 5.0) ** 2 * (256.0 / vertices) ** 2
    return phi, float(max(e_arc * np.sqrt(n) / box**2, 1e-12))


def union_bracket(shape: Shape, x, y, angle, box: float, vertices: int = 2048):
    """Rigorous bracket ``lo <= phi <= hi`` from the unions of inscribed and circumscribed
    polygons (exact for polygons: ``lo == hi``)."""
    if isinstance(shape, RegularPolygon):
        phi, _ = union_fraction(shape, x, y, angle, box)
        return phi, phi
    lo = _union_area(periodic_polygons(shape, x, y, angle, box, vertices, "inscribed"), box)
    hi = _union_area(periodic_polygons(shape, x, y, angle, box, vertices, "circumscribed"), box)
    return lo / box**2, hi / box**2
