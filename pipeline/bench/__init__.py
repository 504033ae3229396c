"""Benchmarks: run time against error, beside the paper's numbers and PoreSpy.

``python -m pipeline bench [--quick] [--backend numpy|cupy] [--out DIR] [--only A,B]
[--max-seconds S]`` runs the registered benchmarks (:data:`REGISTRY`), writes
``DIR/<name>.csv`` and ``DIR/<name>.png`` (seconds against error, log-log) per benchmark,
``DIR/all.csv`` and ``DIR/summary.md``, and prints a table naming the device.

Errors are always against an independent reference (exact clipping or union, a rigorous
bracket, a 4x finer computation), never against the method itself; see each benchmark's
docstring and :mod:`.reference`. A benchmark that raises is recorded as a failed row and the
others still run.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import traceback
from pathlib import Path

from .common import Context, row
from .corr import bench_porespy, bench_s1, bench_s2, bench_s3
from .packs import bench_impenetrable, bench_large, bench_overlap, bench_penetrable
from .report import format_table, write_csv, write_markdown, write_png
from .studies import bench_memory, bench_studies

__all__ = ["main", "REGISTRY", "run"]

#: name -> (function, one-line description). Order is the run order.
REGISTRY = {
    "s1": (bench_s1, "S1 of the Table 4 pentagons, 1e5..1e9 points"),
    "s2": (bench_s2, "S2 at all r <= 5 d_eq: FFT resolutions vs the paper's lines"),
    "porespy": (bench_porespy, "our S2 vs PoreSpy two_point_correlation, same images"),
    "s3": (bench_s3, "S3 on a 32 x 32 x 16 table: FFT vs the paper's triangles"),
    "overlap": (bench_overlap, "DEM overlap area per step: sampled (paper) vs exact"),
    "penetrable": (bench_penetrable, "Table 5: penetrable phi 0.8 at tolerance 1e-2..1e-5"),
    "impenetrable": (bench_impenetrable, "DEM phi 0.8, N 407: pentagons, kappa 1.5 m 1.5"),
    "large": (bench_large, "DEM N = 10^4 squares at phi 0.7"),
    "memory": (bench_memory, "peak memory of the largest study cases"),
    "studies": (bench_studies, "the paper's fraction + shape studies, end to end"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise SystemExit(f"error: bench: {message}")


def _parser():
    p = _Parser(prog="python -m pipeline bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="CI sizes (seconds, CPU)")
    p.add_argument("--backend", choices=("numpy", "cupy"), default="numpy")
    p.add_argument("--out", default="bench_out", help="output folder (default bench_out/)")
    p.add_argument("--only", help="comma-separated benchmarks (default all): "
                   + ", ".join(REGISTRY))
    p.add_argument("--skip", help="comma-separated benchmarks to leave out")
    p.add_argument("--max-seconds", type=float, default=None,
                   help="wall-time budget; larger settings are skipped when it runs short")
    p.add_argument("--repeats", type=int, default=5, help="timed repeats of cheap settings")
    return p


def _names(arg, what):
    if not arg:
        return []
    names = [n.strip() for n in arg.split(",") if n.strip()]
    bad = [n for n in names if n not in REGISTRY]
    if bad:
        raise SystemExit(f"error: bench: --{what}: unknown benchmark {bad[0]!r} "
                         f"(known: {', '.join(REGISTRY)})")
    return names


def run(ctx: Context, names) -> list[dict]:
    """Run the named benchmarks; returns all rows (benchmark, device, backend filled in)."""
    ctx.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in names:
        fn, what = REGISTRY[name]
        ctx.log(f"[{time.perf_counter() - ctx.started:7.1f} s] {name}: {what}")
        t0 = time.perf_counter()
        try:
            got = fn(ctx)
        except Exception as exc:  # noqa: BLE001 - one failing benchmark must not stop the rest
            tb = traceback.format_exc()
            (ctx.out / f"{name}.error.txt").write_text(tb)
            ctx.log(f"  {name}: FAILED: {type(exc).__name__}: {exc}")
            got = [row("failed", f"{type(exc).__name__}: {exc}"[:200], math.nan, math.nan,
                       "", "", note=f"traceback in {name}.error.txt")]
        for r in got:
            r.update(benchmark=name, device=ctx.device, backend=ctx.backend)
        rows += got
        write_csv(ctx.out / f"{name}.csv", got)
        try:
            write_png(ctx.out / f"{name}.png", name, got, ctx.device)
        except Exception as exc:  # noqa: BLE001 - a figure must not lose the numbers
            ctx.log(f"  {name}: no PNG ({exc})")
        ctx.log(f"  {name}: {len(got)} rows in {time.perf_counter() - t0:.1f} s")
        # incremental: a run stopped from outside keeps what it has measured
        write_csv(ctx.out / "all.csv", rows)
        write_markdown(ctx.out / "summary.md", rows, ctx.device)
    return rows


def main(argv=None) -> int:
    """Entry point of ``python -m pipeline bench``; returns the exit code."""
    try:
        args = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
        names = _names(args.only, "only") or list(REGISTRY)
        skip = set(_names(args.skip, "skip"))
    except SystemExit as exc:
        if exc.code not in (0, None):
            print(exc.code if isinstance(exc.code, str) else "error: bench: bad arguments",
                  file=sys.stderr)
            return 2
        return 0
    names = [n for n in names if n not in skip]
    from ..errors import PipelineError  # noqa: PLC0415

    try:
        ctx = Context(backend=args.backend, quick=args.quick, out=Path(args.out),
                      max_seconds=args.max_seconds, repeats=max(1, args.repeats),
                      log=lambda s: print(s, flush=True))
    except PipelineError as exc:
        print(f"error: bench: {exc}", file=sys.stderr)
        return 2
    print(f"bench on {ctx.device}{' (quick)' if ctx.quick else ''}", flush=True)
    rows = run(ctx, names)
    write_csv(ctx.out / "all.csv", rows)
    write_markdown(ctx.out / "summary.md", rows, ctx.device)
    print()
    print(format_table(rows, ctx.device))
    print()
    print("targets:")
    print(format_table(rows, ctx.device, headline_only=True))
    print(f"\nwrote {ctx.out}/all.csv, summary.md and one CSV + PNG per benchmark "
          f"({time.perf_counter() - ctx.started:.0f} s)")
    failed = [r for r in rows if r["method"] == "failed"]
    return 1 if failed else 0
