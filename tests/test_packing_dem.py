"""Impenetrable DEM: no overlap by an independent exact check, kernels vs shapely, errors."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import shapely

import pipeline as pl
from pipeline.errors import InvalidParameter, PackingError
from pipeline.geometry import convex_overlap, transform
from pipeline.options import ImpenetrableOptions
from pipeline.packing import max_fraction
from pipeline.packing.contacts import (
    best_axis,
    neighbor_pairs,
    normal_angles,
    polygons_separated,
    slab_overlap,
    superellipses_separated,
    windowed_overlap,
)
from pipeline.packing.dem import _exact_overlaps, contact_model, containment_scale
from pipeline.packing.sampled import sampled_overlap

PENT = pl.RegularPolygon(sides=5, d_eq=5.0)
SQUARE = pl.RegularPolygon(sides=4, d_eq=5.0)
SE = pl.SuperEllipse(kappa=1.5, m=1.5, d_eq=5.0)


def max_pair_overlap(shape, x, y, a, box, n=1024):
    """Largest overlap area over all pairs (periodic images included), by shapely.

    Polygons use their exact vertices; curved shapes their *circumscribed* n-gon, which
    contains the true shape, so the value bounds the true overlap from above.
    """
    mode = "area" if isinstance(shape, pl.RegularPolygon) else "circumscribed"
    P = shape.world_polygons(np.zeros_like(x), np.zeros_like(y), a, n=n, mode=mode)
    R = 2.0 * shape.circumradius
    worst = 0.0
    for i in range(len(x)):
        dx = x - x[i]
        dy = y - y[i]
        dx -= box * np.round(dx / box)
        dy -= box * np.round(dy / box)
        near = np.nonzero((np.hypot(dx, dy) < R) & (np.arange(len(x)) > i))[0]
        if near.size == 0:
            continue
        pi = shapely.Polygon(P[i])
        pj = shapely.polygons(P[near] + np.stack([dx[near], dy[near]], -1)[:, None, :])
        worst = max(worst, float(shapely.area(shapely.intersection(pi, pj)).max()))
    return worst


CASES = [
    (PENT, 0.5), (SE, 0.5), (SQUARE, 0.6), (pl.Disk(d_eq=5.0), 0.5),
    (pl.RegularPolygon(3), 0.5), (pl.SuperEllipse(3.0, 1.0), 0.5), (pl.SuperEllipse(1.0, 8.0), 0.5),
]


@pytest.mark.parametrize("shape, phi", CASES, ids=lambda v: getattr(v, "label", str(v)))
def test_no_overlap_by_independent_exact_check(shape, phi):
    box = 35.0
    p = pl.pack(shape, phi, box=box, packing="impenetrable", seed=1, backend="numpy")
    assert p.n_particles == round(phi * box**2 / shape.area)
    assert p.phi == pytest.approx(p.n_particles * shape.area / box**2)
    assert p.info["max_residual_overlap"] == 0.0
    assert max_pair_overlap(shape, p.x, p.y, p.angle, box) <= 1e-6 * shape.area


@pytest.mark.parametrize("shape", [PENT, SE])
def test_dense_small_pack_reaches_phi_0_8(shape):
    box = 40.0
    p = pl.pack(shape, 0.8, box=box, packing="impenetrable", seed=2, backend="numpy")
    assert max_pair_overlap(shape, p.x, p.y, p.angle, box) <= 1e-6 * shape.area
    assert p.info["min_gap"] > 0.0


@pytest.mark.parametrize("normal", ["centres", "area"])
def test_both_normals_pack_elongated_ellipses(normal):
    # damping 0.6: with the default low damping (0.05) the paper's centre-line normal jams
    # elongated ellipses at phi 0.5 (that is what normal="auto" switches away from)
    box, shape = 40.0, pl.SuperEllipse(3.0, 1.0)
    p = pl.pack(shape, 0.5, box=box, packing="impenetrable", seed=4, normal=normal,
                max_steps=50_000, damping=0.6)
    assert p.info["normal"] == normal and p.info["normal_switch_step"] is None
    assert max_pair_overlap(shape, p.x, p.y, p.angle, box) <= 1e-6 * shape.area


def test_sampled_overlap_method_packs_without_overlap():
    box = 30.0
    p = pl.pack(PENT, 0.5, box=box, packing="impenetrable", seed=3, overlap="sampled",
                sample_points=4096, backend="numpy")
    assert p.info["method"] == "dem-sampled"
    assert max_pair_overlap(PENT, p.x, p.y, p.angle, box) <= 1e-6 * PENT.area


def test_same_seed_same_poses():
    kw = dict(box=30.0, packing="impenetrable", backend="numpy")
    a = pl.pack(SE, 0.6, seed=5, **kw)
    b = pl.pack(SE, 0.6, seed=5, **kw)
    c = pl.pack(SE, 0.6, seed=6, **kw)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.angle, b.angle)
    assert a.info["steps"] == b.info["steps"]
    assert not np.array_equal(a.x, c.x)


def test_impossible_and_unreachable_requests():
    with pytest.raises(InvalidParameter) as e:
        pl.pack(PENT, 0.95, box=40.0, packing="impenetrable", seed=1)
    assert e.value.name == "phi" and "densest" in str(e.value)
    with pytest.raises(InvalidParameter):
        pl.pack(pl.Disk(d_eq=5.0), 0.91, box=40.0, packing="impenetrable")
    with pytest.raises(InvalidParameter) as e:
        pl.pack(PENT, 0.5, box=40.0, packing="impenetrable", overlap="magic")
    assert e.value.name == "overlap"
    with pytest.raises(InvalidParameter) as e:
        pl.pack(PENT, 0.5, box=40.0, packing="impenetrable", stiffness=3.0)
    assert e.value.name == "stiffness"
    with pytest.raises(PackingError, match="max_steps"):
        pl.pack(PENT, 0.8, box=40.0, packing="impenetrable", seed=1, max_steps=20)


def test_max_fraction_table():
    assert max_fraction(SQUARE) == 1.0
    assert max_fraction(PENT) == pytest.approx((5 - math.sqrt(5)) / 3)
    assert max_fraction(pl.Disk(d_eq=5.0)) == pytest.approx(math.pi / math.sqrt(12))
    assert max_fraction(pl.RegularPolygon(8)) == pytest.approx(0.9062, abs=2e-4)
    assert max_fraction(pl.SuperEllipse(1.0, 0.5)) == pytest.approx(1.0, abs=1e-6)
    assert 0.9069 < max_fraction(SE) < 1.0


# --- kernels --------------------------------------------------------------------------------
def _random_pairs(rng, shape, B, reach):
    ai, aj = rng.uniform(0, 2 * np.pi, B), rng.uniform(0, 2 * np.pi, B)
    r = rng.uniform(0, reach, B)
    r[: B // 3] = rng.uniform(1.9, 2.05, B // 3) * shape.inradius       # shallow contacts
    t = rng.uniform(0, 2 * np.pi, B)
    return ai, aj, r * np.cos(t), r * np.sin(t)


@pytest.mark.parametrize("shape", [PENT, pl.RegularPolygon(3), SE, pl.SuperEllipse(1.0, 50.0),
                                   pl.SuperEllipse(5.0, 1.0)])
def test_overlap_kernels_match_shapely_and_geometry(shape):
    rng = np.random.default_rng(0)
    model = contact_model(shape, ImpenetrableOptions())
    poly = model.poly
    ai, aj, dx, dy = _random_pairs(rng, shape, 600, 2 * model.radius)
    A, cx, cy, gx, gy = _exact_overlaps(np, shape, model, ai, aj, dx, dy)
    P = transform(np, poly, np.zeros_like(dx), np.zeros_like(dx), ai)
    Q = transform(np, poly, dx, dy, aj)
    inter = shapely.intersection(shapely.polygons(P), shapely.polygons(Q))
    ref = shapely.area(inter)
    assert np.abs(A - ref).max() < 1e-9
    big = ref > 1e-6
    c = shapely.centroid(inter[big])
    assert np.abs(cx[big] - shapely.get_x(c)).max() < 1e-7
    assert np.abs(cy[big] - shapely.get_y(c)).max() < 1e-7
    A2, _, _ = convex_overlap(np, P, Q)                         # the lead's kernel agrees
    assert np.abs(A - A2).max() < 1e-9
    A3, _, _, gx3, gy3 = slab_overlap(np, poly, ai, aj, dx, dy, len(poly))  # centre-line slab
    assert np.abs(A - A3).max() < 1e-9
    assert np.abs(gx - gx3).max() < 1e-8 and np.abs(gy - gy3).max() < 1e-8


@pytest.mark.parametrize("shape", [PENT, SE])
def test_area_gradient_normal_is_minus_the_derivative_of_the_overlap(shape):
    rng = np.random.default_rng(6)
    model = contact_model(shape, ImpenetrableOptions())
    ai, aj, dx, dy = _random_pairs(rng, shape, 200, 2 * model.radius)
    A, _, _, gx, gy = _exact_overlaps(np, shape, model, ai, aj, dx, dy)
    h = 1e-6
    ddx = (_exact_overlaps(np, shape, model, ai, aj, dx + h, dy)[0]
           - _exact_overlaps(np, shape, model, ai, aj, dx - h, dy)[0]) / (2 * h)
    ddy = (_exact_overlaps(np, shape, model, ai, aj, dx, dy + h)[0]
           - _exact_overlaps(np, shape, model, ai, aj, dx, dy - h)[0]) / (2 * h)
    ok = A > 1e-3                                   # g is twice -dS/dd (both boundaries)
    assert np.abs(0.5 * gx[ok] + ddx[ok]).max() < 1e-4 * (1 + np.abs(gx[ok]).max())
    assert np.abs(0.5 * gy[ok] + ddy[ok]).max() < 1e-4 * (1 + np.abs(gy[ok]).max())


def test_windowed_overlap_reports_windows_that_do_not_fit():
    rng = np.random.default_rng(1)
    model = contact_model(SE, ImpenetrableOptions())
    ai, aj, dx, dy = _random_pairs(rng, SE, 300, 2 * model.radius)
    axis = best_axis(np, SE, model.sigma, ai, aj, dx, dy)
    alpha = normal_angles(model.poly)
    full, *_, ok_full = windowed_overlap(np, model.poly, alpha, ai, aj, dx, dy, axis, 64)
    small, *_, ok = windowed_overlap(np, model.poly, alpha, ai, aj, dx, dy, axis, 4)
    assert ok_full.all() and not ok.all()
    assert np.abs(small[ok] - full[ok]).max() < 1e-10


def test_neighbor_pairs_match_brute_force():
    rng = np.random.default_rng(2)
    box, N, cut = 50.0, 300, 6.0
    x, y = rng.uniform(0, box, N), rng.uniform(0, box, N)
    i, j, dx, dy = neighbor_pairs(np, x, y, box, cut)
    got = {(min(a, b), max(a, b)) for a, b in zip(i.tolist(), j.tolist(), strict=True)}
    assert len(got) == len(i)                                    # each pair once
    DX = x[None, :] - x[:, None]
    DY = y[None, :] - y[:, None]
    DX -= box * np.round(DX / box)
    DY -= box * np.round(DY / box)
    ii, jj = np.nonzero((np.hypot(DX, DY) < cut) & np.triu(np.ones((N, N), bool), 1))
    assert got == set(zip(ii.tolist(), jj.tolist(), strict=True))
    assert np.allclose(np.hypot(dx, dy), np.hypot(DX[i, j], DY[i, j]))


def test_separation_tests_are_conservative():
    rng = np.random.default_rng(3)
    for shape in (SE, pl.SuperEllipse(1.0, 8.0), pl.Disk(d_eq=5.0)):
        ai, aj, dx, dy = _random_pairs(rng, shape, 400, 2.2 * shape.circumradius)
        sep, gap = superellipses_separated(np, shape, ai, aj, dx, dy)
        inner = shape.polygon(1024, "inscribed")
        outer = shape.polygon(1024, "circumscribed")
        z = np.zeros_like(dx)
        Pi = shapely.polygons(transform(np, inner, z, z, ai))
        Qi = shapely.polygons(transform(np, inner, dx, dy, aj))
        Po = shapely.polygons(transform(np, outer, z, z, ai))
        Qo = shapely.polygons(transform(np, outer, dx, dy, aj))
        overlapping = shapely.area(shapely.intersection(Pi, Qi)) > 0
        apart = shapely.distance(Po, Qo) > 1e-6
        assert not (sep & overlapping).any()        # never certifies an overlapping pair
        assert sep[apart].all()                     # finds every clear separation
    ai, aj, dx, dy = _random_pairs(rng, PENT, 800, 2.2 * PENT.circumradius)
    sep, _ = polygons_separated(np, PENT.polygon(), ai, aj, dx, dy)
    z = np.zeros_like(dx)
    inter = shapely.area(shapely.intersection(
        shapely.polygons(transform(np, PENT.polygon(), z, z, ai)),
        shapely.polygons(transform(np, PENT.polygon(), dx, dy, aj))))
    assert np.array_equal(sep, inter <= 1e-12)


def test_contact_polygon_contains_the_true_curve():
    for shape in (SE, pl.SuperEllipse(1.0, 50.0), pl.SuperEllipse(5.0, 1.0)):
        poly = shape.polygon(64, "area")
        s = containment_scale(shape, poly)
        assert 1.0 < s < 1.01
        ring = shape.polygon(8192, "inscribed")
        assert shapely.Polygon(poly * s * (1 + 1e-9)).contains(shapely.MultiPoint(ring))


def test_sampled_overlap_converges_to_exact():
    rng = np.random.default_rng(4)
    ai, aj, dx, dy = _random_pairs(rng, PENT, 60, 2 * PENT.circumradius)
    A, cx, cy = sampled_overlap(np, PENT, 1.0, ai, aj, dx, dy, 250_000)
    P = transform(np, PENT.polygon(), np.zeros_like(dx), np.zeros_like(dx), ai)
    Q = transform(np, PENT.polygon(), dx, dy, aj)
    ref, rcx, _ = convex_overlap(np, P, Q)
    assert np.abs(A - ref).max() < 2e-3 * PENT.area
    big = ref > 0.5
    assert np.abs(cx[big] - rcx[big]).max() < 2e-2


def test_polygonization_overlap_area_error():
    """The 64-gon's overlap areas against the true super-ellipse (fine 4096-gon)."""
    rng = np.random.default_rng(5)
    ai, aj, dx, dy = _random_pairs(rng, SE, 400, 2 * SE.circumradius)
    z = np.zeros_like(dx)
    errs = []
    for n in (64, 4096):
        poly = SE.polygon(n, "area")
        P = shapely.polygons(transform(np, poly, z, z, ai))
        Q = shapely.polygons(transform(np, poly, dx, dy, aj))
        errs.append(shapely.area(shapely.intersection(P, Q)))
    coarse, fine = errs
    keep = fine > 0.05
    rel = np.abs(coarse[keep] - fine[keep]) / fine[keep]
    assert np.median(rel) < 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("shape", [PENT, SE])
def test_fig4_phi_0_8_n_407(shape):
    p = pl.pack(shape, 0.8, box=100.0, packing="impenetrable", seed=2022, backend="numpy")
    assert p.n_particles == 407
    assert max_pair_overlap(shape, p.x, p.y, p.angle, 100.0) <= 1e-6 * shape.area
    assert p.info["seconds"] < 30.0


@pytest.mark.slow
@pytest.mark.parametrize("phi", [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8])
def test_fig7_superellipse_m2(phi):
    shape = pl.SuperEllipse(1.0, 2.0)
    p = pl.pack(shape, phi, box=100.0, packing="impenetrable", seed=7, backend="numpy")
    assert max_pair_overlap(shape, p.x, p.y, p.angle, 100.0) <= 1e-6 * shape.area


@pytest.mark.slow
def test_fig10_squares_phi_0_7():
    p = pl.pack(SQUARE, 0.7, box=100.0, packing="impenetrable", seed=10, backend="numpy")
    assert max_pair_overlap(SQUARE, p.x, p.y, p.angle, 100.0) <= 1e-6 * SQUARE.area


@pytest.mark.gpu
@pytest.mark.parametrize("shape", [PENT, SE])
def test_cupy_dem_is_deterministic_and_overlap_free(cp, shape):
    kw = dict(box=30.0, packing="impenetrable", seed=5, gpu_min_particles=0)
    a = pl.pack(shape, 0.6, backend="cupy", **kw)
    b = pl.pack(shape, 0.6, backend="cupy", **kw)
    assert a.info["backend"] == "cupy"
    # the default for so small a pack: the host's NumPy (rounding differs from the GPU's,
    # so the chaotic relaxation ends elsewhere, as safely)
    c = pl.pack(shape, 0.6, backend="cupy", **{**kw, "gpu_min_particles": 1000})
    assert c.info["backend"] == "numpy" and "dispatch" in c.info
    assert max_pair_overlap(shape, c.x, c.y, c.angle, 30.0) <= 1e-6 * shape.area
    assert np.array_equal(a.x, b.x) and np.array_equal(a.angle, b.angle)
    assert max_pair_overlap(shape, a.x, a.y, a.angle, 30.0) <= 1e-6 * shape.area
    ai, aj, dx, dy = _random_pairs(np.random.default_rng(0), shape, 300, 2 * shape.circumradius)
    model = contact_model(shape, ImpenetrableOptions())
    ref = _exact_overlaps(np, shape, model, ai, aj, dx, dy)
    got = _exact_overlaps(cp, shape, model, *(cp.asarray(v) for v in (ai, aj, dx, dy)))
    for r, g in zip(ref, got, strict=True):
        assert np.abs(r - cp.asnumpy(g)).max() < 1e-9


def test_gpu_requests_for_small_packs_run_on_the_host(monkeypatch):
    import pipeline.packing as packing

    gpu = object()  # stands for the CuPy namespace
    monkeypatch.setattr(packing, "backend_name", lambda xp: "cupy" if xp is gpu else "numpy")
    xp, why = packing._dispatch(gpu, 407, 1000)
    assert xp is np and "N = 407 < gpu_min_particles = 1000" in why
    assert packing._dispatch(gpu, 10_000, 1000) == (gpu, "")
    assert packing._dispatch(gpu, 407, 0) == (gpu, "")          # forced
    assert packing._dispatch(np, 10, 1000) == (np, "")           # a NumPy request stays
    # the measured crossover of whole packs (docs/packing.md)
    assert ImpenetrableOptions().gpu_min_particles == 2000
    with pytest.raises(InvalidParameter, match="gpu_min_particles"):
        pl.pack(SQUARE, 0.3, box=30.0, packing="impenetrable", gpu_min_particles=-1)


def test_segment_sum_in_fixed_order_equals_bincount():
    from pipeline.backend import segment_sum

    rng = np.random.default_rng(3)
    n = 50
    ids = rng.integers(0, n - 5, 4000)           # the last groups stay empty
    w = rng.normal(0.0, 1e3, ids.size)
    ref = np.bincount(ids, weights=w, minlength=n)
    got = segment_sum(np, ids, w, n, sort=True)
    assert got.shape == (n,) and np.all(got[n - 5:] == 0.0)
    assert np.abs(got - ref).max() <= 1e-12 * np.abs(w).sum()
    assert np.array_equal(segment_sum(np, ids, w, n), ref)     # NumPy: bincount itself


@pytest.mark.parametrize("shape", [pl.RegularPolygon(3), pl.Disk()], ids=["triangle", "disk"])
def test_impenetrable_packs_have_no_large_scale_density_excess(shape):
    # S2(r) of an impenetrable pack relaxes to phi^2 within a few d_eq. Two failure modes
    # of the relaxation leave it above: a dissipative gas that clusters (drag 0, triangles:
    # +0.0099 over r = 2-5 d_eq) and a quench that freezes the random start's clusters
    # (contact damping 0.6, disks: +0.019). Penetrable packs sit within +-0.001.
    r = np.arange(10.0, 25.01, 1.0)
    excess = []
    for seed in (1, 2):
        p = pl.pack(shape, 0.5, box=100.0, packing="impenetrable", seed=seed, backend="numpy")
        excess.append(np.mean(pl.s2(p, r, resolution=16, backend="numpy") - p.phi**2))
    assert abs(np.mean(excess)) < 0.003


@pytest.mark.parametrize("W, H", [(3, 5), (4, 6), (8, 10), (13, 15), (64, 66)])
def test_compiled_clipping_equals_the_array_form_bit_for_bit(W, H):
    """The numba loop (the host's default) against the NumPy form CuPy runs: identical
    results, parallel and blocking half-planes included, so packs do not depend on it."""
    from pipeline.packing.contacts import _clip_terms_xp, _compiled_clip

    loop = _compiled_clip()
    if loop is None:
        pytest.skip("numba is not installed (or PIPELINE_NUMBA=0)")
    rng = np.random.default_rng(W)
    B = 500
    ax, ay, bx, by = (rng.normal(size=(B, W)) for _ in range(4))
    phi = rng.uniform(0, 2 * np.pi, (B, H))
    hnx, hny, hc = np.cos(phi), np.sin(phi), rng.normal(2.0, 1.0, (B, H))  # mostly kept
    hnx[:, 0], hny[:, 0] = 0.0, 0.0                      # degenerate: blocked where hc < 0
    hnx[::7, 1], hny[::7, 1] = by[::7, 0] - ay[::7, 0], ax[::7, 0] - bx[::7, 0]  # along edge 0
    ref = _clip_terms_xp(np, ax, ay, bx, by, hnx, hny, hc)
    got = loop(ax, ay, bx, by, hnx, hny, hc)
    assert (ref[0] == 0).any() and (ref[0] != 0).any()   # both clipped-away and kept pieces
    for r, g in zip(ref, got, strict=True):
        np.testing.assert_array_equal(r, g)


def test_a_pack_is_the_same_with_and_without_numba(tmp_path):
    import subprocess
    import sys

    code = ("import numpy as np, pipeline as pl; p = pl.pack(pl.SuperEllipse(1.5, 1.5), 0.6, "
            "box=30.0, packing='impenetrable', seed=3, backend='numpy'); "
            f"np.save({str(tmp_path / 'p.npy')!r}, np.stack([p.x, p.y, p.angle]))")
    env = {**os.environ, "PIPELINE_NUMBA": "0"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=300)
    p = pl.pack(SE, 0.6, box=30.0, packing="impenetrable", seed=3, backend="numpy")
    np.testing.assert_array_equal(np.load(tmp_path / "p.npy"), np.stack([p.x, p.y, p.angle]))
