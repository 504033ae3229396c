"""The benchmark command: ``--quick`` writes a CSV and a PNG per benchmark, with finite errors
against the independent references, below loose bounds; bad arguments exit 2."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from pipeline.backend import cupy_available
from pipeline.bench import REGISTRY, main
from pipeline.bench.reference import CONFIGS, load

# loose upper bounds of the error of each (benchmark, method) in --quick mode: they catch a
# broken estimator or reference, not a regression of a few per cent
BOUNDS = {
    ("s1", "rows"): 1e-3, ("s1", "raster"): 2e-3, ("s1", "points"): 2e-3,
    ("s2", "fft"): 2e-3, ("s2", "lines"): 5e-2,
    ("porespy", "ours (fft + ring average)"): 1e-3,
    ("s3", "fft"): 1e-2, ("s3", "triangles"): 0.1,
    ("overlap", "exact (slab clipping)"): 1e-2, ("overlap", "sampled (paper)"): 0.2,
    ("penetrable", "boolean-gibbs"): 1e-3,
    ("impenetrable", "dem-exact"): 0.0, ("large", "dem-exact"): 0.0,
    ("memory", "run_case"): 0.5,
}


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    code = main(["--quick", "--out", str(out)])
    with open(out / "all.csv") as f:
        rows = list(csv.DictReader(f))
    return code, out, rows


def test_quick_runs_and_writes_files(quick):
    code, out, rows = quick
    assert code == 0, [r for r in rows if r["method"] == "failed"]
    assert (out / "summary.md").exists()
    names = {r["benchmark"] for r in rows}
    assert names == set(REGISTRY)
    for name in REGISTRY:
        assert (out / f"{name}.csv").exists()
        measured = [r for r in rows if r["benchmark"] == name and r["seconds"] and r["error"]]
        if measured:
            assert (out / f"{name}.png").stat().st_size > 1000, name
    assert all(r["device"].startswith("cpu") for r in rows)


def test_quick_errors_are_finite_and_small(quick):
    _, _, rows = quick
    checked = 0
    for r in rows:
        bound = BOUNDS.get((r["benchmark"], r["method"]))
        if bound is None or r["method"].startswith("porespy") or not r["seconds"]:
            continue
        err, sec = float(r["error"]), float(r["seconds"])
        assert math.isfinite(err) and math.isfinite(sec) and sec > 0, r
        assert err <= bound, (r["benchmark"], r["method"], r["setting"], err)
        checked += 1
    assert checked >= 12


def test_quick_penetrable_within_its_tolerance(quick):
    _, _, rows = quick
    for r in rows:
        if r["benchmark"] == "penetrable":
            assert float(r["error"]) <= float(r["tolerance"])


def test_references_are_independent_and_consistent():
    for name in CONFIGS:
        ref = load(name)
        # S2(0) of the exact clipping equals the exact union fraction (no overlaps)
        assert abs(ref["s2_exact"][0] - ref["phi_exact"]) < 1e-9
        assert np.all(np.diff(ref["r"]) > 0)
    sq = load("square_phi07")
    # the 4x finer S3 reference degenerates to the exact S2 at r2 = 0
    s2 = dict(zip(np.round(sq["r"], 9), sq["s2_exact"], strict=True))
    for k, i in enumerate(sq["s3_ref_rows"]):
        expect = s2[round(float(sq["s3_r"][i]), 9)]
        assert np.abs(sq["s3_ref"][k][0] - expect).max() < 2e-4


def test_bad_arguments_exit_2(tmp_path, capsys):
    assert main(["--only", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown benchmark 'nope'" in capsys.readouterr().err
    assert main(["--backend", "tpu"]) == 2


@pytest.mark.skipif(cupy_available(), reason="a GPU is present")
def test_cupy_without_gpu_is_refused(tmp_path, capsys):
    assert main(["--quick", "--backend", "cupy", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: bench:") and "cupy" in err.lower()
