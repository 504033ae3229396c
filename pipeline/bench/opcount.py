"""Count the array operations of a kernel: a CPU-side proxy of its GPU kernel launches.

On a GPU, small problems are launch-bound: every ``xp`` call costs a kernel launch and some
Python, ~10-30 us with CuPy, whatever the array size. Running a kernel with
:func:`counting_namespace` (NumPy behind a counter) tells how many such calls it makes,
hence a floor on its GPU time, without a GPU::

    python -m pipeline.bench.opcount

prints the counts of the headline kernels (S1 rows, raster, S2 FFT).
"""

from __future__ import annotations

import collections
import functools
import types

import numpy as np

__all__ = ["counting_namespace"]

_FUNCS = ("asarray", "zeros", "ones", "full", "arange", "empty", "concatenate", "stack",
          "zeros_like", "ones_like", "full_like", "where", "lexsort", "cumsum", "bincount",
          "broadcast_to", "argsort", "sort", "mod", "floor", "ceil", "sqrt", "cos", "sin",
          "abs", "minimum", "maximum", "clip", "take_along_axis", "searchsorted", "argmax",
          "nonzero", "exp", "conj", "hypot", "arctan2", "round")


def counting_namespace():
    """``(xp, counts)``: a NumPy namespace whose calls and array operations are counted.

    Array operators, ufuncs, ``__array_function__`` dispatch, indexing and the listed
    module functions each count one (an FFT counts one per call).
    """
    counts: collections.Counter = collections.Counter()

    def plain(a):
        if isinstance(a, Counted):
            return a.view(np.ndarray)
        if isinstance(a, (list, tuple)):
            return type(a)(plain(x) for x in a)
        return a

    def wrapped(r):
        return r.view(Counted) if type(r) is np.ndarray else r

    class Counted(np.ndarray):
        def __array_ufunc__(self, uf, method, *inputs, **kw):
            counts[f"{uf.__name__}.{method}"] += 1
            if "out" in kw:
                kw["out"] = tuple(plain(o) for o in kw["out"])
            return wrapped(getattr(uf, method)(*plain(inputs), **kw))

        def __array_function__(self, func, types_, args, kwargs):
            counts[func.__name__] += 1
            return wrapped(func(*plain(args), **{k: plain(v) for k, v in kwargs.items()}))

        def __getitem__(self, key):
            counts["getitem"] += 1
            return wrapped(np.ndarray.__getitem__(self.view(np.ndarray), plain(key)))

        def __setitem__(self, key, value):
            counts["setitem"] += 1
            np.ndarray.__setitem__(self.view(np.ndarray), plain(key), plain(value))

    xp = types.ModuleType("counting_numpy")
    xp.__dict__.update({k: getattr(np, k) for k in dir(np) if not k.startswith("__")})

    def wrap(f, name):
        @functools.wraps(f)
        def g(*a, **k):
            counts[name] += 1
            return wrapped(f(*plain(a), **{kk: plain(v) for kk, v in k.items()}))
        return g

    for name in _FUNCS:
        setattr(xp, name, wrap(getattr(np, name), name))
    fft = types.ModuleType("counting_numpy.fft")
    for name in ("rfft2", "irfft2", "fft2", "ifft2"):
        setattr(fft, name, wrap(getattr(np.fft, name), f"fft.{name}"))
    xp.fft = fft
    return xp, counts


def main() -> None:
    from ..correlation import autocorrelation, ring_average  # noqa: PLC0415
    from ..raster import coverage, row_fraction  # noqa: PLC0415
    from .reference import load, packing  # noqa: PLC0415

    ref = load("pentagon_phi05")
    p = packing(ref)
    xp, counts = counting_namespace()
    jobs = {
        "S1 rows, 3162 lines (1e7 points)": lambda: row_fraction(
            xp, p.shape, p.x, p.y, p.angle, p.box, 3162),
        "raster coverage 960^2 (48 px/d_eq)": lambda: coverage(
            xp, p.shape, p.x, p.y, p.angle, p.box, 960),
        "S2 autocorrelation + ring average, 101 r": lambda: ring_average(
            xp, autocorrelation(xp, xp.asarray(np.zeros((960, 960)))),
            xp.asarray(ref["r"] / (100 / 960))),
    }
    for name, fn in jobs.items():
        counts.clear()
        fn()
        top = ", ".join(f"{k} {v}" for k, v in counts.most_common(6))
        print(f"{name}: {sum(counts.values())} array operations ({top})")


if __name__ == "__main__":
    main()
