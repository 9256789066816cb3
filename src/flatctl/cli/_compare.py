"""``flatctl compare``: the trackers of section 3.1 side by side on one reference.

``flatctl compare extended-unicycle`` runs the issue's study -- the course reference,
|a| <= 0.5, |omega| <= 1, noise std sqrt(0.2), dt = 0.1 -- with open loop, the flatness
tracker (k_p = k_d = 2), the time-varying LQR and the MPC (RTI, horizon ``--horizon``);
``flatctl compare FILE.toml`` does the same for a model file: the reference of its
``[plan]`` (its input bounds clip the flatness tracker and the TV-LQR, and all its bounds,
inputs and states, are the MPC's constraints; ``--param`` values), open
loop, the flatness tracker of its ``[flatness]`` outputs when it has them (``--poles``,
default -1 +- 1j per order-2 output, the course's k_p = k_d = 2, and -1 repeated for other
orders; its inputs clipped to the plan's bounds), TV-LQR and MPC. ``--json`` prints
``{"trackers": {name: {rms_error, max_error, final_error, input_bound_violations,
step_us_median, step_us_p99, ...}}, ...}``; ``--plot FILE`` writes the figure of paths,
errors and inputs against their bounds.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

from ..errors import ControllerFallbackWarning
from ._common import EXIT_FAILED, EXIT_OK, UsageError, emit, load_system_arg
from ._edges import check_output_file, warn
from ._laws import pole_sets
from ..sim import MAX_STEPS
from ._trackers import check_horizon, diagonal_weights, input_bounds

__all__ = ["cmd_compare", "default_poles", "register"]

#: The issue's study: weights, bounds, noise, sample time, horizon.
COURSE_Q, COURSE_R = "10,10,1,1", "1,1"
COURSE_BOUNDS = {"a": (-0.5, 0.5), "omega": (-1.0, 1.0)}
DEFAULT_NOISE = math.sqrt(0.2)


def _course(args):
    from ..compile import FlatTracker
    from ._demo import course_reference
    from ..symbolic import extended_unicycle
    sys_ = extended_unicycle()
    if args.poles is not None:
        flat = FlatTracker.from_poles(pole_sets(args.poles), a_max=COURSE_BOUNDS["a"][1],
                                      omega_max=COURSE_BOUNDS["omega"][1])
        return sys_, course_reference(), dict(COURSE_BOUNDS), {"flatness": flat}, {}, \
            COURSE_Q, COURSE_R
    flat = FlatTracker(kp=2, kd=2, a_max=COURSE_BOUNDS["a"][1],
                       omega_max=COURSE_BOUNDS["omega"][1])
    return sys_, course_reference(), dict(COURSE_BOUNDS), {"flatness": flat}, {}, COURSE_Q, \
        COURSE_R


def default_poles(orders) -> str:
    """Per-output pole sets: -1 +- 1j for order 2 (k_p = k_d = 2), -1 repeated otherwise."""
    return ";".join("-1+1j,-1-1j" if r == 2 else ",".join(["-1"] * r) for r in orders)


def _flatness_tracker(args, model, values, bounds):
    """The file's flatness tracker (or None without [flatness] outputs), clipped to the
    symmetric part of the plan's input bounds."""
    from argparse import Namespace
    from ..flat import flatness
    from ._laws import LAWS, LawContext
    if model.outputs is None:
        if args.poles is not None:
            raise UsageError(f"--poles sets the flatness tracker's gains; {model.source!r} has "
                             "no [flatness] outputs. Fix: drop --poles.")
        return None
    poles = args.poles or default_poles(flatness(model.system, list(model.outputs)).orders)
    limits = [f"{u}={min(-lo, hi):.17g}" for u, (lo, hi) in bounds.items()
              if lo < 0 < hi and math.isfinite(min(-lo, hi))]
    ns = Namespace(poles=poles, kp=None, kd=None, v_min=None, limit=limits, reference=None)
    return LAWS["tracker"].build(LawContext(model, ns, values, "compare")).controller


def _model_file(args, sys_, model):
    from ._laws import planned_reference
    from ._params import resolve_params
    values = resolve_params(sys_, model, args.param)
    reference = planned_reference(model, values, "compare")
    bounds = dict(model.plan.bounds)          # the MPC's constraints: inputs and states
    params = {p: float(values[p]) for p in sys_.parameter_names}
    flat = _flatness_tracker(args, model, values, input_bounds(sys_, bounds))
    extra = {} if flat is None else {"flatness": flat}
    return sys_, reference, bounds, extra, params, None, None


def cmd_compare(args) -> int:
    from ..trackers import lqr_tracker, mpc_tracker
    from ..sim import compare_trackers
    if args.seeds < 1:
        raise UsageError(f"--seeds must be >= 1; got {args.seeds}. Fix: e.g. --seeds 10.")
    if args.horizon < 1:
        raise UsageError(f"--horizon must be >= 1 (steps); got {args.horizon}. Fix: e.g. "
                         "--horizon 20.")
    if not (args.dt > 0 and math.isfinite(args.dt)):
        raise UsageError(f"--dt must be a finite number > 0 (s); got {args.dt}.")
    if not (args.noise >= 0 and math.isfinite(args.noise)):
        raise UsageError(f"--noise must be a finite number >= 0 (the input noise std); got "
                         f"{args.noise}. Fix: e.g. --noise 0.447.")
    check_output_file(args.plot, force=args.force)     # before any work is done
    if args.target.replace("_", "-") == "extended-unicycle":
        sys_, ref, bounds, extra, params, q, r = _course(args)
    else:
        sys_, model = load_system_arg(args.target)
        if model is None or model.plan is None:
            raise UsageError(f"compare takes 'extended-unicycle' or a model file with a [plan] "
                             f"section (the reference); got {args.target!r}. Fix: add [plan] "
                             "with x0, xf, bounds, N (and tf).")
        sys_, ref, bounds, extra, params, q, r = _model_file(args, sys_, model)
    check_horizon(args.horizon, args.dt, ref.tf)
    steps = int(ref.tf / args.dt + 1e-9) + 1
    runs = args.seeds * (len(extra) + 3)        # open loop, the extras, TV-LQR, MPC
    if runs * steps > MAX_STEPS:
        raise UsageError(f"--seeds {args.seeds} would simulate {runs * steps:.3g} steps "
                         f"({runs} runs of {steps}; limit MAX_STEPS = {MAX_STEPS:.0e}, hours of "
                         f"MPC steps). Fix: at most --seeds "
                         f"{max(1, MAX_STEPS // (steps * (len(extra) + 3)))}.")
    Q = diagonal_weights(args.Q if args.Q is not None else q, sys_.nstates, "--Q")
    R = diagonal_weights(args.R if args.R is not None else r, sys_.ninputs, "--R")
    trackers = {"open loop": None, **extra,
                "tv-lqr": lqr_tracker(sys_, ref, Q, R, dt=args.dt,
                                      bounds=input_bounds(sys_, bounds)),
                "mpc": mpc_tracker(sys_, ref, Q, R, N=args.horizon, dt=args.dt, bounds=bounds,
                                   params=list(params.values()) or None)}
    with warnings.catch_warnings():     # reported once, below, per tracker
        warnings.simplefilter("ignore", ControllerFallbackWarning)
        cmp = compare_trackers(sys_, ref, trackers, noise_std=args.noise,
                               seeds=range(1, args.seeds + 1), dt=args.dt)
    failed = {name: s.fallbacks for name, s in cmp.scores.items() if s.fallbacks}
    for name, count in failed.items():
        warn("compare", f"the {name} tracker fell back on {count} steps over the "
             f"{args.seeds} seeds (its documented fallback was applied there; exit 1). Fix: "
             "more --iterations, a longer --horizon, less --noise or looser bounds.")
    data = cmp.to_json()
    if args.plot:
        from ..plot import plot_comparison
        plot_comparison(cmp, path=args.plot, overwrite=args.force)
        data["plot"] = str(Path(args.plot).name)
    text = (f"{sys_.name}: {len(trackers)} trackers, noise std {args.noise:g}, seeds 1..."
            f"{args.seeds}, dt {args.dt:g} s, MPC horizon {args.horizon}, scored on "
            f"{', '.join(cmp.outputs)}\n" + cmp.table())
    emit(data, text, args.json)
    return EXIT_FAILED if failed else EXIT_OK


def register(sub) -> None:
    p = sub.add_parser("compare", help="open loop, flatness tracker, TV-LQR and MPC side by "
                       "side on one reference with the same noise",
                       description=__doc__.split("\n\n")[1] if __doc__ else None)
    p.add_argument("target", metavar="FILE|extended-unicycle",
                   help="a model file with a [plan] section, or 'extended-unicycle' (the "
                   "course study)")
    p.add_argument("--noise", type=float, default=DEFAULT_NOISE,
                   help="std of the noise on every applied input (default sqrt(0.2))")
    p.add_argument("--seeds", type=int, default=1, help="runs per tracker: seeds 1..K")
    p.add_argument("--dt", type=float, default=0.1, help="sample time, s (default 0.1)")
    p.add_argument("--Q", default=None, help="state weights (diagonal), e.g. 10,10,1,1")
    p.add_argument("--R", default=None, help="input weights (diagonal), e.g. 1,1")
    p.add_argument("--horizon", type=int, default=20, help="MPC horizon N in steps")
    p.add_argument("--poles", default=None, help="the flatness tracker's poles: one set for "
                   "every output or ';' between per-output sets (default -1+1j,-1-1j per "
                   "order-2 output, i.e. kp = kd = 2)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="FILE.toml: a parameter value (repeatable)")
    p.add_argument("--plot", default=None, metavar="FILE.png",
                   help="write the figure (paths, errors, inputs against their bounds)")
    p.add_argument("--force", action="store_true", help="overwrite the --plot file")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=cmd_compare)
