"""One run per store: the lock beside a local store, through the API and the command line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest
from conftest import ROOT, TINY, subprocess_env

from pipeline import store as st
from pipeline.errors import StoreError
from pipeline.runlock import lock_path, run_lock


def test_a_held_lock_refuses_a_second_holder_and_is_released(tmp_path):
    store = str(tmp_path / "s.zarr")
    with run_lock(store, "run a"):
        held = json.loads(open(lock_path(store)).read())
        assert held["pid"] == os.getpid() and held["what"] == "run a"
        with pytest.raises(StoreError, match="another run is writing this store") as e:
            with run_lock(store):
                pass
        assert f"pid {os.getpid()}" in str(e.value) and "\n" not in str(e.value)
    assert not os.path.exists(lock_path(store))
    with pytest.raises(RuntimeError), run_lock(store):   # released on an exception too
        raise RuntimeError
    assert not os.path.exists(lock_path(store))


def test_a_dead_runs_lock_is_taken_over_and_another_hosts_is_not(tmp_path):
    store = str(tmp_path / "s.zarr")
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    with open(lock_path(store), "w") as f:
        json.dump({"pid": gone.pid, "host": os.uname().nodename, "since": "then"}, f)
    with run_lock(store):
        assert json.loads(open(lock_path(store)).read())["pid"] == os.getpid()
    with open(lock_path(store), "w") as f:
        json.dump({"pid": 1, "host": "elsewhere", "since": "then"}, f)
    with pytest.raises(StoreError, match=f"if that run is gone, delete {lock_path(store)}"):
        with run_lock(store):
            pass
    assert os.path.exists(lock_path(store))                 # not ours: left alone


def test_urls_are_not_locked(tmp_path):
    with run_lock("memory://somewhere/s.zarr"):
        assert not list(tmp_path.iterdir())


def test_a_second_run_on_a_busy_store_exits_2_and_changes_nothing(tmp_path):
    study = tmp_path / "tiny.yaml"
    study.write_text(TINY)
    path = tmp_path / "tiny.zarr"
    cmd = [sys.executable, "-m", "pipeline", "run", str(study), "--store", str(path),
           "--workers", "1", "--quiet"]
    first = subprocess.Popen(cmd, cwd=ROOT, env=subprocess_env(PIPELINE_STANDIN_SLEEP=0.3),
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        while (not os.path.exists(lock_path(path)) or not st.exists(str(path))) and \
                time.time() < deadline:
            time.sleep(0.05)
        second = subprocess.run(cmd, cwd=ROOT, env=subprocess_env(), capture_output=True,
                                text=True, timeout=120)
        assert second.returncode == 2
        assert second.stderr.count("\n") == 1 and "another run is writing" in second.stderr
        assert f"pid {first.pid}" in second.stderr
        assert first.poll() is None                         # the first run goes on
        _, err = first.communicate(timeout=180)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 0, err
    assert (st.read_status(str(path)) == 1).all()
    assert not os.path.exists(lock_path(path))
    history = st.open_dataset(str(path)).attrs["history"]
    assert len(history) == 1                                # the refused run wrote nothing
