"""Stress tests: shapes at the edges, fractions from 0.01 up, many seeds, precision far from
the origin, DEM time steps at the stability limit, reproducibility, memory.

The default run (not slow) stays under ~2 minutes on 2 CPU cores; ``-m slow`` adds the
100-seed sweeps of every paper shape, the full fraction range and the peak-memory check of
the largest study case; ``-m gpu`` compares float32 on the GPU with float64 on the CPU.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pipeline as pl
from pipeline import raster
from pipeline.backend import cupy_available, get_namespace, to_host
from pipeline.bench.packs import fraction_error, max_overlap
from pipeline.errors import InvalidParameter, PackingError
from pipeline.options import ImpenetrableOptions
from pipeline.packing import max_fraction
from pipeline.packing.dem import contact_model
from pipeline.shapes import _shoelace

ROOT = Path(__file__).resolve().parents[1]

EDGE_M = [0.5, 50.0, 100.0, 200.0]
EDGE_KAPPA = [1.0, 20.0, 50.0]

#: The shapes of the paper's studies (Figs. 4, 7-9, Table 6).
PAPER_SHAPES = {
    "triangle": pl.RegularPolygon(3), "square": pl.RegularPolygon(4),
    "pentagon": pl.RegularPolygon(5), "hexagon": pl.RegularPolygon(6), "disk": pl.Disk(),
    **{f"ellipse-k{k:g}": pl.SuperEllipse(kappa=k, m=1.0) for k in (2.0, 3.0, 4.0, 5.0)},
    "ellipse-k2.28367": pl.SuperEllipse(kappa=2.283670, m=1.0),
    **{f"superellipse-m{m:g}": pl.SuperEllipse(kappa=1.0, m=m) for m in (1.5, 2.0, 5.0, 10.0,
                                                                          50.0)},
    "superellipse-k1.5-m1.5": pl.SuperEllipse(kappa=1.5, m=1.5),
}


def _edge_shapes():
    out = [pl.SuperEllipse(kappa=k, m=m) for m in EDGE_M for k in (1.0, 2.0)]
    out += [pl.SuperEllipse(kappa=k, m=1.0) for k in EDGE_KAPPA[1:]]
    return out


# ----------------------------------------------------------------------------- shapes
@pytest.mark.parametrize("shape", _edge_shapes(), ids=lambda s: s.label)
def test_edge_shape_geometry(shape):
    """Area, perimeter, inside test and chords stay exact and finite at the edges of m, kappa."""
    inner, outer = shape.polygon(4096, "inscribed"), shape.polygon(4096, "circumscribed")
    assert _shoelace(inner) <= shape.area * (1 + 1e-12) <= _shoelace(outer) * (1 + 1e-12)
    assert abs(_shoelace(inner) / shape.area - 1) < 1e-6

    def per(p):
        return np.linalg.norm(np.roll(p, -1, 0) - p, axis=1).sum()

    assert per(inner) <= shape.perimeter * (1 + 1e-12) <= per(outer) * (1 + 1e-9)
    assert 0 < shape.roundness <= 1
    # no overflow or NaN in float32 far outside the particle (m = 200: |u/a|^400)
    g = np.linspace(-10 * shape.circumradius, 10 * shape.circumradius, 401, dtype=np.float32)
    with np.errstate(over="raise", invalid="raise"):
        inside = shape.contains_local(np, g[:, None], g[None, :])
    cell = float(g[1] - g[0]) ** 2
    assert abs(inside.sum() * cell - shape.area) < 0.05 * shape.area + shape.perimeter * 0.2
    # one particle: exact-in-x row fraction against its area
    f = raster.row_fraction(np, shape, [37.3], [61.9], [0.7], 100.0, 20000)
    assert abs(f * 1e4 / shape.area - 1) < 2e-5


@pytest.mark.parametrize("shape", _edge_shapes(), ids=lambda s: s.label)
def test_edge_shape_rasters_are_refused_or_resolved(shape):
    """Too coarse a raster for a thin particle is refused with the needed resolution."""
    p = pl.Packing(shape, x=[30.0], y=[40.0], angle=[0.4], box=100.0)
    need = 1.5 * shape.d_eq / shape.inradius
    with pytest.raises(InvalidParameter, match="too low to resolve"):
        pl.s2(p, [0.0, 1.0], resolution=0.9 * need, backend="numpy")
    v = pl.s2(p, [0.0], resolution=max(16, 1.2 * need), backend="numpy")
    assert abs(v[0] - shape.area / 1e4) < 0.05 * shape.area / 1e4


@pytest.mark.parametrize("m", EDGE_M)
def test_edge_m_packs(m):
    """m = 0.5 (rhombus) ... 200 (near-square): both packers, no overlap, fraction in window."""
    shape = pl.SuperEllipse(kappa=1.0, m=m)
    p = pl.pack(shape, 0.5, box=40.0, packing="impenetrable", seed=1, backend="numpy")
    assert np.all(np.isfinite(p.x)) and max_overlap(p) == 0.0
    q = pl.pack(shape, 0.5, box=40.0, packing="penetrable", seed=1, tolerance=1e-3,
                backend="numpy")
    assert fraction_error(q, 0.5) <= 1e-3


@pytest.mark.parametrize("kappa", EDGE_KAPPA)
def test_edge_kappa_penetrable(kappa):
    shape = pl.SuperEllipse(kappa=kappa, m=1.0)
    q = pl.pack(shape, 0.3, box=80.0, packing="penetrable", seed=1, tolerance=1e-3,
                backend="numpy")
    assert fraction_error(q, 0.3) <= 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("kappa", EDGE_KAPPA[1:])
def test_edge_kappa_impenetrable(kappa):
    """Needles (kappa 20, 50) at phi 0.3: a valid pack or a PackingError, never an overlap."""
    shape = pl.SuperEllipse(kappa=kappa, m=1.0)
    try:
        p = pl.pack(shape, 0.3, box=100.0, packing="impenetrable", seed=1, backend="numpy",
                    max_steps=1000)
    except PackingError as exc:
        assert "phi" in str(exc) or "max_steps" in str(exc)
        return
    assert max_overlap(p) == 0.0


def test_triangle_and_equal_roundness_ellipse():
    """Table 6: the triangle and the ellipse kappa 3.417562 share the roundness 0.777560, and
    both resolve and pack; their S2 still differ (shape beyond roundness)."""
    tri, ell = pl.RegularPolygon(3), pl.SuperEllipse(kappa=3.417562, m=1.0)
    assert abs(tri.roundness - 0.777560) < 1e-6 and abs(ell.roundness - 0.777560) < 1e-6
    r = np.arange(0.0, 10.01, 0.5)
    s = []
    for shape in (tri, ell):
        p = pl.pack(shape, 0.5, box=50.0, packing="impenetrable", seed=2, backend="numpy")
        assert max_overlap(p) == 0.0
        s.append(pl.s2(p, r, resolution=32, backend="numpy"))
    assert np.abs(s[0] - s[1]).max() > 5e-3


@pytest.mark.parametrize("shape", [pl.Disk(), pl.RegularPolygon(3), pl.RegularPolygon(4),
                                   pl.SuperEllipse(kappa=2.0, m=1.0)], ids=lambda s: s.label)
def test_three_pixels_per_d_eq_refused_or_bounded(shape):
    """At 3 pixels per d_eq the estimate is refused, or its reported standard error covers
    its distance to the exact S2 (within 5 sigma plus the stated 1e-3 raster bias)."""
    from pipeline.theory import exact_s2  # noqa: PLC0415

    p = pl.pack(shape, 0.4, box=40.0, packing="impenetrable", seed=3, backend="numpy")
    r = np.arange(0.0, 8.01, 2.0)
    try:
        v, e = pl.s2(p, r, resolution=3, return_error=True, n_offsets=8, seed=0,
                     backend="numpy")
    except InvalidParameter as exc:
        assert "resolution" in str(exc)
        return
    ex = exact_s2(p, r, n_angles=64)
    assert np.all(np.abs(v - ex) <= 5 * e + 1e-3), (np.abs(v - ex), e)


# ----------------------------------------------------------------------------- fractions
@pytest.mark.parametrize("phi", [0.01, 0.2, 0.5, 0.8, 0.95])
def test_penetrable_fraction_range(phi):
    box = 100.0 if phi < 0.1 else 40.0
    shape = pl.RegularPolygon(4)
    tol = min(1e-3, 0.4 * min(phi, 1 - phi))
    p = pl.pack(shape, phi, box=box, packing="penetrable", seed=5, tolerance=tol,
                backend="numpy")
    assert fraction_error(p, phi) <= tol


def test_impenetrable_low_fraction_and_refusal_above_the_limit():
    shape = pl.RegularPolygon(5)
    p = pl.pack(shape, 0.01, box=100.0, packing="impenetrable", seed=5, backend="numpy")
    assert p.n_particles == 5 and max_overlap(p) == 0.0
    with pytest.raises(InvalidParameter, match="densest"):
        pl.pack(shape, min(0.99, max_fraction(shape) + 0.01), box=40.0,
                packing="impenetrable", seed=5, backend="numpy")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["triangle", "square", "pentagon", "disk", "ellipse-k2",
                                  "superellipse-k1.5-m1.5"])
def test_impenetrable_fraction_range(name):
    """phi 0.01 ... 0.8 (the paper's range) on box 60: valid packs; above, up to 0.9 of the
    claimed limit, a valid pack or a PackingError within the step budget."""
    shape = PAPER_SHAPES[name]
    for phi in (0.01, 0.1, 0.3, 0.5, 0.7, 0.8):
        box = 100.0 if phi < 0.05 else 60.0
        p = pl.pack(shape, phi, box=box, packing="impenetrable", seed=7, backend="numpy")
        assert np.all(np.isfinite(p.x)) and max_overlap(p) == 0.0, phi
    high = 0.9 * max_fraction(shape)
    if high > 0.8:
        try:
            p = pl.pack(shape, high, box=40.0, packing="impenetrable", seed=7,
                        backend="numpy", max_steps=5000)
        except PackingError:
            return
        assert max_overlap(p) == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("packing", ["impenetrable", "penetrable"])
@pytest.mark.parametrize("name", list(PAPER_SHAPES))
def test_hundred_seeds(name, packing):
    """100 seeds of every paper shape at phi 0.5 (box 30, N ~ 23): no failure, NaN or
    overlap, and the penetrable fraction within its tolerance."""
    shape = PAPER_SHAPES[name]
    seeds = np.random.SeedSequence(2022).generate_state(100, dtype=np.uint64)
    for s in seeds:
        p = pl.pack(shape, 0.5, box=30.0, packing=packing, seed=int(s), tolerance=1e-3,
                    backend="numpy")
        assert np.all(np.isfinite(p.x) & np.isfinite(p.y) & np.isfinite(p.angle))
        if packing == "impenetrable":
            assert max_overlap(p) == 0.0, int(s)
        else:
            assert fraction_error(p, 0.5) <= 1e-3, int(s)


# ----------------------------------------------------------------------------- precision
def _poses(n, box, seed, lo=0.0, hi=None):
    rng = np.random.default_rng(seed)
    hi = box if hi is None else hi
    return rng.uniform(lo, hi, n), rng.uniform(lo, hi, n), rng.uniform(0, 2 * np.pi, n)


@pytest.mark.parametrize("shape", [pl.RegularPolygon(5), pl.SuperEllipse(kappa=1.5, m=1.5)],
                         ids=lambda s: s.label)
def test_float32_against_float64_box_100(shape):
    """The float32 working dtype (the GPU's) against float64 on the same configuration."""
    x, y, a = _poses(254, 100.0, 1)
    n = raster.grid_size(100.0, shape.d_eq, 32)
    c64 = raster.coverage(np, shape, x, y, a, 100.0, n)
    c32 = raster.coverage(np, shape, x, y, a, 100.0, n, dtype=np.float32)
    assert np.abs(c32.astype(np.int64) - c64).sum() <= 1e-4 * c64.sum()
    f64 = raster.row_fraction(np, shape, x, y, a, 100.0, 5000)
    f32 = raster.row_fraction(np, shape, x, y, a, 100.0, 5000, dtype=np.float32)
    assert abs(f32 - f64) < 1e-6


def test_far_from_the_origin_box_1e4():
    """Box 10^4: particles near x, y = 10^4 lose no pixels in float32, and a shift by whole
    pixels moves the raster by exactly those pixels (no drift of the span ends)."""
    shape = pl.RegularPolygon(5, d_eq=20.0)
    box, n = 1.0e4, 4096                          # h = 2.44140625, exact in binary
    h = box / n
    x, y, a = _poses(60, box, 2, lo=box - 400.0, hi=box - 20.0)
    c64 = raster.coverage(np, shape, x, y, a, box, n)
    c32 = raster.coverage(np, shape, x, y, a, box, n, dtype=np.float32)
    assert np.abs(c32.astype(np.int64) - c64).sum() <= 2e-3 * c64.sum()
    k = 1500
    shifted = raster.coverage(np, shape, x - k * h, y - k * h, a, box, n)
    assert np.array_equal(np.roll(np.roll(shifted, k, axis=0), k, axis=1), c64)
    f64 = raster.row_fraction(np, shape, x, y, a, box, 200_000)
    f32 = raster.row_fraction(np, shape, x, y, a, box, 200_000, dtype=np.float32)
    near = raster.row_fraction(np, shape, x - (box - 500), y - (box - 500), a, box, 200_000)
    assert abs(f32 - f64) < 1e-9 and abs(near - f64) < 1e-9


@pytest.mark.gpu
@pytest.mark.skipif(not cupy_available(), reason="needs CuPy and a GPU")
@pytest.mark.parametrize("box", [100.0, 1.0e4])
def test_gpu_float32_against_cpu_float64(box):
    cp = get_namespace("cupy")
    shape = pl.RegularPolygon(5, d_eq=5.0 if box == 100.0 else 20.0)
    n = 640 if box == 100.0 else 4096
    x, y, a = _poses(254 if box == 100.0 else 60, box, 3, lo=0.0 if box == 100.0 else box - 400)
    c64 = raster.coverage(np, shape, x, y, a, box, n)
    c32 = to_host(raster.coverage(cp, shape, x, y, a, box, n, dtype=np.float32))
    assert np.abs(c32.astype(np.int64) - c64).sum() <= 2e-3 * c64.sum()
    rows = 20000 if box == 100.0 else 200_000
    f64 = raster.row_fraction(np, shape, x, y, a, box, rows)
    f32 = raster.row_fraction(cp, shape, x, y, a, box, rows, dtype=np.float32)
    assert abs(f32 - f64) < 1e-6


# ----------------------------------------------------------------------------- DEM
def test_dem_time_step_at_the_stability_limit():
    """At the largest allowed step (dt_fraction 0.15) the DEM returns a valid pack or a
    PackingError, never NaN poses or overlaps; a larger dt_fraction is refused up front."""
    shape = pl.RegularPolygon(5)
    try:
        p = pl.pack(shape, 0.5, box=40.0, packing="impenetrable", seed=1, backend="numpy",
                    dt_fraction=0.15, max_steps=3000)
        assert np.all(np.isfinite(p.x)) and max_overlap(p) == 0.0
    except PackingError as exc:
        assert "max_steps" in str(exc) or "jammed" in str(exc) or "dt" in str(exc)
    with pytest.raises(InvalidParameter, match="dt_fraction"):
        pl.pack(shape, 0.5, box=40.0, packing="impenetrable", seed=1, backend="numpy",
                dt_fraction=0.5)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("periods", [1.0, 10.0])
def test_dem_blow_up_is_reported_as_a_time_step_problem(periods):
    """An explicit dt beyond the stability limit must stop early with a PackingError that
    names dt (divergence), not run the whole step budget on a NaN state."""
    shape = pl.RegularPolygon(5)
    opts = contact_model(shape, ImpenetrableOptions())
    period = opts.dt / 0.06
    with pytest.raises(PackingError, match="dt"):
        pl.pack(shape, 0.6, box=40.0, packing="impenetrable", seed=1, backend="numpy",
                dt=periods * period, max_steps=2000)


@pytest.mark.parametrize("packing", ["impenetrable", "penetrable"])
def test_identical_seeds_identical_packs(packing):
    shape = pl.SuperEllipse(kappa=1.5, m=1.5)
    a, b = (pl.pack(shape, 0.6, box=40.0, packing=packing, seed=11, tolerance=1e-3,
                    backend="numpy") for _ in range(2))
    for k in ("x", "y", "angle"):
        assert np.array_equal(getattr(a, k), getattr(b, k))
    assert a.phi == b.phi


# ----------------------------------------------------------------------------- memory
_PEAK = r"""
import json, sys

def hwm():
    # peak RSS of this process image: VmHWM (ru_maxrss would include the parent's RSS at
    # fork, which Linux carries across execve)
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
from pipeline.study import load_study
from pipeline.tasks import run_case
study = load_study(sys.argv[1])
out = run_case(study.cases[0], "numpy")
print(json.dumps({"rss": hwm(),
                  "seconds": out["seconds"]}))
"""


@pytest.mark.slow
def test_largest_study_case_fits_in_memory():
    """The S3 case of studies/three_point.yaml (the largest shipped case) on this CPU."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", _PEAK, str(ROOT / "studies/three_point.yaml")],
                          capture_output=True, text=True, env=env, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-2000:]
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    print(f"peak RSS {info['rss'] / 2**20:.0f} MiB of {total / 2**30:.0f} GiB "
          f"in {info['seconds']:.1f} s")
    assert info["rss"] < 0.5 * total
    assert math.isfinite(info["seconds"])
