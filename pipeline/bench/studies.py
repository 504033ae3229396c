"""Whole-study benchmarks: the paper's fraction and shape studies through the real CLI, and
the peak memory of the largest study case.

``python -m pipeline run STUDY --store TMP --backend B --quiet`` runs in a subprocess and is
timed as a user would time it (cluster start-up included). When the remaining budget cannot
hold a full study, a subset study (first replicate, fewer fractions) runs instead and the
time is extrapolated by the case count, and the row says so.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .common import ROOT, Context, row, subprocess_env

__all__ = ["bench_studies", "bench_memory"]

STUDIES = ("fraction", "shape")
#: Rough seconds of a full study (for the budget), CPU 2 cores and one GPU.
ESTIMATE = {"fraction": (900.0, 120.0), "shape": (1800.0, 200.0)}


def _run_cli(args, timeout):
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "pipeline", *args], capture_output=True,
                          text=True, timeout=timeout, env=subprocess_env(), cwd=str(ROOT))
    return time.perf_counter() - t0, proc


def _subset_yaml(src: Path, dst: Path) -> None:
    """A smaller study of the same kinds of cases: one replicate, every other fraction and
    every other value of each swept shape parameter (ends kept)."""
    import yaml  # noqa: PLC0415

    def thin(v):
        if isinstance(v, list) and len(v) > 2:
            keep = v[::2]
            return keep if keep[-1] == v[-1] else [*keep, v[-1]]
        return v

    doc = yaml.safe_load(src.read_text())
    doc["replicates"] = 1
    doc["phi"] = thin(doc.get("phi"))
    for entry in doc.get("shapes", []):
        for params in entry.values():
            if isinstance(params, dict):
                for k in params:
                    params[k] = thin(params[k])
    doc["study"] = doc["study"] + "_subset"
    dst.write_text(yaml.safe_dump(doc))


def _count(store: str) -> tuple[int, int]:
    """(done, failed) cases of a store."""
    from ..store import status_counts  # noqa: PLC0415

    c = status_counts(store)
    return int(c["done"]), int(c["failed"])


def bench_studies(ctx: Context) -> list[dict]:
    """The paper's fraction (32 cases) and shape (68 cases) studies, end to end."""
    if ctx.quick:
        return [row("pipeline run", "skipped in --quick", math.nan, math.nan, "", "",
                    note="run without --quick")]
    out = []
    for name in STUDIES:
        study = ROOT / "studies" / f"{name}.yaml"
        full_est = ESTIMATE[name][1 if ctx.gpu else 0]
        with tempfile.TemporaryDirectory() as tmp:
            subset = not ctx.affordable(full_est * 1.3)
            path = study
            if subset:
                path = Path(tmp) / f"{name}_subset.yaml"
                _subset_yaml(study, path)
            n_full = _n_cases(study)
            n_run = _n_cases(path)
            if subset and not ctx.affordable(full_est * n_run / n_full * 1.3):
                out.append(row("pipeline run", f"{name} study", math.nan, math.nan, "", "",
                               note="skipped: not enough budget left"))
                continue
            store = str(Path(tmp) / f"{name}.zarr")
            limit = max(60.0, ctx.left()) if math.isfinite(ctx.left()) else 3 * 3600
            try:
                t, proc = _run_cli(["run", str(path), "--store", store, "--backend",
                                    ctx.backend, "--quiet"], timeout=limit)
            except subprocess.TimeoutExpired:
                out.append(row("pipeline run", f"{name} study", math.nan, math.nan, "", "",
                               note=f"timed out after {limit:.0f} s"))
                continue
            done, failed = _count(store) if Path(store).exists() else (0, n_run)
            seconds = t * n_full / n_run if subset else t
            note = (f"extrapolated from a {n_run}-case subset ({t:.1f} s) to {n_full} cases"
                    if subset else f"{n_run} cases")
            if proc.returncode not in (0, 1):
                note += f"; exit {proc.returncode}: {proc.stderr.strip()[-300:]}"
            target = ctx.target(3600.0, 600.0)
            out.append(row("pipeline run", f"{name} study ({n_full} cases)", seconds,
                           failed / max(n_run, 1), "failed fraction of cases",
                           "store status", headline=True, target_seconds=target,
                           target_error=0.0, note=note, cases_done=done))
    tot = [x for x in out if x.get("headline")]
    if len(tot) == len(STUDIES):
        n_all = sum(int(x["setting"].split("(")[1].split()[0]) for x in tot)
        out.append(row("pipeline run", f"fraction + shape studies (all {n_all} cases)",
                       sum(x["seconds"] for x in tot), max(x["error"] for x in tot),
                       "failed fraction of cases", "store status", headline=True,
                       target_seconds=ctx.target(3600.0, 600.0), target_error=0.0,
                       note="; ".join(x["note"] for x in tot)))
        for x in tot:
            x["headline"] = False
    return out


def _n_cases(path: Path) -> int:
    from ..study import load_study  # noqa: PLC0415

    return len(load_study(str(path)).cases)


_MEMORY_SNIPPET = r"""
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
from pipeline.backend import get_namespace
backend, path, key = sys.argv[1:4]
study = load_study(path)
case = [c for c in study.cases if c.key == key][0] if key else max(
    study.cases, key=lambda c: c.expected_particles)
out = run_case(case, backend)
xp = get_namespace(backend)
gpu = 0
if xp.__name__.startswith("cupy"):
    xp.cuda.Device().synchronize()
    gpu = xp.get_default_memory_pool().total_bytes()
    total = xp.cuda.runtime.memGetInfo()[1]
else:
    total = 0
print(json.dumps({"key": case.key, "seconds": out["seconds"],
                  "rss": hwm(),
                  "gpu_pool": gpu, "gpu_total": total}))
"""


def _machine_memory() -> float:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError):
        return math.nan


def bench_memory(ctx: Context) -> list[dict]:
    """Peak memory of the largest cases of the shipped studies (own process per case).

    Host: peak resident set size of the case's own process (``VmHWM``); GPU: bytes held by
    CuPy's memory pool after the case (the pool keeps freed blocks: its high-water mark).
    """
    cases = [("three_point", ""), ("fraction", "")]
    if ctx.quick:
        cases = [("quickstart", "")]
    out = []
    env = subprocess_env()
    mem = _machine_memory()
    for name, key in cases:
        if not ctx.affordable(120.0 if not ctx.quick else 10.0):
            continue
        path = ROOT / "studies" / f"{name}.yaml"
        proc = subprocess.run([sys.executable, "-c", _MEMORY_SNIPPET, ctx.backend, str(path),
                               key], capture_output=True, text=True, env=env, cwd=str(ROOT),
                              timeout=900)
        if proc.returncode != 0:
            out.append(row("run_case", f"{name}: failed", math.nan, math.nan, "", "",
                           note=proc.stderr.strip()[-300:]))
            continue
        info = json.loads(proc.stdout.strip().splitlines()[-1])
        note = (f"peak host RSS {info['rss'] / 2**20:.0f} MiB of {mem / 2**30:.0f} GiB")
        frac = info["rss"] / mem
        if ctx.gpu:
            note += (f"; GPU pool {info['gpu_pool'] / 2**20:.0f} MiB of "
                     f"{info['gpu_total'] / 2**30:.0f} GiB")
            frac = max(frac, info["gpu_pool"] / max(info["gpu_total"], 1))
        out.append(row("run_case", f"{name}: largest case {info['key']}", info["seconds"],
                       frac, "peak memory / device memory", "VmHWM, CuPy pool",
                       note=note, rss_bytes=info["rss"], gpu_pool_bytes=info["gpu_pool"]))
    return out
