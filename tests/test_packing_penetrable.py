"""Penetrable packer: fraction true to the tolerance by exact unions, law, determinism, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

import pipeline as pl
from pipeline.errors import InvalidParameter, PackingError
from pipeline.packing import boolean_count
from pipeline.packing.rows import RowCoverage, polygon_chord
from pipeline.packing.union import union_bracket, union_fraction
from pipeline.raster import row_fraction

SQUARE = pl.RegularPolygon(sides=4, d_eq=5.0)
PENT = pl.RegularPolygon(sides=5, d_eq=5.0)
SE = pl.SuperEllipse(kappa=1.5, m=1.5, d_eq=5.0)
SE2 = pl.SuperEllipse(kappa=1.0, m=2.0, d_eq=5.0)


def shapely_fraction(shape, x, y, a, box, n=None, mode="area"):
    """Independent union fraction: shapely polygons with all 8 periodic images, clipped."""
    P = shape.world_polygons(x, y, a, n=n or 4, mode=mode)
    polys = [shapely.Polygon(p + np.array([sx, sy]))
             for p in P for sx in (-box, 0, box) for sy in (-box, 0, box)]
    u = shapely.union_all(polys)
    return shapely.area(shapely.intersection(u, shapely.box(0, 0, box, box))) / box**2


def test_boolean_count_matches_the_paper_formula():
    assert boolean_count(SQUARE, 0.8, 100.0) == round(-math.log(0.2) * 1e4 / SQUARE.area)
    assert boolean_count(SQUARE, 0.8, 100.0) == 820      # the paper's 819 is the floor


@pytest.mark.parametrize("shape", [SQUARE, PENT, pl.RegularPolygon(3)])
def test_polygon_fraction_within_tolerance_by_exact_union(shape):
    box, phi, tol = 35.0, 0.6, 2e-4
    p = pl.pack(shape, phi, box=box, seed=3, tolerance=tol, backend="numpy")
    assert p.n_particles == boolean_count(shape, phi, box)
    exact = shapely_fraction(shape, p.x, p.y, p.angle, box)
    assert abs(exact - phi) <= tol
    assert abs(exact - p.phi) < 1e-10
    assert p.info["phi_error_bound"] <= 1e-11


@pytest.mark.parametrize("shape", [SE, SE2, pl.Disk(d_eq=5.0), pl.SuperEllipse(3.0, 1.0)])
def test_curved_fraction_within_tolerance_by_rigorous_bracket(shape):
    box, phi, tol = 35.0, 0.5, 2e-4
    p = pl.pack(shape, phi, box=box, seed=4, tolerance=tol, backend="numpy")
    lo = shapely_fraction(shape, p.x, p.y, p.angle, box, n=1024, mode="inscribed")
    hi = shapely_fraction(shape, p.x, p.y, p.angle, box, n=1024, mode="circumscribed")
    assert lo <= hi
    assert phi - tol <= lo and hi <= phi + tol        # the true fraction is in the window
    assert lo - p.info["phi_error_bound"] <= p.phi <= hi + p.info["phi_error_bound"]


def test_area_polygon_union_error_is_below_its_stated_bound():
    rng = np.random.default_rng(11)
    box = 30.0
    for shape in (SE, SE2):
        N = boolean_count(shape, 0.8, box)
        x, y, a = rng.uniform(0, box, N), rng.uniform(0, box, N), rng.uniform(0, 6.3, N)
        phi, err = union_fraction(shape, x, y, a, box)
        lo, hi = union_bracket(shape, x, y, a, box, vertices=2048)
        assert hi - lo < 2e-6
        assert lo - err <= phi <= hi + err
        assert err < 1e-5


def test_tight_tolerance_small_box():
    p = pl.pack(SQUARE, 0.8, box=30.0, seed=5, tolerance=1e-5, backend="numpy")
    assert abs(shapely_fraction(SQUARE, p.x, p.y, p.angle, 30.0) - 0.8) <= 1e-5


def test_same_seed_same_poses_and_seed_sequence():
    kw = dict(box=30.0, tolerance=1e-4, backend="numpy")
    a = pl.pack(SE, 0.7, seed=7, **kw)
    b = pl.pack(SE, 0.7, seed=7, **kw)
    c = pl.pack(SE, 0.7, seed=8, **kw)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.angle, b.angle)
    assert a.phi == b.phi
    assert not np.array_equal(a.x, c.x)
    ss = np.random.SeedSequence(2022)
    d = pl.pack(SQUARE, 0.4, seed=ss, **kw)
    e = pl.pack(SQUARE, 0.4, seed=np.random.SeedSequence(2022), **kw)
    assert np.array_equal(d.y, e.y)


def test_loose_tolerance_accepts_the_prior_draw():
    p = pl.pack(SQUARE, 0.5, box=30.0, seed=1, tolerance=0.2, backend="numpy")
    assert p.info["prior_draw"] is True and p.info["n_moves"] == 0


@pytest.mark.parametrize("kw, name", [
    (dict(phi=1.0), "phi"), (dict(phi=0.0), "phi"), (dict(phi=-0.1), "phi"),
    (dict(phi=1.2), "phi"), (dict(tolerance=0.0), "tolerance"),
    (dict(tolerance=-1e-3), "tolerance"),
    (dict(tolerance=0.3), "tolerance"), (dict(colour="red"), "colour"), (dict(batch=0), "batch"),
    (dict(packing="soft"), "packing"), (dict(box=5.0), "box"), (dict(seed="x"), "seed"),
    (dict(seed=-1), "seed"), (dict(seed=True), "seed"),
])
def test_impossible_requests_raise_invalid_parameter(kw, name):
    args = dict(shape=SQUARE, phi=0.5, box=30.0, seed=1, tolerance=1e-3)
    args.update(kw)
    with pytest.raises(InvalidParameter) as e:
        pl.pack(**args)
    assert e.value.name == name


def test_budget_exhaustion_raises_packing_error():
    with pytest.raises(PackingError, match="max_attempts"):
        pl.pack(SQUARE, 0.8, box=40.0, seed=2, tolerance=1e-6, max_attempts=200)


# --- the row structure --------------------------------------------------------------------
@pytest.mark.parametrize("shape", [SQUARE, pl.Disk(d_eq=5.0)])
def test_row_structure_is_the_row_estimator_after_many_moves(shape):
    rng = np.random.default_rng(0)
    box, N, n_rows = 30.0, 60, 600
    x, y, a = rng.uniform(0, box, N), rng.uniform(0, box, N), rng.uniform(0, 6.3, N)
    cov = RowCoverage(np, shape, box, n_rows)
    cov.build(x, y, a)
    assert cov.fraction() == pytest.approx(row_fraction(np, shape, x, y, a, box, n_rows), abs=1e-12)
    E = cov.fraction()
    for _ in range(40):
        i = int(rng.integers(N))
        cov.remove(i)
        r0, a0, L0 = cov.pose_chords(x[i:i + 1], y[i:i + 1], a[i:i + 1])
        u_old = cov.own_area(r0, a0, L0)[0]
        x[i], y[i], a[i] = rng.uniform(0, box), rng.uniform(0, box), rng.uniform(0, 6.3)
        r, ac, L = cov.pose_chords(x[i:i + 1], y[i:i + 1], a[i:i + 1])
        u_new = cov.own_area(r, ac, L)[0]
        cov.insert(i, r[0], ac[0], L[0])
        E += (u_new - u_old) / box**2
    assert cov.fraction() == pytest.approx(E, abs=1e-12)
    assert cov.fraction() == pytest.approx(row_fraction(np, shape, x, y, a, box, n_rows), abs=1e-12)


def test_polygon_chord_is_exact_for_polygons():
    rng = np.random.default_rng(1)
    chord = polygon_chord(PENT.polygon())
    ang = rng.uniform(0, 2 * np.pi, (40, 1))
    dy = rng.uniform(-1.1, 1.1, (40, 30)) * PENT.circumradius
    lo, hi = chord(np, dy, ang)
    lo2, hi2 = PENT.chord(np, dy, ang)
    inside = hi2 > lo2
    assert np.array_equal(inside, hi > lo)
    assert np.abs(lo - lo2)[inside].max() < 1e-12 and np.abs(hi - hi2)[inside].max() < 1e-12


def _nn_distances(x, y, box):
    dx = x[:, None] - x[None, :]
    dy = y[:, None] - y[None, :]
    dx -= box * np.round(dx / box)
    dy -= box * np.round(dy / box)
    d = np.hypot(dx, dy)
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


def test_law_matches_exact_rejection_sampling():
    """The chain's packs and whole-pack rejection sampling (exact) agree in law: nearest
    neighbour distances, pooled over many small packs (two-sample KS test)."""
    from scipy.stats import ks_2samp

    box, phi, tol, reps = 20.0, 0.5, 3e-3, 60
    N = boolean_count(SQUARE, phi, box)
    rng = np.random.default_rng(99)
    exact = []
    while len(exact) < reps:
        x, y, a = rng.uniform(0, box, N), rng.uniform(0, box, N), rng.uniform(0, 2 * np.pi, N)
        if abs(union_fraction(SQUARE, x, y, a, box)[0] - phi) <= tol:
            exact.append(_nn_distances(x, y, box))
    chain = [_nn_distances(p.x, p.y, box) for p in (
        pl.pack(SQUARE, phi, box=box, seed=1000 + k, tolerance=tol, mix_window=0.0,
                backend="numpy") for k in range(reps))]
    assert ks_2samp(np.concatenate(exact), np.concatenate(chain)).pvalue > 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("shape", [SQUARE, SE, SE2])
def test_table5_case(shape):
    """Paper Table 5: phi = 0.8 +- 1e-5 at box 100 (N = 820)."""
    p = pl.pack(shape, 0.8, box=100.0, seed=2022, tolerance=1e-5, backend="numpy")
    assert p.n_particles == 820
    if isinstance(shape, pl.RegularPolygon):
        assert abs(shapely_fraction(shape, p.x, p.y, p.angle, 100.0) - 0.8) <= 1e-5
    else:
        lo, hi = union_bracket(shape, p.x, p.y, p.angle, 100.0, vertices=2048)
        assert 0.8 - 1e-5 <= lo and hi <= 0.8 + 1e-5
    assert p.info["seconds"] < 10.0


@pytest.mark.gpu
def test_cupy_penetrable_matches_numpy(cp):
    kw = dict(box=30.0, seed=9, tolerance=1e-4)
    a = pl.pack(SE, 0.6, backend="cupy", gpu_min_particles=0, **kw)
    b = pl.pack(SE, 0.6, backend="numpy", **kw)
    assert a.info["backend"] == "cupy" and "dispatch" not in a.info
    # by default a GPU request runs the chain on the host, with the same poses as NumPy
    c = pl.pack(SE, 0.6, backend="cupy", **kw)
    assert c.info["backend"] == "numpy" and "gpu_min_particles" in c.info["dispatch"]
    assert np.array_equal(c.x, b.x) and np.array_equal(c.angle, b.angle)
    assert abs(a.phi - 0.6) <= 1e-4 and abs(b.phi - 0.6) <= 1e-4
    # same host random stream: the chains agree unless round-off flips a decision (on an
    # H100 the Table 5 runs made identical proposal counts on both backends)
    assert abs(a.info["n_proposals"] - b.info["n_proposals"]) <= 0.1 * b.info["n_proposals"]
