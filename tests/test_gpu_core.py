"""CuPy against NumPy on the same configuration: one code path, same answers.

Run on a GPU machine with ``python -m pytest -m gpu``.
"""

import numpy as np
import pytest

import pipeline as pl
from pipeline import raster
from pipeline.backend import to_host
from pipeline.geometry import convex_overlap, sat_overlap, transform

pytestmark = pytest.mark.gpu

SHAPES = [
    pl.RegularPolygon(sides=5),
    pl.SuperEllipse(kappa=1.5, m=1.5),
    pl.Disk(),
    pl.SuperEllipse(kappa=2.0, m=50.0),
]


def _poses(n, box, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, box, n), rng.uniform(0, box, n), rng.uniform(0, 2 * np.pi, n)


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.label)
def test_coverage_and_row_fraction_agree(cp, shape):
    box = 100.0
    x, y, a = _poses(254, box, 1)
    n = raster.grid_size(box, shape.d_eq, 32)
    c_np = raster.coverage(np, shape, x, y, a, box, n)
    c_cp = to_host(raster.coverage(cp, shape, x, y, a, box, n))
    assert np.array_equal(c_np, c_cp)
    f_np = raster.row_fraction(np, shape, x, y, a, box, 20000)
    f_cp = raster.row_fraction(cp, shape, x, y, a, box, 20000)
    assert abs(f_np - f_cp) < 1e-9
    # float32 on the GPU against float64 on the CPU: pixel counts within a few boundary pixels
    c32 = to_host(raster.coverage(cp, shape, x, y, a, box, n, dtype=np.float32))
    assert np.abs(c32.astype(np.int64) - c_np).sum() <= 1e-4 * c_np.sum()


@pytest.mark.parametrize("shape", SHAPES[:2], ids=lambda s: s.label)
def test_points_inside_agree(cp, shape):
    box = 100.0
    x, y, a = _poses(254, box, 2)
    rng = np.random.default_rng(3)
    px, py = rng.uniform(0, box, 200_000), rng.uniform(0, box, 200_000)
    got_np = raster.points_inside(np, shape, x, y, a, box, px, py)
    got_cp = to_host(raster.points_inside(cp, shape, x, y, a, box, cp.asarray(px), cp.asarray(py)))
    assert np.array_equal(got_np, got_cp)


def test_convex_overlap_agrees(cp):
    rng = np.random.default_rng(4)
    shape = pl.SuperEllipse(kappa=1.5, m=1.5)
    loc = shape.polygon(64)
    B = 500
    args = [rng.uniform(0, 3, B) for _ in range(4)] + [rng.uniform(0, 6.3, B) for _ in range(2)]
    P = transform(np, loc, args[0], args[1], args[4])
    Q = transform(np, loc, args[2], args[3], args[5])
    a_np, x_np, _ = convex_overlap(np, P, Q)
    a_cp, x_cp, _ = convex_overlap(cp, cp.asarray(P), cp.asarray(Q))
    assert np.allclose(a_np, to_host(a_cp), atol=1e-12)
    assert np.allclose(x_np, to_host(x_cp), atol=1e-10, equal_nan=True)
    assert np.array_equal(
        sat_overlap(np, P, Q), to_host(sat_overlap(cp, cp.asarray(P), cp.asarray(Q)))
    )
