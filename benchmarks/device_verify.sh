#!/usr/bin/env bash
# One device call after a DEM change: the GPU DEM tests, run-to-run reproducibility of a
# pack forced onto the GPU (gpu_min_particles = 0), then the large-N and memory benchmarks.
#   bash benchmarks/device_verify.sh        (with .whl carried)
source "$(dirname "$0")/device_env.sh"
timeout 150 python3 -m pytest -m gpu -p no:cacheprovider -o addopts="-ra" -v --tb=short \
  tests/test_packing_dem.py 2>&1 | tail -12 | tee "$O/dem_gpu_tests.log"
timeout 200 python3 - <<'PY' 2>&1 | tee "$O/reproducible.txt"
import time, numpy as np, pipeline as pl
sq = pl.RegularPolygon(4)
N = 1000
box = (N * sq.area / 0.5) ** 0.5
runs = []
for k in range(2):
    t = time.perf_counter()
    p = pl.pack(sq, 0.5, box=box, packing="impenetrable", seed=11, backend="cupy",
                gpu_min_particles=0)
    runs.append(p)
    print(f"run {k}: backend {p.info['backend']}, N {p.n_particles}, steps {p.info['steps']}, "
          f"{time.perf_counter() - t:.1f} s")
a, b = runs
print("identical poses:", np.array_equal(a.x, b.x) and np.array_equal(a.y, b.y)
      and np.array_equal(a.angle, b.angle))
PY
timeout 330 python3 -m pipeline bench --backend cupy --out /tmp/bv --max-seconds 240 \
  --only large,memory 2>&1 | tail -20 | tee "$O/bench_verify.log"
(cd /tmp && tar czf "$O/bench_verify.tgz" bv)
