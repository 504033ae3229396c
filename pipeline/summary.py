"""Summary tables of a study store (pandas), as printed by ``python -m pipeline summary``.

Whatever the study, every *group* of cases (same shape, packing, target fraction and swept
options; replicates pooled) gets one row of :func:`group_table`:

- ``phi_mean``, ``phi_sd``: measured S1 over the replicates (paper §4.1); ``phi_error``:
  mean of ``|phi - phi_target|``;
- ``s2_half_d``, ``s2_d``, ``s2_2d``: S2 at ``r = d_eq/2, d_eq, 2 d_eq`` (interpolated);
- ``slope0``: S2'(0) from the one-sided second-order difference
  ``(-3 S2(0) + 4 S2(dr) - S2(2 dr)) / (2 dr)``, beside ``slope0_theory = -s/pi`` with
  ``s = N P / box^2`` the interface length per unit area: exact for impenetrable grains, and
  multiplied by the matrix fraction ``1 - phi`` for penetrable ones (a Boolean model's
  expected uncovered perimeter, DESIGN.md "Correctness oracles");
- ``min_r``, ``min_depth`` (``phi^2 - S2``) of the first trough and ``max_r``,
  ``max_height`` (``S2 - phi^2``) of the first peak after it: the oscillations of
  impenetrable packs (paper Figs 7-9); a point counts as an extremum when it is the extreme
  of the window ``r +- d_eq/2``, so sampling noise on a fine ``r`` grid is not mistaken for one.
  The trough need not lie below ``phi^2``: a pack with large-scale density fluctuations
  (impenetrable packs relaxed from Poisson starts keep some) has S2 above ``phi^2`` out to
  ``r >> d_eq``, and its trough then has a negative depth;
- ``s3_origin``: mean over theta of S3(0, 0, theta), which must equal phi (paper eq. 24);
- ``psi6``, ``seconds``, ``seconds_pack``.

The printed summary picks views of that table by what the store holds: a packing-fraction
view when several phi were run (paper §4.1), a shape view when several shapes were (§4.2)
with the paper's Table 6, a timing view when a packing option was swept (Table 5).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from .shapes import RegularPolygon, SuperEllipse

__all__ = ["case_table", "group_table", "table6", "summary_tables", "format_summary",
           "write_csv", "shape_label"]

POLYGON_NAMES = {3: "triangle", 4: "square", 5: "pentagon", 6: "hexagon"}


def shape_label(family: str, sides, kappa, m) -> str:
    """Readable shape name: ``square``, ``disk``, ``ellipse k=2``, ``superellipse k=1 m=2``."""
    if family == "polygon":
        return POLYGON_NAMES.get(int(sides), f"{int(sides)}-gon")
    if family == "disk":
        return "disk"
    if float(m) == 1.0:
        return f"ellipse k={float(kappa):g}"
    return f"superellipse k={float(kappa):g} m={float(m):g}"


def s2_features(r: np.ndarray, s2: np.ndarray, phi: float, d_eq: float) -> dict:
    """Characteristic values of one S2 curve (see the module docstring).

    Parameters
    ----------
    r : ndarray, shape (n,)
        Uniform distances starting at 0 (box units).
    s2 : ndarray, shape (n,)
        S2 of the particle phase.
    phi : float
        Measured particle fraction (S2 -> phi^2 far away).
    d_eq : float
        Equivalent diameter (box units).
    """
    out = dict.fromkeys(("s2_half_d", "s2_d", "s2_2d", "slope0", "min_r", "min_depth",
                         "max_r", "max_height"), math.nan)
    if len(r) < 2 or not np.all(np.isfinite(s2)):
        return out
    for name, at in (("s2_half_d", 0.5), ("s2_d", 1.0), ("s2_2d", 2.0)):
        if at * d_eq <= r[-1] + 1e-12:
            out[name] = float(np.interp(at * d_eq, r, s2))
    dr = r[1] - r[0]
    out["slope0"] = float((-3 * s2[0] + 4 * s2[1] - s2[2]) / (2 * dr) if len(r) > 2
                          else (s2[1] - s2[0]) / dr)
    k = max(1, int(round(0.5 * d_eq / dr)))
    far = phi * phi
    n = len(r)
    i_min = next((i for i in range(1, n - 1)
                  if s2[i] == s2[max(0, i - k):i + k + 1].min()), None)
    if i_min is None:
        return out
    out["min_r"], out["min_depth"] = float(r[i_min]), float(far - s2[i_min])
    i_max = next((i for i in range(i_min + 1, n - 1)
                  if s2[i] == s2[max(0, i - k):i + k + 1].max()), None)
    if i_max is not None:
        out["max_r"], out["max_height"] = float(r[i_max]), float(s2[i_max] - far)
    return out


def case_table(ds) -> pd.DataFrame:
    """One row per *done* case: parameters, scalar results and S2 features.

    Parameters
    ----------
    ds : xarray.Dataset
        A store as saved (:func:`pipeline.store.open_dataset`), ``case`` indexed by keys.
    """
    ds = ds.load()
    done = np.asarray(ds["status"].values) == 1
    d_eq, box = float(ds.attrs.get("d_eq", 5.0)), float(ds.attrs.get("box", 100.0))
    sweeps = [n for n in ds.attrs.get("sweep_names", []) if n in ds]
    rows = []
    r = ds["r"].values if "r" in ds else np.zeros(0)
    for i in np.flatnonzero(done):
        v = {name: ds[name].values[i] for name in ("shape", "sides", "kappa", "m", "phi_target",
                                                   "packing", "replicate", "phi", "n_particles",
                                                   "roundness", "perimeter", "seconds",
                                                   "seconds_pack")}
        row = {
            "index": int(i), "key": str(ds["case"].values[i]),
            "shape": shape_label(str(v["shape"]), v["sides"], v["kappa"], v["m"]),
            "family": str(v["shape"]), "sides": int(v["sides"]), "kappa": float(v["kappa"]),
            "m": float(v["m"]), "packing": str(v["packing"]),
            "phi_target": float(v["phi_target"]), "replicate": int(v["replicate"]),
            "roundness": float(v["roundness"]), "phi": float(v["phi"]),
            "n_particles": int(v["n_particles"]),
            "seconds": float(v["seconds"]), "seconds_pack": float(v["seconds_pack"]),
        }
        row.update({n: (ds[n].values[i].item() if hasattr(ds[n].values[i], "item")
                        else ds[n].values[i]) for n in sweeps})
        row["phi_error"] = abs(row["phi"] - row["phi_target"])
        s = row["n_particles"] * float(v["perimeter"]) / box**2
        matrix = (1.0 - row["phi"]) if row["packing"] == "penetrable" else 1.0
        row["s"] = s
        row["slope0_theory"] = -s * matrix / math.pi
        if "s2" in ds:
            row.update(s2_features(r, ds["s2"].values[i], row["phi"], d_eq))
        if "s3" in ds:
            r1, r2 = ds["r1"].values, ds["r2"].values
            if 0.0 in r1 and 0.0 in r2:
                s3 = ds["s3"].values[i]
                row["s3_origin"] = float(s3[list(r1).index(0.0), list(r2).index(0.0)].mean())
        if "psi6" in ds:
            row["psi6"] = float(ds["psi6"].values[i])
        rows.append(row)
    return pd.DataFrame(rows)


def group_keys(cases: pd.DataFrame) -> list:
    """Columns identifying a group: shape, packing, phi_target and the swept options
    (store coordinates named ``<packing>_<option>``)."""
    sweeps = [c for c in cases.columns if c.split("_", 1)[0] in ("penetrable", "impenetrable")]
    return ["shape", "packing", "phi_target", *sweeps]


def group_table(cases: pd.DataFrame) -> pd.DataFrame:
    """Replicates pooled: one row per group, means (and ``phi_sd``), ``n`` replicates."""
    if cases.empty:
        return pd.DataFrame()
    keys = group_keys(cases)
    metrics = [c for c in ("roundness", "n_particles", "phi_error", "s", "slope0",
                           "slope0_theory",
                           "s2_half_d", "s2_d", "s2_2d", "min_r", "min_depth", "max_r",
                           "max_height", "s3_origin", "psi6", "seconds", "seconds_pack")
               if c in cases]
    g = cases.groupby(keys, sort=False, dropna=False)
    out = g[metrics].mean()
    out.insert(0, "n", g.size())
    out.insert(1, "phi_mean", g["phi"].mean())
    out.insert(2, "phi_sd", g["phi"].std(ddof=1).fillna(0.0))
    return out


def table6() -> pd.DataFrame:
    """Paper Table 6: roundness of regular polygons and the ellipse kappa of equal roundness.

    The kappa solves ``SuperEllipse(kappa, m=1).roundness = roundness(polygon)`` (brentq on
    [1, 50]; the ellipse's roundness decreases monotonically with kappa).
    """
    rows = []
    for n, name in POLYGON_NAMES.items():
        target = RegularPolygon(sides=n).roundness
        kappa = brentq(lambda k, t=target: SuperEllipse(kappa=k, m=1.0).roundness - t,
                       1.0, 50.0, xtol=1e-12)
        rows.append({"shape": name, "roundness": target, "kappa_ellipse": kappa})
    rows.append({"shape": "circle", "roundness": 1.0, "kappa_ellipse": 1.0})
    return pd.DataFrame(rows).set_index("shape")


def summary_tables(ds) -> dict:
    """All tables of a store: ``groups`` always, ``table6`` when the store has polygons.

    Returns
    -------
    dict of str -> pandas.DataFrame
        ``cases`` (done cases), ``groups`` (:func:`group_table`) and maybe ``table6``.
    """
    cases = case_table(ds)
    tables = {"cases": cases, "groups": group_table(cases)}
    if not cases.empty and (cases["family"] == "polygon").any():
        tables["table6"] = table6()
    return tables


def _fmt(df: pd.DataFrame, spec: str = ".5g") -> str:
    return df.to_string(float_format=lambda v: format(v, spec), na_rep="-")


def format_summary(tables: dict, ds=None) -> str:
    """Human-readable summary text (the views that apply to this store)."""
    groups, cases = tables["groups"], tables["cases"]
    lines = []
    if ds is not None:
        status = np.asarray(ds["status"].values)
        lines.append(f"study {ds.attrs.get('study', '?')}: {status.size} cases, "
                     f"{int((status == 1).sum())} done, {int((status == -1).sum())} failed, "
                     f"{int((status == 0).sum())} pending")
    if groups.empty:
        return "\n".join(lines + ["no finished case yet"])
    n_phi = cases["phi_target"].nunique()
    n_shape = cases["shape"].nunique()
    sweeps = group_keys(cases)[3:]
    have_s2 = "slope0" in groups
    if n_phi > 1 or (n_shape == 1 and not sweeps):
        view = groups[["n", "phi_mean", "phi_sd"] + (
            ["s2_half_d", "s2_d", "s2_2d", "min_r", "min_depth", "max_r", "max_height"]
            if have_s2 else [])].copy()
        lines += ["", "Packing fraction (paper §4.1): measured phi over replicates, "
                  "S2 at d/2, d, 2d, first trough and peak about phi^2", _fmt(view)]
    if n_shape > 1:
        cols = ["n", "roundness", "phi_mean"] + (
            ["slope0", "slope0_theory", "min_r", "min_depth", "max_r", "max_height"]
            if have_s2 else [])
        lines += ["", "Particle shape (paper §4.2): S2'(0) measured vs -s/pi, first trough "
                  "and peak", _fmt(groups[cols])]
    if "table6" in tables:
        lines += ["", "Table 6: roundness of regular polygons and the ellipse of equal "
                  "roundness", _fmt(tables["table6"], ".6f")]
    if sweeps:
        view = groups[["n", "phi_mean", "phi_sd", "phi_error", "seconds_pack", "seconds"]]
        lines += ["", f"Timing by {', '.join(sweeps)} (paper Table 5): packing and total "
                  "seconds per case", _fmt(view)]
    if "s3_origin" in groups:
        lines += ["", "S3: mean of S3(0, 0, theta) must equal phi (paper eq. 24)",
                  _fmt(groups[["n", "phi_mean", "s3_origin"]])]
    return "\n".join(lines)


def write_csv(tables: dict, path) -> list:
    """Write ``groups`` to ``path`` and the other tables beside it (``<stem>.<name>.csv``).

    Returns
    -------
    list of str
        The files written.
    """
    from pathlib import Path  # noqa: PLC0415

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tables["groups"].to_csv(path)
    written = [str(path)]
    for name, table in tables.items():
        if name == "groups":
            continue
        other = path.with_name(f"{path.stem}.{name}.csv")
        table.to_csv(other, index=name != "cases")
        written.append(str(other))
    return written

