"""One case: build the packing once, then measure every requested output on it.

This is the only module where the layers meet: it calls the packers
(:func:`pipeline.packing.pack`), the estimators (:func:`pipeline.correlation.s2`,
:func:`~pipeline.correlation.s3`) and :func:`pipeline.order.psi6`, imported *inside*
:func:`run_case` so that the study, store and executor layers import (and their tests run)
on a machine, or at a moment, where a kernel is missing.

A task returns a small dict of NumPy values (a few tens of kB: the poses and the curves) and
never touches the store: the coordinator writes it (see :mod:`pipeline.executor`).
"""

from __future__ import annotations

import json
import math
import time

import numpy as np

from .backend import backend_name, device_name, get_namespace, to_host
from .study import CaseSpec

__all__ = ["run_case", "case_seeds", "estimate_seconds", "RESULT_KEYS"]

# What a task may return, and the store variable each key fills (see pipeline.store).
RESULT_KEYS = ("phi", "n_particles", "x", "y", "angle", "s2", "s3", "psi6", "seconds",
               "seconds_pack", "device", "pack_info")


def case_seeds(case: CaseSpec) -> dict:
    """Independent seeds of the case's random streams, all derived from ``case.seed``.

    The packer gets ``case.seed`` itself, so that ``pack(..., seed=int(ds.seed[i]))``
    rebuilds a stored configuration; the sampling estimators get spawned children.

    Returns
    -------
    dict
        ``{"pack": int, "s2": int, "s3": int}``, each in ``[0, 2**64)``.
    """
    children = np.random.SeedSequence(case.seed).spawn(2)
    s2, s3 = (int(c.generate_state(1, dtype=np.uint64)[0]) for c in children)
    return {"pack": int(case.seed), "s2": s2, "s3": s3}


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist() if v.size <= 64 else f"array{v.shape}"
    return repr(v)


def run_case(case: CaseSpec, backend: str = "auto") -> dict:
    """Pack one case and measure its outputs.

    Parameters
    ----------
    case : CaseSpec
        The sweep point (shape, target fraction, packing, seed, options, outputs).
    backend : {"auto", "numpy", "cupy"}
        Array backend; resolved here, on the worker, so ``auto`` means "a GPU if this worker
        has one". Every kernel then gets the same concrete name.

    Returns
    -------
    dict
        ``phi`` (float, measured S1), ``n_particles`` (int), ``x``, ``y``, ``angle``
        (float64 arrays of length ``n_particles``; box units and radians), ``s2``
        (float64, one value per ``case.r``) when asked, ``s3`` (float64,
        ``(len r1, len r2, len theta)``) when asked, ``psi6`` (float) when asked,
        ``seconds`` (wall time of the whole case), ``seconds_pack`` (of the packing alone),
        ``device`` (str) and ``pack_info`` (JSON text of what the packer reported).

    Notes
    -----
    The packing is built once and every output is measured on that same configuration.
    A penetrable case never runs the DEM; S3 is computed only when the study asks for it.
    """
    from pipeline.packing import pack  # noqa: PLC0415 (lazy: kernels may be absent)

    xp = get_namespace(backend)  # raises BackendUnavailable for cupy without a GPU
    name = backend_name(xp)
    seeds = case_seeds(case)
    start = time.perf_counter()
    opts = case.pack_options
    kwargs = {"tolerance": opts.pop("tolerance")} if case.packing == "penetrable" else {}
    packing = pack(case.shape(), case.phi_target, box=case.box, packing=case.packing,
                   seed=seeds["pack"], backend=name, **kwargs, **opts)
    seconds_pack = time.perf_counter() - start
    out = {
        "phi": float(packing.phi),
        "n_particles": int(packing.n_particles),
        "x": np.asarray(to_host(packing.x), dtype=np.float64),
        "y": np.asarray(to_host(packing.y), dtype=np.float64),
        "angle": np.asarray(to_host(packing.angle), dtype=np.float64),
        "seconds_pack": seconds_pack,
        "pack_info": json.dumps(dict(packing.info), default=_jsonable, sort_keys=True),
    }
    if case.s2 is not None:
        from pipeline.correlation import s2  # noqa: PLC0415

        kw = {k: v for k, v in vars(case.s2).items() if k not in ("r_max", "dr")}
        out["s2"] = np.asarray(to_host(s2(packing, case.r, seed=seeds["s2"], backend=name, **kw)),
                               dtype=np.float64)
    if case.s3 is not None:
        from pipeline.correlation import s3  # noqa: PLC0415

        kw = {k: v for k, v in vars(case.s3).items() if k not in ("r1", "r2", "theta")}
        out["s3"] = np.asarray(to_host(s3(packing, np.asarray(case.s3.r1, float),
                                          np.asarray(case.s3.r2, float),
                                          np.asarray(case.s3.theta, float),
                                          seed=seeds["s3"], backend=name, **kw)),
                               dtype=np.float64)
    if case.psi6:
        from pipeline.order import psi6  # noqa: PLC0415

        out["psi6"] = float(psi6(packing))
    out["seconds"] = time.perf_counter() - start
    out["device"] = device_name(xp)
    return out


# Rough CPU costs (seconds, one core of the 2-core development machine), for ``check``
# only: they order cases and give the order of magnitude. Fitted on 2026-12-13 to the
# paper's cases with the default options and the numba clipping
# (benchmarks/measured/cpu_numba/: DEM seconds per particle and step, steps against phi;
# the penetrable chain per particle at Table 5).
_COST = {
    "penetrable_per_particle": 2.5e-3,  # Gibbs chain + exact check, per particle
    "dem_polygon": 2.7e-6,              # one DEM step of one polygon (<= 8 sides), phi 0.5
    "dem_curved": 5e-6,                 # the same for a disk / ellipse (64-gon clipping)
    "dem_steps": 160.0,                 # steps to remove all overlaps at high phi
    "case_overhead": 0.05,              # set-up and the final certificate
    "fft_per_pixel": 1e-7,              # one raster + FFT pass, per pixel
    "s3_fft_passes_per_point": 2.0,     # FFT passes per (r1, theta) pair of S3
}


def _dem_seconds(case: CaseSpec) -> float:
    """DEM CPU time: N x steps(phi) x cost per particle and step (shape, phi)."""
    n, phi = case.expected_particles, case.phi_target
    if case.family == "polygon" and case.sides <= 8:
        per = _COST["dem_polygon"]
    else:
        per = _COST["dem_curved"]
        if case.family == "superellipse":
            # squarer shapes need wider clipping windows; elongated ones many more steps
            # (ellipse kappa 5: 545 steps and the area normal, ~25x a disk)
            per *= (1 + 1.5 * abs(math.log10(case.m))) * (1 + 0.2 * (case.kappa - 1) ** 3)
    steps = _COST["dem_steps"] * (1 - math.exp(-phi / 0.25))
    return _COST["case_overhead"] + n * steps * per * (0.5 + 2 * phi**2)


def estimate_seconds(case: CaseSpec) -> float:
    """Order-of-magnitude CPU time of :func:`run_case` for a case (for ``check``).

    Returns
    -------
    float
        Seconds on one CPU core. On a GPU worker S2 and S3 run ~10-20x faster; packs
        below ``gpu_min_particles`` run on the host either way (BENCHMARKS.md).
    """
    n = case.expected_particles
    if case.packing == "penetrable":
        cost = _COST["case_overhead"] + n * _COST["penetrable_per_particle"]
    else:
        cost = _dem_seconds(case)
    if case.s2 is not None:
        pixels = (case.box / case.d_eq * case.s2.resolution) ** 2
        cost += 3 * pixels * math.log2(max(pixels, 2)) * _COST["fft_per_pixel"] / 20
    if case.s3 is not None:
        pixels = (case.box / case.d_eq * case.s3.resolution) ** 2
        passes = len(case.s3.r1) * len(case.s3.theta) * _COST["s3_fft_passes_per_point"]
        cost += passes * pixels * math.log2(max(pixels, 2)) * _COST["fft_per_pixel"] / 20
    return float(cost)
