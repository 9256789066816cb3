"""Checks of :func:`flatctl.sim.simulate`'s arguments, and its reference rows.

Every check names the value that arrived and the fix. References come in four forms,
all turned into rows (one per time t_k, ``(n+1, nr)``, or one row when constant): an
object with ``flat(t)`` (a :class:`~flatctl.planning.Trajectory`), a callable t -> row,
an array, a single row (a pose goal). A controller that makes its own rows from a
reference (the optional protocol member ``reference_rows(reference, times)``: the LQR
tracker's x_d, u_d and gains, the MPC's window) is asked for them instead, with the
reference given (or None: its own). Open loop takes u_d(t_k) from ``reference.at``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from ..errors import InputError, ModelError
from ..symbolic import System, check_parameter_sign, plain_number

__all__ = ["MAX_RESULT_BYTES", "MAX_STEPS", "check_controller", "check_result_bytes",
           "check_system", "initial_memory", "noise_levels", "open_loop_inputs",
           "parameter_values", "real_values", "reference_rows", "steps", "vector"]

#: Most steps one rollout may take. The states alone need 8 * nx bytes a step (2.4 GB for
#: the unicycle at 10^8 steps), plus inputs, applied inputs, noise and reference rows.
MAX_STEPS = 10**8
#: Largest arrays one :func:`~flatctl.sim.simulate` or :func:`~flatctl.sim.monte_carlo` call
#: allocates (estimated before anything runs; see :func:`check_result_bytes`).
MAX_RESULT_BYTES = 2 * 1024**3


# ---------------------------------------------------------------- checks
def steps(tf, dt) -> int:
    """The number of steps n = floor(tf / dt) (tf rounded down to whole steps).

    Examples
    --------
    >>> steps(60.0, 0.01), steps(0.35, 0.1)
    (6000, 3)
    """
    for name, value in (("dt", dt), ("tf", tf)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
                or not math.isfinite(value) or value <= 0:
            raise InputError(f"{name} must be a finite number > 0 (seconds); got {value!r}. "
                             f"Fix: e.g. {name}={'0.01' if name == 'dt' else '10.0'}.")
    if tf < dt * (1 - 1e-12):
        raise InputError(f"tf = {tf!r} is shorter than one step dt = {dt!r}. Fix: tf >= dt.")
    n = math.floor(tf / dt + 1e-9)
    if n > MAX_STEPS:
        raise InputError(f"tf / dt = {n} steps exceeds MAX_STEPS = {MAX_STEPS:.0e}: the "
                         "result arrays would not fit in memory. Fix: a larger dt or a shorter "
                         "tf, or split the run.")
    return n


def check_result_bytes(n: int, widths: int) -> int:
    """Estimated bytes of one rollout of ``n`` steps whose buffers and result hold
    ``widths`` numbers per time point; an InputError above :data:`MAX_RESULT_BYTES`.

    Examples
    --------
    >>> check_result_bytes(1000, 20)
    160160
    """
    size = 8 * (n + 1) * widths
    if size > MAX_RESULT_BYTES:
        fit = max(1, MAX_RESULT_BYTES // (8 * widths) - 1)
        raise InputError(f"{n} steps need about {size / 2**30:.1f} GiB for the run's arrays "
                         f"(limit MAX_RESULT_BYTES = {MAX_RESULT_BYTES / 2**30:.0f} GiB). Fix: "
                         f"at most {fit} steps: a larger dt or a shorter tf, or split the run.")
    return size


def _has_bool(value) -> bool:
    return any(isinstance(v, (bool, np.bool_)) or (isinstance(v, (list, tuple)) and
                                                   _has_bool(v)) for v in value)


def real_values(value, what: str) -> np.ndarray:
    """``value`` as a new float array; complex, text, bool and object entries refused with
    an error naming the dtype (numpy would cast them: drop the imaginary part, parse the
    text, turn True into 1).

    Examples
    --------
    >>> real_values([1, 2.5], "x0").tolist()
    [1.0, 2.5]
    >>> try:
    ...     real_values(np.array([1j]), "x0")
    ... except InputError as exc:
    ...     print(str(exc)[:57])
    x0 must be real numbers; got an array of dtype complex128
    """
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be numbers; got {value!r:.80}.") from None
    if arr.dtype.kind not in "fiu":
        raise InputError(f"{what} must be real numbers; got an array of dtype {arr.dtype} "
                         f"({str(value)[:60]}). Fix: pass floats.")
    if isinstance(value, (list, tuple)) and _has_bool(value):
        raise InputError(f"{what} must be real numbers; got a bool in {value!r:.80}. Fix: "
                         "pass floats (True and False are not numbers here).")
    return arr.astype(float)


def vector(value, size: int, what: str, names) -> np.ndarray:
    """``size`` finite floats (x0, params, m0), or an error naming the entries."""
    arr = real_values(value, what).ravel()
    if arr.size != size:
        raise ModelError(f"{what} needs {size} values {list(names)}; got {arr.size} "
                         f"({value!r}). Fix: one value per entry, in that order.")
    if not np.all(np.isfinite(arr)):
        bad = [n for n, v in zip(names, arr) if not math.isfinite(v)]
        raise InputError(f"{what} must be finite; {bad} are {arr[~np.isfinite(arr)]}. "
                         "Fix: give finite values.")
    return arr


def noise_levels(noise_std, sys) -> np.ndarray:
    """One standard deviation >= 0 per input."""
    std = real_values(noise_std, "noise_std").ravel()
    if std.size == 1:
        std = np.repeat(std, sys.ninputs)
    if std.size != sys.ninputs or not np.all(np.isfinite(std)) or np.any(std < 0):
        raise InputError(f"noise_std must be one number >= 0 or one per input "
                         f"{list(sys.input_names)}; got {noise_std!r}. Fix: e.g. "
                         "noise_std=0.2**0.5.")
    return std


def parameter_values(sys, params) -> tuple[float, ...]:
    """Values of the plant parameters, in ``sys.parameters`` order: ``params`` (a mapping
    over the system's own known values, a model file's ``[parameters]``, or a sequence),
    else the known values."""
    names = sys.parameter_names
    known = dict(getattr(sys, "values", {}) or {})
    if params is None and known:
        params = known
    if params is None and names:
        raise ModelError(f"{sys.name!r} has parameters {list(names)}; simulate needs their "
                         "values. Fix: pass params={name: value, ...}.")
    if isinstance(params, Mapping):
        params = {**known, **params}
        missing = [n for n in names if n not in params]
        unknown = sorted(str(k) for k in params if str(k) not in names)
        if missing or unknown:
            raise ModelError(f"params must give the parameters {list(names)} of {sys.name!r}; "
                             f"missing {missing}, unknown {unknown}. Fix: params={{name: "
                             "value}} for exactly those (a typo is never ignored).")
        # exact values (a ModelFile's params, sympy Rationals) become floats here
        params = [plain_number(params[n]) for n in names]
    values = tuple(vector(params if params is not None else [], len(names), "params", names))
    for name, v in zip(names, values):
        check_parameter_sign(sys, name, v, f"params[{name!r}]")
    return values


def check_system(sys) -> None:
    """``sys`` must be a flatctl System (not a name, not None)."""
    if not isinstance(sys, System):
        raise ModelError(f"sys must be a flatctl System (the plant); got "
                         f"{type(sys).__name__} {sys!r:.60}. Fix: e.g. flatctl.unicycle(), "
                         "or load_model(path).system.")


def check_controller(sys, controller):
    """The controller, checked against the plant: it measures the plant's states and
    commands its inputs, by name (no substitution: pass ``trk.kinematic`` for the
    kinematic tracker on the unicycle)."""
    law = getattr(controller, "law", None)
    if law is None or not hasattr(controller, "function"):
        raise ModelError(f"controller must be a compiled law (flatctl.compile: .law, .params, "
                         f".function) or None for open loop; got {type(controller).__name__} "
                         f"{controller!r:.60}. Fix: e.g. compile_law(law, params).")
    if tuple(law.state_names) != sys.state_names:
        hint = ""
        kin = getattr(controller, "kinematic", None)
        if kin is not None and tuple(kin.law.state_names) == sys.state_names:
            hint = " Its kinematic form fits this plant: pass controller.kinematic."
        raise ModelError(f"Controller {law.name!r} measures the states {list(law.state_names)} "
                         f"but {sys.name!r} has {list(sys.state_names)}.{hint} Fix: pair each "
                         "controller with the plant whose states it measures (the pose "
                         "controller and KinematicTracker with unicycle(), FlatTracker with "
                         "extended_unicycle()).")
    if tuple(law.outputs) != sys.input_names:
        raise ModelError(f"Controller {law.name!r} commands {list(law.outputs)} but "
                         f"{sys.name!r} takes the inputs {list(sys.input_names)}.")
    return controller


# ---------------------------------------------------------------- references
def _rows_from(values, times, width: int, what: str, time_columns: bool = False) -> np.ndarray:
    """Rows (n+1, width) from time-major (n+1, width) or (n, width) (the last row held at
    tf) or, when ``time_columns``, from python-control's layout (width, n+1) or (width, n)
    (one column per time; preferred when the shape fits both)."""
    arr, n1 = real_values(values, what), times.size
    if time_columns and arr.ndim == 2 and arr.shape[0] == width and arr.shape[1] in (n1,
                                                                                    n1 - 1):
        arr = arr.T
    if arr.shape == (n1 - 1, width):
        arr = np.vstack([arr, arr[-1:]])
    if arr.shape != (n1, width):
        raise ModelError(f"{what} must give {width} values per time for {n1} times; got "
                         f"shape {arr.shape}. Fix: one column per time, shape ({width}, "
                         f"n_steps + 1) or ({width}, n_steps) (the last held at tf).")
    if not np.all(np.isfinite(arr)):
        k = int(np.argmin(np.isfinite(arr).all(axis=1)))
        raise InputError(f"{what} is not finite at t = {times[k]:.6g} s: {arr[k]}. Fix: a "
                         "reference defined over the whole horizon.")
    return np.ascontiguousarray(arr)


def _call_rows(fn, times, width) -> np.ndarray:
    """A callable t -> row on all times: vectorised when it is (unambiguously), else one
    call per time."""
    try:
        out = np.asarray(fn(times), dtype=float)
    except (TypeError, ValueError):
        out = None  # not vectorised
    if out is not None and width != times.size:
        if out.shape == (times.size, width):
            return out
        if out.shape == (width, times.size):
            return out.T
    return np.array([np.asarray(fn(float(t)), dtype=float).ravel() for t in times])


def reference_rows(controller, reference, times):
    """(rows (n+1, nr), or (1, nr) when constant; names of the columns). Open loop: the
    reference's states x_d(t_k), named by its ``state_names``."""
    if controller is None:
        if not hasattr(reference, "at"):
            raise ModelError("Open loop (controller=None) applies u_d(t) = reference.at(t); "
                             f"got reference={reference!r}. Fix: pass a Trajectory.")
        names = tuple(getattr(reference, "state_names", ()))
        states = np.asarray(reference.at(times)[0], dtype=float)
        return _rows_from(states, times, states.shape[0], "reference.at(t)", True), names
    law, width = controller.law, controller.function.size1_in(1)
    names = tuple(law.reference_names)
    if reference is None and not callable(getattr(controller, "reference_rows", None)):
        reference = getattr(controller, "default_reference", None)
        if reference is None:
            raise ModelError(f"Controller {law.name!r} has no default reference; pass "
                             f"reference= (a row "
                             f"{list(names)}, a Trajectory, a callable t -> row or an array).")
    own = getattr(controller, "reference_rows", None)
    if callable(own) and (reference is None or not isinstance(reference, np.ndarray)):
        rows = own(reference, times)   # the controller makes its rows (LQR gains, MPC windows)
        return _rows_from(rows, times, width, f"{law.name}.reference_rows(t)"), names
    if not isinstance(reference, np.ndarray) and callable(getattr(reference, "flat", None)):
        outputs = list(getattr(law, "flat_outputs", ())) or None
        rows = reference.flat(times, flatness=outputs)
        return _rows_from(rows, times, width, "reference.flat(t)", True), names
    if callable(reference):
        rows = _call_rows(reference, times, width)
        return _rows_from(rows, times, width, "reference(t)"), names
    arr = real_values(reference, "reference")
    if arr.ndim == 1:
        return vector(arr, width, "reference", names).reshape(1, width), names
    return _rows_from(arr, times, width, "reference", True), names


def open_loop_inputs(sys, reference, times) -> np.ndarray:
    """u_d(t_k) = reference.at(t_k) inputs, rows (n, nu)."""
    theirs = getattr(getattr(reference, "system", None), "input_names", sys.input_names)
    if tuple(theirs) != sys.input_names:
        raise ModelError(f"The reference's inputs {list(theirs)} are not the inputs "
                         f"{list(sys.input_names)} of {sys.name!r}. Fix: plan on that system.")
    _, u = reference.at(times[:-1])
    return _rows_from(np.asarray(u, dtype=float).reshape(sys.ninputs, -1), times[:-1],
                      sys.ninputs, "reference.at(t) inputs", True)


def initial_memory(controller, row0, m0) -> np.ndarray:
    """m_0: ``m0``, else ``controller.initial_memory(r_0)`` (the protocol's rule, e.g. the
    reference speed of the kinematic tracker), else zeros."""
    memory = tuple(getattr(controller.law, "memory", ())) if controller is not None else ()
    mem_names = [str(s) for s in memory]
    if m0 is not None:
        return vector(m0, len(memory), "m0", mem_names)
    if not memory:
        return np.zeros(0)
    if hasattr(controller, "initial_memory"):
        return vector(controller.initial_memory(row0), len(memory), "initial_memory", mem_names)
    return np.zeros(len(memory))
