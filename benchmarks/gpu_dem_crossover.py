"""Per-step time of the DEM against N on CuPy and on the host's NumPy, kernels warm.

    python3 benchmarks/gpu_dem_crossover.py [steps] [repeats]

For each shape and N (phi 0.7, the overlapping start), runs ``steps`` DEM steps (the pack
stops with PackingError: max_steps) ``repeats`` times per backend and prints the median
milliseconds per step, so the particle count where the GPU starts to pay can be read off
(the ``gpu_min_particles`` default). CuPy is warmed first at every N of the sweep's first
size class, so no kernel compilation is timed.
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
shapes = (pl.RegularPolygon(4), pl.SuperEllipse(1.5, 1.5), pl.RegularPolygon(3))


def per_step(shape, N, backend, seed=1):
    xp = get_namespace(backend)
    box = (N * shape.area / 0.7) ** 0.5
    synchronize(xp)
    t = time.perf_counter()
    try:
        pl.pack(shape, 0.7, box=box, packing="impenetrable", seed=seed, backend=backend,
                gpu_min_particles=0, max_steps=steps, patience=10 * steps)
    except PackingError:
        pass
    synchronize(xp)
    return 1e3 * (time.perf_counter() - t) / (steps + 1)


print(f"ms per DEM step (median of {repeats}, {steps} steps, phi 0.7 overlapping start)")
print("| shape | N | numpy ms/step | cupy ms/step | numpy / cupy |\n|---|---|---|---|---|")
for shape in shapes:
    for N in (250, 2000):                 # compile every kernel both list paths use
        per_step(shape, N, "cupy")
    for N in sizes:
        g = statistics.median(per_step(shape, N, "cupy", s) for s in range(repeats))
        # one host repeat at large N (a curved shape costs ~0.2 ms per particle and step)
        c = statistics.median(per_step(shape, N, "numpy", s)
                              for s in range(repeats if N < 5000 else 1))
        print(f"| {shape.label} | {N} | {c:.2f} | {g:.2f} | {c / g:.2f} |", flush=True)
