"""Benchmark table of the packers on the paper's cases: ``python -m pipeline.packing.report``.

Every case is packed on the chosen backend, then checked independently with shapely:

- impenetrable: the largest overlap area over all pairs (periodic images included) of the
  exact polygons, or of the *circumscribed* 256-gons of curved shapes (which contain the true
  shapes, so the value bounds the true overlap from above);
- penetrable: the exact union fraction (polygons) or the rigorous bracket of inscribed and
  circumscribed 2048-gon unions (curved shapes).

Options: ``--only fig4,table5,...`` picks groups, ``--highest`` adds the highest-fraction
search, ``--json FILE`` writes the rows, ``--backend`` as in :func:`pipeline.packing.pack`, and
``--gpu-min-particles N`` overrides the packers' option (0: a GPU request packs every case
on the GPU; by default small packs run on the host, see ``info["dispatch"]``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from ..errors import InvalidParameter, PackingError
from ..order import psi6, psi6_local
from ..shapes import Disk, RegularPolygon, Shape, SuperEllipse
from . import pack
from .union import union_bracket, union_fraction

__all__ = ["cases", "run_case", "highest_fraction", "max_pair_overlap", "main"]


def max_pair_overlap(shape: Shape, x, y, angle, box: float, n: int = 256) -> float:
    """Largest pairwise overlap area (shapely; curved shapes by circumscribed n-gons)."""
    import shapely  # noqa: PLC0415

    mode = "area" if isinstance(shape, RegularPolygon) else "circumscribed"
    x, y, angle = (np.asarray(v, dtype=float) for v in (x, y, angle))
    P = shape.world_polygons(np.zeros_like(x), np.zeros_like(y), angle, n=n, mode=mode)
    reach = 2.0 * float(np.hypot(P[..., 0], P[..., 1]).max())
    worst = 0.0
    for i in range(len(x)):
        dx = x - x[i]
        dy = y - y[i]
        dx -= box * np.round(dx / box)
        dy -= box * np.round(dy / box)
        near = np.nonzero((np.hypot(dx, dy) < reach) & (np.arange(len(x)) > i))[0]
        if near.size:
            pj = shapely.polygons(P[near] + np.stack([dx[near], dy[near]], -1)[:, None, :])
            a = shapely.area(shapely.intersection(shapely.Polygon(P[i]), pj))
            worst = max(worst, float(a.max()))
    return worst


def cases():
    """``{group: [(label, shape, phi, packing, kwargs), ...]}`` of the paper's figures."""
    pent, sq = RegularPolygon(5), RegularPolygon(4)
    se15 = SuperEllipse(1.5, 1.5)
    se2 = SuperEllipse(1.0, 2.0)
    imp = "impenetrable"
    return {
        "fig4": [("pentagon", pent, 0.8, imp, {}), ("SE k1.5 m1.5", se15, 0.8, imp, {})],
        "fig7": [(f"SE k1 m2 phi {p:.1f}", se2, p, imp, {})
                 for p in (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8)],
        "fig8": ([(f"ellipse k{k:g}", SuperEllipse(float(k), 1.0), 0.5, imp, {})
                  for k in (1, 2, 3, 4, 5)]
                 + [(f"SE k1 m{m:g}", SuperEllipse(1.0, float(m)), 0.5, imp, {})
                    for m in (1.5, 2, 5, 10, 20, 50)]
                 + [(RegularPolygon(n).label, RegularPolygon(n), 0.5, imp, {})
                    for n in (3, 4, 5, 6)]
                 + [("disk", Disk(), 0.5, imp, {})]),
        "fig9": [("ellipse k2.28367 (square roundness)", SuperEllipse(2.283670, 1.0), 0.5, imp,
                  {})],
        "fig10": [("square phi 0.7", sq, 0.7, imp, {})],
        "sampled": [("pentagon phi 0.5 sampled 1e4", pent, 0.5, imp,
                     {"overlap": "sampled", "sample_points": 10_000, "box": 50.0})],
        "table5": [("square pen tol 1e-5", sq, 0.8, "penetrable", {"tolerance": 1e-5}),
                   ("SE k1.5 m1.5 pen tol 1e-5", se15, 0.8, "penetrable", {"tolerance": 1e-5}),
                   ("SE k1 m2 pen tol 1e-5", se2, 0.8, "penetrable", {"tolerance": 1e-5})],
    }


def run_case(label, shape, phi, packing, kw, seed=2022, backend="numpy", check=True):
    """Pack one case and check it; returns a row dict."""
    kw = dict(kw)
    box = kw.pop("box", 100.0)
    t, c = time.perf_counter(), time.process_time()
    p = pack(shape, phi, box=box, packing=packing, seed=seed, backend=backend, **kw)
    sec, cpu = time.perf_counter() - t, time.process_time() - c
    row = {"case": label, "packing": packing, "N": p.n_particles, "phi_target": phi,
           "phi": p.phi, "seconds": sec, "cpu_seconds": cpu, "backend": p.info.get("backend")}
    if packing == "impenetrable":
        row.update(steps=p.info["steps"], psi6=psi6(p), psi6_local=psi6_local(p),
                   min_gap=p.info["min_gap"], switch=p.info.get("normal_switch_step"))
        if check:
            row["max_overlap"] = max_pair_overlap(shape, p.x, p.y, p.angle, box) / shape.area
    else:
        row.update(proposals=p.info["n_proposals"], checks=p.info["n_checks"],
                   error_bound=p.info["phi_error_bound"])
        if check:
            if isinstance(shape, RegularPolygon):
                lo = hi = union_fraction(shape, p.x, p.y, p.angle, box)[0]
            else:
                lo, hi = union_bracket(shape, p.x, p.y, p.angle, box, vertices=2048)
            row["exact_lo"], row["exact_hi"] = lo, hi
            row["in_window"] = bool(phi - kw["tolerance"] <= lo and hi <= phi + kw["tolerance"])
    return row


def highest_fraction(shape: Shape, start=0.80, step=0.02, box=100.0, max_steps=20_000,
                     seed=2022, backend="numpy"):
    """Raise phi by ``step`` from ``start`` until the DEM fails within ``max_steps`` (or, if
    ``start`` already fails, lower it until it succeeds).

    Returns the rows of every attempt (``ok`` False for the failing ones).
    """
    def attempt(phi):
        t, c = time.perf_counter(), time.process_time()
        try:
            p = pack(shape, phi, box=box, packing="impenetrable", seed=seed, backend=backend,
                     max_steps=max_steps, patience=max_steps // 4)
            return {"case": shape.label, "phi": p.phi, "N": p.n_particles, "ok": True,
                    "steps": p.info["steps"], "seconds": time.perf_counter() - t,
                    "cpu_seconds": time.process_time() - c, "psi6": psi6(p),
                    "psi6_local": psi6_local(p), "switch": p.info.get("normal_switch_step")}
        except (PackingError, InvalidParameter) as e:
            return {"case": shape.label, "phi": phi, "ok": False,
                    "seconds": time.perf_counter() - t, "cpu_seconds": time.process_time() - c,
                    "error": str(e)[:90]}

    rows = []
    phi = start
    first = attempt(phi)
    rows.append(first)
    direction = 1 if first["ok"] else -1
    while 0.05 < phi < 0.999:
        phi = round(phi + direction * step, 10)
        r = attempt(phi)
        rows.append(r)
        if r["ok"] != first["ok"]:
            break
    return rows


def _fmt(v):
    if isinstance(v, float):
        if math.isinf(v) or math.isnan(v):
            return str(v)
        return f"{v:.4g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.2e}"
    return str(v)


def _table(rows, keys):
    out = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    precise = {"phi", "exact_lo", "exact_hi"}
    for r in rows:
        cells = [f"{r[k]:.7f}" if k in precise and isinstance(r.get(k), float)
                 else _fmt(r.get(k, "")) for k in keys]
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pipeline.packing.report")
    ap.add_argument("--only", default="fig4,fig7,fig8,fig9,fig10,sampled,table5")
    ap.add_argument("--highest", action="store_true")
    ap.add_argument("--backend", default="numpy")
    ap.add_argument("--no-check", action="store_true")
    ap.add_argument("--json", default=None)
    ap.add_argument("--gpu-min-particles", type=int, default=None,
                    help="passed to pack (0: a GPU request packs every case on the GPU)")
    args = ap.parse_args(argv)
    groups = cases()
    rows = []
    for g in args.only.split(","):
        for c in groups[g]:
            if args.gpu_min_particles is not None:
                c = (*c[:4], {**c[4], "gpu_min_particles": args.gpu_min_particles})
            r = run_case(*c, backend=args.backend, check=not args.no_check)
            r["group"] = g
            rows.append(r)
            print(json.dumps(r), file=sys.stderr, flush=True)
    imp = [r for r in rows if r["packing"] == "impenetrable"]
    pen = [r for r in rows if r["packing"] == "penetrable"]
    if imp:
        print(_table(imp, ["group", "case", "N", "phi", "backend", "steps", "seconds",
                           "cpu_seconds", "switch", "psi6", "psi6_local", "min_gap",
                           "max_overlap"]))
    if pen:
        print()
        print(_table(pen, ["case", "N", "phi", "backend", "seconds", "cpu_seconds", "proposals",
                           "checks", "error_bound", "exact_lo", "exact_hi", "in_window"]))
    high = []
    if args.highest:
        for shape in (Disk(), RegularPolygon(3), RegularPolygon(4), RegularPolygon(5),
                      RegularPolygon(6), SuperEllipse(1.5, 1.5), SuperEllipse(1.0, 2.0),
                      SuperEllipse(3.0, 1.0)):
            for r in highest_fraction(shape, backend=args.backend):
                high.append(r)
                print(json.dumps(r), file=sys.stderr, flush=True)
        print()
        print(_table(high, ["case", "phi", "N", "ok", "steps", "seconds", "cpu_seconds", "psi6",
                            "psi6_local", "error"]))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"cases": rows, "highest": high}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
