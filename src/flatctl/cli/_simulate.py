"""``flatctl simulate``: closed-loop runs of the built-in controllers or of a model file.

Targets: ``pose`` (the pose controller (3.11) on the unicycle: one start ``--x0`` or a
Monte Carlo of random starts), ``track`` (the flatness tracker on the extended unicycle,
following the course's planned reference) and ``FILE.toml`` with ``--law`` (see
:mod:`flatctl.cli._laws`). Options that do not apply to the target are refused; the run
is checked before it starts (output file, dt < tf, memory), and after it a ``converged``
flag (JSON) and a warning line say when it ended away from its goal or reference.
"""

from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path
from typing import Any

from ..errors import ControllerFallbackWarning
from ..symbolic import System
from ._common import (
    EXIT_FAILED,
    EXIT_OK,
    UsageError,
    emit,
    load_system_arg,
    parse_floats,
    parse_limit,
)
from ._edges import (
    EXIT_INTERRUPTED,
    HelpFormatter,
    check_output_file,
    refuse_inapplicable,
    warn,
)
from ._laws import LAW_OPTIONS, LAWS, LawContext, add_law_options, choose_law, pole_sets
from ._params import resolve_params

__all__ = ["cmd_simulate", "register"]

#: Pose defaults: the gains and limits of the course exercise; tf of one run / Monte Carlo.
POSE_DEFAULTS = {"k1": 0.4, "k2": 0.8, "k3": 0.8, "v_max": 0.5, "omega_max": 1.0}
POSE_TF, MONTE_CARLO_TF, REGULATOR_TF = 25.0, 60.0, 25.0
#: Fewest steps a run may have (dt >= tf, or a dt so coarse that the run is a few
#: zero-order-hold steps, is refused).
MIN_STEPS = 10
#: The course tracker's gains when none are given (poles -1 +/- 1j on each axis).
TRACK_GAIN = 2.0
#: Options whose applicability depends on the target (the others apply to every target).
_OPTIONAL = ("x0", "goal", "monte_carlo", "box", "k1", "k2", "k3", "v_max", "omega_max",
             "kp", "kd", "poles", "law", "param", "reference", "limit", "v_min", "seed",
             "force", "progress")
_COMMON = {"tf", "dt", "noise", "plot", "json", "seed", "force"}
#: The default sample time; the LQR and MPC trackers are designed at a coarser step (their
#: gains and predictions use it), the course's 0.1 s.
DEFAULT_DT = 0.005
TRACKER_FAMILY_DT = 0.1

_ALLOWED = {
    "pose": _COMMON | {"x0", "goal", "monte_carlo", "box", "k1", "k2", "k3", "v_max",
                       "omega_max", "progress"},
    "track": _COMMON | {"kp", "kd", "poles", "v_max", "omega_max"},
    "lyapunov": _COMMON | {"law", "param", "x0", "monte_carlo", "box", "progress"},
    "tracker": _COMMON | {"law", "param", "reference"},
}
_REASONS = {
    "x0": "a tracker starts on its reference (x0 = the reference at t = 0)",
    "goal": "only the pose controller takes a goal (a regulator goes to its equilibrium)",
    "monte_carlo": "a tracker follows one reference from its start",
    "box": "--box is the Monte Carlo box",
    "progress": "--progress is the Monte Carlo's progress",
    "reference": "only a tracker follows a reference",
    "law": "--law chooses the controller of a model file",
    "param": "the built-in models have no parameters",
}


def _kind(args) -> tuple[str, System | None, object]:
    """(kind, system, model): kind in pose, track, lyapunov, tracker."""
    if args.target in ("pose", "track"):
        return args.target, None, None
    sys_, model = load_system_arg(args.target)
    if model is None:
        raise UsageError(f"simulate takes 'pose', 'track' or a model file FILE.toml; got the "
                         f"built-in model {args.target!r}. Fix: 'simulate pose' (unicycle) or "
                         "'simulate track' (extended unicycle).")
    return choose_law(model, args.law).name, sys_, model


def _check_combinations(args, kind: str, label: str) -> None:
    if kind in _ALLOWED:
        allowed = set(_ALLOWED[kind])
    else:  # a law of the registry: a tracker follows a reference, a regulator starts at x0
        allowed = set(_ALLOWED["tracker" if LAWS[kind].tracks else "lyapunov"])
    if kind in LAWS:
        allowed |= LAWS[kind].options
    refuse_inapplicable(args, allowed, label, (*_OPTIONAL, *LAW_OPTIONS), _REASONS)
    if args.box is not None and args.monte_carlo is None:
        raise UsageError("--box is the side of the Monte Carlo box; it needs --monte-carlo N. "
                         "Fix: add --monte-carlo N or drop --box.")
    if args.seed is not None and not args.noise and args.monte_carlo is None:
        raise UsageError("--seed seeds the input noise and the Monte Carlo starts; this run "
                         "has neither. Fix: add --noise STD or --monte-carlo N, or drop "
                         "--seed.")
    if args.force and args.plot is None:
        raise UsageError("--force allows --plot to overwrite its file; no --plot is given. "
                         "Fix: drop --force.")
    if args.plot is not None and args.monte_carlo is not None:
        raise UsageError("--plot draws one run; a Monte Carlo writes no figure. Fix: drop "
                         "--plot, or simulate one start with --x0 and --plot.")
    if args.monte_carlo is not None and args.x0 is not None:
        raise UsageError("give --x0 (one run) or --monte-carlo N (random starts), not both.")
    if args.monte_carlo is not None and args.monte_carlo < 1:
        raise UsageError(f"--monte-carlo needs N >= 1; got {args.monte_carlo}.")
    if args.box is not None and not args.box > 0:
        raise UsageError(f"--box must be > 0 (m); got {args.box}.")


def _check_times(tf: float, dt: float) -> None:
    """Finite tf, dt > 0 and at least MIN_STEPS steps (dt >= tf is refused with them)."""
    if not (math.isfinite(dt) and dt > 0):
        raise UsageError(f"--dt must be a finite number > 0 (s); got {dt}.")
    if not (math.isfinite(tf) and tf > 0):
        raise UsageError(f"--tf must be a finite number > 0 (s); got {tf}.")
    steps = math.floor(tf / dt + 1e-9)
    if steps < MIN_STEPS:
        raise UsageError(f"--dt {dt:g} s gives {steps} step(s) over tf = {tf:g} s; a sampled "
                         f"run needs at least {MIN_STEPS}. Fix: a smaller --dt (e.g. "
                         f"{min(0.01, tf / 100):g}) or a longer --tf.")


# ---------------------------------------------------------------- runs
def _monte_carlo(args, sys_, controller, x0s_of, tf: float, params=None):
    """Run the Monte Carlo (memory checked first); (data, text, status)."""
    from ..sim import MAX_RESULT_BYTES, MonteCarloInterrupted, monte_carlo, monte_carlo_bytes
    runs = args.monte_carlo
    steps = math.floor(tf / args.dt + 1e-9)
    size = monte_carlo_bytes(sys_.nstates, sys_.ninputs, runs, steps)
    if size > MAX_RESULT_BYTES:
        fit = max(1, runs * MAX_RESULT_BYTES // size)
        raise UsageError(f"--monte-carlo {runs}: the runs need about {size / 2**30:.1f} GiB for "
                         f"their starts, final states and scores (limit "
                         f"{MAX_RESULT_BYTES / 2**30:.0f} GiB). Fix: at most {fit} runs per "
                         "call; pool several calls with different --seed values.")
    x0s = x0s_of(runs)
    try:
        mc = monte_carlo(sys_, controller, x0s, tf=tf, dt=args.dt, seed=args.seed,
                         noise_std=args.noise, params=params,
                         progress=True if args.progress else (None if not args.json
                                                              else False))
    except MonteCarloInterrupted as stop:
        partial = stop.partial
        if partial is None:
            raise KeyboardInterrupt from None
        data = {**partial.to_json(), "interrupted": True, "requested": stop.requested}
        emit(data, f"interrupted after {stop.done} of {stop.requested} runs: {partial}",
             args.json)
        print(f"flatctl simulate: interrupted (Ctrl-C) after {stop.done} of "
              f"{stop.requested} Monte Carlo runs; the summary covers those.", file=sys.stderr)
        return None, None, EXIT_INTERRUPTED
    if mc.converged_fraction < 1:
        w = mc.worst
        warn("simulate", f"{int((~mc.converged).sum())} of {mc.runs} runs did not converge by "
             f"tf = {tf:g} s (worst: run {w} from x0 = {mc.x0s[w].round(4).tolist()}). Fix: a "
             "longer --tf.")
    return mc.to_json(), str(mc), EXIT_FAILED if mc.fallback_runs else EXIT_OK


def _after_run(res, args, tf: float, reference=None) -> None:
    """Warnings after one run: not converged at tf."""
    if res.converged is False:
        heading = res.final_heading_error
        extra = "" if not math.isfinite(heading) else f", heading error {heading:.3g} rad " \
            "(tolerance 0.01)"
        noise = " (input noise keeps a residual error)" if args.noise else ""
        tighter = {"lqr": "larger --Q (or smaller --R)",
                   "mpc": "larger --Q (or smaller --R) or a longer --horizon"}
        fix = (tighter.get(args.law, "faster --poles (larger gains)")
               if res.reference is not None else "a longer --tf") \
            + (", or less --noise" if args.noise else "")
        ref = reference
        if args.law in tighter and ref is not None and ref.time.size > 1:
            # the reference is exact only on its own grid: sampled at another dt, the
            # plan's inputs no longer reproduce its states, which leaves an error
            plan_dt = float(ref.time[-1] - ref.time[0]) / (ref.time.size - 1)
            if abs(plan_dt - res.dt) > 1e-9 * plan_dt:
                fix += f", or --dt {plan_dt!r} (the plan's own step)"
        short = "" if abs(res.tf - tf) <= 1e-9 * max(1.0, tf) else \
            f" (the last whole step of {res.dt:g} s before the reference's tf = {tf:g} s)"
        warn("simulate", f"not converged at tf = {res.tf:g} s{short}: final position error "
             f"{res.final_position_error:.3g} (tolerance 0.001){extra}{noise}. Fix: {fix}.")


def _report(res, notes=()) -> str:
    """The run in a few lines: how the law was built, the result, RMS, convergence."""
    lines = [*notes, str(res)]
    if res.rms_error is not None:
        lines.append(f"tracking RMS error {res.rms_error:.4g}")
    verdict = {True: "yes", False: "NO (see the warning)", None: "undefined (no final error)"}
    lines.append(f"converged at tf = {res.tf:g} s: {verdict[res.converged]}")
    if res.fallbacks:
        lines.append(f"CONTROLLER FAILED on {res.fallbacks} of {res.steps} steps (first at t = "
                     f"{res.first_fallback_time:g} s): the documented fallback was applied")
    return "\n".join(lines)


def _simulate_pose(args):
    import numpy as np

    from ..compile import PoseController
    from ..sim import simulate
    from ..symbolic import unicycle
    gains: dict[str, Any] = {k: POSE_DEFAULTS[k] if getattr(args, k) is None else
                             getattr(args, k) for k in ("k1", "k2", "k3")}
    limits: dict[str, Any] = {}
    for k in ("v_max", "omega_max"):
        value = parse_limit(getattr(args, k), f"--{k.replace('_', '-')}")
        if value == "off":
            raise UsageError(f"--{k.replace('_', '-')} off: the pose law saturates by "
                             "construction. Fix: give a number.")
        limits[k] = POSE_DEFAULTS[k] if value is None else value
    goal = tuple(parse_floats(args.goal or "0,0,0", "--goal", 3))
    pose = PoseController(**gains, **limits, goal=goal)
    if args.monte_carlo is not None:
        tf = MONTE_CARLO_TF if args.tf is None else args.tf
        _check_times(tf, args.dt)
        half = (10.0 if args.box is None else args.box) / 2.0
        rng = np.random.default_rng(args.seed)

        def starts(n):
            return np.column_stack([goal[0] + rng.uniform(-half, half, n),
                                    goal[1] + rng.uniform(-half, half, n),
                                    rng.uniform(-np.pi, np.pi, n)])
        return _monte_carlo(args, unicycle(), pose, starts, tf)
    if args.x0 is None:
        raise UsageError("simulate pose needs --x0 X,Y,THETA (or --monte-carlo N).")
    tf = POSE_TF if args.tf is None else args.tf
    _check_times(tf, args.dt)
    x0 = parse_floats(args.x0, "--x0", 3)
    if np.allclose(x0, goal, rtol=0, atol=1e-12):
        warn("simulate", f"the start --x0 {args.x0} is the goal {list(goal)}: nothing to do.")
    check_output_file(args.plot, force=args.force)
    res = simulate(unicycle(), pose, x0, tf=tf, dt=args.dt, noise_std=args.noise,
                   seed=args.seed)
    _after_run(res, args, tf)
    if args.plot:
        from ..plot import plot_paths
        plot_paths(res, goal=pose.goal, path=args.plot, overwrite=args.force)
    return res.to_json(), _report(res), EXIT_OK


def _numbers(text: str, what: str):
    """``"2"`` -> 2.0, ``"2,3"`` -> (2.0, 3.0) for the (x, y) axes."""
    vals = parse_floats(text, what)
    if len(vals) > 2:
        raise UsageError(f"{what}: one number, or two for the (x, y) axes; got {text!r}.")
    return vals[0] if len(vals) == 1 else tuple(vals)


def _simulate_track(args):
    from ..compile import FlatTracker
    from ..sim import simulate
    from ..symbolic import extended_unicycle
    from ._demo import course_reference
    if args.poles is not None and (args.kp is not None or args.kd is not None):
        raise UsageError("give the gains as --poles or as --kp/--kd, not both.")
    limits: dict[str, Any] = {}
    for k in ("v_max", "omega_max"):
        value = parse_limit(getattr(args, k), f"--{k.replace('_', '-')}")
        if value is not None:
            limits[k] = None if value == "off" else value
    if args.poles is not None:
        trk = FlatTracker.from_poles(pole_sets(args.poles), v_min=1e-3, **limits)
    else:
        kp = TRACK_GAIN if args.kp is None else _numbers(args.kp, "--kp")
        kd = TRACK_GAIN if args.kd is None else _numbers(args.kd, "--kd")
        trk = FlatTracker(kp=kp, kd=kd, v_min=1e-3, **limits)
    check_output_file(args.plot, force=args.force)
    traj = course_reference()
    tf = traj.tf if args.tf is None else args.tf
    _check_times(tf, args.dt)
    res = simulate(extended_unicycle(), trk, traj.states[:, 0], tf=tf, dt=args.dt,
                   reference=traj, noise_std=args.noise, seed=args.seed)
    _after_run(res, args, tf)
    if args.plot:
        from ..plot import plot_paths
        plot_paths(res, reference=traj, path=args.plot, overwrite=args.force)
    return res.to_json(), _report(res), EXIT_OK


def _equilibrium(model, values):
    """The file's equilibrium (default the origin) with the parameter values, as floats."""
    import numpy as np
    import sympy as sp
    sys_ = model.system
    eq = model.equilibrium or {}
    fixed = {p: values[p.name] for p in sys_.parameters if p.name in values}
    return np.array([float(eq.get(s, sp.Integer(0)).subs(fixed)) for s in sys_.states])


def _regulator_start(args, model, built, values):
    """(x0, tf) of a --law lyapunov run, or the Monte Carlo's outcome (a 3-tuple)."""
    import numpy as np
    sys_ = model.system
    tf = (MONTE_CARLO_TF if args.monte_carlo is not None else REGULATOR_TF) \
        if args.tf is None else args.tf
    _check_times(tf, args.dt)
    x_eq = _equilibrium(model, values)
    if args.monte_carlo is not None:
        half = (10.0 if args.box is None else args.box) / 2.0
        rng = np.random.default_rng(args.seed)
        return _monte_carlo(args, sys_, built.controller, lambda n: x_eq + rng.uniform(
            -half, half, (n, sys_.nstates)), tf, built.plant_params)
    x0 = _start(args, model, sys_)
    if np.allclose(x0, x_eq, rtol=0, atol=1e-12):
        warn("simulate", f"the start {x0.tolist()} is the equilibrium: nothing to do.")
    return x0, tf


def _simulate_file(args, kind: str, sys_, model):
    from ..sim import simulate
    from ._laws import LAWS
    values = resolve_params(sys_, model, args.param)
    check_output_file(args.plot, force=args.force)
    if LAWS[kind].tracks and args.tf is not None:
        _check_times(args.tf, args.dt)
    ctx = LawContext(model, args, values, "simulate")
    built = LAWS[kind].build(ctx)
    reference = None
    if not LAWS[kind].tracks:
        start = _regulator_start(args, model, built, values)
        if len(start) == 3:  # a Monte Carlo ran
            return start
        x0, tf = start
    else:
        reference = ctx.reference()
        tf = reference.tf if args.tf is None else args.tf
        _check_times(tf, args.dt)
        x0 = reference.states[:, 0]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        warnings.simplefilter("always", ControllerFallbackWarning)
        res = simulate(sys_, built.controller, x0, tf=tf, dt=args.dt, reference=reference,
                       noise_std=args.noise, seed=args.seed, params=built.plant_params)
    for w in caught:         # the library's warnings in the command's words and flags
        text = str(w.message)
        if issubclass(w.category, ControllerFallbackWarning):
            text = text.split(" Fix:")[0] + (" Fix: more --iterations, a longer --horizon, "
                                             "a start nearer the reference, less --noise or "
                                             "looser bounds (exit 1: the controller failed "
                                             "on some steps).")
        warn("simulate", text)
    _after_run(res, args, tf, reference)
    if args.plot:
        from ..plot import plot_paths, plot_states
        if sys_.nstates >= 2:
            plot_paths(res, reference=reference, path=args.plot, overwrite=args.force)
        else:
            plot_states(res, path=args.plot, overwrite=args.force)
    data = {**res.to_json(), "law": kind, "controller": built.controller.law.name,
            "params": built.plant_params}
    from ..trackers import COUNTERS
    if res.memory is not None and tuple(built.controller.law.memory_names[-3:]) == COUNTERS:
        data["qp_fails"], data["clips"] = int(res.memory[-2, -1]), int(res.memory[-1, -1])
    if reference is not None:
        data["reference_tf"] = reference.tf
    return data, _report(res, built.notes), EXIT_FAILED if res.fallbacks else EXIT_OK


def _start(args, model, sys_):
    """--x0 (every state, or NAME=VALUE for some, the others at 0), else [plan].x0."""
    import numpy as np
    if args.x0 is None:
        spec = model.plan
        if spec is not None and set(spec.x0) == set(sys_.state_names):
            return np.array([spec.x0[s] for s in sys_.state_names])
        raise UsageError(f"--law lyapunov needs a start: --x0 with {sys_.nstates} values "
                         f"{list(sys_.state_names)} (or NAME=VALUE items), or a [plan] x0 of "
                         "every state in the model file.")
    if "=" in args.x0:
        x0 = np.zeros(sys_.nstates)
        for item in args.x0.split(","):
            name, sep, value = item.partition("=")
            if not sep or name.strip() not in sys_.state_names:
                raise UsageError(f"--x0 {args.x0!r}: {item!r} is not NAME=VALUE of a state "
                                 f"{list(sys_.state_names)}.")
            x0[sys_.state_names.index(name.strip())] = parse_floats(value, f"--x0 {name}", 1)[0]
        return x0
    return np.array(parse_floats(args.x0, "--x0", sys_.nstates))


def cmd_simulate(args) -> int:
    kind, sys_, model = _kind(args)
    label = "simulate " + (args.target if model is None else
                           f"{Path(args.target).name} --law {kind}")
    _check_combinations(args, kind, label)
    if args.noise is not None and not (math.isfinite(args.noise) and args.noise >= 0):
        raise UsageError(f"--noise must be a standard deviation >= 0; got {args.noise}.")
    args.noise = args.noise or 0.0
    if sys_ is not None and sys_.is_discrete:     # a discrete model steps by its own dt
        sample = float(sys_.dt or 0.0)            # set (> 0) on every discrete model
        if args.dt is not None and abs(args.dt - sample) > 1e-12 * sample:
            raise UsageError(f"--dt {args.dt:g}: {sys_.name!r} is a discrete-time model with "
                             f"the sample time dt = {sample:g} s. Fix: drop --dt (or --dt "
                             f"{sample:g}).")
        args.dt = sample
    if args.dt is None:
        args.dt = TRACKER_FAMILY_DT if kind in ("lqr", "mpc") else DEFAULT_DT
    if kind == "pose":
        data, text, status = _simulate_pose(args)
    elif kind == "track":
        data, text, status = _simulate_track(args)
    else:
        data, text, status = _simulate_file(args, kind, sys_, model)
    if data is not None:
        emit(data, text, args.json)
    return status


def register(sub) -> None:
    p = sub.add_parser(
        "simulate", help="closed-loop simulation (compiled RK4 rollout)",
        formatter_class=HelpFormatter,
        description="Simulate a closed loop: zero-order hold of each command over --dt, RK4 "
        "plant, optional Gaussian input noise, as one compiled rollout.\n\n"
        "  pose       the pose law (3.11) on the unicycle, from --x0 or --monte-carlo N\n"
        "             random starts in a box around --goal\n"
        "  track      the flatness tracker (3.4) on the extended unicycle, following the\n"
        "             course's planned reference\n"
        "  FILE.toml  a model file's controller (--law lyapunov: its [lyapunov.law];\n"
        "             --law tracker: the tracker of its [flatness] outputs, following its\n"
        "             [plan] or --reference), with --param values\n\n"
        "Options that do not apply to the target are refused (exit 2). A run that ends away "
        "from its goal or reference prints a warning and has \"converged\": false in --json.")
    p.add_argument("target", metavar="TARGET", help="'pose', 'track' or a model file FILE.toml")
    p.add_argument("--x0", help="start: pose X,Y,THETA; FILE (--law lyapunov) every state, or "
                   "NAME=VALUE items (the others 0) (default: the file's [plan] x0)")
    p.add_argument("--goal", help="pose: goal X,Y,THETA (default 0,0,0)")
    p.add_argument("--tf", type=float, default=None,
                   help="final time, s (default: pose and regulators 25, Monte Carlo 60, "
                   "trackers the reference's tf)")
    p.add_argument("--dt", type=float, default=None,
                   help=f"sample time, s (default {DEFAULT_DT:g}; --law lqr|mpc "
                   f"{TRACKER_FAMILY_DT:g}, the step their gains and predictions use; a "
                   "discrete-time model: its own dt)")
    p.add_argument("--noise", type=float, default=None,
                   help="standard deviation of the Gaussian noise added to every input "
                   "(default 0: none)")
    p.add_argument("--progress", action="store_true",
                   help="with --monte-carlo: show the progress on stderr also with --json "
                   "(default: only without --json, for runs longer than a second)")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the noise and the Monte Carlo starts (default: fresh)")
    p.add_argument("--monte-carlo", type=int, default=None, metavar="N",
                   help="pose, --law lyapunov: N random starts in a box around the goal or "
                   "equilibrium (theta uniform in [-pi, pi] for pose)")
    p.add_argument("--box", type=float, default=None,
                   help="with --monte-carlo: side of the box of starts (default 10)")
    for name, default, what in (("k1", 0.4, "gain k1"), ("k2", 0.8, "gain k2"),
                                ("k3", 0.8, "gain k3")):
        p.add_argument(f"--{name}", type=float, default=None,
                       help=f"pose: {what} of (3.11) (default {default})")
    p.add_argument("--v-max", default=None,
                   help="limit of |v|, m/s (default: pose 0.5, track 1; track: 'off' turns "
                   "it off)")
    p.add_argument("--omega-max", default=None,
                   help="limit of |omega|, rad/s (default: pose 1, track 2; track: 'off' "
                   "turns it off)")
    p.add_argument("--poles", help="track, --law tracker: poles of the error dynamics (3.5), "
                   "e.g. \"-1+1j,-1-1j\" for every output, ';' between per-output sets")
    p.add_argument("--kp", help="track, --law tracker: position gain(s), '2' or '2,3' per "
                   "output (default for track: 2)")
    p.add_argument("--kd", help="track, --law tracker: velocity gain(s) (default for track: 2)")
    p.add_argument("--v-min", type=float, default=None,
                   help="--law tracker: floor of the denominators of J^-1 that vanish on "
                   "its singular set (default 1e-3 where J has one)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="FILE: a parameter value (repeatable; wins over the file's "
                   "[parameters])")
    add_law_options(p, reference=True)
    p.add_argument("--plot", help="write the path figure (a .png or .pdf file)")
    p.add_argument("--force", action="store_true", help="let --plot overwrite its file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_simulate)

