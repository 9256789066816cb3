"""A crash never reads as an answer: injected back-end failures and the exit statuses.

Exit statuses mean one thing each: 0 proven, 1 refuted (a checked counterexample), 2 bad
input, 3 unknown, 4 an internal error. A numerical back end that fails inside a method of
proof -- a solver's panic (a ``BaseException``, as pyo3 raises it), a ``LinAlgError`` --
makes that method give up and the others go on; a time alarm that lands while it is being
disarmed never escapes its step.
"""

from __future__ import annotations

import signal
import sys

import numpy as np
import pytest
import sympy as sp

from flatctl.cli import EXIT_INTERNAL, EXIT_OK, EXIT_REFUTED, EXIT_UNKNOWN, main
from flatctl.symbolic import System
from flatctl.verify import verify_lyapunov
from flatctl.verify import _budget

from _support import break_command

x, y = sp.symbols("x y", real=True)


class PanicException(BaseException):
    """What pyo3 raises for a Rust panic (Clarabel's 'Eigval error: Eigen(1)')."""


def test_a_solver_panic_makes_the_sum_of_squares_give_up_and_the_rest_go_on(monkeypatch):
    import cvxpy

    def panic(self, *args, **kwargs):
        raise PanicException("Eigval error: Eigen(1)")
    monkeypatch.setattr(cvxpy.Problem, "solve", panic)
    # -V-dot = (x^2 - y)^2 + y^2 is a sum of squares but no term-by-term or quadratic fact
    f = (-x**3 + x * y, -y)
    sys_ = System.create("sos-needed", ["x", "y"], [], {"x": f[0], "y": f[1]})
    V = x**2 / 2 + y**2 / 2
    res = verify_lyapunov(sys_, V)
    assert res.status in ("unknown", "proven")         # never a crash, never refuted
    assert any("gave up: PanicException" in s for s in res.unknown_steps)


def test_a_linalg_error_makes_the_quadratic_form_give_up(monkeypatch):
    from flatctl.verify import _proofs

    def broken(*args, **kwargs):
        raise np.linalg.LinAlgError("Singular matrix")
    monkeypatch.setattr(_proofs, "_quadratic", broken)
    # V = x^2 + x y + y^2 is positive definite: a quadratic form, and a sum of squares
    sys_ = System.create("sink", ["x", "y"], [], {"x": -x, "y": -y})
    res = verify_lyapunov(sys_, x**2 + x * y + y**2)
    assert res.proven                                   # the sum of squares still proves it
    assert any("gave up: LinAlgError" in s for s in res.unknown_steps)


def test_an_alarm_landing_while_it_is_disarmed_never_escapes(monkeypatch):
    # the budget's timer signal can fire inside _Alarm.__exit__ (its handler re-arms it):
    # the exit disarms again instead of letting OutOfTime out of the step
    if not hasattr(signal, "setitimer"):
        pytest.skip("no interval timer here")
    real = signal.setitimer
    calls = {"n": 0}

    def racing(which, seconds, *rest):
        calls["n"] += 1
        if seconds == 0 and calls["n"] == 2:        # the first disarm: the alarm lands
            real(which, 0)
            raise _budget.OutOfTime
        return real(which, seconds, *rest)
    monkeypatch.setattr(signal, "setitimer", racing)
    budget = _budget.Budget(30)
    assert budget.run("a step", lambda: "done") == "done"
    assert calls["n"] >= 3 and budget.exhausted == []
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)


def _verify_exit(capsys, path):
    status = main(["verify", str(path)])
    capsys.readouterr()
    return status


def test_verify_exit_statuses(tmp_path, capsys):
    model = tmp_path / "m.toml"
    base = ('name = "m"\nstates = ["x", "y"]\ninputs = []\n{extra}[dynamics]\nx = "{fx}"\n'
            'y = "{fy}"\n[lyapunov]\nV = "{V}"\n')
    model.write_text(base.format(fx="-x", fy="-y", V="x**2 + y**2", extra=""))
    assert _verify_exit(capsys, model) == EXIT_OK
    model.write_text(base.format(fx="x", fy="-y", V="x**2 + y**2", extra=""))
    assert _verify_exit(capsys, model) == EXIT_REFUTED
    model.write_text(base.format(fx="-x", fy="-x**2 - y**2", V="x**2 + y",
                                 extra='domain = ["y >= 0"]\n'))
    assert _verify_exit(capsys, model) == EXIT_UNKNOWN


def test_an_internal_error_is_exit_4_never_refuted(capsys, monkeypatch):
    monkeypatch.delenv("FLATCTL_DEBUG", raising=False)
    break_command(monkeypatch, "gains", "boom")
    status = main(["gains", "--poles", "-1,-2"])
    err = capsys.readouterr().err
    assert status == EXIT_INTERNAL == 4 and "internal error: RuntimeError: boom" in err


def test_a_panic_reaching_the_cli_is_exit_4(capsys, monkeypatch):
    from flatctl.flat import _poles

    def panics(*args, **kwargs):
        raise PanicException("Eigval error")
    monkeypatch.delenv("FLATCTL_DEBUG", raising=False)
    monkeypatch.setattr("flatctl.flat.design_gains", panics)
    assert _poles is not None
    status = main(["gains", "--poles", "-1,-2"])
    err = capsys.readouterr().err
    assert status == EXIT_INTERNAL and "internal error: PanicException" in err
    assert "Traceback" not in err
    assert sys.exc_info() == (None, None, None)
