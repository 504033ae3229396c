"""The Zarr store: template, region writes, status order, provenance, open_study, refusal."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import xarray as xr
import zarr
from conftest import TINY, standin_task, tree_digest

from pipeline import store as st
from pipeline.errors import StoreError
from pipeline.study import parse_study

DESIGN_VARIABLES = {"shape", "sides", "kappa", "m", "phi_target", "packing", "replicate",
                    "seed", "status", "phi", "n_particles", "x", "y", "angle", "s2", "psi6",
                    "seconds", "device"}


@pytest.fixture
def tiny():
    return parse_study(TINY, source="tiny.yaml")


@pytest.fixture
def s3_study():
    text = TINY.replace("replicates: 2", "replicates: 1") + \
        "  s3: {r1: [0, 2, 4], r2: [0, 2], theta: [0, 60]}\n"
    return parse_study(text, source="s3.yaml")


def test_template_has_the_design_variables_and_no_result_chunks(tmp_path, tiny):
    path = str(tmp_path / "tiny.zarr")
    layout = st.prepare(path, tiny)
    ds = xr.open_zarr(path, consolidated=False)
    assert DESIGN_VARIABLES <= set(ds.data_vars)
    assert "s3" not in ds  # only when asked
    assert {"error", "seconds_pack", "pack_info", "roundness", "perimeter"} <= set(ds.data_vars)
    for name, var in {**ds.data_vars, **ds.coords}.items():
        assert "units" in var.attrs or "description" in var.attrs, name
    assert ds.sizes["case"] == 16 and ds.sizes["r"] == 7
    assert ds.sizes["particle"] >= max(c.expected_particles for c in tiny.cases)
    assert ds["seed"].dtype == np.uint64
    assert list(ds["seed"].values) == [c.seed for c in tiny.cases]
    assert list(ds["case"].values) == [c.key for c in tiny.cases]
    assert (ds["status"].values == 0).all()
    assert np.isnan(ds["phi"].values).all() and np.isnan(ds["x"].values).all()
    # template written with compute=False: not one chunk of a result variable on disk yet
    for name in layout.result_vars():
        assert not (tmp_path / "tiny.zarr" / name / "c").exists(), name
    group = zarr.open_group(path, mode="r")
    for name, (_, tail, _, _) in layout.result_vars().items():
        assert group[name].chunks == (1, *tail)
    assert group["status"].chunks == (1,)
    attrs = dict(group.attrs)
    assert attrs["study_yaml"] == TINY and attrs["study_hash"] == tiny.hash
    assert attrs["study_normalized"] == tiny.normalized
    assert attrs["history"] == [] and attrs["git_revision"]
    assert {"numpy", "xarray", "zarr", "dask", "python"} <= set(attrs["versions"])
    assert attrs["pipeline_version"]


def test_region_writes_touch_only_their_case_and_status_comes_last(tmp_path, tiny, monkeypatch):
    path = str(tmp_path / "tiny.zarr")
    layout = st.prepare(path, tiny)
    calls = []
    real = st._region_write
    monkeypatch.setattr(st, "_region_write",
                        lambda p, i, data: (calls.append((i, sorted(data))), real(p, i, data)))
    case = tiny.cases[3]
    result = standin_task(case)
    st.write_result(path, layout, case.index, result)
    st.write_failure(path, layout, 5, "PackingError: out of steps", seconds=1.5, device="cpu")
    assert calls[0][0] == 3 and "status" not in calls[0][1] and "s2" in calls[0][1]
    assert calls[1] == (3, ["status"])  # status strictly after the data
    assert calls[3] == (5, ["status"])
    ds = st.open_dataset(path).load()
    n = result["n_particles"]
    assert ds["status"].values.tolist() == [0, 0, 0, 1, 0, -1] + [0] * 10
    assert ds["phi"].values[3] == result["phi"] and ds["n_particles"].values[3] == n
    np.testing.assert_array_equal(ds["x"].values[3, :n], result["x"])
    assert np.isnan(ds["x"].values[3, n:]).all()
    np.testing.assert_array_equal(ds["s2"].values[3], result["s2"])
    assert np.isnan(ds["phi"].values[[0, 1, 2, 4, 5]]).all()
    assert ds["error"].values[5] == "PackingError: out of steps" and ds["error"].values[3] == ""
    assert ds["seconds"].values[5] == 1.5 and ds["device"].values[3] == "cpu"
    # attributes survive region writes (mode="r+" never rewrites them)
    assert ds.attrs["study_hash"] == tiny.hash and ds["phi"].attrs["units"] == "1"


def test_a_result_that_does_not_fit_is_refused_before_writing(tmp_path, tiny):
    path = str(tmp_path / "tiny.zarr")
    layout = st.prepare(path, tiny)
    good = standin_task(tiny.cases[0])
    before = tree_digest(path)
    for bad in ({**good, "s2": good["s2"][:-1]},
                {**good, "x": good["x"][:-1]},
                {**good, "n_particles": layout.n_particle + 1,
                 "x": np.zeros(layout.n_particle + 1), "y": np.zeros(layout.n_particle + 1),
                 "angle": np.zeros(layout.n_particle + 1)}):
        with pytest.raises(StoreError, match="task returned"):
            st.write_result(path, layout, 0, bad)
    assert tree_digest(path) == before


def test_open_study_indexes_cases_by_their_parameters(tmp_path, tiny):
    path = str(tmp_path / "tiny.zarr")
    layout = st.prepare(path, tiny)
    for case in tiny.cases:
        st.write_result(path, layout, case.index, standin_task(case))
    ds = st.open_study(path)
    sel = ds.sel(packing="impenetrable", phi_target=0.5)
    want = [c.key for c in tiny.cases if c.packing == "impenetrable" and c.phi_target == 0.5]
    assert sorted(sel["key"].values) == sorted(want) and len(want) == 4
    assert sel["s2"].shape == (4, 7)
    # NaN kappa of the polygons does not break selection on the other levels
    poly = ds.sel(shape="polygon", sides=5)
    assert poly.sizes["case"] == 8 and np.isnan(poly["kappa"].values).all()
    disk = ds.sel(shape="disk", kappa=1.0, m=1.0, packing="penetrable", replicate=1)
    assert disk.sizes["case"] == 2
    np.testing.assert_allclose(disk["phi"].values, disk["s2"].values[:, 0])


def test_a_store_of_another_study_or_no_study_is_refused(tmp_path, tiny):
    path = str(tmp_path / "tiny.zarr")
    st.prepare(path, tiny)
    before = tree_digest(path)
    other = parse_study(TINY.replace("phi: [0.2, 0.5]", "phi: [0.2, 0.6]"), source="o.yaml")
    with pytest.raises(StoreError, match=r"different study .* differs in phi"):
        st.prepare(path, other)
    assert tree_digest(path) == before
    plain = tmp_path / "plain.zarr"
    zarr.open_group(str(plain), mode="w", zarr_format=3)
    with pytest.raises(StoreError, match="not a pipeline store"):
        st.prepare(str(plain), tiny)
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "notes.txt").write_text("hello")
    with pytest.raises(StoreError):
        st.prepare(str(junk), tiny)
    with pytest.raises(StoreError, match="no such store"):
        st.open_study(tmp_path / "missing.zarr")


def test_history_is_kept_through_zarr_attributes(tmp_path, tiny):
    path = str(tmp_path / "tiny.zarr")
    st.prepare(path, tiny)
    i = st.append_history(path, "run tiny: 16 cases")
    st.set_history(path, i, "run tiny: 16 cases -> 16 done")
    st.append_history(path, "run tiny: nothing to do")
    history = st.open_dataset(path).attrs["history"]
    assert len(history) == 2 and history[0].endswith("-> 16 done")
    assert history[0][:4].isdigit()  # timestamped


def test_s3_store_and_fsspec_url(s3_study):
    url = "memory://pipeline-tests/s3.zarr"  # any fsspec URL; memory keeps the test local
    layout = st.prepare(url, s3_study)
    for case in s3_study.cases[:3]:
        st.write_result(url, layout, case.index, standin_task(case))
    ds = st.open_study(url)
    assert ds["s3"].shape == (8, 3, 2, 2)
    assert list(ds["theta"].values) == [0.0, 60.0] and ds["theta"].attrs["units"] == "degree"
    done = ds.isel(case=[0, 1, 2]).load()
    # S3(0, 0, theta) = phi and S3(r, 0, theta) = S2(r) for the stand-in raster too
    s3 = done["s3"].values
    np.testing.assert_allclose(s3[:, 0, 0, :], np.repeat(done["phi"].values[:, None], 2, 1))
    np.testing.assert_allclose(s3[:, 1, 0, 0], done["s2"].values[:, 2])
    assert st.status_counts(url) == {"pending": 5, "done": 3, "failed": 0, "total": 8}


def test_pack_info_and_swept_options_are_variables(tmp_path):
    study = parse_study(TINY.replace("packing: [impenetrable, penetrable]", "packing: penetrable")
                        + "penetrable: {tolerance: [1.0e-2, 1.0e-3]}\n", source="sw.yaml")
    path = str(tmp_path / "sw.zarr")
    layout = st.prepare(path, study)
    case = study.cases[1]
    st.write_result(path, layout, case.index,
                    {**standin_task(case), "pack_info": json.dumps({"attempts": 3})})
    ds = st.open_study(path)
    assert "penetrable_tolerance" in ds.indexes["case"].names
    assert ds.sel(penetrable_tolerance=1e-3).sizes["case"] == 8
    assert json.loads(str(ds["pack_info"].values[1])) == {"attempts": 3}
    assert math.isclose(ds["roundness"].values[-1], 0.929950, abs_tol=1e-6)
