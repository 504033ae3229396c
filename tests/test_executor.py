"""The executor on a real LocalCluster of worker processes: end to end, resume, lost workers,
bounded window, GPU resources."""

from __future__ import annotations

import functools
import os
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import TINY, failing_task, standin_task

from pipeline import executor as ex
from pipeline import store as st
from pipeline.study import ClusterSpec, parse_study

pytestmark = pytest.mark.timeout(300)


def _log_lines(path: Path) -> list:
    return path.read_text().split() if path.exists() else []


def test_end_to_end_and_selection(tmp_path, tiny_study, client):
    ds = ex.run_study(tiny_study, store=str(tmp_path / "tiny.zarr"), task=standin_task,
                      client=client, progress=False)
    assert (ds["status"].values == 1).all()
    sel = ds.sel(packing="impenetrable", phi_target=0.5)
    assert sel.sizes["case"] == 4
    assert set(sel["key"].values) == {
        f"{s}-phi0.5-impenetrable-r{r}" for s in ("disk", "polygon-sides5") for r in (0, 1)}
    for i in range(4):
        case = next(c for c in parse_study(TINY).cases if c.key == sel["key"].values[i])
        want = standin_task(case)
        n = int(sel["n_particles"].values[i])
        assert n == want["n_particles"] and sel["phi"].values[i] == want["phi"]
        np.testing.assert_array_equal(sel["x"].values[i, :n], want["x"])
        assert np.isnan(sel["x"].values[i, n:]).all()
        np.testing.assert_array_equal(sel["s2"].values[i], want["s2"])
    history = ds.attrs["history"]
    assert len(history) == 1 and "16 done, 0 failed" in history[0]


def test_resume_runs_only_what_is_not_done(tmp_path, tiny_study, client):
    log = tmp_path / "calls.log"
    failing = ["disk-phi0.5-penetrable-r1", "polygon-sides5-phi0.2-impenetrable-r0"]
    path = str(tmp_path / "tiny.zarr")
    # the shared cluster's workers were spawned before this test set its environment:
    # hand the task its settings explicitly
    task = functools.partial(_env_task, env={"PIPELINE_STANDIN_LOG": str(log),
                                             "PIPELINE_FAIL_KEYS": ",".join(failing)})
    ds = ex.run_study(tiny_study, store=path, task=task, client=client, progress=False)
    assert len(_log_lines(log)) == 14  # the failing ones raise before logging
    status = dict(zip(ds["key"].values, ds["status"].values, strict=True))
    assert [k for k, v in status.items() if v == -1] == sorted(failing, key=list(status).index)
    errors = dict(zip(ds["key"].values, ds["error"].values, strict=True))
    assert errors[failing[0]] == f"RuntimeError: planned failure of {failing[0]}"
    assert errors["disk-phi0.2-impenetrable-r0"] == ""
    assert np.isnan(ds.sel(shape="disk", packing="penetrable", phi_target=0.5,
                           replicate=1)["phi"].values).all()
    # rerun: only the two failed cases are invoked, and now they succeed
    log.unlink()
    task = functools.partial(_env_task, env={"PIPELINE_STANDIN_LOG": str(log)})
    ds = ex.run_study(tiny_study, store=path, task=task, client=client, progress=False)
    assert sorted(_log_lines(log)) == sorted(failing)
    assert (ds["status"].values == 1).all() and (ds["error"].values == "").all()
    # and a third run has nothing to do: no task at all, no cluster needed
    log.unlink()
    ds = ex.run_study(tiny_study, store=path, task=task, client=None, progress=False)
    assert _log_lines(log) == [] and "already done" in ds.attrs["history"][-1]
    assert len(ds.attrs["history"]) == 3


def _env_task(case, backend, env):
    os.environ.update(env)
    for k in ("PIPELINE_STANDIN_LOG", "PIPELINE_FAIL_KEYS"):
        if k not in env:
            os.environ.pop(k, None)
    return failing_task(case, backend)


def _killer_task(case, backend, marker_dir):
    """Kills its own worker process the first time it runs case 1 (a lost worker)."""
    marker = Path(marker_dir) / f"{case.key}.attempt"
    if case.index == 1 and not marker.exists():
        marker.write_text(str(os.getpid()))
        os._exit(1)  # no cleanup, no exception: the process just dies
    return standin_task(case, backend)


def test_a_killed_worker_is_survived_and_its_case_rerun(tmp_path, tiny_study):
    from distributed import Client, LocalCluster

    path = str(tmp_path / "tiny.zarr")
    task = functools.partial(_killer_task, marker_dir=str(tmp_path))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0", silence_logs=50) as cluster, \
            Client(cluster) as client:
        ds = ex.run_study(tiny_study, store=path, task=task, client=client, progress=False)
    marker = tmp_path / f"{parse_study(TINY).cases[1].key}.attempt"
    assert marker.exists()  # the first attempt did kill its worker
    assert (ds["status"].values == 1).all()
    case = parse_study(TINY).cases[1]
    assert ds["phi"].values[1] == standin_task(case)["phi"]


class _CountingClient:
    """A Client proxy that records how many futures are in flight at each submit."""

    def __init__(self, client):
        self._client, self.in_flight, self.peak = client, 0, 0

    def submit(self, *args, **kwargs):
        self.in_flight += 1
        self.peak = max(self.peak, self.in_flight)
        return self._client.submit(*args, **kwargs)

    def __getattr__(self, name):
        return getattr(self._client, name)


def test_window_bounds_the_futures_in_flight(tmp_path, client):
    study = parse_study(TINY)
    layout = st.prepare(str(tmp_path / "w.zarr"), study)
    counting = _CountingClient(client)
    seen = []

    def on_result(case, outcome):
        counting.in_flight -= 1
        seen.append(case.key)
        st.write_result(str(tmp_path / "w.zarr"), layout, case.index, outcome["result"])

    counts = ex.run_cases(counting, study.cases, on_result, task=standin_task, window=3,
                          progress=False)
    assert counts == {"done": 16, "failed": 0}
    assert counting.peak <= 3 and sorted(seen) == sorted(c.key for c in study.cases)


class _FakeClient:
    def __init__(self, resources):
        self.resources = resources

    def scheduler_info(self, n_workers=-1):
        return {"workers": {f"w{i}": {"nthreads": 2, "resources": r}
                            for i, r in enumerate(self.resources)}}


def test_gpu_resource_only_on_gpu_workers_and_gpu_backends():
    gpu, cpu = _FakeClient([{"GPU": 1}, {"GPU": 1}]), _FakeClient([{}, {}])
    assert ex.gpu_resources(gpu, "cupy") == {"GPU": 1}
    assert ex.gpu_resources(gpu, "auto") == {"GPU": 1}
    assert ex.gpu_resources(gpu, "numpy") is None
    assert ex.gpu_resources(cpu, "cupy") is None  # would wait forever otherwise
    assert ex.default_window(cpu) == 8


def test_local_cluster_size(monkeypatch):
    monkeypatch.setattr(os, "cpu_count", lambda: 8)
    assert ex.local_size(ClusterSpec()) == (8, 1)
    assert ex.local_size(ClusterSpec(), workers=2) == (2, 4)
    assert ex.local_size(ClusterSpec(n_workers=4, threads_per_worker=1)) == (4, 1)
    assert ex.local_size(ClusterSpec(n_workers=3), workers=1) == (1, 8)


def test_unreachable_scheduler_is_a_cluster_error(tmp_path, tiny_study):
    path = tmp_path / "never.zarr"
    with pytest.raises(ex.ClusterError, match="cannot start or reach"):
        ex.run_study(parse_study(tiny_study.read_text() + "cluster: {timeout: 1}\n"),
                     store=str(path), scheduler="tcp://127.0.0.1:9", progress=False)
    assert not path.exists()  # nothing is created before the cluster is up


def _kernels_ready() -> bool:
    try:
        from pipeline.correlation import s2  # noqa: F401
        from pipeline.packing import pack  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.skipif(not _kernels_ready(), reason="pipeline.packing.pack / "
                    "pipeline.correlation.s2 not available yet (remove this skip once they land)")
def test_real_run_case_end_to_end(tmp_path, client):
    text = textwrap.dedent("""\
        study: real
        box: 30.0
        phi: 0.15
        packing: [penetrable, impenetrable]
        shapes: [{disk: {}}, {polygon: {sides: 5}}]
        penetrable: {tolerance: 1.0e-2}
        outputs: {s2: {r_max: 5.0, dr: 0.5, resolution: 8}, psi6: false}
        """)
    ds = ex.run_study(parse_study(text), store=str(tmp_path / "real.zarr"), client=client,
                      progress=False)
    bad = {k: e for k, e, s in zip(ds["key"].values, ds["error"].values,
                                   ds["status"].values, strict=True) if s != 1}
    assert not bad
    pen = ds.sel(packing="penetrable")
    assert np.all(np.abs(pen["phi"].values - 0.15) <= 1e-2)
    np.testing.assert_allclose(ds["s2"].values[:, 0], ds["phi"].values, atol=0.02)
    assert (ds["device"].values != "").all()


def test_run_case_packs_once_and_measures_only_what_is_asked(monkeypatch):
    """run_case against recording fakes of the kernels (their signatures are fixed)."""
    import types

    from pipeline.tasks import case_seeds, run_case

    calls = []

    class FakePacking:
        def __init__(self, n):
            self.x = self.y = self.angle = np.linspace(0, 1, n)
            self.phi, self.n_particles, self.info = 0.3, n, {"steps": np.int64(7)}

    def pack(shape, phi, box=100.0, packing="penetrable", seed=None, tolerance=1e-4,
             backend="auto", **options):
        calls.append(("pack", shape.label, phi, box, packing, seed, tolerance, backend,
                      sorted(options)))
        return FakePacking(4)

    def s2(p, r, method="fft", resolution=32, n_lines=1, seed=None, backend="auto"):
        calls.append(("s2", len(r), method, resolution, seed))
        return np.full(len(r), 0.3)

    def s3(p, r1, r2, theta, method="fft", resolution=32, n_triangles=1, seed=None,
           backend="auto"):
        calls.append(("s3", len(r1), len(r2), tuple(theta)))
        return np.zeros((len(r1), len(r2), len(theta)))

    def psi6(p):
        calls.append(("psi6",))
        return 0.5

    for name, attrs in (("pipeline.packing", {"pack": pack}),
                        ("pipeline.correlation", {"s2": s2, "s3": s3}),
                        ("pipeline.order", {"psi6": psi6})):
        monkeypatch.setitem(sys.modules, name, types.SimpleNamespace(**attrs))

    study = parse_study(textwrap.dedent("""\
        study: fake
        box: 30.0
        shapes: [{polygon: {sides: 4}}]
        penetrable: {tolerance: 1.0e-3}
        outputs: {s2: {r_max: 2.0, dr: 0.5, resolution: 8}, psi6: false}
        """))
    imp, pen = study.cases
    out = run_case(pen, "numpy")
    assert calls == [("pack", "square", 0.5, 30.0, "penetrable", pen.seed, 1e-3, "numpy",
                      sorted(n for n in pen.pack_options if n != "tolerance")),
                     ("s2", 5, "fft", 8, case_seeds(pen)["s2"])]
    assert set(out) == {"phi", "n_particles", "x", "y", "angle", "s2", "seconds",
                        "seconds_pack", "device", "pack_info"}
    assert out["device"] == "cpu" and out["pack_info"] == '{"steps": 7}'
    calls.clear()
    run_case(imp, "numpy")
    assert calls[0][4] == "impenetrable" and "overlap" in calls[0][8]  # DEM options only here
    assert [c[0] for c in calls] == ["pack", "s2"]  # no S3, no psi6: not asked
    calls.clear()
    three = parse_study(textwrap.dedent("""\
        study: fake3
        box: 30.0
        packing: impenetrable
        shapes: [{disk: {}}]
        outputs: {s2: false, s3: {r1: [0, 1], r2: [0], theta: [0, 60]}}
        """)).cases[0]
    out = run_case(three, "numpy")
    assert [c[0] for c in calls] == ["pack", "s3", "psi6"]
    assert out["s3"].shape == (2, 1, 2) and "s2" not in out and out["psi6"] == 0.5
