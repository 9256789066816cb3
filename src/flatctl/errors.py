"""Errors of flatctl.

Every error says what was expected, what arrived (value, shape, type) and the fix.
All derive from :class:`FlatctlError`, and each also derives from the built-in error a
caller who does not know flatctl would catch (``ValueError``, ``TypeError``,
``RuntimeError``, ``FileExistsError``), so ``except ValueError`` keeps working.

- :class:`ModelError` -- a bad model, model file, expression, symbol or law definition;
- :class:`InputError` -- a bad value at run time: a non-finite state, a wrong shape, a
  time step <= 0, a parameter out of its range;
- :class:`CallError` -- an object called the wrong way (``step`` on a static law, no
  reference where one is needed);
- :class:`NotFlatError`, :class:`PoleError` -- flatness and gain design;
- :class:`SolveError` -- a numerical solve (the optimal control problem) failed;
- :class:`CodegenError` -- building, generating or verifying C failed;
- :class:`SimulationError` -- a rollout produced a non-finite state;
- :class:`OutputExistsError` -- a file would be overwritten without ``force``.

Warnings: :class:`FlatctlWarning` is the base of flatctl's own warnings;
:class:`ControllerFallbackWarning` says that a controller fell back on some steps (an MPC
whose QP was not solved applied its documented fallback input) -- never silently.
"""

from __future__ import annotations

__all__ = [
    "CallError",
    "CodegenError",
    "ControllerFallbackWarning",
    "FlatctlError",
    "FlatctlWarning",
    "InputError",
    "ModelError",
    "NotFlatError",
    "OutputExistsError",
    "PoleError",
    "SimulationError",
    "SolveError",
]


class FlatctlError(Exception):
    """Base class of every error flatctl raises on purpose."""


class ModelError(FlatctlError, ValueError):
    """A model, model file, expression, symbol or law definition is malformed."""


class InputError(FlatctlError, ValueError):
    """A value given at run time is out of its domain (non-finite, wrong shape, range)."""


class CallError(FlatctlError, TypeError):
    """An object was called the wrong way (e.g. ``step`` on a static law)."""


class NotFlatError(FlatctlError, ValueError):
    """The decoupling matrix J is singular for the chosen outputs."""


class PoleError(FlatctlError, ValueError):
    """Desired poles that cannot define real, stable error dynamics."""


class SolveError(FlatctlError, RuntimeError):
    """A numerical solve (the optimal control problem) failed.

    Attributes
    ----------
    status : str or None
        The solver's own status word (IPOPT's ``return_status``).
    stats : dict
        Whatever the solver reported (iterations, timings).
    """

    def __init__(self, message: str, status: str | None = None, stats: dict | None = None):
        super().__init__(message)
        self.status = status
        self.stats = dict(stats or {})


class CodegenError(FlatctlError, RuntimeError):
    """Code generation, building or verification of generated C failed."""


class SimulationError(FlatctlError, RuntimeError):
    """A rollout produced a non-finite state (the message names the first step)."""


class OutputExistsError(FlatctlError, FileExistsError):
    """A file flatctl would write exists already (and ``force`` is False)."""


class FlatctlWarning(UserWarning):
    """Base class of the warnings flatctl gives on purpose (each names the fix)."""


class ControllerFallbackWarning(FlatctlWarning, RuntimeWarning):
    """A controller used its documented fallback on some steps (e.g. an MPC step whose QP
    was not solved): the run's ``fallbacks`` and ``first_fallback_time`` say where."""
