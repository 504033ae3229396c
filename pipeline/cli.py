"""Command line: ``python -m pipeline run | status | summary | plot | check | bench``.

Exit codes: 0 done; 1 some cases failed (their errors are stored and printed); 2 bad input.
Any user error (a :class:`~pipeline.errors.PipelineError`, a missing file, a YAML syntax
error, bad arguments) prints one line ``error: ...`` on stderr and no traceback, before
anything is written, so an existing store is left byte-identical.

Developer hook: ``PIPELINE_TASK=module:function`` replaces :func:`pipeline.tasks.run_case`
by another ``task(case, backend) -> dict`` (the tests use a stand-in); the run's history
line records it.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from .errors import PipelineError

__all__ = ["main"]


class UsageError(PipelineError):
    """Bad command-line arguments."""


class _Parser(argparse.ArgumentParser):
    # argparse prints usage plus a message and exits; we want the one-line contract
    def error(self, message):
        raise UsageError(f"{self.prog}: {message}")


def _positive(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 1")
    return n


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m pipeline", description="n-point correlation study pipeline")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="run the pending cases of a study, then print the summary")
    run.add_argument("study", metavar="STUDY.yaml")
    run.add_argument("--store", help="store path or fsspec URL (default results/<study>.zarr)")
    run.add_argument("--backend", choices=("auto", "numpy", "cupy"),
                     help="array backend (default: the study's backend)")
    run.add_argument("--scheduler", metavar="ADDRESS", help="use an existing Dask scheduler")
    run.add_argument("--workers", type=_positive, metavar="N", help="local worker processes")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=_run)

    status = sub.add_parser("status", help="count done, failed and pending cases")
    status.add_argument("store", metavar="STORE")
    status.set_defaults(func=_status)

    summary = sub.add_parser("summary", help="print the summary tables")
    summary.add_argument("store", metavar="STORE")
    summary.add_argument("--csv", metavar="FILE", help="also write the tables as CSV")
    summary.set_defaults(func=_summary)

    plot = sub.add_parser("plot", help="write PNG figures")
    plot.add_argument("store", metavar="STORE")
    plot.add_argument("--out", metavar="DIR", help="output directory "
                      "(default: <store without .zarr>-figures)")
    plot.set_defaults(func=_plot)

    check = sub.add_parser("check", help="validate a study file, list its cases and cost")
    check.add_argument("study", metavar="STUDY.yaml")
    check.add_argument("--store", help="also check this store against the study")
    check.set_defaults(func=_check)

    sub.add_parser("bench", help="benchmarks (pipeline.bench)", add_help=False)
    return p


def _task_from_env():
    spec = os.environ.get("PIPELINE_TASK")
    if not spec:
        return None
    module, _, name = spec.partition(":")
    try:
        return getattr(importlib.import_module(module), name or "run_case")
    except (ImportError, AttributeError) as exc:
        raise UsageError(f"PIPELINE_TASK = {spec!r}: cannot import it ({exc})") from None


def _print_failures(ds) -> None:
    import numpy as np  # noqa: PLC0415

    status = np.asarray(ds["status"].values)
    errors = ds["error"].values
    keys = ds["case"].values
    for i in np.flatnonzero(status == -1):
        print(f"failed: {keys[i]}: {errors[i]}", file=sys.stderr)


def _run(args) -> int:
    from .executor import run_study  # noqa: PLC0415
    from .store import open_dataset, status_counts  # noqa: PLC0415
    from .study import load_study  # noqa: PLC0415
    from .summary import format_summary, summary_tables  # noqa: PLC0415

    study = load_study(args.study)
    task = _task_from_env()
    path = args.store or study.default_store
    run_study(study, store=path, backend=args.backend, scheduler=args.scheduler,
              workers=args.workers, task=task, progress=not args.quiet)
    ds = open_dataset(path)
    print(format_summary(summary_tables(ds), ds))
    counts = status_counts(path)
    print(f"store: {path}")
    if counts["failed"]:
        _print_failures(ds)
        return 1
    return 0


def _status(args) -> int:
    from .store import open_dataset, status_counts  # noqa: PLC0415

    ds = open_dataset(args.store)
    counts = status_counts(args.store)
    print(f"{ds.attrs.get('study', '?')}: {counts['total']} cases: {counts['done']} done, "
          f"{counts['failed']} failed, {counts['pending']} pending")
    if counts["failed"]:
        _print_failures(ds)
        return 1
    return 0


def _summary(args) -> int:
    from .store import open_dataset  # noqa: PLC0415
    from .summary import format_summary, summary_tables, write_csv  # noqa: PLC0415

    ds = open_dataset(args.store)
    tables = summary_tables(ds)
    print(format_summary(tables, ds))
    if args.csv:
        for path in write_csv(tables, args.csv):
            print(f"wrote {path}")
    return 0


def _plot(args) -> int:
    from .plots import make_figures  # noqa: PLC0415
    from .store import open_dataset  # noqa: PLC0415

    ds = open_dataset(args.store)
    out = args.out
    if out is None:
        base = args.store.rstrip("/")
        out = (base[:-5] if base.endswith(".zarr") else base) + "-figures"
        if "://" in out:
            out = f"figures/{ds.attrs.get('study', 'study')}"
    written = make_figures(ds, out)
    for path in written:
        print(path)
    if not written:
        print("no finished case to plot yet")
    return 0


def _check(args) -> int:
    from .store import exists, prepare, read_status  # noqa: PLC0415
    from .study import load_study  # noqa: PLC0415
    from .tasks import estimate_seconds  # noqa: PLC0415

    study = load_study(args.study)
    n = len(study.cases)
    outputs = ", ".join([k for k in ("s2", "s3") if getattr(study, k) is not None]
                        + (["psi6"] if study.psi6 else [])) or "none"
    print(f"study {study.name}: {n} cases, hash {study.hash[:16]}, outputs {outputs}, "
          f"backend {study.backend}")
    width = max(len(c.key) for c in study.cases)
    print(f"{'case':<{width}}  {'seed':>20}  {'N':>5}  {'~cpu s':>8}")
    total = 0.0
    for c in study.cases:
        est = estimate_seconds(c)
        total += est
        print(f"{c.key:<{width}}  {c.seed:>20}  {c.expected_particles:>5}  {est:>8.3g}")
    print(f"rough cost: {total:.3g} CPU-seconds ({total / 3600:.2g} CPU-hours) in total; "
          "on a GPU S2/S3 run ~10-20x faster (BENCHMARKS.md); packs below "
          "gpu_min_particles run on the host either way")
    path = args.store or study.default_store
    prepare(path, study, create=False)  # raises StoreError for a store of another study
    if exists(path):
        done = int((read_status(path) == 1).sum())
        print(f"store {path}: exists, {done} of {n} cases done (run resumes)")
    else:
        print(f"store {path}: new")
    return 0


def _bench(argv) -> int:
    try:
        bench = importlib.import_module("pipeline.bench")
    except ModuleNotFoundError as exc:
        if exc.name not in ("pipeline.bench",):
            raise
        print("error: bench: not available yet (pipeline.bench is missing)", file=sys.stderr)
        return 2
    return int(bench.main(argv) or 0)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def main(argv=None) -> int:
    """Entry point of ``python -m pipeline``; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] == "bench":
            return _bench(argv[1:])
        args = _parser().parse_args(argv)
        return args.func(args)
    except PipelineError as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head`: stop quietly (Python docs recipe)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
