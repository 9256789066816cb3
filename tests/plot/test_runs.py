"""Figures of closed-loop simulations: paths, states, inputs, V(t) and tracking errors, with
units, bounds and python-control's layout, for models whose outputs are not (x, y).
"""

from __future__ import annotations

import numpy as np
import pytest

import flatctl as fc
from flatctl.compile import compile_law
from flatctl.laws import tracking_law
from flatctl.planning import plan
from flatctl.plot import plot_trajectory
from flatctl.sim import SimulationResult

from _support import POLAR_ARM_MODEL, POLAR_ARM_PARAMS


def _legend(ax) -> set[str]:
    return {t.get_text() for t in ax.get_legend().get_texts()}


def test_paths_have_units_arrows_and_marks(pose_runs):
    fig = fc.plot_paths(pose_runs, labels=["a", "b"], goal=(0, 0, 0),
                        obstacles=[(1.0, -1.0, 0.2)])
    ax = fig.axes[0]
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    assert {t.get_text() for t in ax.get_legend().get_texts()} == {"a", "b", "goal"}
    assert len(ax.collections) >= 3          # heading arrows of both runs and the goal's
    assert len(ax.patches) == 1              # the obstacle


def test_states_and_inputs_with_units_and_bounds(pose_runs):
    fig = fc.plot_states(pose_runs[0])
    assert [a.get_ylabel() for a in fig.axes] == ["x [m]", "y [m]", "theta [rad]"]
    fig = fc.plot_inputs(pose_runs[0], bounds={"v": (-0.5, 0.5), "omega": (-1.0, 1.0)})
    assert [a.get_ylabel() for a in fig.axes] == ["v [m/s]", "omega [rad/s]"]
    v_ax = fig.axes[0]
    assert sorted(ln.get_ydata()[0] for ln in v_ax.lines if ln.get_label() == "bound") == \
        [-0.5, 0.5]


def test_lyapunov_log_scale_stops_at_final_approach(pose_runs):
    fig = fc.plot_lyapunov(pose_runs, labels=["a", "b"])
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    curve = ax.lines[0]
    assert curve.get_xdata()[-1] < pose_runs[0].time[-1]    # cut at the ball entry
    assert np.all(np.diff(curve.get_ydata()) <= 1e-12)      # V decreases on this run


def test_tracking_error_and_errors(track_runs, pose_runs, tmp_path):
    fig = fc.plot_tracking_error(track_runs, labels=["open", "closed"])
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels[0].startswith("open (RMS") and labels[1].startswith("closed (RMS")
    with pytest.raises(ValueError, match="no tracking error"):
        fc.plot_tracking_error(pose_runs)
    with pytest.raises(ValueError, match="no V"):
        fc.plot_lyapunov(track_runs)
    target = tmp_path / "paths.pdf"
    fc.plot_paths(track_runs, path=target)
    assert target.read_bytes()[:4] == b"%PDF"
    with pytest.raises(FileExistsError):
        fc.plot_paths(track_runs, path=target)


def test_reference_paths_in_python_control_layout(track_runs):
    traj = fc.course_reference(N=20)
    closed = track_runs[1]
    # a Trajectory (its x, y), a tracking run (its reference rows x_d, y_d), (2, nt) rows
    for reference, rows in ((traj, traj.states[:2]), (closed, closed.reference[:2]),
                            (traj.states[[0, 1]], traj.states[:2])):
        ax = fc.plot_paths(closed, reference=reference).axes[0]
        line = next(ln for ln in ax.lines if ln.get_label() == "reference")
        np.testing.assert_array_equal(line.get_xydata().T, rows)
    with pytest.raises(ValueError, match=r"shape \(>=2, nt\)"):
        fc.plot_paths(closed, reference=np.zeros(5))


def test_simulation_plots_use_the_results_units():
    time = np.arange(3.0)
    res = SimulationResult("hover", "open-loop", time, np.zeros((2, 3)), np.ones((2, 3)),
                           np.ones((2, 3)), ("p", "q"), ("Fx", "Fy"),
                           units={"p": "m", "q": "m", "Fx": "N", "Fy": "N"})
    assert [a.get_ylabel() for a in fc.plot_states(res).axes] == ["p [m]", "q [m]"]
    fig = fc.plot_inputs(res, bounds={"Fx": (-2, 2)})
    (ax,) = fig.axes
    assert ax.get_ylabel() == "Fx, Fy [N]" and _legend(ax) == {"Fx", "Fy", "bound"}
    assert fc.plot_paths(res).axes[0].get_xlabel() == "p [m]"


@pytest.fixture(scope="module")
def arm():
    """The polar arm (flat outputs phi [rad], r [m]): a plan, a tracking run (closed and
    open loop) and a regulator run of its model file's Lyapunov law."""
    model = fc.loads_model(POLAR_ARM_MODEL, "polar_arm.toml")
    sys, p = model.system, POLAR_ARM_PARAMS
    law = tracking_law(fc.flatness(sys, list(model.outputs)))
    gains = fc.design_gains([-3 + 3j, -3 - 3j]).parameters_for(law)
    traj = plan(sys, [0, 0.3, 0, 0], [1.5, 0.8, 0, 0], bounds={"tau": (-0.5, 0.5),
                "F": (-1, 1)}, N=20, params=p)
    x0 = traj.states[:, 0] + np.array([0.1, -0.05, 0, 0])
    kw = dict(tf=traj.tf, dt=0.01, reference=traj, params=p, backend="vm")
    # the tracker takes only the model parameters it uses (J0, m), not the regulator's gains
    used = {k: v for k, v in p.items() if k in law.parameter_names}
    closed = fc.simulate(sys, compile_law(law, {**gains, **used}), x0, **kw)
    open_loop = fc.simulate(sys, None, x0, outputs=["phi", "r"], **kw)
    regulator = fc.simulate(sys, compile_law(model.feedback_law, p), [1.0, 0.6, 0, 0],
                            tf=5.0, dt=0.01, params=p, backend="vm")
    return traj, closed, open_loop, regulator


def test_paths_of_a_model_without_x_and_y(arm):
    traj, closed, open_loop, _ = arm
    assert closed.units["phi"] == "rad" and closed.error_names == ("error_phi", "error_r")
    ax = fc.plot_paths([open_loop, closed], reference=traj).axes[0]
    # its tracked flat outputs against each other, labelled with the file's units
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("phi [rad]", "r [m]")
    assert ax.get_aspect() == "auto"              # rad against m: no common scale
    np.testing.assert_array_equal(ax.lines[2].get_xydata().T, closed.states[:2])
    for reference, rows in ((traj, traj.states[:2]), (closed, closed.reference[:2]),
                            (open_loop, open_loop.reference[:2])):
        line = next(ln for ln in fc.plot_paths(closed, reference=reference).axes[0].lines
                    if ln.get_label() == "reference")
        np.testing.assert_array_equal(line.get_xydata().T, rows)
    assert closed.reference_names[:2] == ("phi_d", "r_d")
    ax = fc.plot_paths(closed, coordinates=("r", "s")).axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("r [m]", "s [m/s]")


def test_tracking_error_of_outputs_in_different_units(arm):
    _, closed, open_loop, _ = arm
    fig = fc.plot_tracking_error([open_loop, closed], labels=["open", "closed"])
    phi_ax, r_ax = fig.axes                       # rad and m: one panel each, signed
    assert (phi_ax.get_ylabel(), r_ax.get_ylabel()) == ("phi - phi_d [rad]", "r - r_d [m]")
    np.testing.assert_array_equal(phi_ax.lines[1].get_ydata(), closed.tracking_error[0])
    rms = np.sqrt(np.mean(closed.tracking_error[1] ** 2))   # RMS of r alone, in m
    assert f"closed (RMS {rms:.3g} m)" in {t.get_text() for t in r_ax.get_legend().get_texts()}
    log = fc.plot_tracking_error(closed, log=True).axes[0]
    assert log.get_yscale() == "log" and log.get_ylabel() == "|phi - phi_d| [rad]"


def test_states_inputs_plan_and_lyapunov_of_the_arm(arm):
    traj, closed, _, regulator = arm
    assert [a.get_ylabel() for a in fc.plot_states(closed).axes] == [
        "phi [rad]", "r [m]", "w [rad/s]", "s [m/s]"]
    assert [a.get_ylabel() for a in fc.plot_inputs(closed).axes] == ["tau [N*m]", "F [N]"]
    assert [a.get_ylabel() for a in fc.plot_inputs(traj).axes] == ["tau [N*m]", "F [N]"]
    fig = plot_trajectory(traj)
    assert [a.get_ylabel() for a in fig.axes] == ["r [m]", "tau [N*m]", "F [N]"]
    assert fig.axes[0].get_xlabel() == "phi [rad]"
    assert fc.plot_states(traj).axes[0].get_title().endswith("planned reference of polar-arm")
    ax = fc.plot_lyapunov(regulator).axes[0]      # V of the model file's [lyapunov]
    assert ax.get_yscale() == "log"
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), regulator.V)
    assert regulator.V[-1] < 1e-3 * regulator.V[0]


def test_paths_need_two_states_and_known_coordinates(arm):
    one = SimulationResult("integrator", "open-loop", np.arange(3.0), np.zeros((1, 3)),
                           np.zeros((1, 3)), np.zeros((1, 3)), ("q",), ("u",))
    with pytest.raises(fc.InputError, match=r"\['q'\].*plot_states"):
        fc.plot_paths(one)
    with pytest.raises(fc.InputError, match=r"\['x'\].*Fix: pass coordinates="):
        fc.plot_paths(arm[1], coordinates=("phi", "x"))
    with pytest.raises(fc.InputError, match=r"coordinates='phi'.*Fix"):
        fc.plot_paths(arm[1], coordinates="phi")
