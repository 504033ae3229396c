"""Shared fixtures of the pipeline-layer tests, and a stand-in task.

:func:`standin_task` replaces :func:`pipeline.tasks.run_case` in the tests of the study,
store, executor and command-line layers, so that they neither wait for nor depend on the
packing and correlation kernels: Boolean disks (uniform centres, no packer) and a brute-force
periodic raster S2/S3. It is deterministic in ``case.seed``, so a resumed store can be
compared value for value with an uninterrupted one.

Subprocess tests select it with ``PIPELINE_TASK=conftest:standin_task`` and ``PYTHONPATH``
set to this directory; ``PIPELINE_STANDIN_SLEEP`` slows each task down (seconds) and
``PIPELINE_STANDIN_LOG`` names a file that every invocation appends its case key to.
"""

from __future__ import annotations

import os
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent


def _raster(case, n_pix: int) -> np.ndarray:
    rng = np.random.default_rng(case.seed)
    n = case.expected_particles
    x, y = rng.uniform(0, case.box, (2, n))
    g = (np.arange(n_pix) + 0.5) * case.box / n_pix
    X, Y = np.meshgrid(g, g, indexing="xy")
    img = np.zeros((n_pix, n_pix), dtype=bool)
    R = case.d_eq / 2
    for cx, cy in zip(x, y, strict=True):
        dx = (X - cx + case.box / 2) % case.box - case.box / 2
        dy = (Y - cy + case.box / 2) % case.box - case.box / 2
        img |= dx * dx + dy * dy <= R * R
    return x, y, img


def _shift(img, dx_pix, dy_pix):
    return np.roll(np.roll(img, -int(round(dy_pix)), axis=0), -int(round(dx_pix)), axis=1)


def standin_task(case, backend="auto"):
    """Boolean disks + brute-force raster S2/S3: the result dict of ``run_case``."""
    log = os.environ.get("PIPELINE_STANDIN_LOG")
    if log:
        with open(log, "a") as f:
            f.write(case.key + "\n")
    time.sleep(float(os.environ.get("PIPELINE_STANDIN_SLEEP", "0")))
    n_pix = 48
    x, y, img = _raster(case, n_pix)
    px = case.box / n_pix
    out = {"phi": float(img.mean()), "n_particles": len(x), "x": x, "y": y,
           "angle": np.zeros(len(x)), "seconds_pack": 0.0, "pack_info": "{}"}
    angles = np.linspace(0, np.pi, 4, endpoint=False)
    if case.s2 is not None:
        out["s2"] = np.array([np.mean([(img & _shift(img, r * np.cos(a) / px,
                                                      r * np.sin(a) / px)).mean()
                                       for a in angles]) for r in case.r])
    if case.s3 is not None:
        s3 = np.zeros((len(case.s3.r1), len(case.s3.r2), len(case.s3.theta)))
        for i, r1 in enumerate(case.s3.r1):
            for j, r2 in enumerate(case.s3.r2):
                for k, t in enumerate(np.deg2rad(case.s3.theta)):
                    s3[i, j, k] = np.mean([
                        (img & _shift(img, r1 * np.cos(a) / px, r1 * np.sin(a) / px)
                         & _shift(img, r2 * np.cos(a + t) / px, r2 * np.sin(a + t) / px)).mean()
                        for a in angles])
        out["s3"] = s3
    if case.psi6:
        out["psi6"] = 0.0
    out["seconds"] = 0.01
    out["device"] = "cpu"
    return out


def failing_task(case, backend="auto"):
    """Fails the cases whose key is listed in ``$PIPELINE_FAIL_KEYS`` (comma separated)."""
    if case.key in os.environ.get("PIPELINE_FAIL_KEYS", "").split(","):
        raise RuntimeError(f"planned failure of {case.key}")
    return standin_task(case, backend)


TINY = textwrap.dedent("""\
    study: tiny
    seed: 7
    box: 30.0
    d_eq: 5.0
    replicates: 2
    packing: [impenetrable, penetrable]
    phi: [0.2, 0.5]
    shapes:
      - disk: {}
      - polygon: {sides: 5}
    outputs:
      s2: {r_max: 6.0, dr: 1.0, resolution: 8}
    """)


@pytest.fixture
def cp():
    """The CuPy namespace, or skip: for the ``gpu`` tests (``pytest -m gpu``)."""
    from pipeline.backend import cupy_available, get_namespace

    if not cupy_available():
        pytest.skip("CuPy with a visible GPU is not available")
    return get_namespace("cupy")


@pytest.fixture
def tiny_study(tmp_path):
    """A 16-case study file (2 shapes x 2 phi x 2 packings x 2 replicates)."""
    p = tmp_path / "tiny.yaml"
    p.write_text(TINY)
    return p


@pytest.fixture(scope="session")
def client():
    """A real LocalCluster of 2 worker processes (shared by the tests of a session)."""
    import cloudpickle
    from distributed import Client, LocalCluster

    # the stand-in tasks live in this file: send them by value, whatever sys.path the
    # spawned workers get
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0", silence_logs=40) as cluster, \
            Client(cluster) as c:
        yield c


def subprocess_env(**extra) -> dict:
    """Environment of ``python -m pipeline`` subprocesses that use the stand-in task."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), str(ROOT), env.get("PYTHONPATH", "")])
    env["PIPELINE_TASK"] = "conftest:standin_task"
    env.update({k: str(v) for k, v in extra.items()})
    return env


def tree_digest(path) -> dict:
    """``{relative path: sha256}`` of every file under ``path`` (byte-identity checks)."""
    import hashlib

    out = {}
    for p in sorted(Path(path).rglob("*")):
        if p.is_file():
            out[str(p.relative_to(path))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out
