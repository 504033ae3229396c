"""Benchmarks of the packers: penetrable at a precise fraction (Table 5), impenetrable DEM
at phi 0.8 and at N = 10^4, and the paper's sampled overlap against the exact one.

Errors: the penetrable fraction from an independent exact union (squares) or a rigorous
inscribed/circumscribed bracket (super-ellipses); the impenetrable packs' largest residual
overlap from shapely intersections of the true shapes (circumscribing polygons for curved
shapes, so the check can only over-report); the overlap areas against shapely
intersections of 1024-gons.
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from ..errors import PackingError
from .common import ROOT, Context, repeats_for, row, subprocess_env, timed

__all__ = ["bench_penetrable", "bench_impenetrable", "bench_overlap", "bench_large",
           "max_overlap"]

PAPER_T5 = {"superellipse": {1e-2: 0.13, 1e-3: 0.78, 1e-4: 6.46, 1e-5: 43.25},
            "square": {1e-2: 0.06, 1e-3: 0.21, 1e-4: 2.71, 1e-5: 18.52}}


def _pl():
    import pipeline as pl  # noqa: PLC0415

    return pl


def _timed_pack(ctx, fn):
    t0 = time.perf_counter()
    p = fn()
    ctx.sync()
    return time.perf_counter() - t0, p


# ----------------------------------------------------------------------------- penetrable
def fraction_error(pack, target: float) -> float:
    """Worst-case ``|phi_true - target|`` from an independent exact union: exact for polygons,
    the rigorous bracket of 2048-gon unions for curved shapes."""
    from ..packing.union import union_bracket, union_fraction  # noqa: PLC0415
    from ..shapes import RegularPolygon  # noqa: PLC0415

    if isinstance(pack.shape, RegularPolygon):
        phi, _ = union_fraction(pack.shape, pack.x, pack.y, pack.angle, pack.box)
        return abs(phi - target)
    lo, hi = union_bracket(pack.shape, pack.x, pack.y, pack.angle, pack.box, vertices=2048)
    return max(abs(lo - target), abs(hi - target))


def bench_penetrable(ctx: Context) -> list[dict]:
    """Table 5: penetrable phi 0.8 (box 100, N 820) at tolerances 1e-2 ... 1e-5.

    Seconds: median over seeds (each seed is one pack; the time of one draw varies with
    the seed). Error: the worst seed's ``|phi_true - 0.8|`` from the independent union.
    """
    pl = _pl()
    shapes = {"superellipse": pl.SuperEllipse(kappa=1.5, m=1.5), "square": pl.RegularPolygon(4)}
    if ctx.quick:
        plan, seeds = {"square": [1e-3]}, [1]
    else:
        tols = [1e-3, 1e-5] if ctx.gpu else [1e-2, 1e-3, 1e-4, 1e-5]
        plan, seeds = {k: tols for k in shapes}, [1, 2, 3]
    # every tolerance gets one seed, the headline tolerance three (median)
    # warm-up (imports, caches)
    pl.pack(shapes["square"], 0.3, box=30.0, packing="penetrable", seed=0, tolerance=1e-3,
            backend=ctx.backend)
    out = []
    for name, tols in plan.items():
        for tol in tols:
            use = seeds if tol == 1e-5 else seeds[:1]
            if not ctx.affordable(4.0 * len(use)):
                continue
            times, errs = [], []
            for s in use:
                try:
                    t, p = _timed_pack(ctx, lambda s=s, tol=tol, name=name: pl.pack(
                        shapes[name], 0.8, box=100.0, packing="penetrable", seed=s,
                        tolerance=tol, backend=ctx.backend))
                except PackingError:              # loud, not wrong: a miss of the target
                    errs.append(math.inf)
                    continue
                times.append(t)
                errs.append(fraction_error(p, 0.8))
            if not times:
                times = [math.nan]
            head = tol == 1e-5
            out.append(row("boolean-gibbs", f"{name}, tolerance {tol:.0e}",
                           statistics.median(times), max(errs), "max over seeds |phi - 0.8|",
                           "exact union (square) / rigorous 2048-gon bracket (super-ellipse)",
                           tolerance=tol, seeds=len(use), paper_seconds=PAPER_T5[name][tol],
                           headline=head, target_seconds=ctx.target(5.0, 1.0) if head
                           else math.nan, target_error=tol))
            if ctx.gpu and head:
                # a GPU request runs the chain on the host by default (gpu_min_particles):
                # the same packs forced onto the GPU, the data behind that choice
                t, p = _timed_pack(ctx, lambda tol=tol, name=name, s=use[0]: pl.pack(
                    shapes[name], 0.8, box=100.0, packing="penetrable", seed=s,
                    tolerance=tol, backend=ctx.backend, gpu_min_particles=0))
                out.append(row("boolean-gibbs (forced GPU)",
                               f"{name}, tolerance {tol:.0e}, seed {use[0]}",
                               t, fraction_error(p, 0.8),
                               "max over seeds |phi - 0.8|", "as above", tolerance=tol,
                               note="gpu_min_particles 0; the headline row ran where the "
                                    "pipeline's default puts it (the host)"))
    return out


# ----------------------------------------------------------------------------- impenetrable
def max_overlap(pack, vertices: int = 512) -> float:
    """Largest pairwise overlap area of the true shapes over the particle area (periodic).

    Polygons use their exact vertices; curved shapes their circumscribed ``vertices``-gon
    (a superset), so a zero is a certificate and a positive value an upper bound. The
    circumscribed polygon stands out of the curve by ~``R (pi/V)^2 / 2`` (6e-5 at d_eq 5,
    V = 512): when it reports an overlap, the pairs are rechecked with 16x the vertices, so
    that a certified gap of ~1e-5 (the DEM stops as soon as the true shapes are apart) is
    not reported as an overlap.
    """
    from ..packing.union import periodic_polygons  # noqa: PLC0415
    from ..shapes import RegularPolygon  # noqa: PLC0415

    exact = isinstance(pack.shape, RegularPolygon)
    mode = "area" if exact else "circumscribed"
    val = _max_pair_overlap(periodic_polygons(pack.shape, pack.x, pack.y, pack.angle,
                                              pack.box, vertices, mode))
    if val > 0 and not exact:
        val = _max_pair_overlap(periodic_polygons(pack.shape, pack.x, pack.y, pack.angle,
                                                  pack.box, 16 * vertices, mode))
    return val / pack.shape.area


def _max_pair_overlap(polys) -> float:
    import shapely  # noqa: PLC0415

    tree = shapely.STRtree(polys)
    a, b = tree.query(polys, predicate="intersects")
    keep = a < b
    if not keep.any():
        return 0.0
    return float(shapely.area(shapely.intersection(polys[a[keep]], polys[b[keep]])).max())


def bench_impenetrable(ctx: Context) -> list[dict]:
    """DEM at phi 0.8, box 100, N 407: pentagons and super-ellipses kappa 1.5, m 1.5.

    Seconds: median over seeds. Error: the worst seed's largest residual overlap (shapely).
    """
    pl = _pl()
    shapes = {"pentagon": pl.RegularPolygon(5),
              "superellipse k1.5 m1.5": pl.SuperEllipse(kappa=1.5, m=1.5)}
    if ctx.quick:
        plan, seeds, phi, box = [("pentagon", "exact")], [1], 0.5, 40.0
    else:
        # the paper's sampled overlap last: it is the slowest and is not a target
        plan = [("pentagon", "exact"), ("superellipse k1.5 m1.5", "exact"),
                ("pentagon", "sampled")]
        seeds, phi, box = [1, 2, 3], 0.8, 100.0
    pl.pack(shapes["pentagon"], 0.3, box=30.0, packing="impenetrable", seed=0,
            backend=ctx.backend)                                    # warm-up
    out = []
    for name, method in plan:
        opts = {"overlap": method}
        use = seeds
        if method == "sampled":
            # the paper's sampled overlap: one seed, a bounded step budget (its noisy
            # areas can stall the relaxation, which then costs the whole budget)
            opts.update(sample_points=10_000 if ctx.gpu else 1_000, max_steps=3000)
            use = seeds[:1]
        est = (4.0 if method == "exact" else 60.0) * len(use)
        if not ctx.affordable(est):
            continue
        times, errs, steps, failed = [], [], [], []
        for s in use:
            try:
                t, p = _timed_pack(ctx, lambda s=s, opts=opts, name=name: pl.pack(
                    shapes[name], phi, box=box, packing="impenetrable", seed=s,
                    backend=ctx.backend, **opts))
            except PackingError as exc:       # loud, not wrong: count it as a miss
                failed.append(f"seed {s}: {exc}")
                continue
            times.append(t)
            errs.append(max_overlap(p))
            steps.append(p.info.get("steps", 0))
        head = method == "exact" and not ctx.quick
        N = int(round(phi * box**2 / shapes[name].area))
        setting = f"{name}, phi {phi:g}, N {N}, overlap {method}" + (
            f" ({opts['sample_points']} points/pair)" if method == "sampled" else "")
        note = (f"{len(failed)} of {len(use)} seeds raised PackingError: "
                + "; ".join(f[:160] for f in failed)) if failed else ""
        out.append(row(f"dem-{method}", setting,
                       statistics.median(times) if times else math.nan,
                       math.inf if failed else max(errs),
                       "max residual overlap / particle area (inf: a seed failed)",
                       "shapely intersections of the true shapes (circumscribed "
                       "512-gons for curves)",
                       steps=int(statistics.median(steps)) if steps else 0,
                       seeds_ok=len(times), headline=head,
                       target_seconds=ctx.target(30.0, 2.0) if head else math.nan,
                       target_error=0.0 if head else math.nan, note=note))
        if ctx.gpu and head:
            # the headline ran where a GPU request puts N 407 (the host, gpu_min_particles);
            # the same pack forced onto the GPU
            try:
                t, p = _timed_pack(ctx, lambda name=name: pl.pack(
                    shapes[name], phi, box=box, packing="impenetrable", seed=seeds[0],
                    backend=ctx.backend, gpu_min_particles=0))
                err = max_overlap(p)
            except PackingError:
                t, err = math.nan, math.inf
            out.append(row("dem-exact (forced GPU)", setting + ", seed 1", t, err,
                           "max residual overlap / particle area", "as above",
                           note="gpu_min_particles 0"))
    return out


_LARGE = r"""
import json, sys, time, numpy as np, pipeline as pl
backend, N, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
shape = pl.RegularPolygon(4)
box = (N * shape.area / 0.7) ** 0.5
# warm-up: box 80 (N 98) takes the cell-list path, so every kernel the timed pack launches
# is compiled here (CuPy compiles each on first use: ~12 s on a fresh machine, see
# docs/packing.md); the cold figure is benchmarks/gpu_dem_profile.py's first run
pl.pack(shape, 0.3, box=80.0, packing="impenetrable", seed=0, backend=backend,
        gpu_min_particles=0)
t0 = time.perf_counter()
# the GPU scaling case: forced onto the GPU for a GPU backend (gpu_min_particles = 0)
p = pl.pack(shape, 0.7, box=box, packing="impenetrable", seed=1, backend=backend,
            gpu_min_particles=0)
t = time.perf_counter() - t0
np.savez(out, x=p.x, y=p.y, angle=p.angle, box=box)
print(json.dumps({"seconds": t, "steps": int(p.info.get("steps", 0)), "n": p.n_particles}))
"""


def bench_large(ctx: Context) -> list[dict]:
    """DEM of N = 10^4 squares at phi 0.7 (box 529.6): the scaling case (GPU target 60 s).

    Runs in its own process with a timeout (the remaining budget), so a slow device cannot
    overrun the bench; the residual overlap is checked here with shapely.
    """
    import json  # noqa: PLC0415
    import subprocess  # noqa: PLC0415
    import sys  # noqa: PLC0415
    import tempfile  # noqa: PLC0415
    from pathlib import Path  # noqa: PLC0415

    pl = _pl()
    N = 200 if ctx.quick else 10_000
    limit = 120.0 if ctx.quick else min(ctx.left(), 1800.0)
    head = not ctx.quick and ctx.gpu
    setting = f"squares, phi 0.7, N {N}"
    if limit < 20.0:
        return [row("dem-exact", setting, math.nan, math.nan, "", "",
                    note="skipped: not enough budget left")]
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "pack.npz")
        try:
            proc = subprocess.run([sys.executable, "-c", _LARGE, ctx.backend, str(N), out],
                                  capture_output=True, text=True, timeout=limit,
                                  cwd=str(ROOT), env=subprocess_env())
        except subprocess.TimeoutExpired:
            return [row("dem-exact", setting, math.nan, math.nan, "", "", headline=head,
                        target_seconds=60.0 if head else math.nan,
                        note=f"not finished within the remaining budget ({limit:.0f} s)")]
        if proc.returncode != 0:
            raise RuntimeError(proc.stderr.strip()[-400:])
        info = json.loads(proc.stdout.strip().splitlines()[-1])
        with np.load(out) as z:
            p = pl.Packing(pl.RegularPolygon(4), x=z["x"], y=z["y"], angle=z["angle"],
                           box=float(z["box"]), phi=0.7)
    return [row("dem-exact", f"{setting}, box {p.box:.1f}", info["seconds"], max_overlap(p),
                "max residual overlap / particle area",
                "shapely intersections of the true shapes", steps=info["steps"],
                headline=head, target_seconds=60.0 if head else math.nan,
                target_error=0.0 if head else math.nan)]


# ----------------------------------------------------------------------------- overlap
def _contact_pairs(shape, N: int, box: float, seed: int, max_pairs: int):
    """Overlapping pairs of a random (initial DEM) state: angles, offsets and exact areas."""
    import shapely  # noqa: PLC0415

    from ..packing.contacts import neighbor_pairs  # noqa: PLC0415

    rng = np.random.default_rng(seed)
    u = rng.random((N, 3))
    x, y, a = u[:, 0] * box, u[:, 1] * box, u[:, 2] * 2 * np.pi
    i, j, dx, dy = neighbor_pairs(np, x, y, box, 2.0 * shape.circumradius)
    i, j, dx, dy = i[:max_pairs], j[:max_pairs], dx[:max_pairs], dy[:max_pairs]
    zero = np.zeros(len(i))
    P = shapely.polygons(shape.world_polygons(zero, zero, a[i], n=1024))
    Q = shapely.polygons(shape.world_polygons(dx, dy, a[j], n=1024))
    exact = shapely.area(shapely.intersection(P, Q))
    return a[i], a[j], dx, dy, exact


def bench_overlap(ctx: Context) -> list[dict]:
    """Overlap area per DEM step: the paper's point sampling against exact clipping.

    All touching pairs of a random phi 0.8 state (N 407, box 100, the DEM's first step) of
    super-ellipses kappa 1.5, m 1.5 and of pentagons. Error: max over pairs of
    ``|S - S_ref| / A`` against shapely intersections of 1024-gons (exact vertices for the
    pentagons).
    """
    pl = _pl()
    from ..options import ImpenetrableOptions  # noqa: PLC0415
    from ..packing import dem  # noqa: PLC0415
    from ..packing.sampled import sampled_overlap  # noqa: PLC0415

    xp = ctx.xp
    shapes = {"superellipse k1.5 m1.5": pl.SuperEllipse(kappa=1.5, m=1.5),
              "pentagon": pl.RegularPolygon(5)}
    if ctx.quick:
        shapes = {"superellipse k1.5 m1.5": shapes["superellipse k1.5 m1.5"]}
    max_pairs = 200 if ctx.quick else 100_000
    points = [100, 1_000] if ctx.quick else [100, 1_000, 10_000, 100_000] + (
        [1_000_000] if ctx.gpu else [])
    kind = "max over pairs |S - S_exact| / A"
    src = "shapely intersection of 1024-gons (pentagons: exact vertices)"
    out = []
    for name, shape in shapes.items():
        ai, aj, dx, dy, ref = _contact_pairs(shape, 407, 100.0, 1, max_pairs)
        hit = ref > 0
        ai, aj, dx, dy, ref = (v[hit] for v in (ai, aj, dx, dy, ref))
        B = len(ref)
        dev = [xp.asarray(v) for v in (ai, aj, dx, dy)]
        label = f"{name}, {B} overlapping pairs of a random phi 0.8 state"
        verts = [64] if isinstance(shape, pl.RegularPolygon) else [32, 64, 128, 256]
        for V in verts:
            model = dem.contact_model(shape, ImpenetrableOptions(polygon_vertices=V,
                                                                 margin=1e-9))

            def exact(model=model, shape=shape, dev=dev):
                return dem._exact_overlaps(xp, shape, model, *dev)[0]

            t, S, _ = timed_local(ctx, exact)
            err = np.abs(np.asarray(_host(S)) - ref).max() / shape.area
            setting = label + ("" if isinstance(shape, pl.RegularPolygon)
                               else f", {V}-gon contact shape")
            out.append(row("exact (slab clipping)", setting, t, err, kind, src, pairs=B,
                           vertices=V))
        for n in points:
            est = B * n * 4e-8 * (0.02 if ctx.gpu else 1.0)
            if not ctx.affordable(est * 3):
                continue

            def sampled(n=n, shape=shape, dev=dev):
                return sampled_overlap(xp, shape, 1.0, *dev, n)[0]

            t, S, _ = timed_local(ctx, sampled, 3 if est < 5 else 1)
            err = np.abs(np.asarray(_host(S)) - ref).max() / shape.area
            out.append(row("sampled (paper)", f"{label}, {n:.0e} points/pair", t, err, kind,
                           src, pairs=B, sample_points=n))
    return out


def _host(a):
    from ..backend import to_host  # noqa: PLC0415

    return to_host(a)


def timed_local(ctx, fn, repeats=None):
    return timed(ctx, fn, repeats if repeats is not None else repeats_for(ctx, 0.1))
