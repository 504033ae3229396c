"""Array backends: the one module that imports CuPy.

Kernels receive an array namespace ``xp`` (``numpy`` or ``cupy``) and never import CuPy
themselves; this keeps one code path for CPU and GPU (the SciPy array-API idea) and lets the
package import on machines without a GPU.
"""

from __future__ import annotations

import functools
from types import ModuleType

import numpy as np

from .errors import BackendUnavailable, InvalidParameter

BACKENDS = ("auto", "numpy", "cupy")


@functools.cache
def _cupy() -> ModuleType | None:
    """CuPy if it imports and sees at least one GPU, else None (cached)."""
    try:
        import cupy  # noqa: PLC0415  (the only CuPy import of the package)

        if cupy.cuda.runtime.getDeviceCount() < 1:
            return None
        return cupy
    except Exception:  # ImportError, CUDARuntimeError, missing driver ...
        return None


def cupy_available() -> bool:
    """True when CuPy imports and a CUDA device is visible."""
    return _cupy() is not None


def get_namespace(backend: str = "auto") -> ModuleType:
    """Return the array namespace for a backend name.

    Parameters
    ----------
    backend : {"auto", "numpy", "cupy"}
        ``"auto"`` picks CuPy when a GPU is usable, NumPy otherwise.

    Returns
    -------
    module
        ``numpy`` or ``cupy``.
    """
    if backend not in BACKENDS:
        raise InvalidParameter("backend", backend, f"must be one of {', '.join(BACKENDS)}")
    if backend == "numpy":
        return np
    cp = _cupy()
    if cp is None:
        if backend == "cupy":
            raise BackendUnavailable(
                "backend = 'cupy': CuPy is not installed or sees no GPU; "
                "install the 'gpu' extra on a GPU machine or use backend 'numpy'"
            )
        return np
    return cp


def backend_name(xp: ModuleType) -> str:
    """``"cupy"`` or ``"numpy"`` for an array namespace."""
    return "cupy" if xp.__name__.startswith("cupy") else "numpy"


def namespace_of(a) -> ModuleType:
    """Array namespace of an array (NumPy for anything that is not a CuPy array)."""
    cp = _cupy()
    if cp is not None and isinstance(a, cp.ndarray):
        return cp
    return np


def to_host(a) -> np.ndarray:
    """Move an array to host memory as a NumPy array (no copy for NumPy input)."""
    if isinstance(a, np.ndarray):
        return a
    get = getattr(a, "get", None)
    if get is not None:
        return get()
    return np.asarray(a)


def device_name(xp: ModuleType) -> str:
    """Human-readable device of a namespace, e.g. ``"cpu"`` or ``"cuda:0 NVIDIA H100"``."""
    if backend_name(xp) == "numpy":
        return "cpu"
    dev = xp.cuda.Device()
    props = xp.cuda.runtime.getDeviceProperties(dev.id)
    name = props["name"].decode() if isinstance(props["name"], bytes) else props["name"]
    return f"cuda:{dev.id} {name}"


def synchronize(xp: ModuleType) -> None:
    """Wait for queued GPU work (no-op on NumPy); use before reading a timer."""
    if backend_name(xp) == "cupy":
        xp.cuda.Device().synchronize()


def segment_sum(xp: ModuleType, ids, w, n: int, *, sort: bool | None = None):
    """Sums of ``w`` grouped by ``ids``, added in the same order on every run.

    Parameters
    ----------
    xp : module
        Array namespace of ``ids`` and ``w``.
    ids : array of int, shape (K,)
        Group of each value, in ``[0, n)``.
    w : array of float, shape (K,)
        Values.
    n : int
        Number of groups.
    sort : bool, optional
        Force (True) or skip (False) the sorted path; default: sorted except on NumPy.

    Returns
    -------
    array, shape (n,)
        ``out[k] = sum(w[ids == k])`` (0 for an empty group).

    Notes
    -----
    NumPy's weighted ``bincount`` adds sequentially. CuPy's adds with atomics, whose order
    changes from run to run; in a chaotic integration (the DEM) the last-bit differences
    grow until two runs from one seed end in different packs (seen on an H200). The sorted
    path orders the values by group (a stable sort), takes one cumulative sum and
    differences it at the group ends (found by ``searchsorted``, no host sync): a fixed
    order, with an absolute error of about ``eps * K * max|w|``.
    """
    if sort is None:
        sort = backend_name(xp) != "numpy"
    if not sort:
        return xp.bincount(ids, weights=w, minlength=n)[:n]
    order = xp.argsort(ids, kind="stable") if xp is np else xp.argsort(ids)  # CuPy: stable
    ids_s = ids[order]
    cs = xp.concatenate([xp.zeros(1, dtype=w.dtype), xp.cumsum(w[order])])
    ends = cs[xp.searchsorted(ids_s, xp.arange(n), side="right")]
    return ends - xp.concatenate([xp.zeros(1, dtype=w.dtype), ends[:-1]])

