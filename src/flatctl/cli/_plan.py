"""``flatctl plan``: the command, its JSON document and the text report of a trajectory.

For a model file, the problem comes from its ``[plan]`` section (x0, xf, bounds, tf, N)
and the command line overrides it key by key (``--bound`` name by name); parameter values
from ``[parameters]`` and ``--param``. ``--json`` writes the document that
``simulate FILE --law tracker --reference PLAN.json`` reads back.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ._common import EXIT_OK, UsageError, emit, load_system_arg, parse_floats, parse_range
from ._edges import HelpFormatter, check_output_file, warn
from ..symbolic import short
from ._params import require_params, resolve_params

if TYPE_CHECKING:  # CasADi loads only when a command needs it
    from ..planning import Trajectory

__all__ = ["cmd_plan", "plan_json", "plan_report", "register", "same_place"]


def plan_json(traj: Trajectory) -> dict:
    """The JSON document of ``flatctl plan --json``: tf, cost, status, iterations,
    solve_seconds, build_seconds, time, states {name: list}, inputs {name: list}
    (and the problem), and ``constraint_margins``: each named constraint's worst value on
    a 10x resampling (<= 0 holds for an inequality; |g| for an equality)."""
    from ..planning import constraint_margins
    out = traj.to_json()
    out["constraint_margins"] = constraint_margins(traj)
    return out


def plan_report(traj: Trajectory) -> str:
    """A plain-text report for ``flatctl plan``: result, timings, attempts, checks."""
    from ..planning import OCPProblem
    pb, st = traj.problem, traj.stats
    lines = [str(traj)]
    if isinstance(pb, OCPProblem):
        tf = "free" if pb.tf is None else f"fixed {pb.tf:g} s"
        lines.append(f"  problem: {pb.method}, N = {pb.N}, tf {tf}, time_weight "
                     f"{pb.time_weight:g}, x0 {dict(pb.x0 or {})}, xf {dict(pb.xf or {})}")
        if pb.cost is not None or pb.terminal_cost is not None:
            lines.append(f"  cost: integral of {short(str(pb.cost or 'u R u'), 60)}"
                         + (f" + {short(str(pb.terminal_cost), 40)} at tf"
                            if pb.terminal_cost is not None else ""))
    lines.append(f"  IPOPT: {st.get('status')} in {st.get('iterations')} iterations; solve "
                 f"{1e3 * st.get('solve_seconds', np.nan):.1f} ms, build "
                 f"{1e3 * st.get('build_seconds', np.nan):.1f} ms; max violation "
                 f"{st.get('max_violation', np.nan):.2g}")
    for a in st.get("attempts", ()):
        mark = "kept" if a["guess"] == st.get("attempt") else \
            ("feasible" if a["accepted"] else "rejected")
        lines.append(f"    guess {a['guess']}: {a['status']}, cost {a['cost']:.6g} ({mark})")
    for name, row in (*zip(traj.state_names, traj.states), *zip(traj.input_names,
                                                                  traj.inputs)):
        bound = dict(pb.bounds).get(name) if isinstance(pb, OCPProblem) else None
        extra = f", bounds {bound}" if bound else ""
        lines.append(f"  {name}: range [{row.min():.4g}, {row.max():.4g}]{extra}")
    if isinstance(pb, OCPProblem):
        for cx, cy, r in pb.obstacles:
            x, _ = traj.at(np.linspace(0.0, traj.tf, 10 * traj.N + 1))
            ix, iy = traj.state_names.index("x"), traj.state_names.index("y")
            gap = np.min(np.hypot(x[ix] - cx, x[iy] - cy)) - r
            lines.append(f"  obstacle ({cx:g}, {cy:g}, r={r:g}): min clearance {gap:.4g} "
                         "(10x resampling)")
    if isinstance(pb, OCPProblem) and pb.constraints:
        from ..planning import constraint_margins
        margins = constraint_margins(traj)
        for c in pb.constraints:
            holds = "holds" if margins[c.name] <= 1e-6 else \
                "exceeded between the nodes and midpoints the NLP enforces: a larger N"
            what = "max g" if c.kind == "le" else "max |g|"
            lines.append(f"  {c.where} constraint {c.name} ({short(c.text, 40)}): {what} "
                         f"{margins[c.name]:.3g} on a 10x resampling ({holds})")
    return "\n".join(lines)


# ---------------------------------------------------------------- the command
def _boundary(text: str, what: str):
    """``0,0,-1.57`` (every state) or ``x=0,y=0`` (a subset by name)."""
    if "=" not in text:
        return parse_floats(text, what)
    out = {}
    for item in text.split(","):
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise UsageError(f"{what}: expected name=value items like x=0,y=0; got {item!r}.")
        out[name.strip()] = parse_floats(value, f"{what} {name.strip()}", 1)[0]
    return out


def _bound(text: str) -> tuple[str, tuple[float, float]]:
    return parse_range(text, "--bound")


def _as_mapping(sys_, value) -> dict[str, float]:
    if isinstance(value, dict):
        return value
    if len(value) != sys_.nstates:
        return {}  # the planner names the mismatch
    return dict(zip(sys_.state_names, value))


def same_place(sys_, x0, xf) -> bool:
    """Every state the goal fixes has the start's value (a trivial plan)."""
    start, goal = _as_mapping(sys_, x0), _as_mapping(sys_, xf)
    return bool(goal) and all(n in start and abs(start[n] - v) <= 1e-12
                              for n, v in goal.items())


def _problem(args, sys_, model) -> dict:
    """x0, xf, bounds, tf, N: the file's [plan] overridden by the command line."""
    from ..symbolic import MAX_PLAN_INTERVALS
    spec = getattr(model, "plan", None)
    x0 = _boundary(args.x0, "--x0") if args.x0 is not None else \
        None if spec is None else dict(spec.x0)
    xf = _boundary(args.xf, "--xf") if args.xf is not None else \
        None if spec is None else dict(spec.xf)
    if x0 is None or xf is None:
        where = "" if model is None else f" or a [plan] section in {model.source!r}"
        raise UsageError(f"plan needs the start and the goal: --x0 and --xf{where}. Fix: e.g. "
                         f"--x0 {','.join('0' for _ in sys_.state_names)} --xf "
                         f"{sys_.state_names[0]}=1.")
    bounds = {} if spec is None else dict(spec.bounds)
    bounds.update(dict(_bound(b) for b in args.bound))
    N = args.N if args.N is not None else 50 if spec is None else spec.N
    if N > MAX_PLAN_INTERVALS:
        raise UsageError(f"--N {N}: at most {MAX_PLAN_INTERVALS} intervals (the problem has "
                         f"about N * {sys_.nstates + sys_.ninputs} variables). Fix: a "
                         "smaller --N.")
    tf = args.tf if args.tf is not None else None if spec is None else spec.tf
    objectives = {} if spec is None else spec.objectives()
    if args.time_weight is not None:
        objectives["time_weight"] = args.time_weight
    return {"x0": x0, "xf": xf, "bounds": bounds, "N": N, "tf": tf, "objectives": objectives}


def cmd_plan(args) -> int:
    from ..planning import plan
    sys_, model = load_system_arg(args.target)
    if args.force and args.plot is None:
        raise UsageError("--force allows --plot to overwrite its file; no --plot is given. "
                         "Fix: drop --force.")
    check_output_file(args.plot, force=args.force)
    values = resolve_params(sys_, model, args.param)
    params = require_params(sys_, values, "plan") if sys_.parameter_names else None
    problem = _problem(args, sys_, model)
    obstacles = [tuple(parse_floats(o, "--obstacle", 3)) for o in args.obstacle]
    if same_place(sys_, problem["x0"], problem["xf"]):
        warn("plan", "the goal xf equals the start x0: the plan is to stay (tf is the "
             "shortest the solver allows). Fix: a different --xf.")
    if args.tf_guess is not None and problem["tf"] is not None:
        raise UsageError("--tf-guess is the first guess of a free final time; the final time "
                         "is fixed here (--tf or the file's [plan] tf). Fix: drop one of them.")
    traj = plan(sys_, problem["x0"], problem["xf"], bounds=problem["bounds"], N=problem["N"],
                tf=problem["tf"], obstacles=obstacles, method=args.method, params=params,
                tf_guess=args.tf_guess, **problem["objectives"])
    if args.plot:
        from ..plot import plot_trajectory
        plot_trajectory(traj, bounds=problem["bounds"], obstacles=obstacles, path=args.plot,
                        overwrite=args.force)
    emit(plan_json(traj), plan_report(traj), args.json)
    return EXIT_OK


def register(sub) -> None:
    p = sub.add_parser(
        "plan", help="open-loop reference by an optimal control problem (CasADi + IPOPT)",
        formatter_class=HelpFormatter,
        description="Plan an open-loop reference from x0 to xf: minimum time and effort "
        "(time_weight * tf + integral of u'u) under bounds and disc obstacles -- or the cost, "
        "constraints and final conditions a model file's [plan] writes (cost, "
        "terminal_cost, Q, R, x_ref, u_ref, P_f, xf_bounds, xf_weight, [plan.constraints], "
        "[plan.terminal_constraints]) -- by RK4 "
        "multiple shooting or Hermite-Simpson collocation, solved by IPOPT; both driving "
        "directions are tried and the cheaper kept. For a model file the problem comes from "
        "its [plan] section, and the options below override it key by key. Exit status 1 "
        "when no trajectory meets the constraints.")
    p.add_argument("target", help="'unicycle', 'extended-unicycle' or FILE.toml")
    p.add_argument("--x0", help="start: every state 0,0,-1.5708 or some by name x=0,y=0 "
                   "(default: the file's [plan] x0)")
    p.add_argument("--xf", help="goal: every state 5,5,-1.5708 or some by name x=5,y=5 (the "
                   "others free) (default: the file's [plan] xf)")
    p.add_argument("--bound", action="append", default=[], metavar="NAME=LO:HI",
                   help="bound a state or input, e.g. v=-0.5:0.5 (repeatable; adds to and "
                   "overrides the file's [plan] bounds)")
    p.add_argument("--tf", type=float, default=None,
                   help="fixed final time, s (default: the file's [plan] tf, else free)")
    p.add_argument("--time-weight", type=float, default=None,
                   help="weight of tf in the cost (free tf; default: the file's [plan] "
                   "time_weight, else 1)")
    p.add_argument("--tf-guess", type=float, default=None, metavar="S",
                   help="free tf: the final time of the first guess, s (default: from the "
                   "model's distances and limits, then a short sweep)")
    p.add_argument("--N", type=int, default=None,
                   help="number of intervals (default: the file's [plan] N, else 50)")
    p.add_argument("--method", choices=("multiple-shooting", "collocation"),
                   default="multiple-shooting", help="transcription of the dynamics")
    p.add_argument("--obstacle", action="append", default=[], metavar="CX,CY,R",
                   help="a disc the path (x, y) avoids (repeatable)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="FILE: a parameter value (repeatable; wins over the file's "
                   "[parameters])")
    p.add_argument("--plot", help="write a figure (a .png or .pdf file)")
    p.add_argument("--force", action="store_true", help="let --plot overwrite its file")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (what --reference of simulate reads)")
    p.set_defaults(func=cmd_plan)
