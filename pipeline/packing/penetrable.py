"""Penetrable (Boolean-model) packings at a precise particle fraction (paper §2.2).

The model: ``N = round(-ln(1 - phi) box^2 / A)`` particles with independent uniform poses in
the periodic box, *conditioned* on the true particle fraction lying in the window
``|phi_true - phi| <= tolerance``. The paper draws whole packs until one lands in the window
(43 s and 18.5 s at tolerance 1e-5 on its GPU, Table 5): the chance of a hit is about
``2 tol / (2.5 sigma)`` with ``sigma ~ 0.014`` at phi = 0.8, box 100, so ~2000 packs.

This sampler draws one pack and then works one particle at a time:

1. **Prior draw.** N i.i.d. uniform poses. If the exact fraction (below) is already in the
   window, this *is* a draw from the conditional law (rejection sampling, first try): done.
2. **Drive.** Otherwise particles are redrawn, one at a time, from fresh uniform poses until
   the fraction enters the chain window ``|E - phi| <= w`` (``w = window * tolerance``); a
   redraw is kept when it brings the fraction closer.
3. **Mix.** ``sweeps`` systematic sweeps (random order) of Gibbs updates inside the window:
   particle i is removed and proposals for it are drawn uniformly (batches of ``batch``) until
   one keeps the fraction in the window. Taking the first in-window proposal of an i.i.d.
   sequence is an exact draw from the uniform law restricted to the allowed set, i.e. from
   the conditional of particle i given the others and the window, so each update leaves the
   target law (uniform poses given the window) invariant. (If ``max_proposals_per_update``
   proposals all miss, the particle stays: that kernel is still symmetric on the allowed set,
   hence still exact.) One sweep redraws every particle, which erases the drive phase's bias.
4. **Check.** The fraction is measured exactly (:func:`~.union.union_fraction`: exact
   polygon union, error ~1e-12 for polygons, stated bound ~3e-7 for curved shapes at box
   100) and the pack is accepted only if ``|phi_exact - phi| <= tolerance - error``. Otherwise
   the chain is re-anchored on the exact value and continues (drive, then the check again).

The chain's fraction ``E`` is the exact-in-x, midpoint-in-y estimator on ``rows_per_d_eq``
lines per ``d_eq`` (:class:`~.rows.RowCoverage`); each proposal costs one bounding box of
rows. ``E`` differs from the exact fraction by ~1e-5 at 32 rows per d_eq, but the chain is
anchored on the exact value: what matters is the error of a *change* of E (one move), a few
1e-7, which the window margin ``(1 - window) tolerance`` absorbs.

The result is the Boolean model conditioned on the fraction lying in a window of half-width
``<= tolerance`` around phi, and the returned ``phi`` is the exact (decision) fraction.
"""

from __future__ import annotations

import math
import time
from functools import partial

import numpy as np

from ..backend import to_host
from ..configuration import Packing
from ..errors import InvalidParameter, PackingError
from ..options import PenetrableOptions
from ..shapes import Disk, RegularPolygon, Shape
from .rows import RowCoverage, polygon_chord
from .union import union_fraction

__all__ = ["boolean_count", "pack_penetrable"]


def boolean_count(shape: Shape, phi: float, box: float) -> int:
    """Particles of the Boolean model, ``N = round(-ln(1 - phi) box^2 / A)``."""
    return int(round(-math.log1p(-phi) * box**2 / shape.area))


def _chord_function(shape: Shape, vertices: int):
    """Chord function of the chain: exact for polygons and disks; curved shapes use their
    area-preserving ``vertices``-gon (its per-move effect on the fraction, ~1e-8, is far below
    the y-quadrature error; what the row structure needs is a fixed function)."""
    if isinstance(shape, Disk):
        return shape.chord
    if isinstance(shape, RegularPolygon) and shape.sides <= 6:
        return shape.chord
    return polygon_chord(shape.polygon(vertices, "area"))


def _draw(rng: np.random.Generator, n: int, box: float):
    u = rng.random((n, 3))
    return u[:, 0] * box, u[:, 1] * box, u[:, 2] * (2.0 * np.pi)


def pack_penetrable(
    shape: Shape, phi: float, box: float, rng: np.random.Generator, xp, opts: PenetrableOptions
) -> Packing:
    """Penetrable pack conditioned on its exact fraction (see the module docstring).

    Parameters
    ----------
    shape : Shape
    phi : float
        Target fraction in (0, 1).
    box : float
    rng : numpy.random.Generator
        Host generator: every random number is drawn here (reproducible on any backend).
    xp : module
        Array namespace of the chain.
    opts : PenetrableOptions

    Returns
    -------
    Packing
        ``phi`` is the exact fraction; ``info`` holds ``n_proposals``, ``n_moves``,
        ``n_checks``, ``phi_error_bound``, ``chain_estimator_error`` (E - exact at the last
        check), ``seconds`` and the phase counts.
    """
    t0 = time.perf_counter()
    tol = float(opts.tolerance)
    N = boolean_count(shape, phi, box)
    if N < 1:
        raise InvalidParameter(
            "phi", phi, f"gives N = 0 particles in a box of {box:g}; use a larger box or phi"
        )
    lo_reach, hi_reach = shape.area / box**2, N * shape.area / box**2
    if phi - tol > hi_reach or phi + tol < lo_reach:
        raise InvalidParameter(
            "phi", phi, f"is out of reach of N = {N} particles in a box of {box:g} (their union "
            f"covers between {lo_reach:.4g} and {hi_reach:.4g}); use a larger box")
    x, y, a = _draw(rng, N, box)
    check = partial(union_fraction, shape, box=box, vertices=opts.check_vertices)
    phi_x, err = check(x, y, a)
    info = {
        "method": "boolean-gibbs",
        "n_particles": N,
        "tolerance": tol,
        "n_proposals": 0,
        "n_moves": 0,
        "n_checks": 1,
        "n_drive_moves": 0,
        "n_entries": 0,
    }
    if tol - err <= 0:
        raise InvalidParameter(
            "tolerance", tol, f"is below the error {err:.2g} of the exact fraction; raise "
            "check_vertices or the tolerance"
        )
    if abs(phi_x - phi) <= tol - err:
        info.update(phi_error_bound=err, seconds=time.perf_counter() - t0, prior_draw=True)
        return Packing(shape, x, y, a, box=box, phi=phi_x, info=info)

    n_rows = max(1, int(round(box * opts.rows_per_d_eq / shape.d_eq)))
    cov = RowCoverage(xp, shape, box, n_rows, chord=_chord_function(shape, opts.chain_vertices))
    cov.build(x, y, a)
    X = xp.asarray(x)
    Y = xp.asarray(y)
    A = xp.asarray(a)
    E = cov.fraction()
    offset = phi_x - E
    w = opts.window * tol                       # the chain's final window
    w_mix = max(w, float(opts.mix_window))      # the mixing window (see the module docstring)
    box2 = box * box
    B = int(opts.batch)
    budget = int(opts.max_attempts)

    def update(i: int, half: float, greedy: bool, cap: int) -> bool:
        """Redraw particle i into ``|fraction - phi| <= half`` (Gibbs: first proposal that
        lands); ``greedy`` also keeps a proposal that brings the fraction closer."""
        nonlocal E
        rows0, a0, L0 = cov.remove(i)
        u_old = float(cov.own_area(rows0, a0, L0)[0])
        base = E - u_old / box2 + offset          # fraction without particle i
        cur = abs(E + offset - phi)
        tried = 0
        while tried < cap:
            if info["n_proposals"] >= budget:
                cov.insert(i, rows0[0], a0[0], L0[0])
                raise PackingError(
                    f"penetrable: {budget} proposals did not bring the fraction within "
                    f"{tol:g} of {phi:g}; raise max_attempts or the tolerance"
                )
            cx, cy, ca = _draw(rng, B, box)
            CX, CY, CA = xp.asarray(cx), xp.asarray(cy), xp.asarray(ca)
            rows, ac, Lc = cov.pose_chords(CX, CY, CA)
            u = cov.own_area(rows, ac, Lc)
            dist = xp.abs(base + u / box2 - phi)
            ok = (dist <= half) | (dist < cur) if greedy else dist <= half
            hit = int(xp.argmax(ok.astype(xp.int8)))
            if bool(ok[hit]):
                info["n_proposals"] += hit + 1
                cov.insert(i, rows[hit], ac[hit], Lc[hit])
                X[i], Y[i], A[i] = CX[hit], CY[hit], CA[hit]
                E = base - offset + float(u[hit]) / box2
                info["n_moves"] += 1
                return True
            info["n_proposals"] += B
            tried += B
        cov.insert(i, rows0[0], a0[0], L0[0])     # stay: still a symmetric (exact) kernel
        return False

    def dist_now() -> float:
        return abs(E + offset - phi)

    cap = int(opts.max_proposals_per_update)
    # 2. drive into the mixing window
    while dist_now() > w_mix:
        update(int(rng.integers(N)), w_mix, True, cap)
        info["n_drive_moves"] += 1
    # 3. Gibbs sweeps inside the mixing window
    n_updates = int(math.ceil(opts.sweeps * N))
    order = np.concatenate(
        [rng.permutation(N) for _ in range(max(1, -(-n_updates // N)))]
    )[:n_updates]
    for i in order:
        update(int(i), w_mix, False, cap)
    # 4. Gibbs entries of random particles into the final window, each followed by the check
    reach = 0.5 * shape.area / box2             # beyond this one move rarely suffices
    while True:
        while dist_now() > w:
            if dist_now() > reach:
                update(int(rng.integers(N)), w, True, cap)
                info["n_drive_moves"] += 1
            else:
                update(int(rng.integers(N)), w, False, max(B, cap // 4))
                info["n_entries"] += 1
        xh, yh, ah = (np.array(to_host(v)) for v in (X, Y, A))
        phi_x, err = check(xh, yh, ah)
        info["n_checks"] += 1
        E = cov.fraction()                       # resync the running sum (round-off only)
        info["chain_estimator_error"] = E + offset - phi_x
        if abs(phi_x - phi) <= tol - err:
            break
        if info["n_checks"] > opts.max_checks:
            raise PackingError(
                f"penetrable: {info['n_checks']} exact checks missed the window "
                f"{phi:g} +- {tol:g}; raise rows_per_d_eq or lower window"
            )
        offset = phi_x - E                       # re-anchor the chain on the exact value
    info.update(phi_error_bound=err, seconds=time.perf_counter() - t0, prior_draw=False)
    return Packing(shape, xh, yh, ah, box=box, phi=phi_x, info=info)
