"""Time of the DEM against N on CuPy and on the host's NumPy, kernels warm.

    python3 benchmarks/gpu_dem_crossover.py [steps] [repeats] [sizes] [shapes]

``steps > 0``: for each shape and N (phi 0.7, the overlapping start) runs ``steps`` DEM steps
(the pack stops with PackingError: max_steps) ``repeats`` times per backend and prints the
median milliseconds per step. ``steps = 0``: whole packs (seeds 0..repeats-1), median
seconds. Either way the particle count where the GPU starts to pay can be read off (the
``gpu_min_particles`` default). CuPy is warmed first on both neighbour-list paths, so no
kernel compilation is timed. ``sizes`` is a comma list (default 250,...,10000); ``shapes``
a comma list of ``square``, ``se`` (kappa 1.5, m 1.5), ``triangle``.
"""
import statistics
import sys
import time

import pipeline as pl
from pipeline.backend import get_namespace, synchronize
from pipeline.errors import PackingError

steps = int(sys.argv[1]) if len(sys.argv) > 1 else 20
repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
sizes = tuple(int(v) for v in sys.argv[3].split(",")) if len(sys.argv) > 3 else (
    250, 500, 1000, 2000, 5000, 10_000)
SHAPES = {"square": pl.RegularPolygon(4), "se": pl.SuperEllipse(1.5, 1.5),
          "triangle": pl.RegularPolygon(3)}
shapes = [SHAPES[s] for s in (sys.argv[4] if len(sys.argv) > 4 else "square,se,triangle"
                              ).split(",")]


def timed(shape, N, backend, seed=1):
    """``(seconds, steps)`` of one pack (``steps`` steps, or whole when steps is 0)."""
    xp = get_namespace(backend)
    box = (N * shape.area / 0.7) ** 0.5
    kw = dict(max_steps=steps, patience=10 * steps) if steps else {}
    synchronize(xp)
    t = time.perf_counter()
    try:
        n = pl.pack(shape, 0.7, box=box, packing="impenetrable", seed=seed, backend=backend,
                    gpu_min_particles=0, **kw).info["steps"]
    except PackingError:
        n = steps
    synchronize(xp)
    return time.perf_counter() - t, n


unit = "ms/step" if steps else "s (whole pack)"
print(f"DEM {unit}, median of {repeats}, phi 0.7" + (f", {steps} steps of the overlapping "
                                                      "start" if steps else ""))
print(f"| shape | N | numpy {unit} | cupy {unit} | numpy / cupy | steps |\n"
      "|---|---|---|---|---|---|")
for shape in shapes:
    for N in (250, 2000):                 # compile every kernel both list paths use
        timed(shape, N, "cupy")
    for N in sizes:
        value = (lambda r: 1e3 * r[0] / (r[1] + 1)) if steps else (lambda r: r[0])
        runs = [timed(shape, N, "cupy", s) for s in range(repeats)]
        g = statistics.median(value(r) for r in runs)
        # one host repeat at large N (a curved shape costs ~0.1 ms per particle and step)
        c = statistics.median(value(timed(shape, N, "numpy", s))
                              for s in range(repeats if N < 5000 else 1))
        print(f"| {shape.label} | {N} | {c:.3g} | {g:.3g} | {c / g:.2f} | "
              f"{statistics.median(r[1] for r in runs)} |", flush=True)
