"""``flatctl sweep``: JSON keys, the netCDF round trip, refusals and exit statuses, Dask."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
import xarray as xr

from flatctl.cli._sweep import parse_grid

from _support import EXAMPLES, run_cli

FAST = ["--starts", "6", "--tf", "20", "--dt", "0.01"]


def test_grid_syntax():
    assert parse_grid(["k1=0.2:1.0:5", "k2=0.4,0.8", "saturation=clip,scale"]) == {
        "k1": [0.2, 0.4, 0.6, 0.8, 1.0], "k2": [0.4, 0.8],
        "saturation": ["clip", "scale"]}
    assert parse_grid(["k1=-1:1:1"]) == {"k1": [-1.0]}


def test_pose_sweep_json_keys_and_numbers(capsys):
    status, out, err = run_cli(capsys, "sweep", "pose", "--grid", "k1=0.4:0.8:2", *FAST,
                               "--seed", "3", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert set(data) >= {"system", "controller", "dims", "runs", "status", "converged_fraction",
                         "messages", "table", "tf", "dt", "engine", "workers", "chunk_size",
                         "wall_seconds", "start_steps", "start_steps_per_second", "out"}
    assert data["dims"] == {"k1": 2, "noise_std": 1, "seed": 1, "start": 6}
    assert data["runs"] == 12 and data["status"]["ok"] == 12 and data["engine"] == "threads"
    assert data["start_steps"] == 12 * 2000 and data["out"] is None
    rows = {row["k1"]: row for row in data["table"]}
    assert set(rows) == {0.4, 0.8}
    # larger k1: faster convergence (more starts converged by tf = 20 s)
    assert rows[0.8]["converged_fraction"] > rows[0.4]["converged_fraction"]
    assert rows[0.8]["max_abs_u"] == {"v": 0.5, "omega": 1.0}   # the course's limits


def test_out_writes_netcdf_and_refuses_to_overwrite(capsys, tmp_path):
    out = tmp_path / "results.nc"
    status, text, err = run_cli(capsys, "sweep", "pose", "--noise", "0,0.1", "--seeds", "2",
                                *FAST, "--out", str(out))
    assert status == 0, err
    assert f"wrote {out}" in text and "runs: 24 ok" in text
    ds = xr.open_dataset(out).load()
    assert dict(ds.sizes) == {"param_set": 1, "noise_std": 2, "seed": 2, "start": 6}
    assert ds.attrs["controller"] == "pose" and ds.attrs["steps"] == 2000
    assert np.array_equal(ds.final_x.sel(noise_std=0.0, seed=0),
                          ds.final_x.sel(noise_std=0.0, seed=1))
    before = out.read_bytes()
    status, _, err = run_cli(capsys, "sweep", "pose", *FAST, "--out", str(out))
    assert status == 2 and "exists; nothing was run" in err and "--force" in err
    assert out.read_bytes() == before
    status, _, err = run_cli(capsys, "sweep", "pose", *FAST, "--out", str(out), "--force")
    assert status == 0, err
    assert xr.open_dataset(out).sizes["noise_std"] == 1


def test_failed_runs_exit_1_and_are_named(capsys):
    status, out, err = run_cli(capsys, "sweep", "pose", "--grid", "k1=0.4,-1", "--starts", "3",
                               "--tf", "1", "--dt", "0.01", "--json")
    assert status == 1
    data = json.loads(out)
    assert data["status"] == {"ok": 3, "non_finite": 0, "error": 3, "not_run": 0}
    assert "'k1'" in data["messages"][0] and "3 of 6 runs failed" in err
    assert "Traceback" not in err and "RuntimeWarning" not in err


def test_a_model_file_regulator_sweeps_a_plant_parameter(capsys):
    model = str(EXAMPLES / "mass_spring_damper.toml")
    status, out, err = run_cli(capsys, "sweep", model, "--law", "lyapunov", "--grid", "c=0.5,2",
                               "--param", "k=1", "--box", "2", "--starts", "5", "--tf", "20",
                               "--json")
    assert status == 0, err
    rows = {row["c"]: row for row in json.loads(out)["table"]}
    assert rows[2.0]["converged_fraction"] == 1.0 and rows[0.5]["converged_fraction"] < 1.0
    assert rows[2.0]["max_abs_u"] == {"u": 0.0}                   # u = 0: no input at all


@pytest.mark.parametrize("argv, match", [
    (["--grid", "k1"], "NAME=LO:HI:N"),
    (["--grid", "k1=1:2"], "LO:HI:N"),
    (["--grid", "k9=1,2"], "k9"),
    (["--starts", "0"], "--starts"),
    (["--out", "r.csv"], ".nc"),
    (["--force"], "--force"),
    (["--law", "tracker"], "model file"),
    (["--scheduler", "cluster"], "scheduler"),
])
def test_bad_input_exits_2(capsys, argv, match):
    status, _, err = run_cli(capsys, "sweep", "pose", "--starts", "2", "--tf", "1", *argv)
    assert status == 2 and match in err and "Traceback" not in err


def test_no_dask_exits_3(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)   # not installed
    status, _, err = run_cli(capsys, "sweep", "pose", "--starts", "2", "--tf", "1",
                             "--scheduler", "dask")
    assert status == 3 and "flatctl[dask]" in err


@pytest.mark.slow
def test_scheduler_dask_gives_the_threads_numbers(capsys, tmp_path):
    pytest.importorskip("dask.distributed")
    args = ["sweep", "pose", "--grid", "k1=0.4,0.8", "--noise", "0.1", "--seeds", "2", *FAST]
    status, _, err = run_cli(capsys, *args, "--out", str(tmp_path / "threads.nc"))
    assert status == 0, err
    status, out, err = run_cli(capsys, *args, "--scheduler", "dask", "--workers", "2",
                               "--chunk-size", "4", "--out", str(tmp_path / "dask.nc"), "--json")
    assert status == 0, err
    assert (json.loads(out)["engine"], json.loads(out)["workers"]) == ("dask", 2)
    here = xr.open_dataset(tmp_path / "threads.nc").load()
    there = xr.open_dataset(tmp_path / "dask.nc").load()
    for name in here.data_vars:
        assert np.array_equal(here[name].values, there[name].values, equal_nan=True), name
