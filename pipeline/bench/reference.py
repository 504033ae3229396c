"""Reference configurations and their independent exact values, shipped with the bench.

The benchmarks time estimators on fixed configurations and compare them with values that do
not come from the estimator under test:

- ``pentagon_phi05``: the paper's Table 4 case (impenetrable regular pentagons, phi = 0.5,
  box 100, d_eq 5; N = 255 here, 254 in the paper). S1 from the exact polygon union
  (:func:`pipeline.packing.union.union_fraction`, round-off exact for polygons) and S2 at
  ``r = 0, 0.25, ..., 25`` (all r <= 5 d_eq) from exact polygon clipping
  (:func:`pipeline.theory.exact_s2`, 512 angles, ~1e-6).
- ``square_phi07``: the paper's Fig. 10 case (impenetrable squares, phi = 0.7). Exact S2 on
  the same grid plus the 32 distances of the S3 table, and S3 on a subset of the
  32 x 32 x 16 table from a 4x finer computation (128 pixels per d_eq, 128 orientations,
  against 32 pixels and 64 orientations in the benchmark).

The poses are stored with the values, so a GPU run measures the very same configuration
whatever its DEM would produce. Rebuild (about 10 minutes on one core) with::

    python -m pipeline.bench.reference [NAME ...]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data"

#: The S3 table of the benchmark (paper Fig. 10 range): 32 r1 x 32 r2 x 16 theta.
S3_R = np.linspace(0.0, 10.0, 32)
S3_THETA = np.linspace(0.0, 180.0, 16)
#: Rows of the S3 table (indices into S3_R for r1) that carry the 4x finer reference.
S3_REF_ROWS = (4, 12, 20, 31)
S2_R = np.round(np.arange(0.0, 25.0 + 1e-9, 0.25), 12)

CONFIGS = {
    "pentagon_phi05": {"sides": 5, "phi": 0.5, "seed": 2022, "s3": False},
    "square_phi07": {"sides": 4, "phi": 0.7, "seed": 2022, "s3": True},
}


def path(name: str) -> Path:
    """File of a reference configuration."""
    return DATA / f"{name}.npz"


def load(name: str) -> dict:
    """Reference data as a dict of NumPy arrays (see the module docstring).

    Raises
    ------
    FileNotFoundError
        With the command that rebuilds it.
    """
    p = path(name)
    if not p.exists():
        raise FileNotFoundError(f"{p} is missing; rebuild it with "
                                f"`python -m pipeline.bench.reference {name}`")
    with np.load(p) as z:
        return {k: z[k] for k in z.files}


def packing(ref: dict):
    """The reference configuration as a :class:`pipeline.Packing` (phi = exact fraction)."""
    import pipeline as pl  # noqa: PLC0415

    shape = pl.RegularPolygon(sides=int(ref["sides"]), d_eq=float(ref["d_eq"]))
    return pl.Packing(shape, x=ref["x"], y=ref["y"], angle=ref["angle"],
                      box=float(ref["box"]), phi=float(ref["phi_exact"]))


def build(name: str, log=print) -> Path:
    """Pack, measure the exact values and write ``data/<name>.npz``."""
    import pipeline as pl  # noqa: PLC0415
    from pipeline.packing.union import union_fraction  # noqa: PLC0415
    from pipeline.theory import exact_s2  # noqa: PLC0415

    cfg = CONFIGS[name]
    shape = pl.RegularPolygon(sides=cfg["sides"], d_eq=5.0)
    t0 = time.perf_counter()
    p = pl.pack(shape, cfg["phi"], box=100.0, packing="impenetrable", seed=cfg["seed"],
                backend="numpy")
    phi_exact, phi_err = union_fraction(shape, p.x, p.y, p.angle, p.box)
    log(f"{name}: packed N = {p.n_particles} in {time.perf_counter() - t0:.1f} s, "
        f"exact phi = {phi_exact:.12f}")
    r = S2_R if not cfg["s3"] else np.unique(np.concatenate([S2_R, S3_R]))
    t0 = time.perf_counter()
    s2 = exact_s2(p, r, n_angles=512)
    log(f"{name}: exact S2 at {len(r)} distances in {time.perf_counter() - t0:.1f} s")
    out = {"sides": cfg["sides"], "phi": cfg["phi"], "seed": cfg["seed"], "box": p.box,
           "d_eq": shape.d_eq, "x": p.x, "y": p.y, "angle": p.angle,
           "phi_exact": phi_exact, "phi_exact_error": phi_err, "r": r, "s2_exact": s2}
    if cfg["s3"]:
        rows = np.asarray(S3_REF_ROWS)
        t0 = time.perf_counter()
        ref = pl.s3(p, S3_R[rows], S3_R, S3_THETA, resolution=128, n_orientations=128,
                    backend="numpy")
        log(f"{name}: 4x finer S3 on {len(rows)} rows in {time.perf_counter() - t0:.1f} s")
        out.update(s3_r=S3_R, s3_theta=S3_THETA, s3_ref_rows=rows, s3_ref=ref,
                   s3_ref_setting=np.array("fft, 128 px per d_eq, 128 orientations"))
    DATA.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path(name), **out)
    return path(name)


if __name__ == "__main__":
    for n in sys.argv[1:] or list(CONFIGS):
        print(build(n), flush=True)
