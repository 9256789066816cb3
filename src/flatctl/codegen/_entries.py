"""The entry points of a controller's C, read through the :class:`~flatctl.compile.CTarget`
protocol: :func:`target_entries` (what the controller lists) and, for laws, :class:`Entry`
(C name, index, the compiled law, vector labels, the start expressions) and
:func:`c_entries`.
"""

from __future__ import annotations

from dataclasses import dataclass

from .._c import check_identifier
from ..compile import (
    Controller,
    CTarget,
    LawEntry,
    SolverEntry,
    StatefulController,
    commanded_memory,
)
from ..errors import CodegenError
from . import _templates as ct

__all__ = ["Entry", "c_entries", "target_entries"]


@dataclass(frozen=True)
class Entry:
    """One entry point: its C name, the compiled law behind it and its vector labels."""

    c_name: str
    index: int
    compiled: Controller | StatefulController   # a CompiledLaw or StatefulCompiledLaw
    labels: tuple[str, str]
    start_memory: tuple | None = None

    @property
    def law(self):
        return self.compiled.law

    @property
    def dims(self) -> tuple[int, int, int]:
        law = self.law
        return len(law.states), len(law.reference), len(law.exprs)

    @property
    def memory(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.law.memory)

    @property
    def start(self):
        """``(expressions, direction symbol)`` of the memory from the reference, or None.

        A stateful law's entry carries it (the kinematic tracker: its reference speed);
        generated C then has ``NAME_init_from_ref``."""
        got = self.start_memory if self.memory else None
        return got if got is not None and self.law.reference else None

    def shape(self, name: str) -> ct.EntryShape:
        nx, nr, nu = self.dims
        return ct.EntryShape(name, self.c_name, f"{name}_law{self.index}", self.labels, nx, nr,
                             nu, self.memory, tuple(i for i, _ in commanded_memory(self.law)))


def target_entries(controller) -> tuple[LawEntry | SolverEntry, ...]:
    """The entry points of a :class:`~flatctl.compile.CTarget` (checked: one solver step
    alone, or law entries)."""
    if not isinstance(controller, CTarget):
        raise CodegenError(f"generate_c needs a compiled controller (PoseController(), "
                           f"FlatTracker(), compile_law(...), lqr_tracker(...), "
                           f"mpc_tracker(...)); got {type(controller).__name__} "
                           f"{controller!r:.40}. Fix: build the controller first.")
    listed = tuple(controller.c_entries())
    if not listed or not all(isinstance(e, (LawEntry, SolverEntry)) for e in listed):
        raise CodegenError(f"{type(controller).__name__}.c_entries() must list LawEntry or "
                           f"SolverEntry items; got {listed!r:.80}.")
    if any(isinstance(e, SolverEntry) for e in listed) and len(listed) > 1:
        raise CodegenError("A solver step is the only entry point of its C file; "
                           f"{type(controller).__name__} lists {len(listed)}.")
    return listed


def c_entries(controller, name: str) -> list[Entry]:
    """The law entry points ``generate_c`` writes for ``controller`` (checked)."""
    out = []
    for i, item in enumerate(target_entries(controller)):
        if not isinstance(item, LawEntry):
            raise CodegenError(f"{type(controller).__name__} is a solver step, not a law.")
        label = getattr(item.compiled, "labels", ("state", "reference"))[1]
        ref = {"goal": "goal", "ref": "ref"}.get(label, "r")
        out.append(Entry(name + item.suffix, i, item.compiled, ("x", ref), item.start))
    if sum(bool(e.memory) for e in out) > 1:
        raise CodegenError("One C file holds at most one stateful entry point.")
    for e in out:
        if not e.law.exprs:
            raise CodegenError(f"{e.law.name!r} has no outputs; there is no command to "
                               "generate C for.")
        for m in e.memory:
            check_identifier(m, f"memory field of {e.law.name!r}", derived=False)
    return out
