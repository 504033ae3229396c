"""``check``'s cost estimate against the measured times of the paper's cases."""

from __future__ import annotations

import json
import statistics
from pathlib import Path

from pipeline.study import parse_study
from pipeline.tasks import estimate_seconds

MEASURED = (Path(__file__).resolve().parents[1] / "benchmarks" / "measured" / "cpu_numba"
            / "report_numba.json")


def _shape(label: str) -> str:
    """The study-file shape of a ``pipeline.packing.report`` case label."""
    if label.startswith("SE k1 m2 phi"):
        return "{superellipse: {kappa: 1, m: 2}}"
    if label.startswith("ellipse k2.28"):
        return "{superellipse: {kappa: 2.28367, m: 1}}"
    if label.startswith("ellipse k"):
        return "{superellipse: {kappa: " + label.split("k")[1] + ", m: 1}}"
    if label.startswith("SE k1 m"):
        return "{superellipse: {kappa: 1, m: " + label.split("m")[1] + "}}"
    if label.startswith("SE k1.5"):
        return "{superellipse: {kappa: 1.5, m: 1.5}}"
    if label == "disk":
        return "{disk: {}}"
    sides = {"triangle": 3, "square": 4, "pentagon": 5, "hexagon": 6}[label.split()[0]]
    return f"{{polygon: {{sides: {sides}}}}}"


def test_dem_estimates_track_the_measured_paper_cases():
    """28 DEM packs of Figs. 4 and 7-10 (box 100, this CPU with numba, `pipeline.packing.report`):
    every estimate within 2x, the median within 1.5x; the spread of the measured times
    (0.08 s to 8 s) is 100x, so a shape- and phi-blind estimate fails."""
    rows = json.loads(MEASURED.read_text())["cases"]
    assert len(rows) == 28
    ratios = []
    for r in rows:
        spec = parse_study(f"study: e\nphi: {r['phi_target']}\npacking: impenetrable\n"
                           f"shapes: [{_shape(r['case'])}]\noutputs: {{s2: false, psi6: false}}",
                           source="e.yaml")
        assert spec.cases[0].expected_particles == r["N"]
        ratios.append(estimate_seconds(spec.cases[0]) / r["seconds"])
    assert 0.5 < min(ratios) and max(ratios) < 2.0, ratios
    assert 1 / 1.5 < statistics.median(ratios) < 1.5


def test_penetrable_estimate_at_the_table5_case():
    """Table 5 case (N 820 by the DESIGN rule, 819 in the paper; tolerance 1e-5): 2.03 s
    square, 2.25 s super-ellipse here."""
    spec = parse_study("study: e\nphi: 0.8\npacking: penetrable\npenetrable: {tolerance: 1e-5}\n"
                       "shapes: [{polygon: {sides: 4}}]\noutputs: {s2: false, psi6: false}",
                       source="e.yaml")
    assert spec.cases[0].expected_particles == 820
    assert 1.0 < estimate_seconds(spec.cases[0]) < 4.5
