"""Study files: defaults, validation (all errors at once), sweeps, stable keys and seeds."""

from __future__ import annotations

import math
import textwrap
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import InvalidParameter, StudyError
from pipeline.options import ImpenetrableOptions, PenetrableOptions, S2Options, S3Options
from pipeline.shapes import Disk
from pipeline.study import case_key, case_seed, load_study, parse_study

STUDIES = Path(__file__).resolve().parents[1] / "studies"


def study(text: str):
    return parse_study(textwrap.dedent(text), source="t.yaml")


def problems(text: str) -> list:
    with pytest.raises(StudyError) as info:
        study(text)
    msg = str(info.value)
    assert "\n" not in msg
    return getattr(info.value, "problems", [msg])


def test_minimal_study_gets_the_documented_defaults():
    s = study("""\
        study: mini
        shapes: [{disk: {}}]
        """)
    assert (s.seed, s.box, s.d_eq, s.replicates) == (2022, 100.0, 5.0, 1)
    assert s.packings == ("impenetrable", "penetrable") and s.phis == (0.5,)
    assert s.s2 == S2Options() and s.s3 is None and s.psi6 is True
    assert s.penetrable == PenetrableOptions() and s.impenetrable == ImpenetrableOptions()
    assert s.backend == "auto" and s.cluster.kind == "local"
    assert s.default_store == "results/mini.zarr"
    assert [c.key for c in s.cases] == ["disk-phi0.5-impenetrable-r0", "disk-phi0.5-penetrable-r0"]
    assert np.allclose(s.r, np.arange(101) * 0.25) and s.r[-1] == 25.0
    # the normalized form has every default filled in
    assert s.normalized["outputs"]["s2"]["resolution"] == 32
    assert s.normalized["penetrable"]["tolerance"] == 1e-4


def test_hash_is_about_content_not_layout():
    a = study("""\
        study: h
        phi: [0.1, 0.2]
        shapes: [{polygon: {sides: 4}}]
        description: one
        cluster: {n_workers: 1}
        """)
    b = study("""\
        shapes:
          - polygon:
              sides: [4]
        phi:
          - 0.1
          - 0.2
        study: h
        description: two      # description, backend and cluster do not change results
        backend: numpy
        """)
    c = study("""\
        study: h
        phi: [0.1, 0.3]
        shapes: [{polygon: {sides: 4}}]
        """)
    assert a.hash == b.hash and a.hash != c.hash
    assert len(a.hash) == 64


def test_list_values_sweep_as_a_cartesian_product():
    s = study("""\
        study: sweep
        replicates: 3
        phi: [0.2, 0.4]
        packing: penetrable
        shapes:
          - superellipse: {kappa: [1, 2], m: [1, 1.5, 2]}
          - polygon: {sides: [3, 6]}
          - disk: {}
        """)
    assert len(s.cases) == (6 + 2 + 1) * 2 * 1 * 3
    assert [c.index for c in s.cases] == list(range(len(s.cases)))
    se = {(c.kappa, c.m) for c in s.cases if c.family == "superellipse"}
    assert se == {(k, m) for k in (1.0, 2.0) for m in (1.0, 1.5, 2.0)}
    poly = [c for c in s.cases if c.family == "polygon"]
    assert {c.sides for c in poly} == {3, 6}
    assert all(math.isnan(c.kappa) and math.isnan(c.m) for c in poly)
    disk = [c for c in s.cases if c.family == "disk"]
    assert all((c.sides, c.kappa, c.m) == (0, 1.0, 1.0) for c in disk)


def test_case_keys_are_canonical_strings():
    assert case_key("superellipse", 0, 1.5, 1.5, 0.5, "impenetrable", 0) == \
        "superellipse-kappa1.5-m1.5-phi0.5-impenetrable-r0"
    assert case_key("polygon", 4, math.nan, math.nan, 0.7, "penetrable", 2) == \
        "polygon-sides4-phi0.7-penetrable-r2"
    assert case_key("superellipse", 0, 2.28367, 1, 0.5, "penetrable", 1,
                    (("tolerance", 1e-5),)) == \
        "superellipse-kappa2.28367-m1-phi0.5-penetrable-tolerance1e-05-r1"
    # integers written as floats give the same key
    s = study("""\
        study: k
        phi: 0.5
        packing: impenetrable
        shapes: [{superellipse: {kappa: 2, m: 1.0}}]
        """)
    assert s.cases[0].key == "superellipse-kappa2-m1-phi0.5-impenetrable-r0"


def test_seeds_derive_from_root_and_parameters_not_position():
    base = """\
        study: seeds
        seed: {seed}
        replicates: 2
        phi: [0.1, 0.5]
        shapes:
          {first}
          {second}
        """
    a = study(base.format(seed=11, first="- disk: {}", second="- polygon: {sides: 5}"))
    b = study(base.format(seed=11, first="- polygon: {sides: 5}", second="- disk: {}"))
    c = study(base.format(seed=12, first="- disk: {}", second="- polygon: {sides: 5}"))
    seeds_a = {x.key: x.seed for x in a.cases}
    assert seeds_a == {x.key: x.seed for x in b.cases}  # reordering keeps every seed
    assert all(seeds_a[x.key] != x.seed for x in c.cases)  # the root seed matters
    assert len(set(seeds_a.values())) == len(seeds_a)
    for x in a.cases:
        ss = np.random.SeedSequence(11, spawn_key=tuple(int(w) for w in np.frombuffer(
            __import__("hashlib").sha256(x.key.encode()).digest()[:16], dtype="<u4")))
        assert x.seed == int(ss.generate_state(1, dtype=np.uint64)[0]) == case_seed(11, x.key)
        assert 0 <= x.seed < 2**64
    # never root + i
    assert sorted(seeds_a.values()) != [11 + i for i in range(len(seeds_a))]


def test_all_problems_are_reported_at_once_with_key_paths():
    got = problems("""\
        study: many
        phi: [0.5, 1.5]
        replicates: 0
        packing: [impenetrable, frozen]
        shapes:
          - disk: {}
          - superellipse: {kappa: 2, m: 0.3}
          - polygon: {sides: 2}
        outputs: {s2: {r_max: 80.0}}
        backend: gpu
        """)
    expected = [
        "phi[1] = 1.5: must be < 1",
        "replicates = 0: must be >= 1",
        "packing[1] = 'frozen': must be one of impenetrable, penetrable",
        "shapes[1].superellipse.m = 0.3: must be >= 0.5",
        "shapes[2].polygon.sides = 2: must be >= 3",
        "outputs.s2.r_max = 80: must be <= box/2 = 50",
        "backend = 'gpu': must be one of auto, numpy, cupy",
    ]
    assert sorted(got) == sorted(expected)


@pytest.mark.parametrize("snippet, path", [
    ("penetrable: {tolerance: 0}", "penetrable.tolerance"),
    ("penetrable: {tolerance: abc}", "penetrable.tolerance"),
    ("penetrable: {tolerence: 1.0e-3}", "penetrable.tolerence"),
    ("impenetrable: {overlap: fuzzy}", "impenetrable.overlap"),
    ("impenetrable: {max_steps: 10.5}", "impenetrable.max_steps"),
    ("impenetrable: {dt: [1, -2]}", "impenetrable.dt[1]"),  # a swept value is checked too
    ("outputs: {s2: {dr: 0.3}}", "outputs.s2.dr"),
    ("outputs: {s2: {method: [fft, lines]}}", "outputs.s2.method"),
    ("outputs: {s3: {r1: [0, -1]}}", "outputs.s3.r1[1]"),
    ("outputs: {s3: {r2: [0, 60]}}", "outputs.s3.r2[1]"),
    ("outputs: {s3: {theta: [0, 0]}}", "outputs.s3.theta[1]"),
    ("outputs: {s4: {}}", "outputs.s4"),
    ("cluster: {n_workers: 0}", "cluster.n_workers"),
    ("cluster: {address: tcp://x:1, kind: slurm}", "cluster.kind"),
    ("cluster: {nodes: 3}", "cluster.nodes"),
    ("seed: 1.5", "seed"),
    ("box: -1", "box"),
    ("study2: x", "study2"),
])
def test_each_bad_key_is_named(snippet, path):
    got = problems(f"study: bad\nshapes: [{{disk: {{}}}}]\n{snippet}\n")
    assert any(p.startswith(path) for p in got), got


def test_option_sections_follow_the_dataclasses():
    """Every field of the option records is accepted with its default, any other refused,
    and a value of the wrong type is refused naming the field (introspection, so fields
    added by the kernel engineers are covered without touching the study module)."""
    lines = ["study: intro", "shapes: [{disk: {}}]"]
    for section, cls in (("penetrable", PenetrableOptions), ("impenetrable", ImpenetrableOptions)):
        ok = {f.name: getattr(cls(), f.name) for f in fields(cls)}
        text = "\n".join(lines + [f"{section}: {ok!r}".replace("None", "null")])
        assert study(text.replace("'", "")).normalized[section] is not None
        for f in fields(cls):
            bad = "\n".join(lines + [f"{section}: {{{f.name}: {{nested: 1}}}}"])
            got = problems(bad)
            assert got and got[0].startswith(f"{section}.{f.name} = "), (f.name, got)
    for name, cls in (("s2", S2Options), ("s3", S3Options)):
        for f in fields(cls):
            got = problems("\n".join(lines + [f"outputs: {{{name}: {{{f.name}: {{a: 1}}}}}}"]))
            assert got[0].startswith(f"outputs.{name}.{f.name}"), got


def test_the_packers_refusals_are_made_at_validation():
    """A value the packer would refuse fails the study before any case runs (exit code 2),
    not every case at run time: each key of ``OPTION_CHECKS`` with a value it refuses."""
    from pipeline.packing import OPTION_CHECKS, pack

    bad = {"max_attempts": 0, "sweeps": -1, "window": 1.5, "mix_window": -1,
           "rows_per_d_eq": 2, "batch": 0, "check_vertices": 8, "chain_vertices": 4,
           "max_proposals_per_update": 0, "max_checks": 0, "overlap": "guess",
           "polygon_vertices": 6, "sample_points": 8, "k_n": 0, "k_t": -1, "gamma_n": -1,
           "gamma_t": -1, "damping": -1, "mu": -1, "dt": 0, "dt_fraction": 0.3,
           "max_steps": -1, "density": 0, "margin": 0.5, "skin": 0, "check_every": 0,
           "patience": 0, "normal": "sideways", "switch_after": 0, "gpu_min_particles": -3}
    assert set(bad) == set(OPTION_CHECKS)         # a new check needs a bad value here
    names = {"penetrable": {f.name for f in fields(PenetrableOptions)},
             "impenetrable": {f.name for f in fields(ImpenetrableOptions)}}
    for key, value in bad.items():
        for section in (s for s in names if key in names[s]):
            got = problems(f"study: b\nshapes: [{{disk: {{}}}}]\n{section}: {{{key}: {value}}}")
            assert len(got) == 1 and got[0].startswith(f"{section}.{key} = "), got
            with pytest.raises(InvalidParameter, match=key):   # the packer agrees
                pack(Disk(), 0.2, box=30.0, packing=section, **{key: value})
    # swept values are checked one by one
    got = problems("study: b\nshapes: [{disk: {}}]\nimpenetrable: {dt_fraction: [0.05, 0.3]}")
    assert got == ["impenetrable.dt_fraction[1] = 0.3: must be a number in (0, 0.15] "
                   "(stability)"]


def test_impenetrable_requests_the_dem_cannot_meet_are_refused_at_validation():
    base = "study: b\nshapes: [{polygon: {sides: [4, 5]}}]\n"
    got = problems(base + "phi: [0.5, 0.95]\npacking: impenetrable")
    assert got == ["phi[1] = 0.95 (impenetrable pentagon): exceeds 0.9213, the densest "
                   "packing of pentagon (see pipeline.packing.limits)"]   # squares tile
    # the particle count's rounding in a small box: 6 pentagons fill 0.974 of box 11
    got = problems(base + "phi: 0.9\nbox: 11\noutputs: {s2: {r_max: 5}}\n"
                   "packing: impenetrable")
    assert len(got) == 2 and "gives N = 6 particles in a box of 11" in got[1]
    assert got[0].startswith("box = 11 (impenetrable square): must exceed 13.55")
    # the same fractions are fine for the Boolean model
    assert len(study(base + "phi: [0.5, 0.95]\npacking: penetrable").cases) == 4
    assert len(study(base + "phi: 0.9\nbox: 11\noutputs: {s2: {r_max: 5}}\n"
                 "packing: penetrable").cases) == 2


def test_yaml_details():
    # YAML 1.2 exponent floats (PyYAML alone reads 1e-3 as a string)
    s = study("study: y\nshapes: [{disk: {}}]\npenetrable: {tolerance: 1e-3}\n")
    assert s.penetrable.tolerance == 1e-3
    with pytest.raises(StudyError, match="duplicate key 'phi'"):
        study("study: y\nphi: 0.1\nphi: 0.2\nshapes: [{disk: {}}]\n")
    with pytest.raises(StudyError, match="YAML syntax error at line 3, column 1"):
        study("study: y\nshapes: [{disk: {}\n")
    with pytest.raises(StudyError, match="empty"):
        study("")
    with pytest.raises(StudyError, match="no such study file"):
        load_study("/nonexistent/study.yaml")


def test_duplicates_are_refused():
    assert problems("study: d\nshapes: [{disk: {}}, {disk: {}}]\n")[0].startswith("shapes[1].disk")
    assert problems("study: d\nshapes: [{polygon: {sides: [4, 4]}}]\n")[0].startswith(
        "shapes[0].polygon.sides[1]")
    assert problems("study: d\nshapes: [{superellipse: {kappa: 1}}, "
                    "{superellipse: {m: 1.0}}]\n")[0].startswith("shapes[1].superellipse")
    assert problems("study: d\npacking: [penetrable, penetrable]\nshapes: [{disk: {}}]\n")


def test_option_lists_sweep_and_outputs_are_only_as_asked():
    s = study("""\
        study: opt
        packing: [impenetrable, penetrable]
        shapes: [{polygon: {sides: 4}}]
        penetrable: {tolerance: [1.0e-2, 1.0e-3]}
        outputs: {s2: false, s3: {r1: [0, 1], r2: [0, 2], theta: 0}}
        """)
    assert s.sweep_names == ("penetrable_tolerance",)
    assert s.cases[1].sweep_coords == {"penetrable_tolerance": 0.01}
    keys = [c.key for c in s.cases]
    assert keys == ["polygon-sides4-phi0.5-impenetrable-r0",
                    "polygon-sides4-phi0.5-penetrable-tolerance0.01-r0",
                    "polygon-sides4-phi0.5-penetrable-tolerance0.001-r0"]
    assert [c.pack_options.get("tolerance") for c in s.cases] == [None, 1e-2, 1e-3]
    assert all(c.s2 is None and len(c.r) == 0 for c in s.cases)
    assert s.cases[0].s3.theta == [0.0] and s.cases[0].s3.r2 == [0.0, 2.0]
    assert "overlap" in s.cases[0].pack_options  # impenetrable cases get the DEM options


def test_expected_particle_counts_follow_design():
    s = study("study: n\nphi: 0.5\nshapes: [{polygon: {sides: 5}}]\n")
    area = math.pi * 25 / 4
    imp, pen = s.cases
    assert imp.expected_particles == round(0.5 * 1e4 / area) == 255
    assert pen.expected_particles == round(-math.log(0.5) * 1e4 / area)


def test_shipped_studies_are_valid_and_at_the_papers_sizes():
    got = {p.stem: load_study(p) for p in sorted(STUDIES.glob("*.yaml"))}
    assert set(got) >= {"fraction", "shape", "three_point", "table4", "table5", "quickstart"}
    for name, s in got.items():
        assert s.name == name
    f = got["fraction"]
    assert f.phis == (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8) and f.box == 100 and f.d_eq == 5
    assert {(c.family, c.kappa, c.m) for c in f.cases} == {("superellipse", 1.0, 2.0)}
    assert set(f.packings) == {"impenetrable", "penetrable"} and f.s3 is None
    sh = got["shape"]
    shapes = {(c.family, c.sides, c.kappa, c.m) for c in sh.cases if c.family != "polygon"}
    assert {("superellipse", 0, float(k), 1.0) for k in range(1, 6)} <= shapes
    assert {("superellipse", 0, 1.0, m) for m in (1.0, 1.5, 2.0, 5.0, 10.0, 50.0)} <= shapes
    assert ("superellipse", 0, 2.28367, 1.0) in shapes and ("disk", 0, 1.0, 1.0) in shapes
    assert {c.sides for c in sh.cases if c.family == "polygon"} == {3, 4, 5, 6}
    assert sh.phis == (0.5,)
    tp = got["three_point"]
    assert tp.s3.theta == [0.0, 10.0, 60.0] and tp.s3.r1 == tp.s3.r2
    assert tp.s3.r1 == [0.5 * i for i in range(21)]
    assert {(c.family, c.sides, c.phi_target, c.packing) for c in tp.cases} == \
        {("polygon", 4, 0.7, "impenetrable")}
    assert got["table5"].sweep_names == ("penetrable_tolerance",)
    q = got["quickstart"]
    assert q.box <= 40 and q.replicates == 1 and q.s3 is None and len(q.cases) <= 8
