#!/usr/bin/env bash
# One device call (<= 10 min): GPU tests, S1 smoke, the two paper studies on CuPy, then as
# much of the GPU benchmark as the remaining time allows. Everything lands in $OUT (8 files).
cd "$(dirname "$0")/.."
O=${OUT:-/tmp/out}; mkdir -p "$O"
TEST_SECONDS=${TEST_SECONDS:-120} STUDY_SECONDS=${STUDY_SECONDS:-150} WORKERS=${WORKERS:-3} \
  OUT="$O" bash benchmarks/device_studies.sh
export PYTHONPATH=/tmp/site:$PWD
mkdir -p /tmp/o2
OUT=/tmp/o2 BENCH_SECONDS=${BENCH_SECONDS:-60} timeout ${BENCH_WALL:-150} bash benchmarks/run_gpu.sh \
  > "$O/bench_gpu.log" 2>&1
tail -n 40 "$O/bench_gpu.log"
(cd /tmp/o2 && tar czf "$O/bench_gpu.tgz" .)
cat "$O/walls.txt"
