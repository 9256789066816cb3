"""The seams every consumer of controllers programs against (``typing.Protocol``).

Simulation, code generation, comparison and sweeps take these protocols, never a
concrete class: a new tracker family joins by providing the members below.

- :class:`Controller` -- a static law: ``u = c(x, r)``;
- :class:`StatefulController` -- dynamic feedback: ``u = c.step(x, r, dt)`` advances
  the memory carried between calls; ``c.reset(m0)`` restarts it;
- :class:`CTarget` -- what :mod:`flatctl.codegen` writes as C and verifies against Python
  for any controller: ``c.c_entries()`` lists its entry points, each a :class:`LawEntry`
  (one law: the C function is the law's expressions through the emitter, its test rows
  the law evaluated independently) or a :class:`SolverEntry` (an iterative solver step:
  its pieces and loop, its test rows from the controller's own reference evaluation), and
  ``c.to_spec()`` what the C sidecar records. Codegen reads nothing else of a controller.

Both expose ``law`` (the :class:`~flatctl.laws.FeedbackLaw`), ``params`` (the values
baked in), ``function`` (the CasADi function with the parameters as constants:
``(x, r) -> u`` or ``(x, r, m, dt) -> (u, m_next)``) and ``default_reference`` (None, or
the reference used when a call passes none). Reviewers of a new controller check these
with ``isinstance(c, Controller)`` (the protocols are runtime-checkable).

Optional member, for trackers whose reference row is more than the reference itself:
``reference_rows(reference, times) -> rows (len(times), nr)`` -- the rows at the sample
times from a Trajectory (or None: the controller's own), e.g. x_d, u_d and the gains
K(t_k) of the time-varying LQR, or the horizon window and terminal weight of the MPC.
:func:`flatctl.sim.simulate` (and everything built on it) calls it when present.

Optional member of a stateful controller that can fall back: ``fallback_index`` -- the
index into its memory of the flag that is nonzero after a step that did not compute its
command as designed and applied its documented fallback instead (the MPC's ``status``:
the QP was not solved). Simulation counts those steps (``SimulationResult.fallbacks``,
``first_fallback_time``) and warns (:class:`~flatctl.errors.ControllerFallbackWarning`);
the command line reports them and exits 1. None (or absent): the controller never falls
back.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from .._c import IterativeStep

from ..errors import CallError

__all__ = ["CTarget", "Controller", "LawEntry", "SolverEntry", "StatefulController",
           "busy_error", "fallback_index"]


@runtime_checkable
class Controller(Protocol):
    """A static feedback law u = pi(x, r) with its parameters baked in."""

    @property
    def law(self) -> Any: ...

    @property
    def params(self) -> Mapping[str, float]: ...

    @property
    def function(self) -> Any: ...

    @property
    def default_reference(self) -> np.ndarray | None: ...

    def __call__(self, x, r=None) -> np.ndarray: ...


@runtime_checkable
class StatefulController(Protocol):
    """A feedback law with memory: (u, m_next) = pi(x, r, m, dt).

    The thread rule of every stateful controller: its memory is one trajectory, so
    ``step`` and ``reset`` refuse to run while another thread is inside one of them
    (:func:`busy_error`), and ``copy()`` gives each thread its own controller.
    """

    @property
    def law(self) -> Any: ...

    @property
    def params(self) -> Mapping[str, float]: ...

    @property
    def function(self) -> Any: ...

    @property
    def default_reference(self) -> np.ndarray | None: ...

    @property
    def memory(self) -> np.ndarray | None: ...

    def initial_memory(self, r) -> np.ndarray: ...

    def reset(self, m0=None) -> None: ...

    def step(self, x, r, dt: float) -> np.ndarray: ...


def busy_error(controller) -> CallError:
    """The error of a stateful controller stepped from two threads at once."""
    law = getattr(controller.law, "name", "")
    return CallError(f"{type(controller).__name__} {law!r} is used from two threads at once; "
                     "its memory is one trajectory. Fix: give each thread its own "
                     "controller (controller.copy()).")


# ---------------------------------------------------------------- code generation
@dataclass(frozen=True)
class LawEntry:
    """An entry point ``NAME + suffix`` computed by one compiled law.

    ``compiled`` offers ``law`` (a :class:`~flatctl.laws.FeedbackLaw`), ``params`` and
    ``labels``; ``start`` is ``(memory expressions, direction symbol)`` of the memory
    from the reference (generated C gets ``NAME_init_from_ref``), or None.
    """

    suffix: str
    compiled: Any
    start: tuple | None = None


@dataclass(frozen=True, eq=False)
class SolverEntry:
    """An entry point ``NAME_step`` that runs an iterative solver step.

    Attributes
    ----------
    step : IterativeStep
        The pieces and the loop (:mod:`flatctl._c._iterative`).
    cold_start : casadi.Function
        ``r -> m0``: the memory before the first step, from a reference row
        (``NAME_init_from_ref``).
    reference : casadi.Function
        ``(x, r, m, dt) -> (u, m_next)`` evaluated independently of the C (CasADi's VM):
        what the self-test vectors and :func:`flatctl.codegen.verify_c` compare against.
    rows : callable
        ``rows(n, seed) -> (X, R, M)``: test rows (states, reference rows, memories) along
        the controller's own reference, warm starts of every kind.
    dt : float
        The only sample time the step accepts.
    status : int
        Index of the memory entry that is 0 after a solved step (else the fallback).
    doc : tuple of str
        Lines that describe the controller in the C comments and the kit's README.
    state_names, outputs : tuple of str
    """

    step: IterativeStep
    cold_start: ca.Function
    reference: ca.Function
    rows: Callable[[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]]
    dt: float
    status: int
    doc: tuple[str, ...]
    state_names: tuple[str, ...]
    outputs: tuple[str, ...]


@runtime_checkable
class CTarget(Protocol):
    """What code generation needs of a controller (see the module)."""

    def c_entries(self) -> tuple[LawEntry | SolverEntry, ...]: ...

    def to_spec(self) -> dict: ...


def fallback_index(controller) -> int | None:
    """The memory index of ``controller``'s fallback flag (see the module), or None."""
    index = getattr(controller, "fallback_index", None)
    return index if isinstance(index, int) and not isinstance(index, bool) else None
