"""Where a DEM step's time goes: per-phase milliseconds per step, NumPy against CuPy.

    python3 benchmarks/gpu_dem_profile.py [backend] [N] [steps]

Packs N squares at phi 0.7 (the bench's scaling case, forced onto the requested backend)
for ``steps`` steps (the run then stops with PackingError: max_steps), with every phase of
:func:`pipeline.packing.dem.pack_impenetrable` wrapped in a device synchronize so that its
time is its own; "glue" is the rest of the loop (indexing, nonzero, host reads, leapfrog).
Then prints cProfile's top functions by own time.
"""
import cProfile
import io
import pstats
import sys
import time
from collections import defaultdict

import pipeline as pl
from pipeline.backend import get_namespace, synchronize
from pipeline.errors import PackingError
from pipeline.packing import dem

backend = sys.argv[1] if len(sys.argv) > 1 else "cupy"
N = int(sys.argv[2]) if len(sys.argv) > 2 else 10_000
steps = int(sys.argv[3]) if len(sys.argv) > 3 else 60
xp = get_namespace(backend)
spent, calls = defaultdict(float), defaultdict(int)


def timed(name, f):
    def wrapper(*a, **k):
        synchronize(xp)
        t = time.perf_counter()
        out = f(*a, **k)
        synchronize(xp)
        spent[name] += time.perf_counter() - t
        calls[name] += 1
        return out
    return wrapper


for name in ("neighbor_pairs", "_exact_overlaps", "_true_separated", "_forces",
             "true_overlaps"):
    setattr(dem, name, timed(name, getattr(dem, name)))

shape = pl.RegularPolygon(4)
box = (N * shape.area / 0.7) ** 0.5
pl.pack(shape, 0.3, box=30.0, packing="impenetrable", seed=0, backend=backend)  # warm-up


def measured(label):
    """One pack of ``steps`` steps; prints its phase table and returns its profile."""
    spent.clear()
    calls.clear()
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    try:
        pl.pack(shape, 0.7, box=box, packing="impenetrable", seed=1, backend=backend,
                gpu_min_particles=0, max_steps=steps, patience=10 * steps)
    except PackingError as e:
        print("stopped:", str(e)[:80])
    prof.disable()
    synchronize(xp)
    wall = time.perf_counter() - t0
    n = steps + 1
    print(f"{label}: backend {backend}, N {N}, {n} steps, wall {wall:.2f} s = "
          f"{1e3 * wall / n:.1f} ms/step")
    print("| phase | calls | ms/step | share |\n|---|---|---|---|")
    for k, v in sorted(spent.items(), key=lambda kv: -kv[1]):
        print(f"| {k} | {calls[k]} | {1e3 * v / n:.2f} | {v / wall:.0%} |")
    rest = wall - sum(spent.values())
    print(f"| glue (rest of the loop) | - | {1e3 * rest / n:.2f} | {rest / wall:.0%} |")
    return prof


# the first run compiles the kernels the small warm-up did not reach (CuPy compiles each
# elementwise kernel on first use; the cache on disk then serves later processes)
measured("first run (after a small warm-up)")
prof = measured("second run")
s = io.StringIO()
pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(22)
print("\n".join(s.getvalue().splitlines()[:45]))
