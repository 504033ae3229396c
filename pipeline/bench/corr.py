"""Benchmarks of the correlation estimators: S1 (Table 4), S2, S3, and S2 against PoreSpy.

Every error is against an independent reference shipped in :mod:`.reference`: the exact
polygon union for S1, exact polygon clipping for S2 (the configurations are
non-overlapping), and a 4x finer computation plus the exact S2 degeneracy for S3.
"""

from __future__ import annotations

import math

import numpy as np

from .common import Context, repeats_for, row, timed
from .reference import S3_R, S3_THETA, load, packing

__all__ = ["bench_s1", "bench_s2", "bench_s3", "bench_porespy"]

PAPER_S1 = {1e5: (0.024, 0.482), 1e6: (0.031, 0.625), 1e7: (0.462, 5.972)}  # (GPU, CPU) s


def _pl():
    import pipeline as pl  # noqa: PLC0415

    return pl


# ----------------------------------------------------------------------------- S1
def bench_s1(ctx: Context) -> list[dict]:
    """S1 of the Table 4 configuration (pentagons, phi 0.5, N 255) for 1e5 ... 1e9 points.

    Methods: ``rows`` (exact union length on n lines, n^2 the equivalent point count),
    ``raster`` (pixel centres of an n x n grid: the paper's arrayed points, classified by
    the span raster) and ``points`` (the paper's arrayed points, exact point test).
    """
    pl = _pl()
    ref = load("pentagon_phi05")
    pack = packing(ref)
    exact = float(ref["phi_exact"])
    box, d = pack.box, pack.shape.d_eq
    kind, src = "|S1 - exact|", "exact polygon union (shapely), round-off exact"
    sizes = [1e5, 1e6] if ctx.quick else [1e5, 1e6, 1e7, 1e8, 1e9]
    rows = []
    for pts in sizes:
        n = int(round(math.sqrt(pts)))
        res = n * d / box
        paper = PAPER_S1.get(pts, (math.nan, math.nan))
        paper_s = paper[0] if ctx.gpu else paper[1]
        # rows: n lines
        t, v, _ = timed(ctx, lambda res=res: pl.s1(pack, "rows", resolution=res,
                                                    backend=ctx.backend),
                        repeats_for(ctx, 0.1))
        head = pts in (1e7, 1e9) if ctx.gpu else pts == 1e7
        tgt = ctx.target(0.3, 1e-3 if pts == 1e7 else 0.1) if head else math.nan
        rows.append(row("rows", f"{n} lines (= {pts:.0e} points)", t, abs(v - exact), kind,
                        src, points=pts, paper_seconds=paper_s, target_seconds=tgt,
                        headline=head))
        # raster: n x n pixel centres (16384^2 at most)
        if n <= 16384 and (ctx.gpu or pts <= 1e7) and ctx.affordable(pts * 2e-7 * 4):
            t, v, _ = timed(ctx, lambda res=res: pl.s1(pack, "raster", resolution=res,
                                                        backend=ctx.backend),
                            repeats_for(ctx, pts * 1e-7))
            rows.append(row("raster", f"{n}^2 pixel centres", t, abs(v - exact), kind, src,
                            points=pts, paper_seconds=paper_s))
        # the paper's arrayed points with the exact point test
        if pts <= (1e7 if not ctx.quick else 1e5) and ctx.affordable(pts * 1e-6 * 4):
            t, v, _ = timed(ctx, lambda pts=pts: pl.s1(pack, "points", n_points=int(pts),
                                                        seed=0, backend=ctx.backend),
                            repeats_for(ctx, pts * 1e-6))
            rows.append(row("points", f"{n}^2 arrayed points, exact test", t,
                            abs(v - exact), kind, src, points=pts, paper_seconds=paper_s))
    return rows


# ----------------------------------------------------------------------------- S2
def _s2_rows(ctx, pl, pack, r, exact, label, settings, lines, head_setting, src):
    kind = "max_r |S2 - exact| (r <= 5 d_eq)"
    rows = []
    for res, k in settings:
        est = (res / 32.0) ** 2 * 0.06 * max(k, 1) * (0.2 if ctx.gpu else 1.0)
        if not ctx.affordable(est * 4):
            continue
        if k == 1:
            fn = lambda res=res: pl.s2(pack, r, resolution=res, backend=ctx.backend)  # noqa: E731
        else:
            fn = lambda res=res, k=k: pl.s2(pack, r, resolution=res, backend=ctx.backend,  # noqa: E731
                                             return_error=True, n_offsets=k, seed=0)[0]
        t, v, _ = timed(ctx, fn, repeats_for(ctx, est))
        setting = f"{res} px/d_eq" + (f", mean of {k} offset rasters" if k > 1 else "")
        head = (res, k) == head_setting
        rows.append(row("fft", f"{label}: {setting}", t, np.abs(v - exact).max(), kind, src,
                        headline=head, target_seconds=ctx.target(2.0, 0.02) if head else math.nan,
                        target_error=1e-4 if head else math.nan))
    for n in lines:
        est = len(r) * n * 1.5e-6 * (0.05 if ctx.gpu else 1.0)
        if not ctx.affordable(est * 2):
            continue
        t, v, _ = timed(ctx, lambda n=n: pl.s2(pack, r, method="lines", n_lines=n, seed=0,
                                                backend=ctx.backend), repeats_for(ctx, est))
        rows.append(row("lines", f"{label}: {n:.0e} lines per r", t, np.abs(v - exact).max(),
                        kind, src, n_lines=n))
    # the paper's lines at the error of the fft headline: binomial n ~ err^-2, t ~ n
    lr = [x for x in rows if x["method"] == "lines"]
    hd = [x for x in rows if x.get("headline")]
    if lr and hd:
        big = max(lr, key=lambda x: x["n_lines"])
        goal = max(hd[0]["error"], 1e-6)
        scale = (big["error"] / goal) ** 2
        rows.append(row("lines (extrapolated)", f"{label}: {big['n_lines'] * scale:.1e} lines "
                        "per r for the fft error", big["seconds"] * scale, goal, kind,
                        "binomial scaling n ~ err^-2 of the largest measured lines run",
                        note="extrapolated, not measured"))
    return rows


def bench_s2(ctx: Context) -> list[dict]:
    """S2 at all r <= 5 d_eq (r = 0, 0.25, ..., 25) on the Table 4 pentagons (and the
    phi 0.7 squares), FFT at several resolutions against the paper's random lines."""
    pl = _pl()
    src = "exact polygon clipping of the non-overlapping configuration (theory.exact_s2)"
    ref = load("pentagon_phi05")
    pack = packing(ref)
    r, exact = ref["r"], ref["s2_exact"]
    if ctx.quick:
        settings, lines = [(16, 1), (32, 1)], [10_000]
    else:
        settings = [(16, 1), (24, 1), (32, 1), (48, 1), (64, 1), (96, 1), (128, 1), (32, 2),
                    (48, 2), (64, 4)]
        lines = [10_000, 100_000, 1_000_000]
    rows = _s2_rows(ctx, pl, pack, r, exact, "pentagons phi 0.5", settings, lines, (48, 1), src)
    if not ctx.quick:
        sq = load("square_phi07")
        keep = np.isin(np.round(sq["r"], 9), np.round(r, 9))
        rows += _s2_rows(ctx, pl, packing(sq), sq["r"][keep], sq["s2_exact"][keep],
                         "squares phi 0.7", [(32, 1), (48, 1), (64, 1)], [], None, src)
    return rows


# ----------------------------------------------------------------------------- S3
def bench_s3(ctx: Context) -> list[dict]:
    """S3 on the 32 r1 x 32 r2 x 16 theta table (r up to 2 d_eq) of the phi 0.7 squares.

    Errors: against the 4x finer reference rows (128 px per d_eq, 128 orientations) and,
    on every r1, against the exact S2 through the degeneracy ``S3(r, 0, theta) = S2(r)``.
    """
    pl = _pl()
    ref = load("square_phi07")
    pack = packing(ref)
    rows_idx = list(ref["s3_ref_rows"])
    s2x = dict(zip(np.round(ref["r"], 9), ref["s2_exact"], strict=True))
    kind = "max |S3 - 4x finer| on the reference rows"
    src = f"4x finer S3 ({ref['s3_ref_setting']}) on rows r1 = " + ", ".join(
        f"{S3_R[i]:.2f}" for i in rows_idx)
    out = []
    if ctx.quick:
        sel, th, plans = [rows_idx[1]], S3_THETA[::5], [(16, 16)]
    else:
        sel, th, plans = list(range(len(S3_R))), S3_THETA, [(16, 32), (32, 64)]
    r1 = S3_R[sel]
    th_idx = [int(np.argmin(np.abs(S3_THETA - t))) for t in th]
    for res, n_or in plans:
        est = len(r1) * n_or * (res / 32.0) ** 2 * 0.018 * (0.02 if ctx.gpu else 1.0)
        if not ctx.affordable(est * 1.5):
            continue
        t, v, _ = timed(ctx, lambda res=res, n_or=n_or: pl.s3(
            pack, r1, S3_R, th, resolution=res, n_orientations=n_or, backend=ctx.backend),
            repeats_for(ctx, est), warmup=0 if est > 20 else 1)
        err = max(float(np.abs(v[sel.index(i)] - ref["s3_ref"][k][:, th_idx]).max())
                  for k, i in enumerate(rows_idx) if i in sel)
        # degeneracy S3(r1, 0, theta) = S2(r1), exact
        deg = max(abs(float(v[a, 0, b]) - s2x[round(float(r1[a]), 9)])
                  for a in range(len(r1)) for b in range(len(th)))
        head = (res, n_or) == (32, 64) and not ctx.quick
        table = f"{len(r1)} r1 x {len(S3_R)} r2 x {len(th)} theta"
        out.append(row("fft", f"{table}, {res} px/d_eq, {n_or} orientations", t, err, kind,
                       src, degeneracy_error=deg, headline=head,
                       target_seconds=ctx.target(300.0, 5.0) if head else math.nan,
                       target_error=1e-3 if head else math.nan))
    # the paper's random triangles on the same table
    n_tri = [10_000] if ctx.quick else [10_000, 100_000]
    for n in n_tri:
        est = n * (len(r1) + len(S3_R) * len(th)) * 1e-6 * (0.05 if ctx.gpu else 1.0)
        if not ctx.affordable(est * 1.5):
            continue
        t, v, _ = timed(ctx, lambda n=n: pl.s3(pack, r1, S3_R, th, method="triangles",
                                                n_triangles=n, seed=0, backend=ctx.backend),
                        1, warmup=0)
        err = max(float(np.abs(v[sel.index(i)] - ref["s3_ref"][k][:, th_idx]).max())
                  for k, i in enumerate(rows_idx) if i in sel)
        out.append(row("triangles", f"{len(r1)} r1 x {len(S3_R)} r2 x {len(th)} theta, "
                       f"{n:.0e} triangles", t, err, kind, src, n_triangles=n))
    tri = [x for x in out if x["method"] == "triangles"]
    fft = [x for x in out if x["method"] == "fft"]
    if tri and fft:
        big = max(tri, key=lambda x: x["n_triangles"])
        goal = min(x["error"] for x in fft)
        scale = (big["error"] / goal) ** 2
        out.append(row("triangles (extrapolated)", f"{big['n_triangles'] * scale:.1e} "
                       "triangles for the best fft error", big["seconds"] * scale, goal, kind,
                       "binomial scaling n ~ err^-2 of the largest measured run",
                       note="extrapolated, not measured"))
    return out


# ----------------------------------------------------------------------------- PoreSpy
def bench_porespy(ctx: Context) -> list[dict]:
    """Our S2 against PoreSpy's ``two_point_correlation`` on the same binary images.

    Both get the raster of the Table 4 pentagons at 32 and 64 px per d_eq; PoreSpy bins
    radially with bin centres on our distances (r = 0.25 ... 25). Errors against the exact
    S2. PoreSpy runs on the host CPU; it is skipped with a message when not installed.
    """
    try:
        import porespy  # noqa: PLC0415
        from porespy.metrics import two_point_correlation  # noqa: PLC0415
    except Exception as exc:  # noqa: BLE001 - optional dependency
        ctx.log(f"  porespy: skipped (not installed: {exc}); pip install porespy")
        return [row("porespy", "skipped: porespy not installed", math.nan, math.nan,
                    "", "", note="pip install 'pipeline[bench]' to run it")]
    from ..backend import to_host  # noqa: PLC0415
    from ..correlation import autocorrelation, ring_average  # noqa: PLC0415
    from ..raster import indicator  # noqa: PLC0415

    ref = load("pentagon_phi05")
    pack = packing(ref)
    r, exact = ref["r"][1:], ref["s2_exact"][1:]
    dr = float(r[1] - r[0])
    kind = "max_r |S2 - exact| (0 < r <= 5 d_eq)"
    src = "exact polygon clipping (theory.exact_s2)"
    xp = ctx.xp
    out = []
    for res in ([32] if ctx.quick else [32, 64]):
        n = int(round(pack.box * res / pack.shape.d_eq))
        h = pack.box / n
        img_dev = indicator(xp, pack.shape, pack.x, pack.y, pack.angle, pack.box, n)
        img = np.asarray(to_host(img_dev))
        edges = (np.arange(len(r) + 1) + 0.5) * dr / h            # pixels; centres on r

        def ours(img_dev=img_dev, h=h):
            C = autocorrelation(xp, img_dev.astype(xp.float64))
            return to_host(ring_average(xp, C, xp.asarray(r / h)))

        def theirs(img=img, edges=edges, h=h):
            return two_point_correlation(img, voxel_size=h, bins=edges)

        t_o, v_o, _ = timed(ctx, ours, repeats_for(ctx, 0.05 * (res / 32) ** 2))
        t_p, tp, _ = timed(ctx, theirs, repeats_for(ctx, 0.5 * (res / 32) ** 2))
        centres = np.asarray(tp.bin_centers, dtype=float)
        # PoreSpy 3.x: ``probability`` is normalized to 1 at r = 0, ``probability_scaled``
        # is S2 itself (its docstring still describes 2.x, where ``probability`` was S2)
        v_p = np.asarray(getattr(tp, "probability_scaled", tp.probability), dtype=float)
        if centres.shape != r.shape or np.abs(centres - r).max() > 1e-6 * dr:
            v_p = np.interp(r, centres, v_p)
        setting = f"same {n}^2 binary image ({res} px/d_eq)"
        out.append(row("ours (fft + ring average)", setting, t_o, np.abs(v_o - exact).max(),
                       kind, src))
        out.append(row(f"porespy {porespy.__version__} (host CPU)", setting, t_p,
                       np.abs(v_p - exact).max(), kind, src,
                       note="non-periodic estimator (zero padding) on the periodic image"))
        if res == 32 and not ctx.quick:
            # PoreSpy does not know the image is periodic; a 3 x 3 tiling makes the
            # wrap-around pairs visible to its non-periodic estimator (fairer to it)
            tiled = np.tile(img, (3, 3))
            t_t, tt, _ = timed(ctx, lambda tiled=tiled, h=h, edges=edges: two_point_correlation(
                tiled, voxel_size=h, bins=edges), 1)
            v_t = np.asarray(getattr(tt, "probability_scaled", tt.probability), dtype=float)
            out.append(row(f"porespy {porespy.__version__} (host CPU)",
                           f"{setting}, tiled 3 x 3", t_t, np.abs(v_t - exact).max(), kind,
                           src, note="the periodic image tiled 3 x 3"))
    return out

