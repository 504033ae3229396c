"""Indicator rasters, exact row fractions and point tests against independent references."""

import numpy as np
import pytest
import shapely

import pipeline as pl
from pipeline import raster

SHAPES = [
    pl.RegularPolygon(sides=3),
    pl.RegularPolygon(sides=5),
    pl.SuperEllipse(kappa=1.5, m=1.5),
    pl.SuperEllipse(kappa=3.0, m=0.5),
    pl.SuperEllipse(kappa=2.0, m=50.0),
    pl.SuperEllipse(kappa=8.0, m=1.0),
    pl.Disk(),
]


def _poses(n, box, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, box, n), rng.uniform(0, box, n), rng.uniform(0, 2 * np.pi, n)


def _exact_union_fraction(shape, x, y, a, box, vertices=4096):
    polys = []
    for p in shape.world_polygons(x, y, a, n=vertices, mode="area"):
        for ox in (-box, 0, box):
            for oy in (-box, 0, box):
                polys.append(shapely.Polygon(p + [ox, oy]))
    return shapely.union_all(polys).intersection(shapely.box(0, 0, box, box)).area / box**2


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.label)
def test_span_raster_equals_per_pixel_test(shape):
    box = 30.0
    x, y, a = _poses(25, box, 11)
    # include particles across the periodic seams and corners
    x[:3], y[:3] = [0.1, box - 0.2, 0.05], [box - 0.1, 0.3, 0.02]
    for n in (97, 192):
        fast = raster.coverage(np, shape, x, y, a, box, n)
        ref = raster.coverage_bruteforce(np, shape, x, y, a, box, n)
        assert np.array_equal(fast, ref)


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.label)
def test_row_fraction_is_exact_union_area(shape):
    box = 30.0
    x, y, a = _poses(30, box, 5)
    exact = _exact_union_fraction(shape, x, y, a, box)
    est = raster.row_fraction(np, shape, x, y, a, box, n_rows=6000)
    # polygons: exact up to the O(h^2) midpoint rule; curved: the 4096-gon reference itself
    # differs from the true union by ~1e-6
    tol = 2e-7 if shape.family == "polygon" else 3e-6
    assert est == pytest.approx(exact, abs=tol)


def test_single_particle_area_and_pixel_count():
    shape = pl.SuperEllipse(kappa=2.0, m=2.0)
    box = 20.0
    f = raster.row_fraction(np, shape, [3.3], [7.1], [0.4], box, n_rows=8000)
    # O(h^1.5) at the top and bottom tangencies of a curved particle (h = d_eq / 2000)
    assert f == pytest.approx(shape.area / box**2, rel=3e-5)
    sq = pl.RegularPolygon(sides=4)
    f = raster.row_fraction(np, sq, [3.3], [7.1], [0.4], box, n_rows=8000)
    assert f == pytest.approx(sq.area / box**2, rel=1e-6)  # piecewise linear: O(h^2) at vertices
    n = 800
    cov = raster.coverage(np, shape, [3.3], [7.1], [0.4], box, n)
    # lattice-point count of a convex set: error O(perimeter * h)
    assert cov.sum() * (box / n) ** 2 == pytest.approx(shape.area, rel=5e-3)
    assert cov.max() == 1


def test_coverage_counts_overlaps():
    d = pl.Disk(d_eq=4.0)
    cov = raster.coverage(np, d, [10.0, 10.0, 10.5], [10.0, 10.0, 10.0], [0, 0, 0], 40.0, 400)
    assert cov.max() == 3
    assert cov[100, 100] == 3


@pytest.mark.parametrize("box", [2.0e3, pytest.param(1.0e4, marks=pytest.mark.slow)])
def test_far_from_origin_float32_keeps_pixels(box):
    """Large boxes: float32 per-row arithmetic gives the same pixels as float64."""
    shape = pl.RegularPolygon(sides=5, d_eq=5.0)
    rng = np.random.default_rng(2)
    x = rng.uniform(box - 50, box, 20)
    y = rng.uniform(box - 50, box, 20)
    a = rng.uniform(0, 2 * np.pi, 20)
    # a window is enough: compare the counts of a grid with h = d_eq / 8
    n = int(box / (shape.d_eq / 8))
    f64 = raster.coverage(np, shape, x, y, a, box, n, dtype=np.float64)
    f32 = raster.coverage(np, shape, x, y, a, box, n, dtype=np.float32)
    diff = np.abs(f64.astype(int) - f32).sum()
    assert f64.sum() > 0
    assert diff <= 1e-3 * f64.sum()


@pytest.mark.parametrize("shape", SHAPES[:4], ids=lambda s: s.label)
def test_points_inside_matches_shapely(shape):
    box = 30.0
    x, y, a = _poses(30, box, 8)
    rng = np.random.default_rng(9)
    px, py = rng.uniform(-box, 2 * box, 20_000), rng.uniform(-box, 2 * box, 20_000)
    got = raster.points_inside(np, shape, x, y, a, box, px, py)
    polys = []
    for p in shape.world_polygons(x, y, a, n=2048, mode="area"):
        for ox in (-box, 0, box):
            for oy in (-box, 0, box):
                polys.append(shapely.Polygon(p + [ox, oy]))
    union = shapely.union_all(polys)
    ref = shapely.contains_xy(union, np.mod(px, box), np.mod(py, box))
    # curved shapes: the polygon reference is off by <= its Hausdorff error near boundaries
    assert (got != ref).mean() < (1e-9 if shape.family == "polygon" else 2e-3)
