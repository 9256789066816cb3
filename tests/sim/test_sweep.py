"""Sweeps (flatctl.sim.sweep): the same numbers as Monte Carlo and simulate, on every engine.

- one parameter set equals ``monte_carlo`` exactly (pose law and flatness tracker), a noisy
  run equals ``simulate(seed=run_seed(s, j))`` exactly;
- the scores (time to converge, max |u|, time at a limit) agree with a simulate run;
- a Dask LocalCluster (2 worker processes) gives the local threads' numbers bit for bit,
  for any chunk size;
- a factory that raises, a non-finite run, a lost chunk and a killed worker are reported per
  run, never lost and never fatal;
- labels, netCDF round trip, tidy DataFrame, Ctrl-C, bad arguments.
"""

from __future__ import annotations

import json
import math
import os
import warnings

import numpy as np
import pytest
import sympy as sp
import xarray as xr

import flatctl as fc
from flatctl.errors import InputError, ModelError, OutputExistsError, SimulationError
from flatctl.sim import (
    CONVERGED_HEADING,
    CONVERGED_POSITION,
    SweepInterrupted,
    box_starts,
    monte_carlo,
    run_seed,
    save_sweep,
    simulate,
    sweep,
    sweep_summary,
)

BOX = {"x": (-4.0, 4.0), "y": (-4.0, 4.0), "theta": (-math.pi, math.pi)}
POSE = fc.PoseController()          # the course's gains and limits (0.5 m/s, 1 rad/s)
TF, DT = 30.0, 0.01


@pytest.fixture(scope="module")
def starts():
    return box_starts(fc.unicycle(), BOX, 24, seed=11)


def _quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return fn(*args, **kwargs)


def test_one_parameter_set_equals_monte_carlo_exactly(starts):
    sys = fc.unicycle()
    ds = sweep(sys, POSE.to_spec(), starts=starts, tf=TF, dt=DT)
    mc = monte_carlo(sys, POSE, starts.states, tf=TF, dt=DT, progress=False)
    one = ds.isel(param_set=0, noise_std=0, seed=0)
    finals = np.column_stack([one[f"final_{s}"].values for s in sys.state_names])
    assert np.array_equal(finals, mc.final_states)
    assert np.array_equal(one.position_error.values, mc.position_error)
    assert np.array_equal(one.heading_error.values, mc.heading_error)
    assert np.array_equal(one.converged.values, mc.converged)
    assert 0 < mc.converged.sum() < mc.runs        # some starts need more than 30 s
    assert (one.status.values == 0).all() and json.loads(ds.attrs["messages"]) == []


def test_noisy_runs_equal_simulate_with_their_run_seed(starts):
    sys = fc.unicycle()
    ds = sweep(sys, POSE, starts=starts, tf=5.0, dt=DT, noise_std=[0.0, 0.1], seeds=[3, 4])
    for s in (3, 4):
        for j in (0, 7, 23):
            res = simulate(sys, POSE, starts.states[j], tf=5.0, dt=DT, noise_std=0.1,
                           seed=run_seed(s, j))
            run = ds.sel(noise_std=0.1, seed=s, start=j).isel(param_set=0)
            got = [float(run[f"final_{n}"]) for n in sys.state_names]
            assert got == res.final_state.tolist()
            assert float(run.max_abs_omega) == np.abs(res.inputs[1, :-1]).max()
    quiet = ds.sel(noise_std=0.0)
    assert np.array_equal(quiet.final_x.sel(seed=3), quiet.final_x.sel(seed=4))  # no noise
    noisy = ds.sel(noise_std=0.1)
    assert not np.array_equal(noisy.final_x.sel(seed=3), noisy.final_x.sel(seed=4))


def test_the_flatness_tracker_sweep_equals_monte_carlo():
    traj = fc.course_reference()
    sys = fc.extended_unicycle()
    trk = fc.FlatTracker(kp=2.0, kd=2.0, v_min=1e-3)
    x0s = traj.states[:, 0] + np.array([[0.0, 0.0, 0.0, 0.0], [0.3, -0.2, 0.0, 0.1],
                                        [-0.4, 0.4, 0.1, -0.2]])
    ds = sweep(sys, trk.to_spec(), starts=x0s, tf=traj.tf, dt=DT, reference=traj,
               params={"kp_x": [2.0, 3.0]})
    mc = monte_carlo(sys, trk, x0s, tf=traj.tf, dt=DT, reference=traj, progress=False)
    one = ds.sel(kp_x=2.0).isel(noise_std=0, seed=0)
    finals = np.column_stack([one[f"final_{s}"].values for s in sys.state_names])
    assert np.array_equal(finals, mc.final_states)
    assert np.array_equal(one.position_error.values, mc.position_error)
    assert one.converged.values.all() and mc.converged.all()
    # per-output errors at tf: the tracker's own error_x, error_y; |(ex, ey)| is the
    # position error up to rounding (hypot here, sqrt of a sum in the law)
    np.testing.assert_allclose(np.hypot(one.error_x.values, one.error_y.values),
                               one.position_error.values, rtol=1e-12)
    other = ds.sel(kp_x=3.0).isel(noise_std=0, seed=0)
    assert not np.array_equal(other.final_x.values, one.final_x.values)


def test_a_tracker_without_a_registered_kind_sweeps_through_a_factory():
    # the TV-LQR's spec cannot rebuild it (its gains come with the reference): a factory can
    traj = fc.course_reference()
    sys = fc.extended_unicycle()

    def lqr(q):
        return fc.lqr_tracker(sys, traj, np.diag([q, q, 1.0, 1.0]), np.eye(2), dt=DT)

    x0s = traj.states[:, 0] + np.array([[0.0, 0.0, 0.0, 0.0], [0.2, -0.1, 0.0, 0.05]])
    ds = sweep(sys, lqr, starts=x0s, tf=traj.tf, dt=DT, reference=traj,
               params={"q": [1.0, 10.0]})
    mc = monte_carlo(sys, lqr(10.0), x0s, tf=traj.tf, dt=DT, reference=traj, progress=False)
    assert np.array_equal(ds.sel(q=10.0).final_x.values.ravel(), mc.final_states[:, 0])
    assert (ds.status.values == 0).all()
    # stiffer position weights track closer at tf
    assert (ds.position_error.sel(q=10.0) < ds.position_error.sel(q=1.0)).all()


def test_an_mpc_tracker_is_rebuilt_from_its_recipe_with_integer_overrides():
    # the MPC records how it was made; a parameter set overrides its horizon N, and the
    # sweep's float 5.0 comes back to the builder as the integer it asked for (horizons 3
    # and 5: nothing here depends on the horizon's length, and each horizon's native C is
    # built by gcc -- those of 5 and 10 steps took 8 s)
    traj = fc.course_reference()
    sys = fc.extended_unicycle()
    mpc = fc.mpc_tracker(sys, traj, np.diag([10.0, 10.0, 1.0, 1.0]), np.eye(2), N=5, dt=0.1,
                         bounds={"a": (-0.5, 0.5), "omega": (-1.0, 1.0)})
    x0s = traj.states[:, 0] + np.array([[0.0, 0.0, 0.0, 0.0], [0.2, -0.1, 0.0, 0.05]])
    ds = sweep(sys, mpc, starts=x0s, tf=4.0, dt=0.1, reference=traj, params={"N": [3, 5]})
    assert (ds.status.values == 0).all()
    mc = monte_carlo(sys, mpc, x0s, tf=4.0, dt=0.1, reference=traj, progress=False)
    own = ds.sel(N=5).isel(noise_std=0, seed=0)
    finals = np.column_stack([own[f"final_{s}"].values for s in sys.state_names])
    assert np.array_equal(finals, mc.final_states)
    shorter = ds.sel(N=3).isel(noise_std=0, seed=0)
    assert not np.array_equal(shorter.final_x.values, own.final_x.values)
    # inputs stay inside the bounds the MPC was built with
    assert float(ds.max_abs_a.max()) <= 0.5 + 1e-12
    assert float(ds.max_abs_omega.max()) <= 1.0 + 1e-12
    # a horizon that is no integer fails its runs (status 2, the builder's message kept)
    bad = _quiet(sweep, sys, mpc, starts=x0s[:1], tf=1.0, dt=0.1, reference=traj,
                 params={"N": [2.5]})
    assert (bad.status.values == 2).all()
    assert "must be an integer" in json.loads(bad.attrs["messages"])[0]


# 6000 steps: the entry lies in the last scored block; 24 000 steps: four blocks earlier
@pytest.mark.parametrize("tf, dt", [(60.0, 0.01), (120.0, 0.005)])
def test_scores_agree_with_a_simulate_run(tf, dt):
    sys = fc.unicycle()
    x0 = [-3.0, 2.0, 1.0]
    ds = sweep(sys, POSE, starts=[x0], tf=tf, dt=dt).isel(param_set=0, noise_std=0, seed=0,
                                                          start=0)
    res = simulate(sys, POSE, x0, tf=tf, dt=dt)
    conv = (res.diagnostics["position_error"] < CONVERGED_POSITION) & \
        (res.diagnostics["heading_error"] < CONVERGED_HEADING)
    k = np.flatnonzero(~conv)[-1] + 1                 # first step after which it stays in
    assert bool(ds.converged) and float(ds.time_to_converge) == k * dt
    assert 20.0 < float(ds.time_to_converge) < 40.0
    u = res.inputs[:, :-1]                            # the commands of every step
    assert float(ds.max_abs_v) == 0.5 and float(ds.max_abs_omega) == 1.0   # the limits
    assert float(ds.saturated_v) == np.count_nonzero(np.abs(u[0]) >= 0.5 * (1 - 1e-9)) * dt
    assert float(ds.saturated_omega) == np.count_nonzero(np.abs(u[1]) >= 1 - 1e-9) * dt
    assert 0 < float(ds.saturated_omega) < float(ds.saturated_v) < 20.0


def test_a_zero_command_is_written_as_zeros():
    # u = 0 is a structurally zero output: the rollout must still write it (max |u| = 0)
    x, u = sp.symbols("x u", real=True)
    sys = fc.System.create("drift", ["x"], ["u"], {"x": -x + u})
    law = fc.FeedbackLaw.from_mapping(sys, {"u": sp.Integer(0)},
                                      diagnostics={"position_error": sp.Abs(x)})
    ctl = fc.compile_law(law)
    res = simulate(sys, ctl, [1.0], tf=1.0, dt=0.01)
    assert not res.inputs.any()
    ds = sweep(sys, ctl, starts=[[1.0], [2.0]], tf=1.0, dt=0.01)
    assert ds.max_abs_u.values.tolist() == [[[[0.0, 0.0]]]]
    assert ds.final_x.values.ravel()[0] == res.final_state[0]


def test_dimensions_are_labelled_by_what_was_swept(starts):
    spec = POSE.to_spec()
    ds = sweep(fc.unicycle(), spec, starts=starts.states[:3], tf=2.0, dt=DT,
               params={"k1": [0.4, 0.8], "k2": [0.8, 1.6, 3.2], "v_max": 0.7}, seeds=2)
    assert dict(ds.sizes) == {"k1": 2, "k2": 3, "noise_std": 1, "seed": 2, "start": 3}
    assert ds.k2.values.tolist() == [0.8, 1.6, 3.2] and ds.seed.values.tolist() == [0, 1]
    assert json.loads(ds.attrs["fixed_params"]) == {"v_max": 0.7}
    assert float(ds.max_abs_v.max()) <= 0.7
    sets = [{"k1": 0.4, "k2": 0.8, "v_max": 0.7}, {"k1": 0.8, "k2": 3.2, "v_max": 0.7}]
    by_set = sweep(fc.unicycle(), spec, starts=starts.states[:3], tf=2.0, dt=DT, params=sets)
    assert by_set.k1.dims == ("param_set",) and by_set.k1.values.tolist() == [0.4, 0.8]
    a = by_set.isel(param_set=1, seed=0).final_x.values
    assert np.array_equal(a, ds.sel(k1=0.8, k2=3.2).isel(seed=0).final_x.values)
    assert not np.array_equal(a, ds.sel(k1=0.4, k2=0.8).isel(seed=0).final_x.values)
    table = sweep_summary(ds)["table"]
    assert len(table) == 6 and set(table[0]) >= {"k1", "k2", "noise_std", "converged_fraction",
                                                 "time_to_converge_median", "max_abs_u"}


def test_chunk_size_does_not_change_a_number(starts):
    kw = dict(starts=starts, tf=4.0, dt=DT, noise_std=0.2, seeds=[5])
    a = sweep(fc.unicycle(), POSE, chunk_size=1, scheduler="sync", **kw)
    b = sweep(fc.unicycle(), POSE, chunk_size=7, scheduler="threads", workers=2, **kw)
    for name in a.data_vars:
        assert np.array_equal(a[name].values, b[name].values, equal_nan=True), name
    assert (a.attrs["chunk_size"], b.attrs["chunk_size"]) == (1, 7)


def test_tidy_frame_and_netcdf_round_trip(starts, tmp_path):
    ds = sweep(fc.unicycle(), POSE, starts=starts.states[:4], tf=2.0, dt=DT,
               params={"k1": [0.4, 0.8]})
    frame = ds.to_dataframe()
    assert len(frame) == 2 * 4 and {"converged", "x0_x", "max_abs_v"} <= set(frame.columns)
    path = tmp_path / "sweep.nc"
    save_sweep(ds, path)
    back = xr.open_dataset(path).load()
    assert back.identical(ds)
    with pytest.raises(OutputExistsError):
        save_sweep(ds, path)
    save_sweep(ds, path, force=True)


def test_a_factory_that_raises_fails_its_runs_only(starts):
    with pytest.warns(RuntimeWarning, match=r"3 of 6 sweep runs failed .*k1"):
        ds = sweep(fc.unicycle(), POSE, starts=starts.states[:3], tf=2.0, dt=DT,
                   params={"k1": [0.4, -1.0]})
    bad, good = ds.sel(k1=-1.0), ds.sel(k1=0.4)
    assert (bad.status.values == 2).all() and (good.status.values == 0).all()
    assert np.isnan(bad.final_x.values).all() and not bad.converged.values.any()
    message = json.loads(ds.attrs["messages"])[int(bad.error.values.ravel()[0])]
    assert "ModelError" in message and "'k1'" in message and "-1.0" in message
    alone = sweep(fc.unicycle(), POSE, starts=starts.states[:3], tf=2.0, dt=DT,
                  params={"k1": [0.4]})
    assert np.array_equal(alone.final_x.values, good.final_x.values[None])


def _blowup():
    """x' = u with u = x**2: finite escape at t = 1/x0 for x0 > 0."""
    x, u = sp.symbols("x u", real=True)
    sys = fc.System.create("blowup", ["x"], ["u"], {"x": u})
    law = fc.FeedbackLaw.from_mapping(sys, {"u": x**2},
                                      diagnostics={"position_error": sp.Abs(x)})
    return sys, fc.compile_law(law)


def test_a_non_finite_run_is_reported_with_its_step():
    sys, ctl = _blowup()
    with pytest.warns(RuntimeWarning, match="1 of 3 sweep runs failed"):
        ds = sweep(sys, ctl, starts=[[-1.0], [0.5], [3.0]], tf=1.0, dt=0.01)
    one = ds.isel(param_set=0, noise_std=0, seed=0)
    assert one.status.values.tolist() == [0, 0, 1]
    with pytest.raises(SimulationError, match=r"step (\d+) ") as err:
        simulate(sys, ctl, [3.0], tf=1.0, dt=0.01)
    step = int(err.value.args[0].split("step ")[1].split(" ")[0])
    assert int(one.failed_step[2]) == step and step > 30      # escape at t = 1/3 s
    assert one.failed_step.values[:2].tolist() == [-1, -1]
    assert float(one.final_x[1]) == simulate(sys, ctl, [0.5], tf=1.0, dt=0.01).final_state[0]


def test_a_lost_chunk_is_reported_not_dropped(starts, monkeypatch):
    from flatctl.sim import _engines

    real = _engines.run_chunk

    def flaky(payload, task):
        if task[3] == 0:
            raise MemoryError("worker ran out of memory")
        return real(payload, task)
    monkeypatch.setattr(_engines, "run_chunk", flaky)
    ds = _quiet(sweep, fc.unicycle(), POSE, starts=starts.states[:6], tf=1.0, dt=DT,
                chunk_size=2, workers=2)
    status = ds.status.values.ravel()
    assert status.tolist() == [2, 2, 0, 0, 0, 0]
    assert json.loads(ds.attrs["messages"]) == ["worker failure: MemoryError: worker ran out "
                                                "of memory"]


def test_ctrl_c_keeps_the_chunks_finished(starts, monkeypatch):
    from flatctl.sim import _engines

    real, calls = _engines.run_chunk, []

    def interrupted(payload, task):
        calls.append(task)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(payload, task)
    monkeypatch.setattr(_engines, "run_chunk", interrupted)
    with pytest.raises(SweepInterrupted) as stop:
        sweep(fc.unicycle(), POSE, starts=starts.states[:8], tf=1.0, dt=DT, chunk_size=2,
              scheduler="sync")
    part = stop.value.partial
    assert (stop.value.done, stop.value.requested) == (4, 8)
    assert part.status.values.ravel().tolist() == [0, 0, 0, 0, 3, 3, 3, 3]
    assert np.isfinite(part.final_x.values.ravel()[:4]).all()


@pytest.mark.parametrize("kwargs, error, match", [
    ({"params": {"k9": [1.0]}}, InputError, r"\['k9'\]"),
    ({"seeds": 0}, InputError, "seeds"),
    ({"seeds": [-1]}, InputError, "seeds"),
    ({"noise_std": -0.1}, InputError, "noise_std"),
    ({"scheduler": "cluster"}, InputError, "scheduler"),
    ({"chunk_size": 0}, InputError, "chunk_size"),
    ({"params": [{"k1": 1.0}, {"k2": 1.0}]}, InputError, "same names"),
    ({"starts": [[0.0, 0.0]]}, ModelError, r"shape \(n, 3\)"),
])
def test_bad_arguments_are_refused_before_anything_runs(kwargs, error, match):
    args = {"starts": [[1.0, 0.0, 0.0]], "tf": 1.0, "dt": 0.1, **kwargs}
    with pytest.raises(error, match=match):
        sweep(fc.unicycle(), POSE, **args)


def test_a_sweep_too_large_for_memory_is_refused_before_it_runs(monkeypatch):
    from flatctl.sim import _inputs, sweep_bytes
    assert sweep_bytes(fc.unicycle(), 1000) == 1000 * (8 * 14 + 10)
    monkeypatch.setattr(_inputs, "MAX_RESULT_BYTES", 10 * 122)
    with pytest.raises(InputError, match=r"20 runs .* at most 10 runs"):
        sweep(fc.unicycle(), POSE, starts=np.zeros((10, 3)), seeds=2, noise_std=0.1,
              tf=1.0, dt=0.1)


def test_a_controller_without_a_spec_runs_locally_only():
    class Wrapped:  # a controller object of no registered kind
        def __init__(self, inner):
            self.law, self.params, self.function = inner.law, inner.params, inner.function
            self.default_reference = inner.default_reference

        def __call__(self, x, r=None):
            return POSE(x, r)

    ds = sweep(fc.unicycle(), Wrapped(POSE), starts=[[1.0, 0.0, 0.0]], tf=1.0, dt=DT)
    assert ds.attrs["controller"] == "pose" and int(ds.status.sum()) == 0
    with pytest.raises(InputError, match="parameter sets"):
        sweep(fc.unicycle(), Wrapped(POSE), starts=[[1.0, 0.0, 0.0]], tf=1.0, dt=DT,
              params={"k1": [0.4]})
    with pytest.raises(InputError, match="spec"):
        sweep(fc.unicycle(), Wrapped(POSE), starts=[[1.0, 0.0, 0.0]], tf=1.0, dt=DT,
              scheduler="dask")


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("dask.distributed")
    import dask
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        local = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                         dashboard_address=None, silence_logs=50)
        client = distributed.Client(local)
        yield client
        client.close()
        local.close()


@pytest.mark.slow
def test_dask_local_cluster_equals_the_local_threads_bit_for_bit(cluster, starts):
    def factory(k1):  # pickled by value; raises for one parameter value
        if k1 > 1.0:
            raise RuntimeError(f"no controller for k1 = {k1}")
        return fc.PoseController(k1=k1)

    kw = dict(starts=starts.states[:10], tf=6.0, dt=DT, params={"k1": [0.4, 0.8, 2.0]},
              noise_std=[0.0, 0.1], seeds=2)
    here = _quiet(sweep, fc.unicycle(), factory, **kw)
    there = _quiet(sweep, fc.unicycle(), factory, scheduler=cluster, chunk_size=3, **kw)
    assert there.attrs["engine"] == "dask:client" and there.attrs["workers"] == 2
    for name in here.data_vars:
        assert np.array_equal(here[name].values, there[name].values, equal_nan=True), name
    assert json.loads(there.attrs["messages"]) == ["RuntimeError: no controller for k1 = 2.0"]
    assert (there.status.sel(k1=2.0).values == 2).all()
    assert (there.status.sel(k1=[0.4, 0.8]).values == 0).all()
    spec = sweep(fc.unicycle(), POSE.to_spec(), scheduler=cluster, **{**kw, "params": None})
    local = sweep(fc.unicycle(), POSE, **{**kw, "params": None})
    assert np.array_equal(spec.final_theta.values, local.final_theta.values)


@pytest.mark.slow
def test_a_tv_lqr_runs_on_dask_workers_from_its_recipe(cluster):
    traj = fc.course_reference()
    sys = fc.extended_unicycle()
    lqr = fc.lqr_tracker(sys, traj, np.diag([10.0, 10.0, 1.0, 1.0]), np.eye(2), dt=0.1)
    x0s = traj.states[:, 0] + np.array([[0.0, 0.0, 0.0, 0.0], [0.2, -0.1, 0.0, 0.05]])
    kw = dict(starts=x0s, tf=traj.tf, dt=0.1, reference=traj)
    there = sweep(sys, lqr, scheduler=cluster, chunk_size=1, **kw)
    here = sweep(sys, lqr, **kw)
    assert there.attrs["engine"] == "dask:client"
    for name in here.data_vars:
        assert np.array_equal(here[name].values, there[name].values, equal_nan=True), name
    assert (there.status.values == 0).all()


@pytest.mark.slow
def test_a_killed_worker_is_reported_per_run(cluster, starts):
    def deadly(k1):
        if k1 > 1.0:
            os._exit(3)  # the worker process dies while building this controller
        return fc.PoseController(k1=k1)

    # both workers up (a signal from the scheduler, not a delay): the two chunks then go
    # one to each; with one worker still starting, both queue on the other, and its death
    # takes the innocent chunk with it (seen once in CI)
    cluster.wait_for_workers(2)
    ds = _quiet(sweep, fc.unicycle(), deadly, starts=starts.states[:4], tf=1.0, dt=DT,
                params={"k1": [0.4, 2.0]}, scheduler=cluster, chunk_size=4)
    assert ds.status.sel(k1=0.4).values.ravel().tolist() == [0, 0, 0, 0]
    assert ds.status.sel(k1=2.0).values.ravel().tolist() == [2, 2, 2, 2]
    messages = json.loads(ds.attrs["messages"])
    assert len(messages) == 1 and messages[0].startswith("worker failure: KilledWorker")


@pytest.mark.parametrize("values, match", [(["a", 2], "mixes words and numbers"),
                                           (["a", "b"], "take numbers here")])
def test_a_sweep_refuses_words_for_a_gain(values, match):
    with pytest.raises(InputError, match=match):
        sweep(fc.unicycle(), fc.PoseController().to_spec(), starts=[[-1, 0, 0]], tf=1.0,
              dt=0.01, params={"k1": values}, scheduler="sync")


@pytest.mark.parametrize("workers", [0, -1, 1.5, True])
def test_a_sweep_refuses_a_bad_worker_count(workers):
    with pytest.raises(InputError, match="workers must be an integer >= 1"):
        sweep(fc.unicycle(), fc.PoseController().to_spec(), starts=[[-1, 0, 0]], tf=1.0,
              dt=0.01, workers=workers)
