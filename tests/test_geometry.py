"""Batched convex clipping and SAT against shapely."""

import numpy as np
import pytest
import shapely

import pipeline as pl
from pipeline.geometry import convex_overlap, polygon_area, sat_overlap, transform


@pytest.mark.parametrize(
    "shape",
    [pl.RegularPolygon(sides=3), pl.RegularPolygon(sides=4), pl.SuperEllipse(kappa=2, m=1.5)],
    ids=lambda s: s.label,
)
def test_overlap_area_centroid_and_sat_match_shapely(shape):
    rng = np.random.default_rng(3)
    B = 400
    loc = shape.polygon(32)
    x1, y1 = rng.uniform(0, 1, B) + 1e4, rng.uniform(0, 1, B) + 1e4  # far from the origin
    d = rng.uniform(0, 2.2 * shape.circumradius, B)
    t = rng.uniform(0, 2 * np.pi, B)
    P = transform(np, loc, x1, y1, rng.uniform(0, 2 * np.pi, B))
    Q = transform(np, loc, x1 + d * np.cos(t), y1 + d * np.sin(t), rng.uniform(0, 2 * np.pi, B))
    area, cx, cy = convex_overlap(np, P, Q)
    overlap = sat_overlap(np, P, Q)
    split = convex_overlap(np, P, Q, max_elements=7 * 32 * 32)  # batches of 7 pairs
    assert all(
        np.array_equal(u, v, equal_nan=True) for u, v in zip(split, (area, cx, cy), strict=True)
    )
    for b in range(B):
        inter = shapely.Polygon(P[b]).intersection(shapely.Polygon(Q[b]))
        assert area[b] == pytest.approx(inter.area, abs=1e-9)
        assert overlap[b] == (inter.area > 0)
        if inter.area > 1e-6:
            assert cx[b] == pytest.approx(inter.centroid.x, abs=1e-7)
            assert cy[b] == pytest.approx(inter.centroid.y, abs=1e-7)
    assert np.allclose(polygon_area(np, P), shapely.Polygon(loc).area)


def test_shared_edges_count_once():
    """Identical polygons (covariogram at r = 0) and half-shifted copies share edges."""
    shape = pl.RegularPolygon(sides=5)
    loc = shape.polygon()
    z = np.zeros(3)
    P = transform(np, loc, z + 3.0, z + 4.0, z + 0.3)
    Q = transform(
        np, loc, np.array([3.0, 3.0 + 1e-3, 3.0]), np.array([4.0, 4.0, 4.0 + 2.0]), z + 0.3
    )
    area, cx, cy = convex_overlap(np, P, Q)
    for b in range(3):
        inter = shapely.Polygon(P[b]).intersection(shapely.Polygon(Q[b]))
        assert area[b] == pytest.approx(inter.area, abs=1e-9)
    assert area[0] == pytest.approx(shape.area, rel=1e-12)
    assert (cx[0], cy[0]) == pytest.approx((3.0, 4.0), abs=1e-12)
    # a square sliding along its own edge line: shared partial edge
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)[None]
    a, _, _ = convex_overlap(np, sq, sq + np.array([0.3, 0.0]))
    assert a[0] == pytest.approx(0.7, abs=1e-12)


def test_identical_and_disjoint_and_touching():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)[None]
    a, cx, cy = convex_overlap(np, sq, sq)
    assert (
        a[0] == pytest.approx(1.0) and cx[0] == pytest.approx(0.5) and cy[0] == pytest.approx(0.5)
    )
    far = sq + 5
    a, cx, _ = convex_overlap(np, sq, far)
    assert a[0] == 0 and np.isnan(cx[0])
    assert not sat_overlap(np, sq, far)[0]
    touching = sq + np.array([1.0, 0.0])
    assert not sat_overlap(np, sq, touching)[0]
    assert convex_overlap(np, sq, touching)[0][0] == pytest.approx(0.0, abs=1e-12)
