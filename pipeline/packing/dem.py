"""Impenetrable packings by the paper's discrete-element relaxation (§2.1, Table 2, eqs. 1-13).

``N = round(phi box^2 / A)`` particles start from independent uniform poses (heavily
overlapping at high phi, the paper's Fig. 4b) and move under the contact forces until no pair
overlaps. Per step:

1. **Broad phase**: a Verlet list of pairs closer than ``2 R_f + skin`` (``R_f`` the contact
   shape's circumradius), rebuilt by the periodic cell list of :mod:`.contacts` whenever a
   particle has moved ``skin / 2``.
2. **Narrow phase** (``overlap``): ``exact`` intersects the contact polygons (exact vertices of
   regular polygons, the area-preserving ``polygon_vertices``-gon of curved shapes) with
   :func:`~.contacts.slab_overlap`, pairs bucketed by how many edges meet the contact slab;
   ``sampled`` is the paper's grid of ``sample_points`` points per pair (:mod:`.sampled`).
3. **Forces** (Table 2, eqs. 5-9), with ``n`` the unit vector from i to j through the overlap
   centroid ``p_c`` and ``v_ij`` the velocity of j's material point at ``p_c`` relative to i's
   (eq. 6): normal ``F_n = (-k_n sqrt(2 S_o / pi) + gamma_n v_ij.n) n`` on i, never
   attractive; tangential ``F_t = (k_t dt + gamma_t) v_t`` (eqs. 8-9, ``v_t`` the tangential
   part of ``v_ij``) capped at ``mu |F_n|`` (Coulomb); ``j`` gets the opposite force; torques
   ``R_c x F`` about each centre with ``R_c = p_c - centre``. The signs are the dissipative
   reading of Table 2 (damping opposes the relative velocity; the printed signs depend on
   the orientation convention of ``n_ij`` and ``v_ij``).
4. **Leapfrog Verlet** (eqs. 10-13) for the centres and angles; periodic wrap.

**Stopping, on the true shapes.** The contact shape is the particle scaled about its centre
by ``1 + margin`` (curved shapes: their polygon scaled further until it contains the true
curve, checked exactly on the support function at the polygon's edge normals). So when the
contact polygons of a pair are disjoint the true particles are disjoint by a gap of about
``margin`` times their size; and every ``check_every`` steps the pairs whose contact shapes
still overlap are tested on the true shapes (separating-axis theorem on the exact vertices,
a support-function separating direction for super-ellipses). The relaxation stops at the
first step where no pair of true shapes overlaps, after a final test of every pair closer
than two circumradii. Budget exhaustion (``max_steps``), divergence (non-finite state) or a
jammed state (no progress of the total overlap over ``patience`` steps) raise
:class:`~pipeline.errors.PackingError`; an overlapping pack is never returned.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..backend import segment_sum, to_host
from ..configuration import Packing
from ..errors import InvalidParameter, PackingError
from ..options import ImpenetrableOptions
from ..shapes import RegularPolygon, Shape
from .contacts import (
    best_axis,
    min_image,
    neighbor_pairs,
    normal_angles,
    polygons_separated,
    slab_overlap,
    superellipses_separated,
    windowed_overlap,
)
from .limits import max_fraction
from .sampled import sampled_overlap

__all__ = ["ContactModel", "contact_model", "pack_impenetrable", "true_overlaps"]


@dataclass(frozen=True)
class ContactModel:
    """Resolved DEM parameters (all in box units, unit time, mass = density x area).

    Attributes
    ----------
    poly : ndarray (V, 2)
        Contact polygon in the particle frame (``exact``), counter-clockwise.
    scale : float
        Contact shape = true shape scaled by ``scale`` (``sampled``; for ``exact`` the
        polygon already includes it).
    radius : float
        Circumradius of the contact shape.
    ring_area : float
        Area of (contact shape minus true shape): a pair whose contact overlap exceeds twice
        this certainly overlaps on the true shapes.
    alpha : ndarray (V,)
        Outward normal angles of the polygon's edges (unwrapped, increasing).
    sigma : float
        The contact polygon lies inside ``sigma`` times the true shape (for slab bounds
        from the true support function).
    mass, inertia : float
        Particle mass and moment of inertia about its centre.
    k_n, k_t, gamma_n, gamma_t, mu, dt : float
    drag : float
        Background drag rate (1 / time): every velocity decays as ``exp(-drag t)``.
    """

    poly: np.ndarray
    scale: float
    radius: float
    ring_area: float
    sigma: float
    alpha: np.ndarray
    mass: float
    inertia: float
    k_n: float
    k_t: float
    gamma_n: float
    gamma_t: float
    mu: float
    dt: float
    drag: float = 0.0


def _polar_moment(poly: np.ndarray) -> float:
    """Polar second moment of area of a CCW polygon about the origin."""
    x, y = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cr = x * y1 - x1 * y
    return float(np.sum(cr * (x * x + x * x1 + x1 * x1 + y * y + y * y1 + y1 * y1)) / 12.0)


def containment_scale(shape: Shape, poly: np.ndarray) -> float:
    """Smallest ``s`` with the true shape inside ``s * poly``: ``max_e h(n_e) / c_e`` over the
    polygon's edges (outward unit normal ``n_e``, offset ``c_e``), exact by the support
    function (a convex set lies in a polygon iff it lies in each edge's half-plane)."""
    e = np.roll(poly, -1, axis=0) - poly
    n = np.stack([e[:, 1], -e[:, 0]], axis=1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    c = (n * poly).sum(axis=1)
    h = shape.support_local(np, n[:, 0], n[:, 1])
    return float(max(1.0, np.max(h / c)))


def shape_gauge(shape: Shape, pts: np.ndarray) -> np.ndarray:
    """Gauge ``g(p) = min{s : p in s K}`` of local points (P, 2) for a super-ellipse."""
    u = np.abs(pts[:, 0]) / shape.a
    v = np.abs(pts[:, 1]) / shape.b
    M = np.maximum(u, v)
    p = 2.0 * shape.m
    return M * ((u / M) ** p + (v / M) ** p) ** (1.0 / p)


def contact_model(shape: Shape, opts: ImpenetrableOptions) -> ContactModel:
    """Contact shape, mass properties and time step from the options."""
    exact_vertices = isinstance(shape, RegularPolygon)
    if exact_vertices:
        base = shape.polygon()
        contain = 1.0
    else:
        base = shape.polygon(opts.polygon_vertices, "area")
        contain = containment_scale(shape, base)
    scale = 1.0 + float(opts.margin)
    poly = base * (contain * scale)
    mass = opts.density * shape.area
    fine = base if exact_vertices else shape.polygon(512, "area")
    inertia = opts.density * _polar_moment(fine)
    area_poly = 0.5 * float(np.sum(poly[:, 0] * np.roll(poly[:, 1], -1)
                                   - np.roll(poly[:, 0], -1) * poly[:, 1]))
    ring = area_poly - shape.area if opts.overlap == "exact" else (scale**2 - 1.0) * shape.area
    radius = float(np.hypot(poly[:, 0], poly[:, 1]).max()) if opts.overlap == "exact" else (
        scale * shape.circumradius)
    m_red = 0.5 * mass
    crit = 2.0 * math.sqrt(opts.k_n * m_red)
    gamma_n = opts.gamma_n if opts.gamma_n is not None else opts.damping * crit
    gamma_t = opts.gamma_t if opts.gamma_t is not None else 0.5 * gamma_n
    period = 2.0 * math.pi * math.sqrt(m_red / opts.k_n)      # of a linear normal contact
    dt = opts.dt if opts.dt is not None else opts.dt_fraction * period
    sigma = 1.0 if exact_vertices else float(shape_gauge(shape, poly).max())
    return ContactModel(poly=poly, scale=scale, radius=radius, ring_area=max(ring, 0.0),
                        sigma=sigma * (1.0 + 1e-12), alpha=normal_angles(poly),
                        mass=mass, inertia=inertia, k_n=float(opts.k_n), k_t=float(opts.k_t),
                        gamma_n=float(gamma_n), gamma_t=float(gamma_t), mu=float(opts.mu),
                        dt=float(dt), drag=float(opts.drag) / period)


def _exact_overlaps(xp, shape, model: ContactModel, ai, aj, dx, dy, dev=None):
    """Contact overlap area, centroid (relative to i) and area gradient of candidate pairs.

    Polygons with few sides use the full polygons (one call); curved shapes first find a thin
    slab from the support function (:func:`~.contacts.best_axis`), drop the pairs it shows
    apart and grow the edge window (4, 8, ... V) only for the pairs that need it.

    Returns
    -------
    area, cx, cy, gx, gy : arrays (B,)
    """
    poly, alpha = dev if dev is not None else (xp.asarray(model.poly), xp.asarray(model.alpha))
    V = model.poly.shape[0]
    B = int(ai.shape[0])
    if V <= 8 or B == 0:
        return slab_overlap(xp, poly, ai, aj, dx, dy, V)
    out = [xp.zeros(B, dtype=xp.float64) for _ in range(5)]
    axis = best_axis(xp, shape, model.sigma, ai, aj, dx, dy)
    todo = xp.nonzero(axis[2] < axis[3])[0]      # the others are apart
    W = 4
    while todo.shape[0]:
        sub = tuple(v[todo] for v in axis)
        *vals, ok = windowed_overlap(xp, poly, alpha, ai[todo], aj[todo], dx[todo], dy[todo],
                                     sub, W)
        done = todo[ok]
        for o, v in zip(out, vals, strict=True):
            o[done] = v[ok]
        if W >= V:
            break
        todo = todo[~ok]
        W *= 2
    return tuple(out)


def _true_separated(xp, shape: Shape, ai, aj, dx, dy):
    """Certified separation of the true shapes of pairs (see :mod:`.contacts`)."""
    if isinstance(shape, RegularPolygon):
        return polygons_separated(xp, xp.asarray(shape.polygon()), ai, aj, dx, dy)
    return superellipses_separated(xp, shape, ai, aj, dx, dy)


def true_overlaps(xp, shape: Shape, x, y, angle, box: float):
    """Pairs of true shapes that are not certified disjoint, and the smallest gap.

    Returns
    -------
    n_overlapping : int
    min_gap : float
        Smallest certified gap over pairs closer than 2.2 circumradii (inf if none).
    """
    X, Y, A = (xp.asarray(np.asarray(v, dtype=np.float64)) for v in (x, y, angle))
    # a little beyond contact (2.2 R) so that the smallest gap of touching pairs is reported
    i, j, dx, dy = neighbor_pairs(xp, X, Y, box, 2.2 * shape.circumradius)
    if i.shape[0] == 0:
        return 0, math.inf
    sep, gap = _true_separated(xp, shape, A[i], A[j], dx, dy)
    return int((~sep).sum()), float(gap.min())


def check_request(shape: Shape, phi: float, box: float, opts: ImpenetrableOptions):
    """Refuse a request the DEM cannot meet, before any work (also run by the study
    validator, so such a study fails with exit code 2 instead of failing its cases).

    Returns
    -------
    N : int
        Particles.
    model : ContactModel

    Raises
    ------
    InvalidParameter
        ``phi`` gives no particle, or reaches the densest packing of the shape
        (:func:`~.limits.max_fraction`); ``box`` is too small for the cell list.
    """
    N = dem_count(shape, phi, box)
    if N < 1:
        raise InvalidParameter("phi", phi, f"gives N = 0 particles in a box of {box:g}")
    limit = max_fraction(shape)
    got = N * shape.area / box**2
    if got >= limit:
        why = "exceeds" if phi >= limit else (
            f"gives N = {N} particles in a box of {box:g}, a fraction of {got:.4f}, which "
            "reaches")
        raise InvalidParameter(
            "phi", phi, f"{why} {limit:.4f}, the densest packing of {shape.label} "
            "(see pipeline.packing.limits)")
    model = contact_model(shape, opts)
    if 2.0 * model.radius + opts.skin >= 0.5 * box:
        raise InvalidParameter("box", box, f"must exceed {2 * (2 * model.radius + opts.skin):.4g}"
                               " (twice the contact cutoff plus skin) for the DEM")
    return N, model


def dem_count(shape: Shape, phi: float, box: float) -> int:
    """Particles of an impenetrable pack, ``N = round(phi box^2 / A)``."""
    return int(round(phi * box**2 / shape.area))


def pack_impenetrable(shape: Shape, phi: float, box: float, rng: np.random.Generator, xp,
                      opts: ImpenetrableOptions) -> Packing:
    """Relax random overlapping poses with the paper's DEM until no pair overlaps.

    Parameters
    ----------
    shape : Shape
    phi : float
        Target fraction; ``N = round(phi box^2 / A)``.
    box : float
    rng : numpy.random.Generator
        Host generator (initial poses); the relaxation is deterministic.
    xp : module
    opts : ImpenetrableOptions

    Returns
    -------
    Packing
        ``phi = N A / box^2`` (exact: no overlaps); ``info`` holds ``steps``, ``seconds``,
        ``dt``, ``n_contacts`` (contact-shape overlaps at the end), ``min_gap`` (smallest
        certified gap of the true shapes), ``max_residual_overlap`` (0: certified) and the
        contact model.
    """
    t0 = time.perf_counter()
    N, model = check_request(shape, phi, box, opts)
    u = rng.random((N, 3))
    x = xp.asarray(u[:, 0] * box)
    y = xp.asarray(u[:, 1] * box)
    th = xp.asarray(u[:, 2] * 2.0 * math.pi)
    vx = xp.zeros(N)
    vy = xp.zeros(N)
    om = xp.zeros(N)
    dt = model.dt
    decay = math.exp(-model.drag * dt)     # background drag (opts.drag), integrated exactly
    exact = opts.overlap == "exact"
    dev = (xp.asarray(model.poly), xp.asarray(model.alpha))   # copied to the device once
    area_normal = opts.normal == "area" and exact
    can_switch = opts.normal == "auto" and exact
    cut = 2.0 * model.radius
    skin = float(opts.skin)
    list_cut = cut + skin
    ref_x = ref_y = None
    pi_ = pj_ = None
    best_total = half_total = math.inf
    best_step = half_step = 0
    step = 0
    info = {"method": f"dem-{opts.overlap}", "n_particles": N, "dt": dt,
            "k_n": model.k_n, "gamma_n": model.gamma_n, "gamma_t": model.gamma_t,
            "k_t": model.k_t, "mu": model.mu, "drag": model.drag, "mass": model.mass,
            "inertia": model.inertia,
            "margin": float(model.scale - 1.0) if not exact else float(
                np.hypot(model.poly[:, 0], model.poly[:, 1]).max() / shape.circumradius - 1.0),
            "list_builds": 0, "normal": opts.normal if exact else "centres",
            "normal_switch_step": None}
    while True:
        # --- broad phase: Verlet list ----------------------------------------------------
        # largest move since the list was built (the "+ 0 * max|omega|" makes a non-finite
        # spin show up in the same device sync)
        disp = 0.0 if ref_x is None else float(xp.maximum(
            xp.abs(min_image(xp, x - ref_x, box)), xp.abs(min_image(xp, y - ref_y, box))
        ).max() + xp.abs(om).max() * 0.0)
        if not math.isfinite(disp) or disp > 0.5 * skin + model.radius:
            # a move of more than a particle radius within one list period (a list lasts
            # while moves stay below skin / 2): the explicit integration is unstable
            err = PackingError(
                f"impenetrable DEM diverged at step {step} (a particle moved {disp:.3g} in "
                f"one step, or the state is non-finite): the time step dt = {dt:.3g} is "
                "beyond the stability limit; lower dt or dt_fraction")
            err.poses, err.steps = None, step
            raise err
        if ref_x is None or disp > 0.5 * skin / math.sqrt(2.0):
            pi_, pj_, _, _ = neighbor_pairs(xp, x, y, box, list_cut)
            ref_x, ref_y = x.copy(), y.copy()
            info["list_builds"] += 1
        dx = min_image(xp, x[pj_] - x[pi_], box)
        dy = min_image(xp, y[pj_] - y[pi_], box)
        near = xp.nonzero(dx * dx + dy * dy < cut * cut)[0]
        i, j, dx, dy = pi_[near], pj_[near], dx[near], dy[near]
        ai, aj = th[i], th[j]
        # --- narrow phase ----------------------------------------------------------------
        if exact:
            S, cx, cy, gx, gy = _exact_overlaps(xp, shape, model, ai, aj, dx, dy, dev)
        else:
            S, cx, cy = _sampled_overlaps(xp, shape, model, ai, aj, dx, dy, opts.sample_points)
            gx, gy = dx, dy                       # no boundary: the centre line
        hit = xp.nonzero(S > 0)[0]
        n_hit = int(hit.shape[0])
        total = float(S.sum())
        # --- stopping on the true shapes ------------------------------------------------
        done = n_hit == 0
        if not done and step % opts.check_every == 0 and float(S.max()) < 2.0 * model.ring_area:
            sep, _ = _true_separated(xp, shape, ai[hit], aj[hit], dx[hit], dy[hit])
            done = bool(sep.all())
        if done:
            xh, yh, th_h = (np.array(to_host(v)) for v in (x, y, th))
            n_bad, gap = true_overlaps(xp, shape, xh, yh, th_h, box)
            if n_bad == 0:
                info.update(steps=step, seconds=time.perf_counter() - t0, n_contacts=n_hit,
                            min_gap=gap, max_residual_overlap=0.0, contact_overlap=total)
                return Packing(shape, xh, yh, th_h, box=box, phi=N * shape.area / box**2,
                               info=info)
        failure = None
        if not math.isfinite(total):
            failure = (f"impenetrable DEM diverged at step {step} (non-finite overlap); "
                       f"lower dt (now {dt:.3g}) or k_n")
        elif total < best_total * (1.0 - 1e-3):
            best_total, best_step = total, step
        if failure is None and can_switch:
            if total < 0.5 * half_total:
                half_total, half_step = total, step
            elif step - half_step > opts.switch_after:
                # the paper's centre-line normal has stalled (the overlap did not halve in
                # switch_after steps; typically elongated particles side by side, pushed along
                # their length): continue with the area-gradient normal
                can_switch, area_normal = False, True
                best_total, best_step = total, step
                info["normal_switch_step"] = step
        if failure is None and step - best_step > opts.patience:
            failure = (f"impenetrable DEM jammed: the total overlap ({total:.3g}, {n_hit} "
                       f"pairs) has not decreased for {opts.patience} steps at phi = {phi:g} "
                       f"({shape.label}); lower phi, or raise patience / max_steps")
        if failure is None and step >= opts.max_steps:
            failure = (f"impenetrable DEM: {n_hit} pairs still overlap after max_steps = "
                       f"{opts.max_steps} at phi = {phi:g} ({shape.label}); raise max_steps "
                       "or lower phi")
        if failure is not None:
            err = PackingError(failure)
            # the last state, for diagnosis (never a result: it overlaps)
            err.poses = tuple(np.array(to_host(v)) for v in (x, y, th))
            err.steps = step
            raise err
        # --- forces (Table 2) ------------------------------------------------------------
        nvx, nvy = (gx[hit], gy[hit]) if area_normal else (dx[hit], dy[hit])
        fx, fy, tq = _forces(xp, model, i[hit], j[hit], dx[hit], dy[hit], S[hit], cx[hit],
                             cy[hit], nvx, nvy, vx, vy, om, N)
        # --- leapfrog (eqs. 10-13) -------------------------------------------------------
        vx = (vx + fx * (dt / model.mass)) * decay
        vy = (vy + fy * (dt / model.mass)) * decay
        om = (om + tq * (dt / model.inertia)) * decay
        x = xp.mod(x + vx * dt, box)
        y = xp.mod(y + vy * dt, box)
        th = th + om * dt
        step += 1


def _sampled_overlaps(xp, shape, model, ai, aj, dx, dy, sample_points):
    """Paper's sampled overlap for the pairs whose contact shapes are not certified apart."""
    B = int(ai.shape[0])
    S = xp.zeros(B, dtype=xp.float64)
    cx = xp.zeros(B, dtype=xp.float64)
    cy = xp.zeros(B, dtype=xp.float64)
    if B == 0:
        return S, cx, cy
    s = model.scale
    # contact shapes are the true shapes scaled by s: separation of (s K_i, s K_j) at offset d
    # is separation of (K_i, K_j) at offset d / s
    sep, _ = _true_separated(xp, shape, ai, aj, dx / s, dy / s)
    cand = xp.nonzero(~sep)[0]
    if cand.shape[0]:
        a, x_, y_ = sampled_overlap(xp, shape, s, ai[cand], aj[cand], dx[cand], dy[cand],
                                    sample_points)
        S[cand], cx[cand], cy[cand] = a, x_, y_
    return S, cx, cy


def _forces(xp, m: ContactModel, i, j, dx, dy, S, cx, cy, nvx, nvy, vx, vy, om, N):
    """Forces and torques of Table 2 / eqs. (5)-(9), summed per particle.

    ``(nvx, nvy)`` is the (unnormalized) contact normal from i to j: the centre line ``d``
    (the paper) or the area gradient.

    Returns
    -------
    fx, fy, tq : arrays (N,)
    """
    if i.shape[0] == 0:
        z = xp.zeros(N)
        return z, z.copy(), z.copy()
    norm = xp.sqrt(nvx * nvx + nvy * nvy)
    good = norm > 0
    safe = xp.where(good, norm, 1.0)
    dist = xp.sqrt(dx * dx + dy * dy)
    dsafe = xp.where(dist > 0, dist, 1.0)
    # a degenerate normal (coincident centres, or no boundary piece) falls back to the centre
    # line, and to x for coincident centres
    nx = xp.where(good, nvx / safe, xp.where(dist > 0, dx / dsafe, 1.0))
    ny = xp.where(good, nvy / safe, xp.where(dist > 0, dy / dsafe, 0.0))
    rix, riy = cx, cy                      # R_c,i: contact point from i's centre
    rjx, rjy = cx - dx, cy - dy            # R_c,j
    # eq. (6): velocity of j's material point at p_c relative to i's
    vrx = (vx[j] - om[j] * rjy) - (vx[i] - om[i] * riy)
    vry = (vy[j] + om[j] * rjx) - (vy[i] + om[i] * rix)
    vn = vrx * nx + vry * ny
    tx, ty = vrx - vn * nx, vry - vn * ny
    # eqs. (5), (7): elastic + damping along n (on i), never attractive
    fn = xp.minimum(-m.k_n * xp.sqrt(2.0 * S / math.pi) + m.gamma_n * vn, 0.0)
    # eqs. (8), (9) with the Coulomb cap
    ct = m.k_t * m.dt + m.gamma_t
    ftx, fty = ct * tx, ct * ty
    ft = xp.sqrt(ftx * ftx + fty * fty)
    cap = m.mu * xp.abs(fn)
    k = xp.where(ft > cap, cap / xp.where(ft > 0, ft, 1.0), 1.0)
    Fx = fn * nx + k * ftx
    Fy = fn * ny + k * fty
    ti = rix * Fy - riy * Fx               # R_c,i x F on i
    tj = -(rjx * Fy - rjy * Fx)            # R_c,j x (-F) on j
    # one grouped sum for the three sums, in a fixed order: a GPU's atomic adds would make
    # the run irreproducible from its seed (segment_sum)
    ids = xp.concatenate([i, j, i + N, j + N, i + 2 * N, j + 2 * N])
    w = xp.concatenate([Fx, -Fx, Fy, -Fy, ti, tj])
    out = segment_sum(xp, ids, w, 3 * N)
    return out[:N], out[N:2 * N], out[2 * N:3 * N]
