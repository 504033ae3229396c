"""Exact geometry of the shapes against independent references."""

import math

import numpy as np
import pytest
import shapely
from scipy.optimize import brentq
from scipy.special import ellipe

import pipeline as pl
from pipeline.errors import InvalidParameter

SHAPES = [
    pl.RegularPolygon(sides=3),
    pl.RegularPolygon(sides=4),
    pl.RegularPolygon(sides=5),
    pl.RegularPolygon(sides=6),
    pl.RegularPolygon(sides=12, d_eq=2.0),
    pl.SuperEllipse(kappa=1.0, m=1.0),
    pl.SuperEllipse(kappa=1.5, m=1.5),
    pl.SuperEllipse(kappa=3.0, m=0.5),
    pl.SuperEllipse(kappa=1.0, m=2.0),
    pl.SuperEllipse(kappa=20.0, m=1.0),
    pl.SuperEllipse(kappa=2.0, m=50.0),
    pl.SuperEllipse(kappa=1.0, m=100.0),
    pl.SuperEllipse(kappa=5.0, m=200.0),
    pl.Disk(d_eq=5.0),
]


def test_paper_table6_roundness_to_six_digits():
    # Paper Table 6: roundness of regular polygons and the kappa of the equal-roundness ellipse
    table = {
        3: (0.777560, 3.417562),
        4: (0.886227, 2.283670),
        5: (0.929950, 1.883470),
        6: (0.952313, 1.675994),
    }
    for n, (roundness, kappa) in table.items():
        r = pl.RegularPolygon(sides=n).roundness
        assert round(r, 6) == roundness
        k = brentq(
            lambda k, r=r: pl.SuperEllipse(kappa=k, m=1.0).roundness - r, 1.0, 10.0, xtol=1e-13
        )
        assert round(k, 6) == kappa
    assert pl.Disk().roundness == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.label)
def test_area_is_equal_area_circle(shape):
    target = math.pi * shape.d_eq**2 / 4
    assert shape.area == pytest.approx(target, rel=1e-15)
    if isinstance(shape, pl.SuperEllipse):
        # independent Gamma-function form of the super-ellipse area
        assert shape.gamma_area == pytest.approx(target, rel=1e-12)
    # shoelace area of a fine inscribed polygonization converges from below
    inner = shape.polygon(4096, "inscribed")
    a_in = shapely.Polygon(inner).area
    assert a_in <= target * (1 + 1e-12)
    assert a_in == pytest.approx(target, rel=2e-4)
    # the area-preserving polygonization is exact in area
    assert shapely.Polygon(shape.polygon(64, "area")).area == pytest.approx(target, rel=1e-12)


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.label)
def test_perimeter_against_fine_polygon(shape):
    ring = shape.polygon(200_000, "inscribed") if shape.family != "polygon" else shape.polygon()
    p = shapely.Polygon(ring).length
    assert p <= shape.perimeter * (1 + 1e-12)
    assert shape.perimeter == pytest.approx(p, rel=1e-8)


def test_perimeter_closed_forms():
    e = pl.SuperEllipse(kappa=2.0, m=1.0)
    assert e.perimeter == pytest.approx(4 * e.a * ellipe(1 - (e.b / e.a) ** 2), rel=1e-14)
    rh = pl.SuperEllipse(kappa=3.0, m=0.5)
    assert rh.perimeter == pytest.approx(4 * math.hypot(rh.a, rh.b), rel=1e-14)
    sq = pl.RegularPolygon(sides=4)
    assert sq.perimeter == pytest.approx(4 * math.sqrt(sq.area), rel=1e-14)
    # m -> infinity tends to the rectangle 2a x 2b
    big = pl.SuperEllipse(kappa=2.0, m=1000.0)
    assert big.perimeter == pytest.approx(4 * (big.a + big.b), rel=2e-3)


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.label)
def test_inside_test_matches_polygon_bounds(shape):
    """Points inside the inscribed polygon are inside; outside the circumscribed, outside."""
    rng = np.random.default_rng(7)
    R = shape.circumradius
    u = rng.uniform(-1.05 * R, 1.05 * R, 40_000)
    v = rng.uniform(-1.05 * R, 1.05 * R, 40_000)
    inside = shape.contains_local(np, u, v)
    pts = shapely.points(u, v)
    inner = shapely.Polygon(shape.polygon(512, "inscribed"))
    outer = (
        shapely.Polygon(shape.polygon(512, "circumscribed")) if shape.family != "polygon" else inner
    )
    assert inside[shapely.contains(inner, pts)].all()
    assert not inside[~shapely.intersects(outer, pts)].any()
    assert inside.mean() == pytest.approx(shape.area / (2.1 * R) ** 2, abs=0.01)
    # rotation: world test equals local test of the rotated offset
    a = 0.7
    c, s = math.cos(a), math.sin(a)
    assert np.array_equal(shape.contains(np, c * u - s * v, s * u + c * v, a), inside)


def test_superellipse_no_overflow_float32_and_large_m():
    for m in (0.5, 50.0, 100.0, 200.0, 1e4):
        s = pl.SuperEllipse(kappa=20.0, m=m)
        u = np.array([0.0, 0.999 * s.a, 1.001 * s.a, 1e30, -1e30, 0.5 * s.a], dtype=np.float32)
        v = np.array([0.0, 0.0, 0.0, 1e30, 0.0, 0.5 * s.b], dtype=np.float32)
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            res = s.contains_local(np, u, v)
        assert res[:5].tolist() == [True, True, False, False, False]


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.label)
def test_radii_and_support(shape):
    ring = shape.polygon(20_000, "inscribed")
    if len(ring) < 100:  # polygons and the rhombus: sample the edges, not just the vertices
        t = np.linspace(0, 1, 2000, endpoint=False)[:, None, None]
        ring = (ring + t * (np.roll(ring, -1, axis=0) - ring)).reshape(-1, 2)
    d = np.hypot(ring[:, 0], ring[:, 1])
    assert d.max() <= shape.circumradius * (1 + 1e-12)
    assert d.max() == pytest.approx(shape.circumradius, rel=1e-6)
    assert shape.inradius <= d.min() * (1 + 1e-12)
    assert shape.inradius == pytest.approx(d.min(), rel=1e-5)
    # support function equals the max projection of the (fine) boundary
    psi = np.linspace(0, 2 * np.pi, 37)
    h = shape.support_local(np, np.cos(psi), np.sin(psi))
    proj = (ring[None, :, 0] * np.cos(psi)[:, None] + ring[None, :, 1] * np.sin(psi)[:, None]).max(
        1
    )
    assert np.allclose(h, proj, rtol=1e-6, atol=0)


@pytest.mark.parametrize(
    "shape", [s for s in SHAPES if s.family != "polygon"], ids=lambda s: s.label
)
def test_polygonization_error_bound(shape):
    for mode in ("area", "inscribed", "circumscribed"):
        poly = shape.polygon(64, mode)
        err = shape.polygon_error(64, mode)
        ring = shapely.Polygon(shape.polygon(8192, "inscribed"))
        h = shapely.hausdorff_distance(shapely.Polygon(poly).exterior, ring.exterior)
        assert h <= err * 1.05 + 1e-9
        assert err < 0.01 * shape.d_eq
    inner = shapely.Polygon(shape.polygon(64, "inscribed"))
    outer = shapely.Polygon(shape.polygon(64, "circumscribed"))
    assert outer.buffer(1e-9).contains(inner)
    assert inner.area <= shape.area <= outer.area * (1 + 1e-12)


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: pl.RegularPolygon(sides=2), "sides"),
        (lambda: pl.RegularPolygon(sides=4.5), "sides"),
        (lambda: pl.SuperEllipse(kappa=1.0, m=0.3), "m"),
        (lambda: pl.SuperEllipse(kappa=0.5, m=1.0), "kappa"),
        (lambda: pl.SuperEllipse(kappa=float("nan"), m=1.0), "kappa"),
        (lambda: pl.Disk(d_eq=-1.0), "d_eq"),
        (lambda: pl.make_shape("star"), "shape"),
    ],
)
def test_bad_arguments_name_the_argument(make, name):
    with pytest.raises(InvalidParameter) as info:
        make()
    assert info.value.name == name
    assert name in str(info.value)
