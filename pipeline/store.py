"""The results store: one Zarr (format 3) group per study, written case by case.

Life cycle (DESIGN.md, "Store" and "Pitfalls"):

1. :func:`prepare` (coordinator, before anything runs) refuses a store made by another study
   (``study_hash`` attribute differs) or with an unexpected layout, and otherwise creates the
   *template* once: every variable with its final shape, dtype, chunks (one case per chunk
   along ``case``) and attributes, written by ``xarray.Dataset.to_zarr(compute=False)`` so
   that no result chunk exists yet. Sweep coordinates (``shape``, ``phi_target``, ``seed`` ...)
   and ``status = 0`` are written in full at this point.
2. :func:`write_result` / :func:`write_failure` write one case as a region write of whole
   chunks (``region={"case": slice(i, i + 1)}``, ``mode="r+"``), then ``status`` in a second
   write: a case counts as done only once its data are on disk, so a kill between the two
   writes leaves it pending and the next run rewrites it whole.
3. Store attributes (provenance, ``history``) are updated through ``zarr`` directly from the
   coordinator, because region writes do not touch attributes.

Besides the variables of DESIGN.md's table the store holds ``error`` (message of a failed
case), ``seconds_pack`` (packing time alone), ``pack_info`` (JSON of the packer's report),
``roundness``, ``perimeter`` and ``n_expected`` (per case, from the shape), and one
``<packing>_<option>`` coordinate per swept packing option (see :data:`ATTRS`).

A store is read with :func:`open_study` (``case`` as a pandas MultiIndex of the parameters)
or plain ``xarray.open_zarr``. No consolidated metadata is used anywhere (it is not part of
Zarr v3, and per-task consolidation races).
"""

from __future__ import annotations

import datetime as _dt
import functools
import importlib.metadata
import os
import subprocess
import sys
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import StoreError
from .study import StudySpec

__all__ = ["open_study", "open_dataset", "exists", "prepare", "write_result", "write_failure",
           "read_status", "status_counts", "append_history", "set_history", "Layout",
           "INDEX_LEVELS"]

INDEX_LEVELS = ("shape", "sides", "kappa", "m", "phi_target", "packing", "replicate")
STATUS = {"pending": 0, "done": 1, "failed": -1}
_STR = np.dtypes.StringDType()

# name -> attributes; every variable has units or description (cf-style "1" = dimensionless)
ATTRS = {
    "case": {"description": "stable case key: shape-params-phi-packing[-option]-replicate"},
    "shape": {"description": "particle family: polygon, superellipse or disk"},
    "sides": {"description": "polygon sides; 0 for super-ellipses and disks", "units": "1"},
    "kappa": {"description": "super-ellipse aspect ratio a/b (1 for a disk); NaN for polygons",
              "units": "1"},
    "m": {"description": "super-ellipse exponent (1 for a disk); NaN for polygons",
          "units": "1"},
    "phi_target": {"description": "target particle fraction", "units": "1"},
    "packing": {"description": "penetrable (Boolean model) or impenetrable (DEM)"},
    "replicate": {"description": "realization number (0-based)", "units": "1"},
    "seed": {"description": "case seed: SeedSequence(root seed, sha256(case key)); "
             "pack(..., seed=int(seed)) rebuilds the packing"},
    "roundness": {"description": "perimeter of the equal-area circle / particle perimeter",
                  "units": "1"},
    "perimeter": {"description": "particle perimeter", "units": "box length"},
    "n_expected": {"description": "particle count of the packing rule for phi_target",
                   "units": "1"},
    "status": {"description": "0 pending, 1 done, -1 failed (written after the data)",
               "flag_values": [0, 1, -1], "flag_meanings": "pending done failed"},
    "phi": {"description": "measured particle fraction S1", "units": "1"},
    "n_particles": {"description": "particles in the box (0 until done)", "units": "1"},
    "x": {"description": "particle centre x in [0, box); NaN past n_particles",
          "units": "box length"},
    "y": {"description": "particle centre y in [0, box); NaN past n_particles",
          "units": "box length"},
    "angle": {"description": "particle angle (counter-clockwise); NaN past n_particles",
              "units": "radian"},
    "r": {"description": "S2 distance", "units": "box length"},
    "s2": {"description": "two-point correlation S2(r) of the particle phase", "units": "1"},
    "r1": {"description": "S3 first side", "units": "box length"},
    "r2": {"description": "S3 second side", "units": "box length"},
    "theta": {"description": "S3 angle between the sides", "units": "degree"},
    "s3": {"description": "three-point correlation S3(r1, r2, theta) of the particle phase",
           "units": "1"},
    "psi6": {"description": "hexatic order |psi6| of the particle centres", "units": "1"},
    "seconds": {"description": "wall time of the task (packing and outputs)", "units": "s"},
    "seconds_pack": {"description": "wall time of the packing alone", "units": "s"},
    "device": {"description": "device of the task, e.g. cpu or cuda:0 <name>"},
    "error": {"description": "error message of a failed case; empty otherwise"},
    "pack_info": {"description": "JSON of what the packer reported (steps, attempts, ...)"},
}


@dataclass(frozen=True)
class Layout:
    """Sizes of a study's store (what the template and every region write must match)."""

    n_cases: int
    n_particle: int
    r: np.ndarray
    s3: tuple | None  # (r1, r2, theta) arrays
    psi6: bool
    sweep_names: tuple

    @classmethod
    def of(cls, study: StudySpec) -> Layout:
        # 10% headroom: a packer may legitimately add a few grains to hit a tolerance
        n_max = max(c.expected_particles for c in study.cases)
        s3 = None
        if study.s3 is not None:
            s3 = tuple(np.asarray(getattr(study.s3, k), dtype=float) for k in ("r1", "r2", "theta"))
        return cls(len(study.cases), int(np.ceil(1.1 * n_max)) + 1, study.r, s3, study.psi6,
                   study.sweep_names)

    def result_vars(self) -> dict:
        """Per-case result variables: name -> (dims, trailing shape, dtype, fill)."""
        out = {
            "phi": (("case",), (), np.float64, np.nan),
            "n_particles": (("case",), (), np.int64, 0),
            "x": (("case", "particle"), (self.n_particle,), np.float64, np.nan),
            "y": (("case", "particle"), (self.n_particle,), np.float64, np.nan),
            "angle": (("case", "particle"), (self.n_particle,), np.float64, np.nan),
        }
        if len(self.r):
            out["s2"] = (("case", "r"), (len(self.r),), np.float64, np.nan)
        if self.s3 is not None:
            out["s3"] = (("case", "r1", "r2", "theta"), tuple(len(a) for a in self.s3),
                         np.float64, np.nan)
        if self.psi6:
            out["psi6"] = (("case",), (), np.float64, np.nan)
        out.update({
            "seconds": (("case",), (), np.float64, np.nan),
            "seconds_pack": (("case",), (), np.float64, np.nan),
            "device": (("case",), (), _STR, ""),
            "error": (("case",), (), _STR, ""),
            "pack_info": (("case",), (), _STR, ""),
        })
        return out


# --- paths -------------------------------------------------------------------------------
def _is_url(path: str) -> bool:
    return "://" in str(path)


def exists(path: str) -> bool:
    """Whether something exists at a store path or fsspec URL."""
    if _is_url(path):
        import fsspec  # noqa: PLC0415

        fs, p = fsspec.core.url_to_fs(path)
        return fs.exists(p)
    return os.path.exists(path)


def _group(path: str, mode: str = "r"):
    import zarr  # noqa: PLC0415

    try:
        return zarr.open_group(str(path), mode=mode, zarr_format=3)
    except Exception as exc:  # FileNotFoundError, GroupNotFoundError, format errors ...
        raise StoreError(f"{path}: not a readable Zarr v3 store ({type(exc).__name__})") from None


# --- provenance ----------------------------------------------------------------------------
@functools.cache
def git_revision() -> str:
    """``git rev-parse HEAD`` of the package checkout (``-dirty`` if modified), or unknown."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--", "."],
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return rev + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def versions() -> dict:
    """Versions of Python and the libraries that shape the results."""
    out = {"python": sys.version.split()[0]}
    for lib in ("pipeline", "numpy", "scipy", "dask", "distributed", "xarray", "zarr", "pandas",
                "shapely", "cupy", "cupy-cuda12x"):
        try:
            out[lib] = importlib.metadata.version(lib)
        except importlib.metadata.PackageNotFoundError:
            pass
    return out


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


# --- template ------------------------------------------------------------------------------
def _template(study: StudySpec, layout: Layout):
    import dask.array as da  # noqa: PLC0415
    import xarray as xr  # noqa: PLC0415

    cases = study.cases
    shapes = [c.shape() for c in cases]
    coords = {"case": ("case", np.array([c.key for c in cases], dtype=_STR), ATTRS["case"])}
    if len(layout.r):
        coords["r"] = ("r", layout.r, ATTRS["r"])
    if layout.s3 is not None:
        coords.update({k: (k, a, ATTRS[k])
                       for k, a in zip(("r1", "r2", "theta"), layout.s3, strict=True)})
    ds = xr.Dataset(coords=coords)
    static = {
        "shape": np.array([c.family for c in cases], dtype=_STR),
        "sides": np.array([c.sides for c in cases], dtype=np.int64),
        "kappa": np.array([c.kappa for c in cases], dtype=np.float64),
        "m": np.array([c.m for c in cases], dtype=np.float64),
        "phi_target": np.array([c.phi_target for c in cases], dtype=np.float64),
        "packing": np.array([c.packing for c in cases], dtype=_STR),
        "replicate": np.array([c.replicate for c in cases], dtype=np.int64),
        "seed": np.array([c.seed for c in cases], dtype=np.uint64),
        "roundness": np.array([s.roundness for s in shapes], dtype=np.float64),
        "perimeter": np.array([s.perimeter for s in shapes], dtype=np.float64),
        "n_expected": np.array([c.expected_particles for c in cases], dtype=np.int64),
        "status": np.zeros(len(cases), dtype=np.int8),
    }
    for name in layout.sweep_names:
        values = [c.sweep_coords.get(name) for c in cases]
        sample = next(v for v in values if v is not None)
        if isinstance(sample, str):
            static[name] = np.array([v or "" for v in values], dtype=_STR)
        else:
            static[name] = np.array([np.nan if v is None else v for v in values], dtype=float)
    encoding = {}
    for name, values in static.items():
        attrs = ATTRS.get(name) or {"description": f"swept option {name.replace('_', '.', 1)} "
                                    "(NaN or empty for cases of the other packing)"}
        ds[name] = ("case", values, attrs)
    encoding["status"] = {"chunks": (1,)}  # rewritten per case: one chunk each
    for name, (dims, tail, dtype, fill) in layout.result_vars().items():
        shape = (layout.n_cases, *tail)
        chunks = (1, *tail)
        ds[name] = (dims, da.full(shape, fill, dtype=dtype, chunks=chunks), ATTRS[name])
        encoding[name] = {"chunks": chunks}
    ds.attrs = {
        "title": f"pipeline study {study.name}",
        "study": study.name,
        "study_yaml": study.text,
        "study_normalized": study.normalized,
        "study_hash": study.hash,
        "sweep_names": list(layout.sweep_names),
        "box": study.box,
        "d_eq": study.d_eq,
        "pipeline_version": versions().get("pipeline", "unknown"),
        "git_revision": git_revision(),
        "versions": versions(),
        "created": _now(),
        "history": [],
    }
    return ds, encoding


def prepare(path: str, study: StudySpec, *, create: bool = True) -> Layout:
    """Check an existing store against the study, or create its template.

    Parameters
    ----------
    path : str
        Local path or fsspec URL of the store.
    study : StudySpec
        The validated study.
    create : bool
        Create the template when the store does not exist (False: only check).

    Returns
    -------
    Layout

    Raises
    ------
    StoreError
        The store belongs to another study, is not a pipeline store, or its layout differs
        from what the study needs. Nothing is written in that case.
    """
    layout = Layout.of(study)
    path = str(path)
    if exists(path):
        _check(path, study, layout)
        return layout
    if not create:
        return layout
    ds, encoding = _template(study, layout)
    if _is_url(path):
        ds.to_zarr(path, mode="w-", compute=False, zarr_format=3, consolidated=False,
                   encoding=encoding)
        return layout
    # Local: build beside the target and rename (atomic), so a kill during creation never
    # leaves a store without its identity attributes.
    parent = Path(path).resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = parent / f".{Path(path).name}.tmp-{uuid.uuid4().hex[:8]}"
    ds.to_zarr(str(tmp), mode="w-", compute=False, zarr_format=3, consolidated=False,
               encoding=encoding)
    os.rename(tmp, path)
    return layout


def _differences(old, new, prefix: str = "") -> list[str]:
    """Key paths where two normalized studies differ, e.g. ``["phi", "penetrable.x (added)"]``.

    A key present only in ``new`` is marked ``(added)``: an option introduced by a newer
    version of the package (its default filled in), which does not make the stores differ.
    """
    from .study import UNHASHED  # noqa: PLC0415

    out = []

    def walk(a, b, p):
        if isinstance(a, dict) and isinstance(b, dict):
            for k in sorted(set(a) | set(b)):
                if not p and k in UNHASHED:
                    continue
                where = f"{p}.{k}" if p else k
                if k not in a or k not in b:
                    out.append(f"{where} ({'added' if k not in a else 'removed'})")
                else:
                    walk(a[k], b[k], where)
        elif a != b:
            out.append(p or "(root)")

    walk(old, new, prefix)
    return out


def _check(path: str, study: StudySpec, layout: Layout) -> None:
    group = _group(path)
    attrs = dict(group.attrs)
    if "study_hash" not in attrs:
        raise StoreError(f"{path}: exists but is not a pipeline store (no study_hash); "
                         "use another --store")
    diffs = [d for d in _differences(attrs.get("study_normalized", {}), study.normalized)
             if not d.endswith("(added)")]
    if attrs["study_hash"] != study.hash and (diffs or "study_normalized" not in attrs):
        diff = ", ".join(diffs[:4]) or "its hash"
        raise StoreError(
            f"{path}: made by a different study ({attrs.get('study', '?')} "
            f"{attrs['study_hash'][:12]}, this file is {study.name} {study.hash[:12]}; "
            f"differs in {diff}); use another --store or the original study file"
        )
    arrays = dict(group.arrays())
    for name, (_, tail, _, _) in layout.result_vars().items():
        a = arrays.get(name)
        want = (layout.n_cases, *tail)
        if a is None or tuple(a.shape) != want or tuple(a.chunks) != (1, *tail):
            got = "missing" if a is None else f"shape {a.shape} chunks {a.chunks}"
            raise StoreError(f"{path}: variable {name} is {got}, expected shape {want} with "
                             "one case per chunk; the store was not made by this pipeline")
    if tuple(arrays["status"].chunks) != (1,):
        raise StoreError(f"{path}: status must have one case per chunk")


# --- writes --------------------------------------------------------------------------------
def _region_write(path: str, index: int, data: dict) -> None:
    import xarray as xr  # noqa: PLC0415

    ds = xr.Dataset({k: (dims, np.asarray(v)[None, ...]) for k, (dims, v) in data.items()})
    # One case = exactly one chunk of every variable (checked by _check/Layout), so this
    # region write never shares a chunk with another case: no locks needed.
    ds.to_zarr(str(path), region={"case": slice(index, index + 1)}, mode="r+",
               consolidated=False, zarr_format=3)


def _payload(layout: Layout, result: dict, error: str) -> dict:
    """Full-chunk arrays of every result variable from a task's result dict."""
    out = {}
    n = int(result.get("n_particles", 0))
    for name, (dims, tail, dtype, fill) in layout.result_vars().items():
        if name == "error":
            out[name] = (dims, np.array(error, dtype=_STR))
            continue
        if name in ("x", "y", "angle"):
            v = np.asarray(result.get(name, np.zeros(0)), dtype=np.float64).reshape(-1)
            if v.shape != (n,):
                raise StoreError(f"task returned {name} of length {v.shape[0]}, "
                                 f"n_particles = {n}")
            if n > tail[0]:
                raise StoreError(f"task returned {n} particles; the store holds at most "
                                 f"{tail[0]} (study's expected count + 10%)")
            full = np.full(tail, np.nan)
            full[:n] = v
            out[name] = (dims, full)
            continue
        if name not in result:
            out[name] = (dims, np.full(tail, fill, dtype=dtype))
            continue
        v = np.asarray(result[name], dtype=dtype)
        if v.shape != tail:
            raise StoreError(f"task returned {name} of shape {v.shape}, the store expects "
                             f"{tail}")
        out[name] = (dims, v)
    return out


def write_result(path: str, layout: Layout, index: int, result: dict) -> None:
    """Write one finished case (data first, then ``status = 1``).

    Raises
    ------
    StoreError
        The result does not fit the store (wrong lengths): nothing is written.
    """
    data = _payload(layout, result, error="")
    _region_write(path, index, data)
    _region_write(path, index, {"status": (("case",), np.int8(STATUS["done"]))})


def write_failure(path: str, layout: Layout, index: int, message: str,
                  seconds: float = float("nan"), device: str = "") -> None:
    """Record a failed case: empty data, its message in ``error``, then ``status = -1``."""
    data = _payload(layout, {"seconds": seconds, "device": device}, error=message)
    _region_write(path, index, data)
    _region_write(path, index, {"status": (("case",), np.int8(STATUS["failed"]))})


def read_status(path: str) -> np.ndarray:
    """The ``status`` array (int8, one value per case)."""
    return np.asarray(_group(path)["status"][:])


def status_counts(path: str) -> dict:
    """``{"done": n, "failed": n, "pending": n, "total": n}``."""
    status = read_status(path)
    out = {name: int(np.sum(status == code)) for name, code in STATUS.items()}
    out["total"] = int(status.size)
    return out


def append_history(path: str, line: str) -> int:
    """Append a history line (store attribute); returns its index."""
    group = _group(path, mode="r+")
    history = list(group.attrs.get("history", []))
    history.append(f"{_now()} {line}")
    group.attrs.update({"history": history})
    return len(history) - 1


def set_history(path: str, index: int, line: str) -> None:
    """Replace history line ``index`` (a run's line, completed with its outcome)."""
    group = _group(path, mode="r+")
    history = list(group.attrs.get("history", []))
    if 0 <= index < len(history):
        history[index] = f"{history[index].split(' ', 1)[0]} {line}"
        group.attrs.update({"history": history})


# --- reading -------------------------------------------------------------------------------
def open_dataset(path: str):
    """The store as saved (``case`` indexed by the case keys); raises StoreError."""
    import xarray as xr  # noqa: PLC0415

    path = str(path)
    if not exists(path):
        raise StoreError(f"{path}: no such store")
    try:
        ds = xr.open_zarr(path, consolidated=False, zarr_format=3)
    except Exception as exc:
        raise StoreError(f"{path}: not a readable Zarr v3 store ({type(exc).__name__})") from None
    if "study_hash" not in ds.attrs:
        raise StoreError(f"{path}: not a pipeline store (no study_hash attribute)")
    # listing order of a store is arbitrary: show variables in the documented order
    order = [v for v in ATTRS if v in ds.data_vars]
    return ds[order + [v for v in ds.data_vars if v not in order]]


def open_study(path):
    """Open a study store with ``case`` indexed by its parameters.

    Parameters
    ----------
    path : str or path-like
        Local path or fsspec URL.

    Returns
    -------
    xarray.Dataset
        Lazily loaded (dask); ``case`` is a pandas MultiIndex of ``shape, sides, kappa, m,
        phi_target, packing, replicate`` (plus any swept option), so that
        ``ds.sel(packing="impenetrable", phi_target=0.5)`` works; the case keys are the
        ``key`` coordinate. Strings are Python objects (pandas-friendly).

    Examples
    --------
    >>> ds = open_study("results/fraction.zarr")             # doctest: +SKIP
    >>> ds.sel(packing="impenetrable", phi_target=0.5).s2   # doctest: +SKIP
    """
    ds = open_dataset(str(path))
    levels = list(INDEX_LEVELS) + [n for n in ds.attrs.get("sweep_names", []) if n in ds]
    ds = ds.rename_vars({"case": "key"})
    for name in [*levels, "key"]:
        values = ds[name].values
        if values.dtype.kind in "TU":
            ds[name] = (ds[name].dims, values.astype(object), ds[name].attrs)
        else:
            ds[name] = (ds[name].dims, values, ds[name].attrs)
    return ds.set_coords([*levels, "key"]).set_index(case=levels)
