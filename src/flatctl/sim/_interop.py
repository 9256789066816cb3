"""python-control interop: a flatctl model (and law) as a ``control.NonlinearIOSystem``.

:func:`to_control` returns the plant dx/dt = f(x, u, p) of a
:class:`~flatctl.symbolic.System`, or the continuous-time closed loop
dx/dt = f(x, pi(x, r; p), p) under a law, as a python-control system, so that
``control.input_output_response``, ``control.interconnect`` or ``control.linearize``
work on flatctl models.

Why a function and not ``System.to_control``: :mod:`flatctl.symbolic` may not import
python-control (nor CasADi), not even lazily -- the import-linter contract of the stages.
A method there would break it; this function lives in the simulation stage, which may.

The right-hand side is one CasADi function built through the bridge of
:mod:`flatctl.compile` (the same conversion, guards and vocabulary -- wrap, saturation,
guarded sinc -- that simulation and C use), evaluated on preallocated numpy buffers
(CasADi's ``Function.buffer``): about 1 us per call, against ~50 us for an ordinary
CasADi call (numpy -> DM -> numpy) and ~150 us for a ``sympy.lambdify``/numpy function
of the pose law. python-control calls it once per stage of its ODE solver, so this is
the cost that counts.
"""

from __future__ import annotations

import re
import threading
from collections.abc import Mapping

import numpy as np

from ..compile import casadi_function
from ..errors import ModelError
from ..laws import FeedbackLaw
from ..symbolic import System

__all__ = ["to_control"]


class _BufferedCall:
    """A CasADi Function of vector inputs evaluated on numpy buffers (one set per thread).

    ``call(*vectors) -> ndarray`` of its single (dense) output.
    """

    def __init__(self, fn):
        self.function = fn
        self._sizes = [fn.nnz_in(i) for i in range(fn.n_in())]
        self._local = threading.local()

    def _buffers(self):
        held = getattr(self._local, "held", None)
        if held is None:
            args, out = [np.zeros(n) for n in self._sizes], np.zeros(self.function.nnz_out(0))
            buf, run = self.function.buffer()
            for i, a in enumerate(args):
                buf.set_arg(i, a.data)  # the buffers' memory, written in place
            buf.set_res(0, out.data)
            held = self._local.held = (buf, run, args, out)
        return held

    def __call__(self, *values) -> np.ndarray:
        _, run, args, out = self._buffers()
        for a, v in zip(args, values):
            a[:] = v
        run()
        return out.copy()


def _law_parts(sys: System, law):
    """(label, exprs of dx/dt, input symbols, extra parameter symbols, default values)."""
    if law is None:
        return None, tuple(sys.f), tuple(sys.inputs), (), {}
    defaults: dict[str, float] = {}
    if not isinstance(law, (Mapping, FeedbackLaw)) and isinstance(
            getattr(law, "law", None), FeedbackLaw):   # a compiled controller
        defaults = {k: float(v) for k, v in dict(getattr(law, "params", {})).items()}
        law = law.law
    if isinstance(law, Mapping):
        closed = sys.f.xreplace(sys.law(law))
        return "law", tuple(closed), (), (), defaults
    if not isinstance(law, FeedbackLaw):
        raise ModelError(f"to_control(): law must be None (the plant), a mapping input -> "
                         f"expression, a FeedbackLaw or a compiled controller; got "
                         f"{type(law).__name__} {law!r:.60}. Fix: e.g. law={{'u': '-x'}} "
                         "parsed by flatctl.parse_expression, or flatctl.pose_feedback_law().")
    return (law.name, *_feedback_closed_loop(sys, law), defaults)


def _feedback_closed_loop(sys: System, law: FeedbackLaw):
    """f(x, pi(x, r; p), p) in the system's symbols; (exprs, reference, law parameters)."""
    if law.stateful:
        raise ModelError(f"to_control(): the law {law.name!r} carries memory "
                         f"{list(law.memory_names)} updated once per sample (dt), so it has no "
                         "continuous-time closed loop. Fix: use its static form (e.g. "
                         "FlatTracker instead of its .kinematic), or flatctl.simulate for the "
                         "sampled-data loop.")
    if set(law.state_names) != set(sys.state_names):
        raise ModelError(f"to_control(): the law {law.name!r} measures the states "
                         f"{list(law.state_names)} but {sys.name!r} has "
                         f"{list(sys.state_names)}. Fix: pair the law with its plant.")
    if set(law.outputs) != set(sys.input_names):
        raise ModelError(f"to_control(): the law {law.name!r} commands {list(law.outputs)} "
                         f"but {sys.name!r} takes {list(sys.input_names)}. Fix: one law "
                         "output per input of the plant.")
    clash = sorted(set(law.reference_names) & {*sys.state_names, *sys.parameter_names})
    if clash:
        raise ModelError(f"to_control(): the reference symbols {clash} of {law.name!r} are "
                         f"also states or parameters of {sys.name!r}. Fix: rename them.")
    by_name = {s.name: sys[s.name] for s in law.states}
    shared = {p: sys[p.name] for p in law.parameters if p.name in sys.parameter_names}
    to_sys = {s: by_name[s.name] for s in law.states} | shared
    u = {sys[name]: e.xreplace(to_sys) for name, e in zip(law.outputs, law.exprs)}
    extra = tuple(p for p in law.parameters if p not in shared)
    return tuple(sys.f.xreplace(u)), tuple(law.reference), extra


def _values(names: tuple[str, ...], params, defaults: Mapping[str, float], where: str):
    given = {} if params is None else params
    if not isinstance(given, Mapping):
        raise ModelError(f"to_control(): params must be a mapping name -> value; got "
                         f"{type(params).__name__}. Fix: params={{'k': 1.0, ...}}.")
    unknown = sorted(set(given) - set(names))
    if unknown:
        raise ModelError(f"to_control(): params names {unknown}, which are not parameters of "
                         f"{where}; they are {list(names)}. Fix: drop or rename them.")
    merged = {**defaults, **given}
    missing = [n for n in names if n not in merged]
    if missing:
        raise ModelError(f"to_control(): {where} needs values for the parameters {missing}. "
                         "Fix: pass params={name: value, ...}.")
    values = {}
    for n in names:
        try:
            values[n] = float(merged[n])
        except (TypeError, ValueError):
            raise ModelError(f"to_control(): the value of parameter {n!r} must be a number; "
                             f"got {merged[n]!r}.") from None
        if not np.isfinite(values[n]):
            raise ModelError(f"to_control(): parameter {n!r} = {values[n]} is not finite. Fix: "
                             "give a finite value.")
    return values


def to_control(sys: System, law=None, params: Mapping[str, float] | None = None, *,
               name: str | None = None):
    """The plant, or its closed loop under ``law``, as a ``control.NonlinearIOSystem``.

    There is deliberately no ``System.to_control``: the symbolic stage may not import
    python-control (see :mod:`flatctl.symbolic`), so the conversion lives here.

    Parameters
    ----------
    sys : System
        The plant dx/dt = f(x, u, p).
    law : optional
        None: the plant itself, inputs = the system's inputs. A mapping
        ``{input: expression}`` in states and parameters (a regulator, e.g. a model
        file's ``[lyapunov.law]``): the closed loop, with no inputs. A
        :class:`~flatctl.laws.FeedbackLaw` (static): the closed loop whose inputs are the
        law's reference symbols (none for a regulator). A compiled controller
        (``.law``, ``.params``): its law, with its parameter values as defaults.
    params : mapping, optional
        ``{name: value}`` of the system's parameters and the law's; they become the
        python-control system's ``params`` (default values that
        ``input_output_response(..., params=...)`` may override per call).
    name : str, optional
        The python-control system name; default the system's name, followed by
        ``-<law name>`` for a closed loop.

    Returns
    -------
    control.NonlinearIOSystem
        States and outputs named and ordered like ``sys.states`` (the output is the
        state); inputs named like the system's inputs or the law's reference.

    Raises
    ------
    ModelError
        Not a System; a law that does not fit the plant (states, inputs), a stateful law
        (no continuous-time closed loop), missing, unknown or non-finite parameters.

    Examples
    --------
    >>> import control
    >>> import flatctl as fc
    >>> plant = to_control(fc.unicycle())
    >>> plant.ninputs, plant.nstates, plant.name
    (2, 3, 'unicycle')
    >>> plant.dynamics(0.0, [0.0, 0.0, 0.0], [1.0, 0.5]).tolist()
    [1.0, 0.0, 0.5]
    >>> loop = to_control(fc.unicycle(), fc.PoseController(goal=(1.0, 0.0, 0.0)))
    >>> xdot = loop.dynamics(0.0, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0])  # goal as input
    >>> loop.input_labels, loop.name, xdot.round(3).tolist()
    (['x_g', 'y_g', 'theta_g'], 'unicycle-pose', [0.4, 0.0, 0.0])
    """
    import control

    if not isinstance(sys, System):
        raise ModelError(f"to_control() needs a flatctl System; got {type(sys).__name__}. "
                         "Fix: flatctl.builtin('unicycle') or flatctl.load_model(path).system.")
    label, exprs, inputs, extra, defaults = _law_parts(sys, law)
    parameters = (*sys.parameters, *extra)
    names = tuple(p.name for p in parameters)
    where = repr(sys.name) if label is None else f"{sys.name!r} under {label!r}"
    values = _values(names, params, {k: v for k, v in defaults.items() if k in names}, where)
    fn = _BufferedCall(casadi_function(
        re.sub(r"\W", "_", f"{sys.name}_{label or 'plant'}_rhs"),
        [("x", sys.states), ("u", inputs), ("p", parameters)], [("xdot", exprs)]))

    def updfcn(t, x, u, params=None):
        given = values if params is None else params
        return fn(x, u, [given[n] for n in names])

    # a discrete model is python-control's discrete system: updfcn gives x[k+1], dt its own
    return control.NonlinearIOSystem(
        updfcn, None, inputs=[s.name for s in inputs], outputs=list(sys.state_names),
        states=list(sys.state_names), params=dict(values),
        name=name or (sys.name if label is None else f"{sys.name}-{label}"),
        **({"dt": sys.dt} if sys.is_discrete else {}))
