"""The command line: exit codes, one-line errors, kill and resume, refusal, summary, plots."""

from __future__ import annotations

import contextlib
import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from conftest import ROOT, TINY, standin_task, subprocess_env, tree_digest

from pipeline import cli
from pipeline import store as st
from pipeline.study import parse_study
from pipeline.summary import s2_features, summary_tables, table6

pytestmark = pytest.mark.timeout(300)

GOOD = "study: good\nshapes: [{disk: {}}]\n"

# (study text, text the one-line error must contain: the key path or the problem)
MALFORMED = [
    ("studyy: x\nshapes: [{disk: {}}]\n", "studyy"),
    ("shapes: [{disk: {}}]\n", "study: missing"),
    ("study: s\n", "shapes: missing"),
    (GOOD + "phi: 1.0\n", "phi = 1.0"),
    (GOOD + "phi: 0\n", "phi = 0"),
    (GOOD + "phi: [0.2, -0.3]\n", "phi[1] = -0.3"),
    ("study: s\nshapes: [{superellipse: {kappa: 1.5, m: 0.3}}]\n", "shapes[0].superellipse.m"),
    ("study: s\nshapes: [{polygon: {sides: 2}}]\n", "shapes[0].polygon.sides"),
    ("study: s\nshapes: [{polygon: {sides: 4.5}}]\n", "sides = 4.5: must be an integer"),
    ("study: s\nshapes: [{superellipse: {kappa: 0.9}}]\n", "shapes[0].superellipse.kappa"),
    ("study: s\nshapes: [{circle: {}}]\n", "shapes[0].circle"),
    ("study: s\nshapes: [{disk: {r: 1}}]\n", "shapes[0].disk.r"),
    (GOOD + "outputs: {s2: {r_max: 60.0}}\n", "outputs.s2.r_max"),
    (GOOD + "outputs: {s3: {r1: [0, -2.5]}}\n", "outputs.s3.r1[1]"),
    (GOOD + "outputs: {s2: {r_max: 10, dr: 3}}\n", "outputs.s2.dr"),
    (GOOD + "replicates: 0\n", "replicates"),
    (GOOD + "packing: hard\n", "packing = 'hard'"),
    (GOOD + "backend: gpu\n", "backend = 'gpu'"),
    (GOOD + "phi: [0.1, 0.1]\n", "phi[1] = 0.1: duplicate"),
    ("study: s\nshapes: [{disk: {}}, {disk: {}}]\n", "shapes[1].disk"),
    (GOOD + "seed: abc\n", "seed = 'abc'"),
    (GOOD + "penetrable: {tol: 1.0e-3}\n", "penetrable.tol"),
    (GOOD + "penetrable: {tolerance: x}\n", "penetrable.tolerance"),
    (GOOD + "impenetrable: {overlap: guess}\n", "impenetrable.overlap"),
    (GOOD + "impenetrable: {max_steps: many}\n", "impenetrable.max_steps"),
    (GOOD + "cluster: {nodes: 4}\n", "cluster.nodes"),
    (GOOD + "box: 4\n", "box = 4"),
    ("study: s\nshapes: {disk: {}}\n", "shapes"),
    ("- study: s\n", "must be a mapping"),
    ("study: s\nshapes: [{disk: {}\n", "YAML syntax error"),
    ("study: s\nstudy: t\nshapes: [{disk: {}}]\n", "duplicate key 'study'"),
    ("study: a b\nshapes: [{disk: {}}]\n", "study = 'a b'"),
]


@pytest.fixture(scope="module")
def existing_store(tmp_path_factory):
    """A store with some done and one failed case, to check it is left byte-identical."""
    path = str(tmp_path_factory.mktemp("store") / "tiny.zarr")
    study = parse_study(TINY, source="tiny.yaml")
    layout = st.prepare(path, study)
    for case in study.cases[:5]:
        st.write_result(path, layout, case.index, standin_task(case))
    st.write_failure(path, layout, 5, "RuntimeError: boom")
    st.append_history(path, "run tiny: test fixture")
    return path


def _main(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("text, needle", MALFORMED, ids=[m[1][:30] for m in MALFORMED])
def test_malformed_study_is_refused_in_one_line(tmp_path, capsys, existing_store, text, needle):
    assert len(MALFORMED) >= 20
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    before = tree_digest(existing_store)
    for command in (["run", bad, "--store", existing_store], ["check", bad]):
        code, out, err = _main(capsys, *command)
        assert code == 2
        assert out == ""
        assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err
        assert needle in err, err
    assert tree_digest(existing_store) == before


@pytest.mark.parametrize("argv, needle", [
    (["run", "missing.yaml"], "no such study file"),
    (["run", "{study}", "--workers", "0"], "--workers"),
    (["run", "{study}", "--backend", "gpu"], "--backend"),
    (["run"], "required"),
    (["status", "nowhere.zarr"], "no such store"),
    (["summary", "{study}"], "not a readable Zarr"),
    (["frobnicate"], "invalid choice"),
])
def test_user_errors_are_one_line(tmp_path, capsys, argv, needle):
    study = tmp_path / "ok.yaml"
    study.write_text(GOOD)
    code, out, err = _main(capsys, *[a.format(study=study) for a in argv])
    assert code == 2 and err.count("\n") == 1 and needle in err and "Traceback" not in err


def test_errors_at_the_process_level(tmp_path, existing_store):
    """The real ``python -m pipeline``: exit code 2, one stderr line, no traceback."""
    before = tree_digest(existing_store)
    for i, (text, needle) in enumerate([MALFORMED[6], MALFORMED[29], MALFORMED[12]]):
        bad = tmp_path / f"bad{i}.yaml"
        bad.write_text(text)
        proc = subprocess.run([sys.executable, "-m", "pipeline", "run", str(bad), "--store",
                               existing_store], capture_output=True, text=True, cwd=ROOT,
                              env=subprocess_env(), timeout=120)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.count("\n") == 1 and needle in proc.stderr
        assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert tree_digest(existing_store) == before


def test_a_store_of_another_study_is_refused(tmp_path, capsys, existing_store):
    other = tmp_path / "other.yaml"
    other.write_text(TINY.replace("phi: [0.2, 0.5]", "phi: [0.2, 0.55]"))
    before = tree_digest(existing_store)
    for command in ("run", "check"):
        code, out, err = _main(capsys, command, other, "--store", existing_store)
        assert code == 2 and err.count("\n") == 1
        assert "different study" in err and "differs in phi" in err
    assert tree_digest(existing_store) == before


def _done(path) -> int:
    try:
        return int((st.read_status(str(path)) == 1).sum())
    except Exception:  # not created yet
        return 0


def _run(args, **env):
    return subprocess.run([sys.executable, "-m", "pipeline", "run", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, timeout=240,
                          env=subprocess_env(**env))


def test_a_killed_run_resumes_to_the_same_store(tmp_path):
    study = tmp_path / "tiny.yaml"
    study.write_text(TINY)
    killed, full = tmp_path / "killed.zarr", tmp_path / "full.zarr"
    proc = subprocess.Popen(
        [sys.executable, "-m", "pipeline", "run", str(study), "--store", str(killed),
         "--workers", "2", "--quiet"], cwd=ROOT, env=subprocess_env(PIPELINE_STANDIN_SLEEP=0.4),
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.time() + 120
        while _done(killed) < 3 and time.time() < deadline and proc.poll() is None:
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)  # kill -9 of the coordinator
        proc.wait(timeout=30)
    finally:
        try:  # its worker processes are in the session we created: reap them too
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    done_at_kill = _done(killed)
    assert 3 <= done_at_kill < 16, done_at_kill
    history = st.open_dataset(str(killed)).attrs["history"]
    assert len(history) == 1 and "->" not in history[0]  # the killed run never finished

    resumed = _run([study, "--store", killed, "--workers", "2", "--quiet"])
    assert resumed.returncode == 0, resumed.stderr
    assert f"{16 - done_at_kill} of 16 cases" in st.open_dataset(str(killed)).attrs["history"][1]
    fresh = _run([study, "--store", full, "--workers", "2", "--quiet"])
    assert fresh.returncode == 0, fresh.stderr
    assert "Packing fraction" in fresh.stdout and "Table 6" in fresh.stdout

    a, b = st.open_dataset(str(killed)).load(), st.open_dataset(str(full)).load()
    assert a.attrs["study_hash"] == b.attrs["study_hash"]
    assert set(a.variables) == set(b.variables)
    for name in a.variables:
        if name in ("seconds", "seconds_pack", "device"):
            continue
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    assert (a["status"].values == 1).all()


def test_ctrl_c_prints_one_line_and_the_run_resumes(tmp_path):
    """A terminal's Ctrl-C reaches the whole process group, worker processes included."""
    study = tmp_path / "tiny.yaml"
    study.write_text(TINY)
    path = tmp_path / "tiny.zarr"
    proc = subprocess.Popen(
        [sys.executable, "-m", "pipeline", "run", str(study), "--store", str(path),
         "--workers", "2", "--quiet"], cwd=ROOT, env=subprocess_env(PIPELINE_STANDIN_SLEEP=0.4),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.time() + 120
        while _done(path) < 3 and time.time() < deadline and proc.poll() is None:
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["error: interrupted; rerun the same command to resume"]
    assert 3 <= _done(path) < 16
    resumed = _run([study, "--store", path, "--workers", "2", "--quiet"])
    assert resumed.returncode == 0, resumed.stderr
    assert _done(path) == 16


def test_failed_cases_exit_1_and_the_other_commands(tmp_path):
    study = tmp_path / "tiny.yaml"
    study.write_text(TINY + "  s3: {r1: [0, 2], r2: [0, 2, 4], theta: [0, 60]}\n")
    path = tmp_path / "tiny.zarr"
    key = "disk-phi0.2-penetrable-r0"
    proc = _run([study, "--store", path, "--quiet"], PIPELINE_TASK="conftest:failing_task",
                PIPELINE_FAIL_KEYS=key)
    assert proc.returncode == 1
    assert f"failed: {key}: RuntimeError: planned failure of {key}" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert "15 done, 1 failed" in proc.stdout

    def cmd(*argv):
        return subprocess.run([sys.executable, "-m", "pipeline", *map(str, argv)],
                              capture_output=True, text=True, cwd=ROOT, timeout=120,
                              env=subprocess_env())

    status = cmd("status", path)
    assert status.returncode == 1
    assert "16 cases: 15 done, 1 failed, 0 pending" in status.stdout
    summary = cmd("summary", path, "--csv", tmp_path / "out" / "tiny.csv")
    assert summary.returncode == 0, summary.stderr
    assert (tmp_path / "out" / "tiny.csv").exists()
    assert (tmp_path / "out" / "tiny.table6.csv").exists()
    assert "S3: mean of S3(0, 0, theta)" in summary.stdout
    plot = cmd("plot", path, "--out", tmp_path / "figs")
    assert plot.returncode == 0, plot.stderr
    pngs = sorted(p.name for p in (tmp_path / "figs").glob("*.png"))
    assert {"packing_disk.png", "packing_pentagon.png", "s2_phi_disk.png",
            "s2_shapes_impenetrable_phi0.5.png", "s3_disk_impenetrable_phi0.5.png"} <= set(pngs)
    for p in (tmp_path / "figs").glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # a rerun retries only the failed case, which now succeeds
    proc = _run([study, "--store", path, "--quiet"])
    assert proc.returncode == 0 and "1 of 16 cases" in st.open_dataset(str(path)).attrs[
        "history"][-1]


def test_check_lists_cases_and_cost(capsys):
    code, out, err = _main(capsys, "check", ROOT / "studies" / "quickstart.yaml",
                           "--store", "/nonexistent/quick.zarr")
    assert code == 0 and err == ""
    study = parse_study((ROOT / "studies" / "quickstart.yaml").read_text())
    for case in study.cases:
        assert case.key in out and str(case.seed) in out
    assert "rough cost" in out and "new" in out


def test_bench_hook(capsys):
    try:
        import pipeline.bench  # noqa: F401
    except ModuleNotFoundError:
        code, out, err = _main(capsys, "bench")
        assert code == 2 and err == "error: bench: not available yet (pipeline.bench is missing)\n"
    else:
        pytest.skip("pipeline.bench exists: the hook delegates to it")


def test_table6_reproduces_the_paper():
    t = table6()
    paper = {"triangle": (0.777560, 3.417562), "square": (0.886227, 2.283670),
             "pentagon": (0.929950, 1.883470), "hexagon": (0.952313, 1.675994),
             "circle": (1.0, 1.0)}
    for shape, (roundness, kappa) in paper.items():
        assert abs(t.loc[shape, "roundness"] - roundness) < 5e-7
        assert abs(t.loc[shape, "kappa_ellipse"] - kappa) < 5e-7


def test_s2_features_of_a_known_curve():
    r = np.arange(0, 25.01, 0.25)
    phi, d = 0.5, 5.0
    # decays with slope -0.25 at 0, then a trough at r = 6 and a peak at r = 11
    s2 = phi**2 + (phi - phi**2) * np.exp(-r) \
        - 0.02 * np.exp(-((r - 6) / 1.5) ** 2) + 0.01 * np.exp(-((r - 11) / 1.5) ** 2)
    f = s2_features(r, s2, phi, d)
    assert abs(f["slope0"] + 0.25) < 0.01
    assert f["min_r"] == pytest.approx(6.0, abs=0.3) and f["min_depth"] > 0.015
    assert f["max_r"] == pytest.approx(11.0, abs=0.3) and f["max_height"] > 0.005
    assert f["s2_d"] == pytest.approx(np.interp(5.0, r, s2))
    monotone = phi**2 + (phi - phi**2) * np.exp(-r / 3)
    g = s2_features(r, monotone, phi, d)
    assert math.isnan(g["min_r"]) and math.isnan(g["max_r"])


def test_summary_adapts_to_what_the_store_holds(tmp_path):
    text = textwrap.dedent("""\
        study: bare
        box: 30.0
        packing: penetrable
        shapes: [{superellipse: {kappa: 1.5, m: 1.5}}]
        penetrable: {tolerance: [1.0e-2, 1.0e-3]}
        outputs: {s2: false, psi6: false}
        """)
    study = parse_study(text)
    path = str(tmp_path / "bare.zarr")
    layout = st.prepare(path, study)
    for case in study.cases:
        st.write_result(path, layout, case.index, standin_task(case))
    from pipeline.plots import make_figures
    from pipeline.summary import format_summary

    ds = st.open_dataset(path)
    tables = summary_tables(ds)
    text = format_summary(tables, ds)
    assert "Timing by penetrable_tolerance" in text and "table6" not in tables
    assert tables["groups"].shape[0] == 2
    assert [p.rsplit("/", 1)[-1] for p in make_figures(ds, tmp_path / "f")] == \
        ["packing_superellipse_k1.5_m1.5.png"]


def test_swept_options_get_their_own_s2_figure(tmp_path):
    study = parse_study(textwrap.dedent("""\
        study: swept
        box: 30.0
        phi: [0.3]
        shapes: [{disk: {}}, {polygon: {sides: 4}}]
        penetrable: {tolerance: [1.0e-2, 1.0e-3]}
        outputs: {s2: {r_max: 6.0, dr: 1.0, resolution: 8}, psi6: false}
        """))
    path = str(tmp_path / "swept.zarr")
    layout = st.prepare(path, study)
    for case in study.cases:
        st.write_result(path, layout, case.index, standin_task(case))
    from pipeline.plots import make_figures

    names = [p.rsplit("/", 1)[-1] for p in make_figures(st.open_dataset(path), tmp_path / "f")]
    # one per shape and phi of the swept packing (penetrable), none for the impenetrable one
    assert {n for n in names if n.startswith("s2_sweep")} == {
        "s2_sweep_disk_penetrable_phi0.3.png", "s2_sweep_square_penetrable_phi0.3.png"}


def test_cupy_without_a_gpu_is_refused_before_anything_starts(tmp_path, capsys):
    from pipeline.backend import cupy_available

    if cupy_available():
        pytest.skip("this machine has a GPU")
    study = tmp_path / "ok.yaml"
    study.write_text(GOOD)
    code, out, err = _main(capsys, "run", study, "--store", tmp_path / "s.zarr", "--backend",
                           "cupy")
    assert code == 2 and err.count("\n") == 1 and "CuPy" in err
    assert not (tmp_path / "s.zarr").exists()


def _kernels_ready() -> bool:
    try:
        from pipeline.correlation import s2  # noqa: F401
        from pipeline.packing import pack  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.slow
@pytest.mark.skipif(not _kernels_ready(), reason="pipeline.packing.pack / "
                    "pipeline.correlation.s2 not available yet")
def test_quickstart_runs_in_under_a_minute(tmp_path):
    """The shipped quickstart with the real kernels, cluster start included."""
    env = subprocess_env()
    env.pop("PIPELINE_TASK")
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "pipeline", "run", "studies/quickstart.yaml",
                           "--store", str(tmp_path / "q.zarr"), "--quiet"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)
    seconds = time.perf_counter() - start
    assert proc.returncode == 0, proc.stderr
    assert seconds < 60, seconds
