"""The host's compiled kernel of :func:`pipeline.packing.contacts._clip_terms` (numba; the
loops are in :mod:`._clip_kernel`).

The NumPy form of the clipping makes ~27 passes over (pairs, edges, half-planes) arrays and
was two thirds of a curved-shape DEM pack on the CPU. This loop does it in one pass, with
the same floating-point operations in the same order, so its results are bit for bit those
of the NumPy form (``tests/test_packing_dem.py`` checks it): a pack from a seed is the same
with or without numba. The sums over edges follow NumPy's pairwise summation (eight
accumulators from eight terms up), for the same reason.

:func:`compiled` gives the kernel, or None where numba is missing or ``PIPELINE_NUMBA=0`` is
set; the NumPy form is used then (and always for CuPy arrays). numba is imported and the
loop compiled on the first call (~1 s, then cached on disk), so commands that never run a
DEM do not pay for it.
"""

from __future__ import annotations

import functools
import os

import numpy as np


@functools.cache
def compiled():
    """The compiled ``clip_terms(ax, ay, bx, by, hnx, hny, hc)`` (W <= 128), or None."""
    if os.environ.get("PIPELINE_NUMBA", "1") == "0":
        return None
    try:
        from ._clip_kernel import clip_terms_loop  # noqa: PLC0415 - only when a DEM runs
    except ImportError:  # pragma: no cover - numba is a dependency; kept optional
        return None

    def clip_terms(ax, ay, bx, by, hnx, hny, hc):
        c = np.ascontiguousarray
        return clip_terms_loop(*(c(v, np.float64) for v in (ax, ay, bx, by, hnx, hny, hc)))

    return clip_terms
