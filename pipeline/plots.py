"""PNG figures of a study store, after the paper's Figs 4/5, 7, 8, 9 and 10.

Every figure is made for each group the store holds, so any study gets its figures:

======================================  ===================================================
file                                    content (paper figure)
======================================  ===================================================
``packing_<shape>.png``                 one configuration per packing and phi, periodic
                                        images drawn (Figs 4c, 5b, 7a-b)
``s2_phi_<shape>.png``                  S2(r) per phi, a panel per packing (Figs 7c-d)
``s2_shapes_<packing>_phi<phi>.png``    S2(r) per shape: ellipses by kappa, super-ellipses
                                        of kappa 1 by m, polygons with the disk (Fig 8)
``s2_roundness_<r>_phi<phi>.png``       shapes of equal roundness, a panel per packing
                                        (Fig 9: square and ellipse kappa = 2.283670)
``s3_<shape>_<packing>_phi<phi>.png``   S3(r1, r2) maps, a panel per theta (Fig 10)
``s2_sweep_<shape>_<packing>_phi<phi>`` S2(r) of each value of the swept options of a
                                        packing (``impenetrable: {drag: [0, 0.6]}``)
======================================  ===================================================

Curves are means over the done replicates. With swept options, the figures other than
``s2_sweep_*`` show the first value of each (the study file's first). Figures are drawn on
the Agg canvas directly (``matplotlib.figure.Figure``), so no global pyplot state or
backend switch is involved.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .shapes import make_shape
from .summary import case_table

__all__ = ["make_figures", "draw_packing"]


def _slug(text: str) -> str:
    """File-name form of a label: ``superellipse k=1.5 m=2`` -> ``superellipse_k1.5_m2``."""
    return re.sub(r"[^A-Za-z0-9._]+", "-", text.replace("=", "").replace(" ", "_")).strip("-")


def _grid(rows: int, cols: int, width: float, height: float):
    """A Figure on the Agg canvas with a rows x cols grid of axes (sizes per panel, inch)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415
    from matplotlib.figure import Figure  # noqa: PLC0415

    fig = Figure(figsize=(width * cols, height * rows), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, cols, squeeze=False)


def _figure(n_panels: int, width: float = 4.2, height: float = 3.6):
    fig, axes = _grid(1, n_panels, width, height)
    return fig, list(axes[0])


def _save(fig, out: Path, name: str, written: list) -> None:
    path = out / f"{_slug(name)}.png"
    fig.savefig(path, dpi=110)
    written.append(str(path))


def _shape_of(row, d_eq):
    params = {"polygon": {"sides": row["sides"]}, "disk": {}}.get(
        row["family"], {"kappa": row["kappa"], "m": row["m"]})
    return make_shape(row["family"], d_eq=d_eq, **params)


def draw_packing(ax, shape, x, y, angle, box: float, color: str = "0.45",
                 outlines: bool = True) -> None:
    """Draw a periodic configuration: every grain plus the images that cross the box edge.

    Parameters
    ----------
    ax : matplotlib Axes
    shape : Shape
    x, y, angle : ndarray, shape (N,)
        Poses (box units, radians).
    box : float
        Box side; the axes show ``[0, box]^2``.
    outlines : bool
        Draw grain outlines (False shows the union, as for penetrable grains).
    """
    from matplotlib.collections import PolyCollection  # noqa: PLC0415

    polys = shape.world_polygons(x, y, angle, n=64)
    reach = shape.circumradius
    images = [polys]
    for sx in (-box, 0.0, box):
        for sy in (-box, 0.0, box):
            if sx == 0.0 and sy == 0.0:
                continue
            # only grains whose circumcircle crosses that edge have a visible image
            near = np.ones(len(x), dtype=bool)
            if sx:
                near &= (x < reach) if sx > 0 else (x > box - reach)
            if sy:
                near &= (y < reach) if sy > 0 else (y > box - reach)
            if near.any():
                images.append(polys[near] + np.array([sx, sy]))
    ax.add_collection(PolyCollection(np.concatenate(images), facecolors=color,
                                     edgecolors="k" if outlines else "none", linewidths=0.3))
    ax.set_xlim(0, box)
    ax.set_ylim(0, box)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def _mean_curve(ds, name, indices):
    return np.mean([ds[name].values[i] for i in indices], axis=0)


def _curves(ax, ds, groups, label_of, title):
    """Plot mean S2 of each (label, indices) group and the long-range phi^2 marks."""
    r = ds["r"].values
    colors = _palette(len(groups))
    for (label, idx), color in zip(groups, colors, strict=True):
        s2 = _mean_curve(ds, "s2", idx)
        ax.plot(r, s2, color=color, lw=1.4, label=label_of(label))
        phi = float(np.mean([ds["phi"].values[i] for i in idx]))
        ax.axhline(phi * phi, color=color, lw=0.6, ls=":")
    ax.set_xlabel("r (box units)")
    ax.set_ylabel(r"$S_{aa}(r)$")
    ax.set_title(title, fontsize=10)
    ax.set_xlim(r[0], r[-1])
    ax.legend(fontsize=7, frameon=False)


def _palette(n):
    from matplotlib import colormaps  # noqa: PLC0415

    cmap = colormaps["viridis"]
    return [cmap(v) for v in np.linspace(0.0, 0.9, max(n, 1))][:n]


def make_figures(ds, out) -> list:
    """Write every figure that applies to the store into ``out``.

    Parameters
    ----------
    ds : xarray.Dataset
        A store as saved (:func:`pipeline.store.open_dataset`).
    out : str or path-like
        Output directory (created).

    Returns
    -------
    list of str
        The PNG files written.
    """
    ds = ds.load()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cases = case_table(ds)
    written: list = []
    if cases.empty:
        return written
    box, d_eq = float(ds.attrs.get("box", 100.0)), float(ds.attrs.get("d_eq", 5.0))
    sweeps = [n for n in ds.attrs.get("sweep_names", []) if n in cases]
    if sweeps:
        if "s2" in ds:  # the swept options side by side, then the figures below for the first
            written += _sweep_figures(ds, cases, sweeps, out)
        first = cases.groupby("packing")[sweeps].transform("first")
        cases = cases[(cases[sweeps].eq(first) | cases[sweeps].isna()).all(axis=1)]

    def idx(frame):
        return list(frame["index"])

    # packings (Figs 4, 5, 7a-b): replicate 0 (or the first done), up to 3 phi per row
    for shape, sub in cases.groupby("shape", sort=False):
        phis = sorted(sub["phi_target"].unique())
        if len(phis) > 3:
            phis = [phis[0], phis[len(phis) // 2], phis[-1]]
        packings = list(dict.fromkeys(sub["packing"]))
        fig, axes = _grid(len(packings), len(phis), 3.2, 3.4)
        for a, packing in enumerate(packings):
            for b, phi in enumerate(phis):
                ax = axes[a][b]
                rows = sub[(sub["packing"] == packing) & (sub["phi_target"] == phi)]
                if rows.empty:
                    ax.set_axis_off()
                    continue
                row = rows.sort_values("replicate").iloc[0]
                i, n = int(row["index"]), int(row["n_particles"])
                draw_packing(ax, _shape_of(row, d_eq), ds["x"].values[i, :n],
                             ds["y"].values[i, :n], ds["angle"].values[i, :n], box,
                             outlines=packing == "impenetrable")
                ax.set_title(f"{packing}, phi = {row['phi']:.3f}, N = {n}", fontsize=9)
        fig.suptitle(shape)
        _save(fig, out, f"packing_{shape}", written)

    if "s2" in ds:
        # S2 per phi (Fig 7c-d)
        for shape, sub in cases.groupby("shape", sort=False):
            if sub["phi_target"].nunique() < 2:
                continue
            packings = list(dict.fromkeys(sub["packing"]))
            fig, axes = _figure(len(packings))
            for ax, packing in zip(axes, packings, strict=True):
                part = sub[sub["packing"] == packing]
                groups = [(phi, idx(g)) for phi, g in part.groupby("phi_target")]
                _curves(ax, ds, groups, lambda p: f"phi = {p:g}", f"{shape}, {packing}")
            _save(fig, out, f"s2_phi_{shape}", written)

        # S2 per shape (Fig 8): ellipses by kappa, kappa = 1 super-ellipses by m, polygons
        for (packing, phi), sub in cases.groupby(["packing", "phi_target"], sort=False):
            if sub["shape"].nunique() < 2:
                continue
            se = sub["family"] == "superellipse"
            panels = [
                ("ellipses (m = 1) by kappa", sub[se & (sub["m"] == 1.0)]),
                ("super-ellipses kappa = 1 by m", sub[se & (sub["kappa"] == 1.0)]),
                ("regular polygons and the disk", sub[sub["family"].isin(["polygon", "disk"])]),
                ("other super-ellipses", sub[se & (sub["m"] != 1.0) & (sub["kappa"] != 1.0)]),
            ]
            panels = [(t, p) for t, p in panels if not p.empty]
            fig, axes = _figure(len(panels))
            for ax, (title, part) in zip(axes, panels, strict=True):
                groups = [(s, idx(g)) for s, g in part.groupby("shape", sort=False)]
                _curves(ax, ds, groups, str, f"{title}\n{packing}, phi = {phi:g}")
            _save(fig, out, f"s2_shapes_{packing}_phi{phi:g}", written)

        # equal roundness, different shapes (Fig 9)
        for phi, sub in cases.groupby("phi_target", sort=False):
            rnd = sub["roundness"].round(5)
            for value in sorted(rnd.unique()):
                part = sub[rnd == value]
                if value >= 0.99999 or part["family"].nunique() < 2:
                    continue
                packings = list(dict.fromkeys(part["packing"]))
                fig, axes = _figure(len(packings))
                for ax, packing in zip(axes, packings, strict=True):
                    p = part[part["packing"] == packing]
                    groups = [(s, idx(g)) for s, g in p.groupby("shape", sort=False)]
                    _curves(ax, ds, groups, str,
                            f"roundness {value:.6f}, {packing}, phi = {phi:g}")
                _save(fig, out, f"s2_roundness_{value:.6f}_phi{phi:g}", written)

    if "s3" in ds:  # Fig 10
        r1, r2, theta = ds["r1"].values, ds["r2"].values, ds["theta"].values
        keys = ["shape", "packing", "phi_target"]
        for (shape, packing, phi), sub in cases.groupby(keys, sort=False):
            s3 = _mean_curve(ds, "s3", idx(sub))
            fig, axes = _figure(len(theta), width=3.8, height=3.4)
            vmin, vmax = np.nanmin(s3), np.nanmax(s3)
            for k, ax in enumerate(axes):
                im = ax.imshow(s3[:, :, k].T, origin="lower", aspect="equal", cmap="viridis",
                               vmin=vmin, vmax=vmax, interpolation="nearest",
                               extent=_extent(r1, r2))
                ax.set_xlabel("r1 (box units)")
                ax.set_ylabel("r2 (box units)")
                ax.set_title(f"theta = {theta[k]:g} deg", fontsize=10)
            fig.colorbar(im, ax=axes, shrink=0.85, label=r"$S_{aaa}(r_1, r_2, \theta)$")
            fig.suptitle(f"{shape}, {packing}, phi = {phi:g}")
            _save(fig, out, f"s3_{shape}_{packing}_phi{phi:g}", written)
    return written


def _sweep_figures(ds, cases, sweeps, out) -> list:
    """``s2_sweep_<shape>_<packing>_phi<phi>.png``: S2 of every value (combination) of the
    swept options of a packing, at each shape and phi."""
    written: list = []
    for (shape, packing, phi), sub in cases.groupby(["shape", "packing", "phi_target"],
                                                     sort=False):
        names = [n for n in sweeps if sub[n].notna().any()]
        if not names:
            continue
        groups = [(values if isinstance(values, tuple) else (values,), list(g["index"]))
                  for values, g in sub.groupby(names, sort=True)]
        if len(groups) < 2:
            continue
        short = [n.removeprefix(f"{packing}_") for n in names]

        def label(values, short=short):
            return ", ".join(f"{n} = {v:g}" if isinstance(v, float) else f"{n} = {v}"
                             for n, v in zip(short, values, strict=True))

        fig, axes = _figure(1, width=5.0)
        _curves(axes[0], ds, groups, label, f"{shape}, {packing}, phi = {phi:g}")
        _save(fig, out, f"s2_sweep_{shape}_{packing}_phi{phi:g}", written)
    return written


def _extent(r1, r2):
    """Pixel-centred extent of an (r1, r2) map (uniform grids; approximate otherwise)."""
    def edges(r):
        h = (r[-1] - r[0]) / max(len(r) - 1, 1) if len(r) > 1 else 1.0
        return r[0] - h / 2, r[-1] + h / 2
    return (*edges(r1), *edges(r2))
