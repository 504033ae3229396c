"""Shared pieces of the benchmarks: run context, timer, rows, device description.

A benchmark is a function ``run(ctx) -> list[dict]``; each dict is one *row*:

``method``, ``setting`` (what was run), ``seconds`` (median wall time of ``repeats`` runs
after a warm-up, GPU synchronized before every timer read), ``error`` (against an
independent reference, never the method itself), ``error_kind`` (what the error measures),
``reference`` (where the reference comes from) and optionally ``target_seconds`` /
``target_error`` / ``paper_seconds`` (the numbers the row is compared with), ``headline``
(the row that decides whether the benchmark's target is met) and ``note``.
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..backend import device_name, get_namespace, synchronize

__all__ = ["Context", "row", "timed", "describe_device", "cpu_model", "ROOT", "subprocess_env"]

#: The repository root (the studies and the package live under it).
ROOT = Path(__file__).resolve().parents[2]


def subprocess_env() -> dict:
    """The environment for a bench subprocess: the repository first on PYTHONPATH, the rest
    kept (the GPU machine's offline wheels live there)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def cpu_model() -> str:
    """CPU model name and core count, e.g. ``"AMD EPYC 7B13 (2 cores)"``."""
    name = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    name = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{name} ({os.cpu_count()} cores)"


def describe_device(xp) -> str:
    """The device the benchmark ran on, in words (GPU name and memory, or the CPU)."""
    if xp is np:
        return f"cpu: {cpu_model()}, numpy {np.__version__}"
    name = device_name(xp)
    try:
        free, total = xp.cuda.runtime.memGetInfo()
        name += f" ({total / 2**30:.0f} GiB)"
    except Exception:  # noqa: BLE001 - description only
        pass
    return f"{name}, cupy {xp.__version__}; host {cpu_model()}"


@dataclass
class Context:
    """What every benchmark gets: backend, mode, output folder and the time budget.

    Attributes
    ----------
    backend : {"numpy", "cupy"}
    quick : bool
        CI mode: small sizes, seconds in total.
    out : Path
        Folder of the CSV/PNG files.
    max_seconds : float or None
        Wall-time budget of the whole run; benchmarks skip their larger settings when the
        remaining budget is short (:meth:`left`).
    repeats : int
        Timed repetitions (the median is reported) for the cheap settings.
    """

    backend: str = "numpy"
    quick: bool = False
    out: Path = Path("bench_out")
    max_seconds: float | None = None
    repeats: int = 5
    started: float = field(default_factory=time.perf_counter)
    log: object = print

    def __post_init__(self):
        self.xp = get_namespace(self.backend)
        self.gpu = self.xp is not np
        self.device = describe_device(self.xp)
        self.out = Path(self.out)

    def left(self) -> float:
        """Seconds left in the budget (inf without one)."""
        if self.max_seconds is None:
            return math.inf
        return self.max_seconds - (time.perf_counter() - self.started)

    def affordable(self, estimate: float) -> bool:
        """Whether a step estimated at ``estimate`` seconds fits in the remaining budget."""
        return estimate <= self.left()

    def sync(self) -> None:
        synchronize(self.xp)

    def target(self, cpu, gpu):
        """The target of this device: ``gpu`` on CuPy, ``cpu`` on NumPy."""
        return gpu if self.gpu else cpu


def timed(ctx: Context, fn, repeats: int | None = None, warmup: int = 1):
    """Median wall time of ``fn()`` over ``repeats`` runs after ``warmup`` untimed runs.

    The device is synchronized before every timer read, so queued GPU work is counted.

    Returns
    -------
    seconds : float
        Median.
    result
        What the last call returned.
    times : list of float
    """
    repeats = ctx.repeats if repeats is None else repeats
    result = None
    for _ in range(warmup):
        result = fn()
    ctx.sync()
    times = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        result = fn()
        ctx.sync()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result, times


def row(method: str, setting: str, seconds: float, error: float, error_kind: str,
        reference: str, **extra) -> dict:
    """One result row (see the module docstring)."""
    out = {"method": method, "setting": setting, "seconds": float(seconds),
           "error": float(error) if error is not None else math.nan,
           "error_kind": error_kind, "reference": reference}
    out.update(extra)
    return out


def repeats_for(ctx: Context, seconds_estimate: float) -> int:
    """Fewer repeats for expensive settings: 5 below 1 s, 3 below 20 s, else 1."""
    if ctx.quick:
        return 3 if seconds_estimate < 0.5 else 1
    if seconds_estimate < 1.0:
        return ctx.repeats
    return 3 if seconds_estimate < 20.0 else 1
