"""The command line at its edges: help, --version, refused options, checks before work,
one-line OS errors, warnings, Ctrl-C (exit 130), memory, fix hints in CLI spelling, one
gain vocabulary."""

import argparse
import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import flatctl
from flatctl.cli import EXIT_INTERRUPTED, build_parser, main
from flatctl.cli import _main as cli_main
from flatctl.cli._edges import cli_spelling, os_error_message
from flatctl.sim import MAX_RESULT_BYTES, monte_carlo_bytes

from _support import EXAMPLES, break_command

HOVER = str(EXAMPLES / "hovercraft.toml")


def run(capsys, *argv):
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


# ---------------------------------------------------------------- help and version
def test_version(capsys):
    status, out, _ = run(capsys, "--version")
    assert status == 0 and out.strip() == f"flatctl {flatctl.__version__}"


def test_every_subcommand_has_a_description_and_every_flag_help():
    commands = _subparsers(build_parser())
    assert set(commands) >= {"verify", "flatness", "gains", "plan", "simulate", "codegen",
                             "demo"}   # and any command added later: the rule holds for all
    for name, p in commands.items():
        assert p.description and len(p.description) > 60, name
        for action in p._actions:
            assert action.help, f"{name} {action.option_strings or action.dest} has no help"


def test_help_shows_the_defaults(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "sample time, s (default 0.005; --law lqr|mpc 0.1," in text
    assert "(default: pose and regulators 25, Monte Carlo 60, trackers the reference's tf)" \
        in text
    assert "(default: None)" not in text and "(default: False)" not in text


# ---------------------------------------------------------------- refused options
@pytest.mark.parametrize("argv, fragment", [
    (["simulate", "track", "--x0", "0,0,0"], "--x0 does not apply to 'simulate track': a "
                                             "tracker starts on its reference"),
    (["simulate", "pose", "--monte-carlo", "30", "--plot", "mc.png"], "a Monte Carlo writes "
                                                                      "no figure"),
    (["simulate", "pose", "--x0", "1,1,0", "--box", "3"], "it needs --monte-carlo N"),
    (["simulate", "pose", "--x0", "1,1,0", "--seed", "1"], "this run has neither"),
    (["simulate", "pose", "--x0", "1,1,0", "--force"], "no --plot is given"),
    (["simulate", "pose", "--x0", "1,1,0", "--poles", "-1,-2"], "--poles does not apply"),
    (["simulate", "track", "--goal", "1,1,0"], "--goal does not apply"),
    (["simulate", HOVER, "--law", "lyapunov", "--x0", "0,0,0,0", "--kp", "2"],
     "--kp does not apply to 'simulate hovercraft.toml --law lyapunov'"),
    (["simulate", HOVER, "--law", "tracker", "--poles", "-1,-2", "--x0", "0,0,0,0"],
     "--x0 does not apply"),
    (["codegen", "pose", "--out", "OUT", "--kp", "2"], "--kp does not apply to 'codegen pose'"),
    (["codegen", "tracker", "--out", "OUT", "--kp", "2", "--kd", "2", "--param", "k=1"],
     "--param does not apply"),
    (["codegen", HOVER, "--law", "lyapunov", "--out", "OUT", "--k1", "1"], "--k1 does not "
                                                                           "apply"),
    (["plan", "unicycle", "--x0", "0,0,0", "--xf", "1,0,0", "--param", "k=1"],
     "'unicycle' has no parameters"),
    (["plan", "unicycle", "--x0", "0,0,0", "--xf", "1,0,0", "--force"], "no --plot is given"),
    (["gains", "--poles", "-1,-2", "--omega-n", "2"], "--omega-n goes with --zeta"),
    (["verify", "pose", "--param", "k1=1"], "takes no --estimate-region or --param"),
])
def test_an_option_that_does_not_apply_is_refused(capsys, tmp_path, argv, fragment):
    argv = [str(tmp_path / "out") if a == "OUT" else a for a in argv]
    status, out, err = run(capsys, *argv)
    assert status == 2 and fragment in err and out == "", err
    assert err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize("argv, fragment", [
    (["simulate", "track", "--dt", "10"], "--dt 10 s gives 1 step(s) over tf = 18.1"),
    (["simulate", "pose", "--x0", "1,1,0", "--dt", "30"], "gives 0 step(s) over tf = 25 s"),
    (["simulate", "pose", "--x0", "1,1,0", "--tf", "0.01"], "a sampled run needs at least 10"),
])
def test_a_run_of_a_few_steps_is_refused(capsys, argv, fragment):
    status, _, err = run(capsys, *argv)
    assert status == 2 and fragment in err, err


# ---------------------------------------------------------------- files, before the work
@pytest.fixture
def no_planning(monkeypatch):
    """Planning that fails loudly: a check that runs before the work never reaches it."""
    import flatctl.planning as planning

    def boom(*args, **kwargs):
        raise AssertionError("the planner ran before the output path was checked")
    monkeypatch.setattr(planning, "plan", boom)


PLAN = ["plan", "unicycle", "--x0", "0,0,0", "--xf", "1,0,0"]


def test_a_plot_path_that_is_a_directory_says_so_before_any_work(capsys, tmp_path,
                                                                 no_planning):
    status, _, err = run(capsys, *PLAN, "--plot", tmp_path)
    assert status == 2 and f"--plot '{tmp_path}' is a directory" in err
    assert "figure.png" in err and "--force" not in err


@pytest.mark.parametrize("name, fragment", [
    ("missing/plan.png", "the folder"), ("plan.svg", "must end in .png or .pdf"),
])
def test_bad_plot_paths_are_refused_before_any_work(capsys, tmp_path, no_planning, name,
                                                    fragment):
    status, _, err = run(capsys, *PLAN, "--plot", tmp_path / name)
    assert status == 2 and fragment in err, err


def test_an_existing_plot_needs_force_before_any_work(capsys, tmp_path, no_planning):
    figure = tmp_path / "plan.png"
    figure.write_bytes(b"mine")
    status, _, err = run(capsys, *PLAN, "--plot", figure)
    assert status == 2 and "pass --force" in err and figure.read_bytes() == b"mine"


def test_an_output_directory_that_is_a_file_is_refused(capsys, tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    status, _, err = run(capsys, "codegen", "pose", "--out", blocker)
    assert status == 2 and "is a file, not a directory" in err
    status, _, err = run(capsys, "codegen", "pose", "--out", blocker / "sub")
    assert status == 2 and "a part of the path is a file" in err


def test_os_errors_are_one_line_naming_the_path(capsys, monkeypatch):
    def denied(args):
        raise PermissionError(13, "Permission denied", "out/tracker.c")
    monkeypatch.setattr(cli_main, "cmd_gains", denied)
    status, out, err = run(capsys, "gains", "--poles", "-1,-2")
    assert status == 2 and out == ""
    assert err == ("flatctl gains: error: file 'out/tracker.c': Permission denied. Fix: "
                   "choose a writable location.\n")
    message = os_error_message(FileNotFoundError(2, "No such file or directory", "a/b.json"))
    assert message == "file 'a/b.json': No such file or directory. Fix: check the path."
    assert "Errno" not in os_error_message(FileExistsError(17, "File exists", "c"))


# ---------------------------------------------------------------- Ctrl-C and memory
def test_ctrl_c_is_one_line_and_exit_130(capsys, monkeypatch):
    def interrupted(args):
        raise KeyboardInterrupt
    monkeypatch.setattr(cli_main, "cmd_gains", interrupted)
    status, out, err = run(capsys, "gains", "--poles", "-1,-2")
    assert status == EXIT_INTERRUPTED == 130 and out == ""
    assert err == "flatctl gains: interrupted (Ctrl-C)\n"


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child needs POSIX signals")
def test_ctrl_c_during_a_monte_carlo_prints_the_runs_finished():
    # the run says when its first runs are done (its progress on stderr); the signal goes
    # then, however long the import and the build took: no clock, no sleep
    proc = subprocess.Popen([sys.executable, "-m", "flatctl", "simulate", "pose",
                             "--monte-carlo", "1000000", "--seed", "1", "--json",
                             "--progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0)
    try:
        seen = b""
        while b"monte carlo" not in seen:      # unbuffered: communicate() reads the rest
            byte = os.read(proc.stderr.fileno(), 1)
            assert byte, f"the run ended before any progress: {seen!r}"
            seen += byte
        proc.send_signal(signal.SIGINT)
        out, rest = proc.communicate(timeout=600)     # a hang guard only
    finally:
        proc.kill()
    err = (seen + rest).decode()
    assert proc.returncode == 130, err
    data = json.loads(out)
    assert data["interrupted"] is True and data["requested"] == 1_000_000
    assert 0 < data["runs"] < 1_000_000 and data["converged_fraction"] == 1.0
    # the last line is the interruption's own, after the progress line it ended
    last = err.strip().splitlines()[-1]
    assert last.startswith("flatctl simulate: interrupted (Ctrl-C) "
                           f"after {data['runs']} of 1000000")
    assert "Traceback" not in err


def test_a_monte_carlo_that_would_not_fit_is_refused_with_the_number(capsys):
    status, _, err = run(capsys, "simulate", "pose", "--monte-carlo", "1000000000")
    steps = 60 * 200        # the Monte Carlo default tf = 60 s at dt = 0.005 s
    size = monte_carlo_bytes(3, 2, 10**9, steps)
    assert status == 2
    assert f"about {size / 2**30:.1f} GiB" in err and "limit 2 GiB" in err
    assert f"at most {10**9 * MAX_RESULT_BYTES // size} runs per call" in err


# ---------------------------------------------------------------- warnings
def test_a_goal_equal_to_the_start_warns(capsys):
    status, out, err = run(capsys, *PLAN[:4], "--xf", "0,0,0", "--N", "10", "--json")
    assert status == 0
    assert "warning: the goal xf equals the start x0" in err
    assert json.loads(out)["tf"] < 1e-5


def test_not_converged_at_tf_is_a_field_and_a_warning(capsys):
    status, out, err = run(capsys, "simulate", "pose", "--x0", "-1,-1,0", "--json")
    data = json.loads(out)
    assert status == 0 and data["converged"] is False
    assert data["final_heading_error"] == pytest.approx(0.0117, abs=5e-4)   # > 0.01 rad
    assert "warning: not converged at tf = 25 s" in err and "a longer --tf" in err
    status, out, err = run(capsys, "simulate", "pose", "--x0", "-1,-1,0", "--tf", "40",
                           "--json")
    assert json.loads(out)["converged"] is True and err == ""


def test_the_start_at_the_goal_warns(capsys):
    status, _, err = run(capsys, "simulate", "pose", "--x0", "1,2,0", "--goal", "1,2,0")
    assert status == 0 and "the start --x0 1,2,0 is the goal" in err


# ---------------------------------------------------------------- hints and gains
def test_fix_hints_are_spelled_for_the_command_line(capsys):
    status, _, err = run(capsys, "gains", "--poles", "-1,2")
    assert status == 2 and "or pass --allow-unstable" in err and "allow_unstable" not in err
    flags = {"--force"}
    assert cli_spelling("Fix: pass force=True (CLI: --force) to overwrite.", flags) == \
        "Fix: pass --force to overwrite."
    # a hint whose flag the command lacks is left out, not mistranslated
    assert cli_spelling("Fix: choose Re < 0 (e.g. -1) or pass allow_unstable=True.", flags) \
        == "Fix: choose Re < 0 (e.g. -1)."
    assert "--param NAME=VALUE" in cli_spelling("Fix: pass params={name: value}.",
                                                {"--param"})


def test_one_gain_vocabulary(capsys):
    status, out, _ = run(capsys, "gains", "--poles", "-1,-2")
    assert status == 0 and "k0=2, k1=3 (kp=2, kd=3)" in out
    status, out, _ = run(capsys, "gains", "--poles", "-1,-2;-1,-2,-3", "--json")
    assert json.loads(out)["named_gains"] == [{"kp": 2.0, "kd": 3.0},
                                              {"k0": 6.0, "k1": 11.0, "k2": 6.0}]
    # simulate track takes --poles too: -1 +/- 1j are its default gains kp = kd = 2
    status, by_poles, err = run(capsys, "simulate", "track", "--poles", "-1+1j,-1-1j",
                                "--dt", "0.01", "--json")
    assert status == 0, err
    status, by_gains, err = run(capsys, "simulate", "track", "--kp", "2", "--kd", "2",
                                "--dt", "0.01", "--json")
    a, b = json.loads(by_poles), json.loads(by_gains)
    assert a["final_state"] == pytest.approx(b["final_state"], abs=1e-12)
    assert math.isclose(a["rms_error"], b["rms_error"], abs_tol=1e-12)


def test_the_demo_lists_its_c_files_in_their_folder():
    from flatctl.cli import DemoReport
    numbers = {"vdot": "-k", "verdict": "negative semidefinite", "lasalle": "x = 0",
               "asymptotically_stable": True, "J": "J", "det": "v", "singular_set": "v = 0",
               "poles": "-1 +/- 1j", "kp": 2.0, "kd": 2.0, "max_pole_error": 0.0,
               "plan_tf": 18.1, "plan_cost": 22.2, "plan_status": "Solve_Succeeded",
               "plan_solve_seconds": 0.02, "parking": {},
               "monte_carlo": {"converged_fraction": 1.0, "runs": 2, "steps_per_second": 1e6},
               "tracking": {"closed_rms": 0.02, "closed_rms_noise_free": 3e-4,
                            "open_rms": 1.2, "noise_std": 0.447},
               "codegen": {"skipped": "no compiler"}}
    out = Path("demo")
    report = DemoReport(out, numbers, (out / "plan.png", out / "c" / "tracker.c"),
                        {"total": 1.0}).report()
    assert "files in demo: plan.png, c/tracker.c" in report


def test_an_unexpected_exception_is_one_line_and_exit_1(capsys, monkeypatch):
    # a defect of flatctl's (here: a command that raises RuntimeError) is one line naming
    # it, exit 1; FLATCTL_DEBUG=1 lets the traceback through for the bug report
    break_command(monkeypatch, "gains", "boom\nsecond line")
    monkeypatch.delenv("FLATCTL_DEBUG", raising=False)
    status, out, err = run(capsys, "gains", "--poles", "-1,-2")
    assert status == 1 and out == ""
    assert err.count("\n") == 1 and "internal error: RuntimeError: boom --" in err
    assert "second line" not in err and "FLATCTL_DEBUG=1" in err
    monkeypatch.setenv("FLATCTL_DEBUG", "1")
    with pytest.raises(RuntimeError, match="boom"):
        main(["gains", "--poles", "-1,-2"])


# ---------------------------------------------------------------- found by a new user
CART = """\
name = "cart-damper"
states = ["p", "v"]
inputs = ["F"]
positive = ["m", "b"]

[parameters]
m = 1.5
b = 0.4

[dynamics]
p = "v"
v = "(F - b*v)/m"

[flatness]
outputs = ["p"]

[plan]
x0 = [0, 0]
xf = [2, 0]
bounds = {F = [-1, 1]}
tf = 5
"""


def test_compare_scores_a_model_on_its_flat_outputs(capsys, tmp_path):
    # flat output p (no x, y): every tracker is scored on p, the one the flatness
    # tracker tracks (it used to fail with "tuple.index(x): x not in tuple")
    model = tmp_path / "cart.toml"
    model.write_text(CART)
    status, out, err = run(capsys, "compare", model, "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["outputs"] == ["p"]
    assert set(data["trackers"]) == {"open loop", "flatness", "tv-lqr", "mpc"}
    for name, score in data["trackers"].items():
        assert math.isfinite(score["rms_error"]) and score["input_bound_violations"] == 0, name
    # closed loops track closer than open loop under the same noise
    assert data["trackers"]["flatness"]["rms_error"] < data["trackers"]["open loop"]["rms_error"]


def test_compare_checks_its_plot_path_and_noise_before_it_runs(capsys, tmp_path, monkeypatch):
    model = tmp_path / "cart.toml"
    model.write_text(CART)
    import flatctl.sim as fsim

    def no_work(*args, **kwargs):
        raise AssertionError("compare ran although its pre-checks should have refused")

    monkeypatch.setattr(fsim, "compare_trackers", no_work)
    status, out, err = run(capsys, "compare", model, "--plot", tmp_path / "nodir" / "c.png")
    assert status == 2 and "--plot" in err and "does not exist" in err and out == ""
    (tmp_path / "c.png").write_bytes(b"mine")
    status, _, err = run(capsys, "compare", model, "--plot", tmp_path / "c.png")
    assert status == 2 and "--force" in err
    assert (tmp_path / "c.png").read_bytes() == b"mine"
    status, _, err = run(capsys, "compare", model, "--noise", "-1")
    assert status == 2 and "--noise must be a finite number >= 0" in err


@pytest.mark.parametrize("command", ["simulate", "sweep"])
def test_a_zero_horizon_is_refused_not_read_as_the_default(capsys, tmp_path, command):
    model = tmp_path / "cart.toml"
    model.write_text(CART)
    extra = ["--starts", "2", "--tf", "1"] if command == "sweep" else []
    status, _, err = run(capsys, command, model, "--law", "mpc", "--horizon", "0", *extra)
    assert status == 2 and "--horizon must be >= 1" in err


def test_value_hints_use_the_flags_and_stay_when_the_command_lacks_them():
    assert cli_spelling("dt must be > 0; got -0.1. Fix: e.g. dt=0.1.", {"--dt"}) == \
        "dt must be > 0; got -0.1. Fix: e.g. --dt 0.1."
    assert cli_spelling("Fix: e.g. tf=10.0.", {"--tf"}) == "Fix: e.g. --tf 10.0."
    assert cli_spelling("Fix: e.g. noise_std=0.2.", {"--noise"}) == "Fix: e.g. --noise 0.2."
    # no --dt on this command: the library's spelling is kept, not cut to "e.g. 0.1"
    assert cli_spelling("Fix: e.g. dt=0.1.", {"--tf"}) == "Fix: e.g. dt=0.1."


def test_a_tracker_off_the_plans_grid_is_told_the_plans_step(capsys, tmp_path):
    # the plan steps 5.05 s / 50; the TV-LQR runs at 0.1 s, ends at 5.0 s and cannot
    # reproduce the reference between its knots: the warning says both, and the step it
    # suggests makes the run exact
    model = tmp_path / "cart.toml"
    model.write_text(CART.replace("tf = 5\n", "tf = 5.05\n"))
    status, _, err = run(capsys, "simulate", model, "--law", "lqr")
    assert status == 0
    assert "not converged at tf = 5 s (the last whole step of 0.1 s before the reference's " \
           "tf = 5.05 s)" in err
    suggested = err.split("or --dt ")[1].split(" ")[0]
    assert float(suggested) == pytest.approx(0.101, rel=1e-12)
    status, out, err = run(capsys, "simulate", model, "--law", "lqr", "--dt", suggested,
                           "--json")
    data = json.loads(out)
    assert status == 0 and data["converged"] and data["final_position_error"] < 1e-9
    assert "not converged" not in err
