"""Helpers shared by the tests: reference computations, model texts and repository paths.

The reference computations (RK4, the unicycle (3.7), the pose law (3.11), the flatness
tracker (3.4)) are written out here in plain Python/numpy from the book's formulas. They
call none of flatctl's numerics (no integrator, no compiled or lambdified law), so a test
that compares flatctl against them compares two implementations that share no code.

Imported by the tests as ``from _support import ...``: tests/conftest.py puts this
directory on ``sys.path``.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

#: The repository (the directory holding src/, tests/, examples/ and notebooks/).
ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
NOTEBOOKS = ROOT / "notebooks"


# ---------------------------------------------------------------- paths in generated text
def machine_paths(*extra: str | os.PathLike) -> list[str]:
    """Absolute path prefixes that must not appear in generated files or notebook outputs.

    The directory holding the checkout, the Python environment, the user's home directory,
    the conventional home roots, plus ``extra`` (e.g. a test's scratch directory); each
    with a trailing separator so that only paths *into* them count. The filesystem root
    itself is never listed (every absolute path starts with it).
    """
    places = [ROOT.parent, Path(sys.prefix), Path.home(), *map(Path, extra)]
    prefixes = {os.path.join(str(p), "") for p in places if p != Path(p.anchor)}
    return sorted(prefixes | {"/home/", "/Users/"})


# ---------------------------------------------------------------- integration
def rk4_step(f: Callable[[np.ndarray], np.ndarray], x, dt: float) -> np.ndarray:
    """One classical Runge-Kutta step (RK4) of x' = f(x) from x over dt.

    k1 = f(x), k2 = f(x + dt/2 k1), k3 = f(x + dt/2 k2), k4 = f(x + dt k3),
    x + dt/6 (k1 + 2 k2 + 2 k3 + k4): the textbook formula in numpy, independent of the
    RK4 that flatctl builds in CasADi for planning and simulation (it is what those are
    checked against). A held input is part of ``f`` (zero-order hold: u fixed over dt);
    a feedback evaluated inside ``f`` is continuous-time feedback.
    """
    x = np.asarray(x, dtype=float)
    k1 = f(x)
    k2 = f(x + dt / 2 * k1)
    k3 = f(x + dt / 2 * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def unicycle_rhs(x, u) -> np.ndarray:
    """The unicycle (3.7): (x, y, theta)' = (v cos theta, v sin theta, omega), u = (v, omega).

    With libm's cos and sin (``math``), the functions compiled code calls as well.
    """
    return np.array([u[0] * math.cos(x[2]), u[0] * math.sin(x[2]), u[1]])


def unicycle_rk4_step(x, u, dt: float) -> np.ndarray:
    """One RK4 step (:func:`rk4_step`) of the unicycle (3.7) with u = (v, omega) held over
    dt (zero-order hold, as the simulator and the planner's transcription hold inputs).

    numpy only, so it is an independent yardstick for flatctl's CasADi RK4 (simulation,
    multiple shooting, ``Trajectory.at``).
    """
    return rk4_step(lambda s: unicycle_rhs(s, u), x, dt)


# ---------------------------------------------------------------- laws in closed form
def wrap_pi(a):
    """a wrapped to (-pi, pi] (tie: -pi -> +pi) by plain numpy modular arithmetic, not by
    flatctl's wrap (which adds a correction step near the ties; avoid those here)."""
    w = np.mod(np.asarray(a, dtype=float) + math.pi, 2 * math.pi) - math.pi
    return np.where(w <= -math.pi, w + 2 * math.pi, w)


def pose_command(states, goals, *, k1, k2, k3, v_max, omega_max, rho_eps,
                 saturation="clip") -> np.ndarray:
    """The pose controller (3.11) in the goal frame, numpy from its documented steps.

    Rows of ``states`` (x, y, theta) and ``goals`` (x_g, y_g, theta_g) -> rows (v, omega):
    goal frame (position rotated by R(theta_g)^T, heading theta - theta_g), polar
    coordinates (3.8) with alpha, delta wrapped to (-pi, pi]; (3.11)
    v = k1 rho cos(alpha), omega = k2 alpha + k1 sinc(alpha) cos(alpha) (alpha + k3 delta);
    inside rho < rho_eps: v = 0, omega = -k2 wrap(theta - theta_g); then ``"clip"`` (each
    input to its limit) or ``"scale"`` (both divided by max(1, |v|/v_max, |omega|/omega_max)).
    Not for points on a wrap tie (alpha or delta = +-pi up to rounding).

    Written from the formulas, not from flatctl's symbolic law, so it checks the compiled
    and lambdified forms of that law independently.
    """
    s = np.atleast_2d(np.asarray(states, dtype=float))
    g = np.broadcast_to(np.asarray(goals, dtype=float), s.shape)
    c, sn = np.cos(g[:, 2]), np.sin(g[:, 2])
    dx, dy = s[:, 0] - g[:, 0], s[:, 1] - g[:, 1]
    xe, ye, the = c * dx + sn * dy, -sn * dx + c * dy, s[:, 2] - g[:, 2]
    rho = np.hypot(xe, ye)
    alpha = wrap_pi(np.arctan2(ye, xe) - the + math.pi)
    delta = wrap_pi(alpha + the)
    v = np.where(rho >= rho_eps, k1 * rho * np.cos(alpha), 0.0)
    w = np.where(rho >= rho_eps,
                 k2 * alpha + k1 * np.sinc(alpha / math.pi) * np.cos(alpha) * (alpha + k3 * delta),
                 -k2 * wrap_pi(the))
    if saturation == "clip":
        v, w = np.clip(v, -v_max, v_max), np.clip(w, -omega_max, omega_max)
    else:
        scale = np.maximum(1.0, np.maximum(np.abs(v) / v_max, np.abs(w) / omega_max))
        v, w = v / scale, w / scale
    return np.column_stack([v, w])


def tracker_command(states, refs, *, kp_x, kp_y, kd_x, kd_y, v_min, a_max=None,
                    omega_max=None, v_max=None) -> np.ndarray:
    """The flatness tracker (3.4) of Example 3.1.1 for the extended unicycle, in numpy.

    Rows of ``states`` (x, y, v, theta) and ``refs`` (x_d, y_d, xd_d, yd_d, xdd_d, ydd_d)
    -> rows (a, omega): w1 = xdd_d - kp_x (x - x_d) - kd_x (v cos theta - xd_d), w2 alike
    in y; a = cos theta w1 + sin theta w2, omega = (-sin theta w1 + cos theta w2) / v_f
    with the signed floor v_f = max(v, v_min) for v >= 0, min(v, -v_min) for v < 0.
    Limits (None: off): a clipped to +-a_max, omega to +-omega_max, and a cut to <= 0
    where v >= v_max, to >= 0 where v <= -v_max.

    Written from Example 3.1.1, not from flatctl's derived law (which computes J^-1 (w - b)
    symbolically), so it checks the compiled tracker independently.
    """
    s = np.atleast_2d(np.asarray(states, dtype=float))
    r = np.atleast_2d(np.asarray(refs, dtype=float))
    x, y, v, th = s.T
    c, sn = np.cos(th), np.sin(th)
    w1 = r[:, 4] - kp_x * (x - r[:, 0]) - kd_x * (v * c - r[:, 2])
    w2 = r[:, 5] - kp_y * (y - r[:, 1]) - kd_y * (v * sn - r[:, 3])
    v_f = np.where(v >= 0, np.maximum(v, v_min), np.minimum(v, -v_min))
    a, w = c * w1 + sn * w2, (-sn * w1 + c * w2) / v_f
    if a_max is not None:
        a = np.clip(a, -a_max, a_max)
    if omega_max is not None:
        w = np.clip(w, -omega_max, omega_max)
    if v_max is not None:
        a = np.where(v >= v_max, np.minimum(a, 0), np.where(v <= -v_max, np.maximum(a, 0), a))
    return np.column_stack([a, w])


def numeric_law(law, params: dict[str, float]) -> Callable[..., np.ndarray]:
    """The law's own expressions, lambdified with the parameters baked in.

    ``f(*states, *memory, *reference[, step]) -> array(outputs + memory_next)``. Unlike
    the helpers above this evaluates flatctl's symbolic law (through sympy and numpy, not
    flatctl's compiled code): it checks what the law says, not that it says the right thing.
    """
    import sympy as sp

    from flatctl.symbolic import NUMPY_MODULES

    values = {p: params[p.name] for p in law.parameters}
    args = [*law.states, *law.memory, *law.reference]
    args += [law.step] if law.step is not None else []
    exprs = [e.xreplace(values) for e in (*law.exprs, *law.memory_next)]
    fn = sp.lambdify(args, exprs, modules=NUMPY_MODULES)
    return lambda *a: np.array(fn(*a), dtype=float)


# ---------------------------------------------------------------- rich display
def rich_latex(obj) -> str | None:
    """What a notebook shows for ``obj`` as LaTeX: IPython's own LaTeX display formatter
    (the public consumer of the rich-display hook), so tests need not call the hook."""
    import pytest

    # IPython is optional: only notebooks use it (the test extra brings it with ipykernel);
    # flatctl itself never imports it.
    formatters = pytest.importorskip("IPython.core.formatters")
    return formatters.LatexFormatter()(obj)


# ---------------------------------------------------------------- model files
#: A two-state model file with every section: x' = y, y' = -k x + u, V = k x^2/2 + y^2/2
#: and the law u = {law} (format it; ``DEMO_MODEL`` is u = -y, for which V-dot = -y^2).
DEMO_MODEL_TEMPLATE = """\
name = "demo"
states = ["x", "y"]
inputs = ["u"]
parameters = ["k"]
positive = ["k"]

[dynamics]
x = "y"
y = "-k*x + u"

[lyapunov]
V = "k*x**2/2 + y**2/2"
[lyapunov.law]
u = "{law}"

[flatness]
outputs = ["x"]
"""
DEMO_MODEL = DEMO_MODEL_TEMPLATE.format(law="-y")

#: V-dot = -x^4 + 2 x^2 y - 2 y^2 = -(x^2 - y)^2 - y^2 <= 0, but neither term by term nor
#: a quadratic form: an honest verifier answers "unknown".
#: V-dot = -x**2 + x*sin(x) - y**2 <= 0 everywhere, but no rule shows it and no
#: counterexample exists: the honest answer is "unknown" (CLI exit 3).
UNKNOWN_MODEL = """\
name = "sine"
states = ["x", "y"]
inputs = []

[dynamics]
x = "-x + sin(x)"
y = "-y"

[lyapunov]
V = "(x**2 + y**2)/2"
[lyapunov.law]
"""

QUARTIC_MODEL = """\
name = "quartic"
states = ["x", "y"]
inputs = []

[dynamics]
x = "-x**3 + x*y"
y = "x**2 - 2*y"

[lyapunov]
V = "(x**2 + y**2)/2"
[lyapunov.law]
"""

#: A polar (R-P) arm in the horizontal plane (notebooks/05_your_own_model.ipynb): a link at
#: angle phi (inertia J0) with a carriage of mass m at radius r. Flat outputs (phi, r) --
#: not (x, y) -- and states, inputs and parameters in different units, declared in [units].
POLAR_ARM_MODEL = """\
name = "polar-arm"
states = ["phi", "r", "w", "s"]
inputs = ["tau", "F"]
parameters = ["J0", "m", "kphi", "kr", "dphi", "dr"]
positive = ["J0", "m", "kphi", "kr", "dphi", "dr"]

[dynamics]
phi = "w"
r = "s"
w = "(tau - 2*m*r*s*w)/(J0 + m*r**2)"
s = "r*w**2 + F/m"

[lyapunov]
V = "kphi*phi**2/2 + kr*r**2/2 + (J0 + m*r**2)*w**2/2 + m*s**2/2"
[lyapunov.law]
tau = "-kphi*phi - dphi*w"
F = "-kr*r - dr*s"

[flatness]
outputs = ["phi", "r"]

[units]
phi = "rad"
r = "m"
w = "rad/s"
s = "m/s"
tau = "N*m"
F = "N"
J0 = "kg*m^2"
m = "kg"
"""
#: Values of the polar arm's parameters: a light link, a 0.5 kg carriage, the PD gains.
POLAR_ARM_PARAMS = {"J0": 0.05, "m": 0.5, "kphi": 1.0, "kr": 2.0, "dphi": 0.6, "dr": 1.5}


# ---------------------------------------------------------------- the command line
def run_cli(capsys, *argv) -> tuple[int, str, str]:
    """``flatctl ARGV`` in-process through :func:`flatctl.cli.main` (the console script is
    that function): (exit status, stdout, stderr). Arguments may be paths or numbers."""
    from flatctl.cli import main

    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def break_command(monkeypatch, command: str, message: str) -> None:
    """Make ``flatctl COMMAND`` raise ``RuntimeError(message)`` (a stand-in for a defect),
    through the CLI's own parser factory."""
    import argparse

    import flatctl.cli._main as cli_main

    def broken(args):
        raise RuntimeError(message)

    real = cli_main.build_parser

    def patched():
        parser = real()
        action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        action.choices[command].set_defaults(func=broken)
        return parser

    monkeypatch.setattr(cli_main, "build_parser", patched)


# A cart with viscous damping and a force bound: one flat output p (no x, y).
CART_DAMPER_MODEL = """\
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


# A torque-driven damped pendulum with its parameter values (both trackers' model).
TORQUE_PENDULUM_MODEL = """
name = "torque-pendulum"
states = ["th", "om"]
inputs = ["tau"]
positive = ["g", "b"]

[parameters]
g = 9.81
b = 0.2

[units]
th = "rad"
om = "rad/s"
tau = "1/s^2"

[dynamics]
th = "om"
om = "-g*sin(th) - b*om + tau"

[plan]
x0 = [0, 0]
xf = {th = 1.5, om = 0}
bounds = {tau = [-12, 12]}
N = 40
tf = 3.0
"""
