"""A CLI fuzz over every subcommand: random option sets with good, bad and hostile values
end in a documented exit status -- 0 done, 1 refuted or failed, 2 bad input, 3 unknown
(130 is Ctrl-C, tested in cli/test_edges.py and cli/test_simulate.py) -- with no
traceback on either stream, no "internal error" (the CLI's last-resort line for an
exception flatctl did not expect), and nothing written beside the examples.

The options are read off the parser itself, so a subcommand or option added later is
fuzzed without touching this file. Values are drawn from a pool per kind of option
(numbers, lists, names, paths, assignments) that mixes valid values, edge values (0, -1,
1e308, nan, inf) and text that is no value at all. Values that make a valid run long
(a horizon, a number of starts) stay small so that one example takes seconds, and each
example runs under a hang guard that fails the test naming the command line.

A fixed budget of ``CI_EXAMPLES`` (every subcommand but the demo) runs by default; the
thorough tier (``-m thorough``, fresh seeds in CI) runs ``THOROUGH_EXAMPLES`` of them and
``DEMO_EXAMPLES`` of the demo, whose run takes 5-10 s (its plain run is an e2e test).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import signal
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from flatctl.cli import build_parser, main

from _support import EXAMPLES, break_command

CI_EXAMPLES = 30
THOROUGH_EXAMPLES = 440
DEMO_EXAMPLES = 12
HANG_GUARD_S = 120
DOCUMENTED = {0, 1, 2, 3}

#: Valid values per kind of option (one of them may still be wrong for a given command).
GOOD = {"number": ["1", "0.5", "2", "0.2"],
        "count": ["1", "2", "3"],
        "vector": ["0,0,0", "1,-1,0.5", "-1,-1,0", "-1,-2", "-1,-2,-3,-4", "1,2,0,0.5"],
        "assignment": ["k1=0.5", "m=1", "c=0.2", "k1=0.2:1.0:3", "omega=-1:1", "a=-0.5:0.5",
                       "x=-1:1"],
        "name": ["pose", "trk", "Pose_1"],
        "matrix": ["10,10,1,1", "1,1", "1"],
        "target": ["pose", "track", "tracker", "unicycle", "extended-unicycle",
                   str(EXAMPLES / "hovercraft.toml"),
                   str(EXAMPLES / "extended_unicycle.toml"),
                   str(EXAMPLES / "duffing_undamped.toml"),
                   str(EXAMPLES / "mass_spring_damper.toml"),
                   str(EXAMPLES / "pendulum_local.toml"),
                   str(EXAMPLES / "unicycle_lyapunov.toml")],
        "--tf": ["0.5", "1", "2"], "--dt": ["0.01", "0.1", "0.05"],
        "--timeout": ["1", "0.5"], "--box": ["1", "0.5"], "--ball": ["0.5", "0.1"],
        "--region": ["ball:0.5"], "--outputs": ["x,y", "x"],
        "--obstacle": ["0,0,0.5", "1,1,0.2"],
        "--plot": ["fig.png"], "--out": ["out", "out.nc"], "--reference": ["ref.json"],
        "--scheduler": ["sync", "threads"]}
#: Values no command should take: edge numbers, text, empty strings, hostile names.
BAD = {"number": ["0", "-1", "1e308", "-1e308", "nan", "inf", "1e-300", "abc", "", "True",
                  "0x10", "1_000"],
       "count": ["0", "-1", "nan", "1.5", "abc", "99999999999999999999"],
       "vector": ["1,2,3,4,5,6,7,8,9,10", "nan,0,0", "1e308,0,0", "a,b,c", "", ","],
       "assignment": ["k1=a:b:c", "=1", "k1", "k1=nan", "no_such=1", "x=1:0",
                      "k1=0.2:1.0:999999999"],
       "name": ["read", "sinf", "x" * 80, "../x", "\u00e9", "", "main"],
       "matrix": ["-1,1", "nan", "abc", "1,1,1,1,1", ""],
       "target": ["lqr", "unicycle_", "nothing", "", "missing.toml", "ref.json", "."],
       "--tf": ["0", "-1", "nan", "1e308", "abc"], "--dt": ["0", "-0.1", "nan", "10", "1e-12"],
       "--plot": ["fig.txt", "sub/fig.png", "", "."], "--out": ["sub/out.nc", "", ".", "out.txt"],
       "--reference": ["missing.json", ""], "--scheduler": ["nowhere:1", "", "tcp://127.0.0.1:1"]}
KINDS = {"--monte-carlo": "count", "--starts": "count", "--seeds": "count", "--N": "count",
         "--horizon": "count", "--workers": "count", "--chunk-size": "count", "--seed": "count",
         "--x0": "vector", "--xf": "vector", "--goal": "vector", "--poles": "vector",
         "--name": "name", "--Q": "matrix", "--R": "matrix", "--param": "assignment",
         "--grid": "assignment", "--limit": "assignment", "--bound": "assignment"}


def _commands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


COMMANDS = _commands()


def _pool(action: argparse.Action, bad: bool) -> list[str]:
    if action.choices:
        return ["nope", ""] if bad else list(map(str, action.choices))
    key = "target" if not action.option_strings else action.option_strings[0]
    kind = key if key in GOOD or key == "target" else KINDS.get(key, "number")
    table = BAD if bad else GOOD
    return table.get(kind) or table[KINDS.get(key, "number")]


@st.composite
def command_lines(draw, skip: tuple[str, ...] = (), only: tuple[str, ...] = ()) -> list[str]:
    """A subcommand (any of ``only``, else any but ``skip``) with some of its options: at
    most ``hostile`` of the values bad."""
    name = draw(st.sampled_from(sorted(only or set(COMMANDS) - set(skip))))
    hostile = draw(st.sampled_from([0, 0, 1, 1, 2]))
    groups: list[list[str]] = []           # the target, each flag with its value
    actions = [a for a in COMMANDS[name]._actions if not isinstance(a, argparse._HelpAction)]
    for action in actions:
        positional = not action.option_strings
        # hypothesis starts from the simplest draws (0): a required argument given, an
        # option left out; now and then a required one is left out, an option put in
        if positional or action.required:
            if draw(st.integers(0, 9)) == 9:
                continue
        elif draw(st.integers(0, 3)) < 3:
            continue
        if action.nargs == 0:
            groups.append([action.option_strings[0]])
            continue
        bad = hostile > 0 and draw(st.booleans())
        hostile -= bad
        value = draw(st.sampled_from(_pool(action, bad)))
        groups.append([value] if positional else [action.option_strings[0], value])
    # the order of the options must not matter
    return [name, *(w for g in draw(st.permutations(groups)) for w in g)]


class Hang(BaseException):
    """Raised by the hang guard (a BaseException, so no handler of flatctl's catches it)."""


def _alarm(signum, frame):
    raise Hang


def _run(argv: list[str], folder: Path) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    old_dir, old = os.getcwd(), signal.signal(signal.SIGALRM, _alarm)
    os.chdir(folder)
    signal.alarm(HANG_GUARD_S)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
                warnings.catch_warnings():
            warnings.simplefilter("default")
            try:
                status = main(argv)
            except Hang:
                pytest.fail(f"flatctl {' '.join(argv)!r} ran past {HANG_GUARD_S} s")
            except BaseException as exc:   # anything but a status is a defect
                pytest.fail(f"flatctl {' '.join(argv)!r} raised {type(exc).__name__}: {exc}")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
        os.chdir(old_dir)
    return status, out.getvalue(), err.getvalue()


def _check(argv: list[str], tmp_path_factory) -> None:
    folder = tmp_path_factory.mktemp("fuzz")
    (folder / "ref.json").write_text('{"not": "a trajectory"}')
    before = set(EXAMPLES.iterdir())
    status, out, err = _run(argv, folder)
    line = f"flatctl {' '.join(argv)}"
    assert "Traceback" not in err and "Traceback" not in out, f"{line}\n{err[-3000:]}"
    if status == 4 or "internal error" in err:   # the CLI's last resort: a defect (exit 4)
        pytest.fail(f"{line}: {err.strip()}")
    assert status in DOCUMENTED, f"{line}: exit {status}\n{err[-2000:]}"
    if status == 2:
        assert err.strip(), f"{line}: exit 2 with no message"
    assert set(EXAMPLES.iterdir()) == before, f"{line} wrote beside the examples"


FUZZ = settings(max_examples=CI_EXAMPLES, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


@FUZZ
@given(command_lines(skip=("demo",)))
def test_fuzzed_command_lines_end_in_a_documented_status(tmp_path_factory, argv):
    _check(argv, tmp_path_factory)


@pytest.mark.thorough
@settings(FUZZ, max_examples=THOROUGH_EXAMPLES)
@given(command_lines(skip=("demo",)))
def test_fuzzed_command_lines_thoroughly(tmp_path_factory, argv):
    _check(argv, tmp_path_factory)


@pytest.mark.thorough
@settings(FUZZ, max_examples=DEMO_EXAMPLES)
@given(command_lines(only=("demo",)))
def test_fuzzed_demo_command_lines(tmp_path_factory, argv):
    _check(argv, tmp_path_factory)


def test_the_fuzz_reaches_every_subcommand_and_option():
    # the strategy's pools cover every option of every subcommand the parser has
    for name, parser in COMMANDS.items():
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            for bad in (False, True):
                assert _pool(action, bad), f"{name} {action.option_strings or action.dest}"
    assert {"verify", "flatness", "gains", "plan", "simulate", "codegen", "compare",
            "sweep", "demo"} <= set(COMMANDS)


def test_the_guard_would_notice_a_traceback(tmp_path_factory, monkeypatch):
    # a command that raises an unexpected exception fails the check
    break_command(monkeypatch, "gains", "boom")
    with pytest.raises(pytest.fail.Exception, match="RuntimeError: boom"):
        _check(["gains", "--poles", "-1,-2"], tmp_path_factory)
