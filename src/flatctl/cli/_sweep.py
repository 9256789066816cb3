"""``flatctl sweep``: gain, limit, noise and seed sweeps over many starts, on threads or Dask.

Targets as for ``simulate``: ``pose`` (the pose law (3.11) on the unicycle), ``track``
(the flatness tracker on the extended unicycle, following the course's reference) and
``FILE.toml`` with ``--law``. ``--grid NAME=LO:HI:N`` (or ``NAME=V1,V2``, repeatable)
sweeps a parameter, ``--starts N`` draws the starts in a box, ``--seeds K`` and
``--noise S1,S2`` add noise dimensions. The summary is printed (``--json``: one object);
``--out FILE.nc`` stores every run as netCDF. Exit status: 0 every run finished (warning
when some did not converge), 1 some runs failed (non-finite or error, reported per
run) or the controller fell back on some steps (the ``fallbacks`` variable), 2 bad
input, 3 the engine is not available (Dask not installed, no scheduler at the address),
130 interrupted.
"""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path
from typing import Any

from ..errors import ControllerFallbackWarning
from ._common import EXIT_OK, EXIT_REFUTED, UsageError, emit, load_system_arg, parse_floats
from ._edges import (
    EXIT_INTERRUPTED,
    HelpFormatter,
    check_output_file,
    outputs_complete,
    warn,
)
from ._laws import LawContext, add_law_options, choose_law, planned_reference, read_reference
from ._params import resolve_params

__all__ = ["cmd_sweep", "parse_grid", "register"]

#: Defaults: horizon of regulators (s) and the box side of their starts (m), of trackers.
REGULATOR_TF, REGULATOR_BOX, TRACKER_BOX = 60.0, 10.0, 1.0
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,63}$")


def parse_grid(items) -> dict[str, list]:
    """``["k1=0.2:1.0:5", "k2=0.4,0.8", "saturation=clip,scale"]`` -> ``{name: values}``:
    LO:HI:N evenly spaced (ends included), or a comma list of numbers or words."""
    out: dict[str, list] = {}
    for item in items or ():
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not _NAME.match(name):
            raise UsageError(f"--grid: expected NAME=LO:HI:N or NAME=V1,V2 like k1=0.2:1.0:5; "
                             f"got {item!r}.")
        if name in out:
            raise UsageError(f"--grid: {name!r} is given twice. Fix: give it once.")
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3 or not parts[2].strip().isdigit() or int(parts[2]) < 1:
                raise UsageError(f"--grid {item!r}: LO:HI:N needs two numbers and a count "
                                 "N >= 1, e.g. k1=0.2:1.0:5.")
            lo, hi = parse_floats(f"{parts[0]},{parts[1]}", f"--grid {name}", 2)
            n = int(parts[2])
            # 12 significant digits: 0.4:0.8:3 gives 0.6, not 0.6000000000000001
            out[name] = [float(f"{lo + (hi - lo) * k / (n - 1):.12g}") for k in range(n)] \
                if n > 1 else [lo]
        else:
            words = [w.strip() for w in text.split(",")]
            if all(_NAME.match(w) for w in words if w) and not all(_number(w) for w in words):
                out[name] = words
            else:
                out[name] = parse_floats(text, f"--grid {name}")
    return out


def _number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _fixed(items) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not _NAME.match(name.strip()):
            raise UsageError(f"--param: expected NAME=VALUE like v_max=1; got {item!r}.")
        out[name.strip()] = parse_floats(value, f"--param {name.strip()}", 1)[0]
    return out


def _box_starts(args, sys_, center, side: float, only=None):
    """--starts N uniform in a box of side ``side`` around ``center`` (the states in
    ``only``, the others at the center; theta of the pose law uniform in [-pi, pi])."""
    from ..sim import box_starts
    half = side / 2.0
    box: dict[str, tuple[float, float]] = {}
    for i, name in enumerate(sys_.state_names):
        if only is not None and name not in only:
            continue
        box[name] = (center[i] - half, center[i] + half)
    if args.target == "pose":
        box["theta"] = (-math.pi, math.pi)
    return box_starts(sys_, box, args.starts, seed=args.seed, center=center)


def _pose(args):
    from ..compile import PoseController
    from ..symbolic import unicycle
    from ._simulate import POSE_DEFAULTS
    goal = (0.0, 0.0, 0.0) if args.goal is None else tuple(parse_floats(args.goal, "--goal", 3))
    fixed: dict[str, Any] = {**POSE_DEFAULTS, **_fixed(args.param)}
    try:
        spec = PoseController(**fixed, goal=goal).to_spec()
    except TypeError:
        raise UsageError(f"--param: the pose law takes {sorted(POSE_DEFAULTS)} and rho_eps; "
                         f"got {sorted(_fixed(args.param))}.") from None
    sys_ = unicycle()
    side = REGULATOR_BOX if args.box is None else args.box
    return sys_, spec, None, {}, _box_starts(args, sys_, goal, side, ("x", "y")), REGULATOR_TF


def _track(args):
    from ..compile import FlatTracker
    from ..symbolic import extended_unicycle
    from ._demo import course_reference
    from ._simulate import TRACK_GAIN
    extra: dict[str, Any] = dict(_fixed(args.param))
    try:
        trk = FlatTracker(kp=extra.pop("kp", TRACK_GAIN), kd=extra.pop("kd", TRACK_GAIN),
                          v_min=extra.pop("v_min", 1e-3), **extra)
    except TypeError:
        raise UsageError("--param: the tracker takes kp, kd, v_min, a_max, omega_max, "
                         f"v_max; got {sorted(_fixed(args.param))}.") from None
    traj = course_reference()
    sys_ = extended_unicycle()
    side = TRACKER_BOX if args.box is None else args.box
    starts = _box_starts(args, sys_, traj.states[:, 0], side, ("x", "y"))
    return sys_, trk.to_spec(), traj, {}, starts, traj.tf


def _file(args):
    from ._laws import LAWS
    sys_, model = load_system_arg(args.target)
    if model is None:
        raise UsageError(f"sweep takes 'pose', 'track' or a model file FILE.toml; got the "
                         f"built-in model {args.target!r}. Fix: 'sweep pose' (unicycle) or "
                         "'sweep track' (extended unicycle).")
    kind = choose_law(model, args.law).name
    given = {item.partition("=")[0].strip() for item in args.param}
    first = [f"{k}={v[0]}" for k, v in parse_grid(args.grid).items()
             if k in sys_.parameter_names and k not in given]  # the grid's values replace it
    values = resolve_params(sys_, model, [*args.param, *first])
    built = LAWS[kind].build(LawContext(model, args, values, "sweep"))
    side = (REGULATOR_BOX if kind == "lyapunov" else TRACKER_BOX) if args.box is None \
        else args.box
    if kind == "lyapunov":
        from ._simulate import _equilibrium
        center, reference, tf = _equilibrium(model, values), None, REGULATOR_TF
    else:
        reference = read_reference(args.reference, sys_, values, "sweep") \
            if args.reference else planned_reference(model, values, "sweep")
        center, tf = reference.states[:, 0], reference.tf
    return (sys_, built.controller, reference, dict(built.plant_params),
            _box_starts(args, sys_, center, side), tf)


def _check(args) -> None:
    for name, value, low in (("--starts", args.starts, 1), ("--seeds", args.seeds, 1),
                             ("--workers", args.workers, 1), ("--chunk-size",
                                                              args.chunk_size, 1)):
        if value is not None and value < low:
            raise UsageError(f"{name} needs an integer >= {low}; got {value}.")
    if args.box is not None and not (math.isfinite(args.box) and args.box > 0):
        raise UsageError(f"--box must be > 0 (the side of the box of starts); got {args.box}.")
    if args.dt is not None and not (math.isfinite(args.dt) and args.dt > 0):
        raise UsageError(f"--dt must be a finite number > 0 (s); got {args.dt}.")
    if args.out is not None:
        out = Path(args.out)
        if out.suffix.lower() != ".nc":
            raise UsageError(f"--out {args.out!r} must end in .nc (netCDF). Fix: e.g. "
                             "results.nc.")
        if (out.exists() or out.is_symlink()) and not args.force:
            raise UsageError(f"--out {args.out!r} exists; nothing was run. Fix: pass --force "
                             "to overwrite it, or choose another file name.")
        if not (out.parent if str(out.parent) else Path(".")).is_dir():
            raise UsageError(f"--out {args.out!r}: its folder does not exist. Fix: create it "
                             "first.")
        check_output_file(args.out, force=args.force, what="--out", suffixes=(".nc",))
    if args.force and args.out is None:
        raise UsageError("--force lets --out overwrite its file; no --out is given. Fix: "
                         "drop --force.")
    if args.target in ("pose", "track") and (args.law or args.reference or args.limit):
        raise UsageError(f"--law, --reference and --limit choose a model file's controller; "
                         f"'sweep {args.target}' has its own. Fix: drop them.")
    if args.goal is not None and args.target != "pose":
        raise UsageError("--goal is the pose law's goal. Fix: drop --goal.")


def _report(summary: dict, out: str | None) -> str:
    dims = " x ".join(f"{s} {d}" for d, s in summary["dims"].items())
    lines = [f"sweep of {summary['controller']} on {summary['system']}: {dims} = "
             f"{summary['runs']} runs ({summary['engine']}, {summary['workers']} workers, "
             f"{summary['chunk_size']} starts a task)"]
    for row in summary["table"]:
        keys = [k for k in row if k not in ("runs", "converged_fraction", "failed",
                                              "not_run", "fallback_runs",
                                              "time_to_converge_median",
                                              "time_to_converge_max", "max_abs_u",
                                              "saturated_mean")]
        label = ", ".join(f"{k}={row[k]}" for k in keys)
        med = row["time_to_converge_median"]
        ttc = "-" if med is None else f"{med:.3g} s (max {row['time_to_converge_max']:.3g})"
        umax = ", ".join(f"|{u}| {'-' if v is None else f'{v:.3g}'}"
                         for u, v in row["max_abs_u"].items())
        lines.append(f"  {label}: converged {100 * row['converged_fraction']:.1f}%, time to "
                     f"converge {ttc}, max {umax}, failed {row['failed']}"
                     + (f", not run {row['not_run']}" if row.get("not_run") else "")
                     + (f", FELL BACK {row['fallback_runs']}" if row.get("fallback_runs")
                        else ""))
    counts = ", ".join(f"{v} {k}" for k, v in summary["status"].items() if v)
    lines.append(f"runs: {counts}; {summary['wall_seconds']:.2f} s, "
                 f"{summary['start_steps_per_second']:.3g} start-steps/s")
    lines += [f"  {m}" for m in summary["messages"][:5]]
    if out:
        lines.append(f"wrote {out}")
    return "\n".join(lines)


def cmd_sweep(args) -> int:
    from ..sim import SweepInterrupted, save_sweep, sweep, sweep_summary
    _check(args)
    build = {"pose": _pose, "track": _track}.get(args.target, _file)
    sys_, controller, reference, fixed, starts, tf = build(args)
    grid = parse_grid(args.grid)
    params = {**{k: v for k, v in fixed.items() if k not in grid}, **grid}  # grids win
    noise = [0.0] if args.noise is None else parse_floats(args.noise, "--noise")
    if any(v < 0 for v in noise):
        raise UsageError(f"--noise: standard deviations must be >= 0; got {args.noise!r}.")
    scheduler = None if args.scheduler in (None, "threads") else args.scheduler
    try:
        with warnings.catch_warnings():  # failed runs, fallbacks: reported below, one line
            warnings.filterwarnings("ignore", "[0-9]+ of [0-9]+ sweep runs failed")
            warnings.simplefilter("ignore", ControllerFallbackWarning)
            ds = sweep(sys_, controller, starts=starts, params=params or None,
                       seeds=range(args.seed, args.seed + args.seeds),
                       noise_std=noise, tf=tf if args.tf is None else args.tf, dt=args.dt,
                       reference=reference, scheduler=scheduler, workers=args.workers,
                       chunk_size=args.chunk_size, progress=False if args.json else None)
    except SweepInterrupted as stop:
        summary = {**sweep_summary(stop.partial), "interrupted": True}
        emit(summary, _report(summary, None), args.json)
        warn("sweep", f"interrupted (Ctrl-C) after {stop.done} of {stop.requested} runs; the "
             "summary covers those (the others: status not_run).")
        return EXIT_INTERRUPTED
    if args.out is not None:
        save_sweep(ds, args.out, force=args.force)
    outputs_complete()          # every run done and saved: Ctrl-C is ignored now
    summary = {**sweep_summary(ds), "out": args.out}
    emit(summary, _report(summary, args.out), args.json)
    failed = summary["runs"] - summary["status"]["ok"]
    if failed:
        first = summary["messages"][0] if summary["messages"] else "a non-finite state"
        warn("sweep", f"{failed} of {summary['runs']} runs failed (first: {first}); see "
             "status, failed_step and error in --out, or the messages in --json.")
    fell = summary["fallback_runs"]
    if fell:
        warn("sweep", f"the controller fell back on some steps in {fell} of {summary['runs']} "
             "runs (its documented fallback was applied there; exit 1); see fallbacks in "
             "--out. Fix: more --iterations, starts nearer the reference, or looser bounds.")
    missed = int((~ds.converged.values).sum()) - failed
    if missed:
        warn("sweep", f"{missed} of {summary['runs']} runs did not converge by tf. Fix: a "
             "longer --tf, other gains, or accept them as the sweep's answer.")
    return EXIT_REFUTED if failed or fell else EXIT_OK


def register(sub) -> None:
    p = sub.add_parser(
        "sweep", help="gain / limit / noise / seed sweeps over many starts (threads or Dask)",
        formatter_class=HelpFormatter,
        description="Run the closed loop for every combination of --grid parameter values, "
        "--noise levels, --seeds and --starts random starts in a box, and score each run: "
        "converged, time to converge, final errors, max |u| and time at a limit per input. "
        "Runs on this machine's threads, or on Dask (--scheduler dask: a local cluster; "
        "--scheduler tcp://HOST:8786: a running one); the same seeds give the same numbers "
        "on every engine.\n\n"
        "  pose       the pose law (3.11) on the unicycle; starts in a box around --goal\n"
        "             (theta uniform in [-pi, pi])\n"
        "  track      the flatness tracker (3.4) on the extended unicycle, following the\n"
        "             course's reference; starts offset in (x, y) from its start\n"
        "  FILE.toml  a model file's controller (--law lyapunov or tracker)\n\n"
        "Exit status: 0 every run finished, 1 some runs failed (non-finite or error, or the "
        "controller fell back on some steps; "
        "reported per run), 2 bad input, 3 engine not available, 130 interrupted.")
    p.add_argument("target", metavar="TARGET", help="'pose', 'track' or a model file FILE.toml")
    p.add_argument("--grid", action="append", default=[], metavar="NAME=LO:HI:N",
                   help="sweep a parameter: LO:HI:N evenly spaced, or V1,V2,... (repeatable; "
                   "the product of all grids runs)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="fix a parameter (pose, track: the controller's, e.g. v_max=1; FILE: "
                   "the model's, as for simulate)")
    p.add_argument("--starts", type=int, default=1000, help="random starts in the box")
    p.add_argument("--box", type=float, default=None,
                   help="side of the box of starts (default: regulators 10, trackers 1)")
    p.add_argument("--goal", help="pose: goal X,Y,THETA (default 0,0,0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the starts, and the first "
                   "noise seed")
    p.add_argument("--seeds", type=int, default=1, help="noise seeds: --seed .. --seed+K-1")
    p.add_argument("--noise", default=None, metavar="S[,S2,...]",
                   help="noise levels: std of the Gaussian noise on every input (default 0)")
    p.add_argument("--tf", type=float, default=None,
                   help="final time, s (default: regulators 60, trackers the reference's tf)")
    p.add_argument("--dt", type=float, default=0.005, help="sample time, s")
    p.add_argument("--scheduler", default=None, metavar="threads|sync|dask|ADDRESS",
                   help="where the runs go (default: this machine's threads)")
    p.add_argument("--workers", type=int, default=None,
                   help="threads, or processes of --scheduler dask (default: the cores)")
    p.add_argument("--chunk-size", type=int, default=None,
                   help="starts per task (default: about 4e6 start-steps a task)")
    p.add_argument("--poles", help="--law tracker: poles of the error dynamics (3.5)")
    p.add_argument("--kp", help="--law tracker: position gain(s)")
    p.add_argument("--kd", help="--law tracker: velocity gain(s)")
    p.add_argument("--v-min", type=float, default=None,
                   help="--law tracker: floor of the denominators of J^-1")
    add_law_options(p, reference=True)
    p.add_argument("--out", help="write every run as netCDF (FILE.nc)")
    p.add_argument("--force", action="store_true", help="let --out overwrite its file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_sweep)
