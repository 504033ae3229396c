"""Outputs of a bench run: one CSV and one PNG (run time against error, log-log) per
benchmark, an ``all.csv``, a Markdown summary, and the compact table printed at the end."""

from __future__ import annotations

import csv
import math
from pathlib import Path

__all__ = ["write_csv", "read_csv", "write_png", "format_table", "write_markdown", "met"]

COLUMNS = ["benchmark", "method", "setting", "seconds", "error", "error_kind", "reference",
           "target_seconds", "target_error", "met", "paper_seconds", "device", "backend",
           "note"]


def met(r: dict) -> str:
    """``yes``/``no`` for rows with a target, empty otherwise."""
    ts = r.get("target_seconds", math.nan)
    if not r.get("headline") or ts is None or not math.isfinite(ts):
        return ""
    if not math.isfinite(r.get("seconds", math.nan)):
        return "no"
    ok = r["seconds"] <= ts
    te = r.get("target_error", math.nan)
    if te is not None and math.isfinite(te):
        ok = ok and math.isfinite(r["error"]) and r["error"] <= te
    return "yes" if ok else "no"


def _cell(v):
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.6g}"
    return "" if v is None else str(v)


def write_csv(path: Path, rows: list[dict]) -> Path:
    """All rows with the fixed columns first, then any extra keys."""
    extra = sorted({k for r in rows for k in r} - set(COLUMNS) - {"headline"})
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS + extra)
        for r in rows:
            r = {**r, "met": met(r)}
            w.writerow([_cell(r.get(k)) for k in COLUMNS + extra])
    return path


def _series(r: dict) -> str:
    """Plot series of a row: the method, the configuration (text before ':') and the
    variant (offset means, tiling), so that one line joins comparable settings only."""
    key = r["method"]
    setting = str(r.get("setting", ""))
    if ":" in setting:
        key += f" ({setting.split(':')[0]})"
    for word in ("offset", "tiled", "gon contact"):
        if word in setting:
            key += f", {word}"
    return key


def write_png(path: Path, name: str, rows: list[dict], device: str) -> Path | None:
    """Run time against error, log-log, one series per method; targets as dashed lines."""
    try:
        import matplotlib  # noqa: PLC0415

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt  # noqa: PLC0415
    except ImportError:
        return None
    pts = [r for r in rows if math.isfinite(r.get("seconds", math.nan))
           and math.isfinite(r.get("error", math.nan))]
    if not pts:
        return None
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    floor = 1e-12
    series = {}
    for r in pts:
        series.setdefault(_series(r), []).append(r)
    for m, sel in series.items():
        sel = sorted(sel, key=lambda r: r["seconds"])
        xs = [max(r["error"], floor) for r in sel]
        ys = [r["seconds"] for r in sel]
        style = "x--" if "extrapolated" in m else "o-"
        ax.plot(xs, ys, style, label=m, alpha=0.85)
    for r in pts:
        if r.get("headline"):
            ax.plot([max(r["error"], floor)], [r["seconds"]], "k*", ms=12)
        ts, te = r.get("target_seconds", math.nan), r.get("target_error", math.nan)
        if r.get("headline") and ts is not None and math.isfinite(ts):
            ax.axhline(ts, color="tab:red", ls=":", lw=1)
            if te is not None and math.isfinite(te) and te > 0:
                ax.axvline(te, color="tab:red", ls=":", lw=1)
        ps = r.get("paper_seconds", math.nan)
        if ps is not None and math.isfinite(ps):
            ax.plot([max(r["error"], floor)], [ps], "s", mfc="none", color="gray")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"error ({pts[0]['error_kind']})")
    ax.set_ylabel("seconds (median)")
    ax.set_title(f"{name} - {device[:70]}", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, title="star: headline; squares: paper; dotted: target",
              title_fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _short(v, fmt="{:.3g}"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return fmt.format(v)


def format_table(rows: list[dict], device: str, headline_only: bool = False) -> str:
    """A fixed-width table: benchmark, method, setting, median s, error, target, met."""
    sel = [r for r in rows if r.get("headline")] if headline_only else rows
    lines = [f"device: {device}"]
    head = f"{'benchmark':<13} {'method':<24} {'setting':<58} {'median s':>9} " \
           f"{'error':>9} {'target s':>9} {'met':>4}"
    lines += [head, "-" * len(head)]
    for r in sel:
        lines.append(f"{r['benchmark']:<13.13} {r['method']:<24.24} {r['setting']:<58.58} "
                     f"{_short(r['seconds']):>9} {_short(r['error'], '{:.2e}'):>9} "
                     f"{_short(r.get('target_seconds')):>9} {met(r):>4}")
    return "\n".join(lines)


def write_markdown(path: Path, rows: list[dict], device: str) -> Path:
    """The rows as a Markdown table (for BENCHMARKS.md)."""
    out = [f"Device: {device}", "",
           "| benchmark | method | setting | median s | error | error of | target s | met | "
           "paper s | note |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append("| " + " | ".join([
            r["benchmark"], r["method"], r["setting"], _short(r["seconds"]),
            _short(r["error"], "{:.2e}"), r.get("error_kind", ""),
            _short(r.get("target_seconds")), met(r), _short(r.get("paper_seconds")),
            str(r.get("note", "") or "")]) + " |")
    Path(path).write_text("\n".join(out) + "\n")
    return Path(path)


def read_csv(path) -> list[dict]:
    """Rows of an ``all.csv`` back as dicts with floats (for :func:`format_table`)."""
    out = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            for k in ("seconds", "error", "target_seconds", "target_error", "paper_seconds"):
                try:
                    r[k] = float(r[k]) if r.get(k) not in (None, "") else math.nan
                except ValueError:
                    r[k] = math.nan
            r["headline"] = r.get("met") in ("yes", "no")
            out.append(r)
    return out


if __name__ == "__main__":  # python -m pipeline.bench.report DIR: the tables of a run
    import sys

    rows = read_csv(Path(sys.argv[1]) / "all.csv")
    device = rows[0]["device"] if rows else "?"
    print(format_table(rows, device))
    print("\ntargets:")
    print(format_table(rows, device, headline_only=True))
