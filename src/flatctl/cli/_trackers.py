"""``--law lqr`` and ``--law mpc`` for model files: the builders, ready for :data:`LAWS`.

Both follow the reference of the file's ``[plan]`` (or ``--reference``), like ``--law
tracker``; ``--Q`` and ``--R`` are the diagonal weights (default 1), ``--horizon`` the MPC's
N (default 20), ``--iterations`` the interior-point iterations per QP (default 10: the most a
QP that is solved by then runs), ``--max-iterations`` the most a QP that is not solved after
``--iterations`` runs before its fallback (default 50), and ``--fixed-iterations`` runs
exactly ``--iterations`` at every step (``early_exit=False``). The plan's
input bounds clip the TV-LQR; the MPC takes all of the plan's bounds, inputs and states,
as the constraints of its QPs (a state bound from x_1 on, as
:func:`flatctl.trackers.mpc_tracker` does). The MPC predicts with the run's ``--dt``
(``codegen``: ``--dt``, default 0.1).

:mod:`flatctl.cli._laws` merges :data:`TRACKER_LAWS` into its registry and adds
:func:`add_tracker_options` to the flags of ``--law``.
"""

from __future__ import annotations

from ._common import UsageError, parse_floats
from ._references import Built, LawContext, LawSpec, planned_reference, read_reference
from ._params import require_params

__all__ = ["TRACKER_LAWS", "add_tracker_options", "check_horizon", "diagonal_weights",
           "input_bounds"]


def diagonal_weights(text, n: int, flag: str) -> list[float]:
    """``--Q``/``--R``: n diagonal weights (one for all; none: all 1), Q >= 0, R > 0."""
    values = parse_floats(text, flag) if text else [1.0]
    if len(values) == 1:
        values = values * n
    positive = flag == "--R"          # R > 0 (the Riccati recursion divides by it), Q >= 0
    if len(values) != n or min(values) < 0 or (positive and min(values) <= 0):
        raise UsageError(f"{flag} takes {n} diagonal weights {'> 0' if positive else '>= 0'} "
                         f"(or one for all); got {text!r}. Fix: e.g. {flag} "
                         f"{','.join(['1'] * n)}.")
    return values


def _setup(ctx: LawContext):
    model, args = ctx.model, ctx.args
    sys_ = model.system
    reference = (read_reference(args.reference, sys_, ctx.values, ctx.command)
                 if getattr(args, "reference", None) else
                 planned_reference(model, ctx.values, ctx.command))
    plant = require_params(sys_, ctx.values, ctx.command)
    bounds = dict(model.plan.bounds if model.plan else {})
    Q = diagonal_weights(getattr(args, "Q", None), sys_.nstates, "--Q")
    R = diagonal_weights(getattr(args, "R", None), sys_.ninputs, "--R")
    return sys_, reference, plant, bounds, Q, R, float(getattr(args, "dt", 0.1) or 0.1)


def check_horizon(N: int, dt: float, tf: float) -> None:
    """``--horizon`` within the MPC's cap and within the reference it follows."""
    from ..trackers.mpc import MAX_HORIZON
    if N > MAX_HORIZON:
        raise UsageError(f"--horizon {N} is beyond the MPC's cap of {MAX_HORIZON} steps (its "
                         f"pieces and C grow with the horizon). Fix: --horizon <= {MAX_HORIZON}, "
                         "e.g. --horizon 20, or a coarser --dt.")
    if N * dt > tf * (1 + 1e-9):
        raise UsageError(f"--horizon {N} at --dt {dt:g} looks {N * dt:g} s ahead, beyond the "
                         f"reference's {tf:g} s. Fix: at most --horizon "
                         f"{max(1, int(tf / dt + 1e-9))}, or a longer reference.")


def input_bounds(sys_, bounds: dict) -> dict:
    """The input entries of a plan's bounds (what a law that clips can honour)."""
    return {k: v for k, v in bounds.items() if k in sys_.input_names}


def _lqr(ctx: LawContext) -> Built:
    from ..trackers import lqr_tracker
    sys_, reference, plant, bounds, Q, R, dt = _setup(ctx)
    trk = lqr_tracker(sys_, reference, Q, R, dt=dt, bounds=input_bounds(sys_, bounds))
    return Built(trk, plant, (f"law: time-varying LQR along the planned reference, Q = "
                              f"diag{tuple(Q)}, R = diag{tuple(R)}, gains at dt = {dt:g} s "
                              "(passed in with the reference row)",))


def _mpc(ctx: LawContext) -> Built:
    from ..trackers import mpc_tracker
    sys_, reference, plant, bounds, Q, R, dt = _setup(ctx)
    given = getattr(ctx.args, "horizon", None)
    if given is not None and given < 1:   # never read 0 as "the default"
        raise UsageError(f"--horizon must be >= 1 (steps); got {given}. Fix: e.g. --horizon 20.")
    N = 20 if given is None else int(given)
    check_horizon(N, dt, reference.tf)
    iterations = getattr(ctx.args, "iterations", None)
    if iterations is not None and not 1 <= iterations <= 100:
        raise UsageError(f"--iterations must be in 1..100 (interior-point iterations per QP); "
                         f"got {iterations}. Fix: e.g. --iterations 10.")
    fixed = bool(getattr(ctx.args, "fixed_iterations", False))
    cap = getattr(ctx.args, "max_iterations", None)
    least = 10 if iterations is None else iterations
    if cap is not None and not least <= cap <= 500:
        raise UsageError(f"--max-iterations must be in {least}..500 (at least --iterations: "
                         f"the most interior-point iterations of a QP not solved after "
                         f"--iterations); got {cap}. Fix: e.g. --max-iterations "
                         f"{max(50, least)}.")
    if cap is not None and fixed:
        raise UsageError("--max-iterations does not apply with --fixed-iterations (every QP "
                         "runs exactly --iterations). Fix: drop one of them.")
    trk = mpc_tracker(sys_, reference, Q, R, N=N, dt=dt, bounds=bounds,
                      params=list(plant.values()) or None, early_exit=not fixed,
                      **({} if iterations is None else {"iterations": iterations}),
                      **({} if cap is None else {"max_iterations": cap}))
    count = trk.solver.iterations
    return Built(trk, plant, (f"law: nonlinear MPC (RTI), N = {N} steps of {dt:g} s, "
                              f"constraints {bounds} (inputs and states, from the plan), "
                              + (f"{count} interior-point iterations per QP (fixed)" if fixed
                                 else f"at most {count} interior-point iterations per QP "
                                 f"(up to {trk.solver.cap} until solved)"),))


#: The tracker families of section 3.1 as ``--law`` entries.
TRACKER_LAWS = {
    "lqr": LawSpec("lqr", "the time-varying LQR along the planned reference (--Q, --R)",
                   frozenset({"Q", "R"}), True, _lqr),
    "mpc": LawSpec("mpc", "nonlinear MPC along the planned reference (--Q, --R, --horizon, "
                   "--iterations, --max-iterations, --fixed-iterations)",
                   frozenset({"Q", "R", "horizon", "iterations", "max_iterations",
                              "fixed_iterations"}), True, _mpc),
}


def add_tracker_options(p) -> None:
    """The flags of ``--law lqr`` and ``--law mpc``."""
    p.add_argument("--Q", default=None, help="--law lqr|mpc: state weights (diagonal)")
    p.add_argument("--R", default=None, help="--law lqr|mpc: input weights (diagonal)")
    p.add_argument("--horizon", type=int, default=None,
                   help="--law mpc: horizon N in steps (default 20)")
    p.add_argument("--iterations", type=int, default=None,
                   help="--law mpc: interior-point iterations per QP (default 10: the most "
                   "a QP that is solved by then runs)")
    p.add_argument("--max-iterations", type=int, default=None,
                   help="--law mpc: the most interior-point iterations of a QP not solved "
                   "after --iterations, before its fallback (default 50)")
    p.add_argument("--fixed-iterations", action="store_true",
                   help="--law mpc: run all --iterations at every step (a fixed cost) "
                   "instead of stopping once the QP is solved")
