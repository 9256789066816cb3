"""Short reprs and notebook displays of every result object of the package
(flatctl.symbolic's ``short`` and ``html_table``, used by every stage's results).

A repr names the object and its key numbers in under MAX_REPR characters (a dataclass's
default repr prints every array and expression it holds: thousands of characters for a
planned trajectory); the notebook hooks return strings that IPython's own display
formatters (the public consumer of the hooks) accept.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import flatctl as fc
from flatctl.codegen import find_compiler
from flatctl.flat import check_gains
from flatctl.symbolic import html_table, short

from _support import EXAMPLES, rich_latex

#: The longest repr accepted (the issue's "under ~300 characters").
MAX_REPR = 300


def rich_html(obj) -> str | None:
    """What a notebook shows for ``obj`` as HTML, through IPython's HTML formatter."""
    formatters = pytest.importorskip("IPython.core.formatters")
    return formatters.HTMLFormatter()(obj)


@pytest.fixture(scope="module")
def objects(tmp_path_factory):
    """One object of every result type, by name (the C ones only with a compiler)."""
    x, y = sp.symbols("x y", real=True)
    spiral = fc.System.create("spiral", ["x", "y"], [], {"x": -x + y, "y": -x - y})
    eu = fc.extended_unicycle()
    flat = fc.flatness(eu, ["x", "y"])
    pose = fc.PoseController(goal=(1.0, -2.0, 0.7))
    traj = fc.plan(eu, [0, 0, 1, 0], [5, 2, 1, 0], N=10, tf=5.0, bounds={"a": (-2, 2)})
    out = {
        "System": fc.pose_system(),
        "ModelFile": fc.load_model(EXAMPLES / "extended_unicycle.toml"),
        "LyapunovResult": fc.verify_lyapunov(spiral, (x**2 + y**2) / 2, {}),
        "RegionEstimate": fc.estimate_region(spiral, (x**2 + y**2) / 2),
        "FlatnessResult": flat,
        "FlatParametrization": flat.parametrization,
        "GainDesign": fc.design_gains([[-1, -2], [-1.5, -2.5]]),
        "GainCheck": check_gains([-1, -2], (2.0, 3.0)),
        "FeedbackLaw": fc.pose_feedback_law(),
        "CompiledLaw": fc.compile_law(fc.pose_feedback_law(), dict(pose.params)),
        "PoseController": pose,
        "FlatTracker": fc.FlatTracker(kp=2.0, kd=2.0),
        "KinematicTracker": fc.KinematicTracker(kp=2.0, kd=2.0),
        "OCPProblem": traj.problem,
        "Trajectory": traj,
        "SimulationResult": fc.simulate(fc.unicycle(), pose, [0, 0, 0], tf=1.0, dt=0.01),
        "MonteCarloResult": fc.monte_carlo(fc.unicycle(), pose, [[0, 0, 0], [1, 1, 0]],
                                           tf=1.0, dt=0.01, trajectories=True,
                                           progress=False),
    }
    # a directory with a long name: the repr shows the directory's name only
    where = tmp_path_factory.mktemp("c" * 80)
    out["CodegenResult"] = fc.generate_c(pose, where, "pose_controller")
    if find_compiler() is not None:
        out["VerifyReport"] = fc.verify_c(where, "pose_controller")
    return out


def test_every_repr_is_short_and_says_what_it_is(objects):
    expected = {"System", "ModelFile", "LyapunovResult", "RegionEstimate", "FlatnessResult",
                "FlatParametrization", "GainDesign", "GainCheck", "FeedbackLaw",
                "CompiledLaw", "PoseController", "FlatTracker", "KinematicTracker",
                "OCPProblem", "Trajectory", "SimulationResult", "MonteCarloResult",
                "CodegenResult"} | ({"VerifyReport"} if find_compiler() is not None else set())
    assert set(objects) == expected
    lengths = {name: len(repr(obj)) for name, obj in objects.items()}
    print("\nrepr lengths:", lengths)
    too_long = {name: n for name, n in lengths.items() if n >= MAX_REPR}
    assert not too_long, too_long
    for name, obj in objects.items():
        assert repr(obj).startswith(type(obj).__name__ + "("), name
        assert "\n" not in repr(obj), name
    assert "5 s" in repr(objects["OCPProblem"]) and "N=10" in repr(objects["Trajectory"])
    assert "'pose' on 'unicycle', 100 steps" in repr(objects["SimulationResult"])
    assert "2 runs of 100 steps" in repr(objects["MonteCarloResult"])
    assert "c" * 80 not in repr(objects["CodegenResult"])


def test_reprs_stay_short_for_long_names():
    names = [f"state_with_a_long_name_{i}" for i in range(30)]
    sys = fc.System.create("a" * 64, names, ["u"], {n: sp.Symbol("u") for n in names})
    traj = fc.Trajectory(sys, [0.0, 1.0], np.zeros((30, 2)), np.zeros((1, 2)))
    assert len(repr(sys)) < MAX_REPR and len(repr(traj)) < MAX_REPR
    assert "..." in repr(sys)


def test_notebook_displays_are_strings(objects):
    law = rich_latex(objects["FeedbackLaw"])
    assert law.startswith("$$\\begin{aligned}") and "v_{max}" in law
    memory = rich_latex(objects["KinematicTracker"].law)
    assert "v^{+}" in memory  # the update of the carried speed
    for name in ("System", "LyapunovResult", "FlatnessResult", "GainDesign"):
        assert isinstance(rich_latex(objects[name]), str), name
    traj = rich_html(objects["Trajectory"])
    assert traj.startswith("<table>") and "extended-unicycle" in traj
    assert "Solve_Succeeded" in traj
    run = rich_html(objects["SimulationResult"])
    assert "&#x27;pose&#x27; on &#x27;unicycle&#x27;" in run and "100 of 0.01 s" in run
    assert "converged" in rich_html(objects["MonteCarloResult"])


def test_display_helpers_escape_and_cut():
    assert short("x" * 100, 20) == "x" * 17 + "..." and short("a\n  b") == "a b"
    table = html_table("<script>", [("a & b", "<b>")])
    assert "<script>" not in table and "&lt;script&gt;" in table and "&amp;" in table
