"""A time budget for the symbolic steps: "unknown" naming the step, never a hang.

Every step of a verification runs inside ``budget.step(name)``. The engines receive
``budget.deadline`` (a ``time.monotonic()`` value) and stop cooperatively; a single sympy
call that runs long (an expansion to a huge degree, a simplification) is interrupted by a
timer signal where one can be used (the main thread on POSIX), so the budget holds there
too. A step that runs out is recorded in ``budget.exhausted``; later steps are skipped.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from collections.abc import Iterator

from ..errors import ModelError

__all__ = ["DEFAULT_TIMEOUT", "Budget", "OutOfTime", "attempt"]

#: Seconds a verification may take by default (``timeout=`` / ``--timeout``).
DEFAULT_TIMEOUT = 20.0


class OutOfTime(Exception):
    """Raised inside a step when the budget is exhausted (caught by :meth:`Budget.step`)."""


class Budget:
    """Seconds left for a verification, and the steps that ran out of them."""

    def __init__(self, timeout: float | None = DEFAULT_TIMEOUT):
        if timeout is not None and (isinstance(timeout, bool) or
                                    not isinstance(timeout, (int, float)) or
                                    not math.isfinite(timeout) or timeout <= 0):
            raise ModelError(f"timeout must be a finite number of seconds > 0 or None; got "
                             f"{timeout!r}. Fix: e.g. timeout=20 (CLI: --timeout 20).")
        self.timeout = timeout
        self.deadline = None if timeout is None else time.monotonic() + float(timeout)
        self.exhausted: list[str] = []

    @property
    def expired(self) -> bool:
        return self.deadline is not None and time.monotonic() >= self.deadline

    def remaining(self) -> float:
        return math.inf if self.deadline is None else max(0.0, self.deadline - time.monotonic())

    @contextlib.contextmanager
    def step(self, name: str) -> Iterator[None]:
        """Run one step; on running out, record ``name`` and leave the block quietly."""
        if self.exhausted or self.expired:
            if name not in self.exhausted:
                self.exhausted.append(name)
            raise _Skip
        timer = _Alarm(self.remaining()) if self.deadline is not None else None
        try:
            with timer or contextlib.nullcontext():
                yield
        except OutOfTime:
            self.exhausted.append(name)
            raise _Skip from None

    def run(self, name: str, fn, *args, default=None, **kwargs):
        """``fn(*args, **kwargs)`` inside :meth:`step`; ``default`` when out of time."""
        try:
            with self.step(name):
                return fn(*args, **kwargs)
        except _Skip:
            return default

    def note(self) -> str:
        if not self.exhausted:
            return ""
        return (f"the time budget of {self.timeout:g} s ran out in: "
                + ", ".join(self.exhausted) + " (pass timeout= / --timeout to allow more)")


class _Skip(Exception):
    """A step left because the budget is exhausted (handled by :meth:`Budget.run`)."""


#: What is never a method's failure: the budget's own signals and the user's.
_CONTROL = (OutOfTime, _Skip, KeyboardInterrupt, SystemExit, GeneratorExit)


def attempt(method: str, fn, *args, failures: list | None = None, **kwargs):
    """``fn(*args, **kwargs)``, or None when a numerical back end fails inside it.

    A method of proof (a sum of squares, an interval box, a quadratic form, a sampling
    search) gives up when its back end fails -- a solver's panic (Clarabel's
    ``PanicException`` derives from ``BaseException``), ``numpy.linalg.LinAlgError``, a
    sympy error -- and the caller goes on with the other methods: a crash is never an
    answer. The failure is appended to ``failures`` (it becomes an "unknown" step). The
    budget's ``OutOfTime``, Ctrl-C and exit pass through.
    """
    try:
        return fn(*args, **kwargs)
    except _CONTROL:
        raise
    except BaseException as exc:  # a back end's failure of any kind
        if failures is not None:
            first = (str(exc).strip().splitlines() or [""])[0][:120]
            failures.append(f"{method} gave up: {type(exc).__name__}"
                            + (f" ({first})" if first else ""))
        return None


class _Alarm:
    """SIGALRM after ``seconds`` in the main thread (POSIX); a no-op elsewhere."""

    def __init__(self, seconds: float):
        self.seconds = seconds
        self.active = (hasattr(signal, "setitimer") and
                       threading.current_thread() is threading.main_thread())
        self.previous: object = None

    def __enter__(self):
        if self.active:
            if self.seconds <= 0:
                raise OutOfTime
            self.previous = signal.signal(signal.SIGALRM, _raise)
            signal.setitimer(signal.ITIMER_REAL, self.seconds)
        return self

    def __exit__(self, *exc):
        if self.active:
            # the alarm may fire while it is being disarmed (its handler re-arms it): then
            # disarm again, so that no OutOfTime is ever raised outside a step
            while True:
                try:
                    signal.setitimer(signal.ITIMER_REAL, 0)
                    signal.signal(signal.SIGALRM,
                                  self.previous or signal.SIG_DFL)  # type: ignore[arg-type]
                    break
                except OutOfTime:
                    continue
        return False


#: When the signal's OutOfTime is swallowed (it can land in a garbage-collector callback
#: or a ``__del__``, where Python prints and ignores exceptions), the timer fires again
#: this much later; a step that leaves normally cancels it on exit.
REARM_SECONDS = 0.05


def _raise(signum, frame):
    signal.setitimer(signal.ITIMER_REAL, REARM_SECONDS)
    raise OutOfTime
