"""Errors of flatctl.

Every error says what was expected, what arrived (value, shape, type) and the fix.
All derive from :class:`FlatctlError`; the value errors also derive from
:class:`ValueError` so ``except ValueError`` keeps working for callers that do not
know flatctl.
"""

from __future__ import annotations

__all__ = [
    "FlatctlError",
    "ModelError",
    "NotFlatError",
    "PoleError",
    "SolveError",
    "CodegenError",
    "SimulationError",
]


class FlatctlError(Exception):
    """Base class of every error flatctl raises on purpose."""


class ModelError(FlatctlError, ValueError):
    """A model, model file, expression or symbol is malformed."""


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
