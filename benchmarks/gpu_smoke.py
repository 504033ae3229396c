"""Quick device check: timings of the S1 kernels on the paper's Table 4 case (pentagons,
phi = 0.5, N = 254, box 100) for 10^5..10^9 grid points, NumPy vs CuPy. Prints a table."""

import math
import time

import numpy as np

import pipeline as pl
from pipeline import raster
from pipeline.backend import device_name, get_namespace, synchronize


def median_time(fn, xp, repeat=5):
    fn()
    synchronize(xp)
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        synchronize(xp)
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def main():
    shape = pl.RegularPolygon(sides=5)
    box = 100.0
    N = 254
    rng = np.random.default_rng(0)
    x, y, a = rng.uniform(0, box, N), rng.uniform(0, box, N), rng.uniform(0, 2 * np.pi, N)
    rows = []
    for name in ("numpy", "cupy"):
        try:
            xp = get_namespace(name)
        except Exception as e:  # noqa: BLE001
            print(name, "unavailable:", e)
            continue
        for pts in (1e5, 1e6, 1e7, 1e8, 1e9):
            if name == "numpy" and pts > 1e8:
                continue
            n = int(round(math.sqrt(pts)))
            t_px = median_time(lambda: (raster.coverage(xp, shape, x, y, a, box, n) > 0).mean(), xp)
            t_rows = median_time(lambda: raster.row_fraction(xp, shape, x, y, a, box, n), xp)
            rows.append((device_name(xp), f"{pts:.0e}", t_px, t_rows))
    print(f"{'device':32s} {'points':>7s} {'pixel S1 s':>11s} {'row S1 s':>10s}")
    for r in rows:
        print(f"{r[0]:32s} {r[1]:>7s} {r[2]:11.4f} {r[3]:10.4f}")


if __name__ == "__main__":
    main()
