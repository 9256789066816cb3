"""The command line at its edges: help, refused options, checks before work, one-line OS
errors, Ctrl-C (exit 130), fix hints in CLI spelling.
"""

import argparse

import pytest

from flatctl.cli import EXIT_INTERRUPTED, _main as cli_main, build_parser
from flatctl.cli._edges import cli_spelling, os_error_message

from _support import EXAMPLES, run_cli

HOVER = str(EXAMPLES / "hovercraft.toml")


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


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
    status, out, err = run_cli(capsys, *argv)
    assert status == 2 and fragment in err and out == "", err
    assert err.count("\n") == 1 and "Traceback" not in err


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
    status, _, err = run_cli(capsys, *PLAN, "--plot", tmp_path)
    assert status == 2 and f"--plot '{tmp_path}' is a directory" in err
    assert "figure.png" in err and "--force" not in err


@pytest.mark.parametrize("name, fragment", [
    ("missing/plan.png", "the folder"), ("plan.svg", "must end in .png or .pdf"),
])
def test_bad_plot_paths_are_refused_before_any_work(capsys, tmp_path, no_planning, name,
                                                    fragment):
    status, _, err = run_cli(capsys, *PLAN, "--plot", tmp_path / name)
    assert status == 2 and fragment in err, err


def test_an_existing_plot_needs_force_before_any_work(capsys, tmp_path, no_planning):
    figure = tmp_path / "plan.png"
    figure.write_bytes(b"mine")
    status, _, err = run_cli(capsys, *PLAN, "--plot", figure)
    assert status == 2 and "pass --force" in err and figure.read_bytes() == b"mine"


def test_an_output_directory_that_is_a_file_is_refused(capsys, tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    status, _, err = run_cli(capsys, "codegen", "pose", "--out", blocker)
    assert status == 2 and "is a file, not a directory" in err
    status, _, err = run_cli(capsys, "codegen", "pose", "--out", blocker / "sub")
    assert status == 2 and "a part of the path is a file" in err


def test_os_errors_are_one_line_naming_the_path(capsys, monkeypatch):
    def denied(args):
        raise PermissionError(13, "Permission denied", "out/tracker.c")
    monkeypatch.setattr(cli_main, "cmd_gains", denied)
    status, out, err = run_cli(capsys, "gains", "--poles", "-1,-2")
    assert status == 2 and out == ""
    assert err == ("flatctl gains: error: file 'out/tracker.c': Permission denied. Fix: "
                   "choose a writable location.\n")
    message = os_error_message(FileNotFoundError(2, "No such file or directory", "a/b.json"))
    assert message == "file 'a/b.json': No such file or directory. Fix: check the path."
    assert "Errno" not in os_error_message(FileExistsError(17, "File exists", "c"))


def test_ctrl_c_is_one_line_and_exit_130(capsys, monkeypatch):
    def interrupted(args):
        raise KeyboardInterrupt
    monkeypatch.setattr(cli_main, "cmd_gains", interrupted)
    status, out, err = run_cli(capsys, "gains", "--poles", "-1,-2")
    assert status == EXIT_INTERRUPTED == 130 and out == ""
    assert err == "flatctl gains: interrupted (Ctrl-C)\n"


def test_fix_hints_are_spelled_for_the_command_line(capsys):
    status, _, err = run_cli(capsys, "gains", "--poles", "-1,2")
    assert status == 2 and "or pass --allow-unstable" in err and "allow_unstable" not in err
    flags = {"--force"}
    assert cli_spelling("Fix: pass force=True (CLI: --force) to overwrite.", flags) == \
        "Fix: pass --force to overwrite."
    # a hint whose flag the command lacks is left out, not mistranslated
    assert cli_spelling("Fix: choose Re < 0 (e.g. -1) or pass allow_unstable=True.", flags) \
        == "Fix: choose Re < 0 (e.g. -1)."
    assert "--param NAME=VALUE" in cli_spelling("Fix: pass params={name: value}.",
                                                {"--param"})


def test_value_hints_use_the_flags_and_stay_when_the_command_lacks_them():
    assert cli_spelling("dt must be > 0; got -0.1. Fix: e.g. dt=0.1.", {"--dt"}) == \
        "dt must be > 0; got -0.1. Fix: e.g. --dt 0.1."
    assert cli_spelling("Fix: e.g. tf=10.0.", {"--tf"}) == "Fix: e.g. --tf 10.0."
    assert cli_spelling("Fix: e.g. noise_std=0.2.", {"--noise"}) == "Fix: e.g. --noise 0.2."
    # no --dt on this command: the library's spelling is kept, not cut to "e.g. 0.1"
    assert cli_spelling("Fix: e.g. dt=0.1.", {"--tf"}) == "Fix: e.g. dt=0.1."
