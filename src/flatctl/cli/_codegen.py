"""``flatctl codegen``: build the controller named on the command line, write, check.

The command-line glue of :mod:`flatctl.codegen`: which options each controller kind
takes, and the outcome (files written and, with ``--check``, the verification report)
that the CLI prints and turns into an exit code. Targets: ``pose``, ``tracker`` (the
course controllers) and ``FILE.toml`` with ``--law`` (:mod:`flatctl.cli._laws`).
"""

from __future__ import annotations

import math

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ModelError
from ._common import OFF, UsageError, emit, load_system_arg, parse_floats, parse_limit
from ._edges import HelpFormatter, check_output_dir, outputs_complete, refuse_inapplicable
from ._laws import LAW_OPTIONS, LawContext, add_law_options, c_name, choose_law
from ._laws import pole_sets
from ._params import resolve_params

if TYPE_CHECKING:  # CasADi loads only when a command needs it
    from ..codegen import CodegenResult, VerifyReport

__all__ = ["CodegenOutcome", "build_controller", "cmd_codegen", "codegen_report", "register"]


@dataclass(frozen=True)
class CodegenOutcome:
    """What ``flatctl codegen`` did: the files written and, with ``--check``, the report."""

    result: CodegenResult
    verification: VerifyReport | None = None

    @property
    def exit_code(self) -> int:
        """0, or 1 when the check ran and failed."""
        return 0 if self.verification is None or self.verification.passed else 1

    def to_json(self) -> dict:
        """Valid JSON whatever the check found (non-finite numbers become strings)."""
        from ..codegen import json_safe
        return json_safe({**self.result.to_json(), "check": None if self.verification is None
                          else self.verification.to_json()})

    def report(self) -> str:
        text = self.result.report()
        return text if self.verification is None else text + "\n" + self.verification.report()


_POSE_KEYS = ("k1", "k2", "k3", "v_max", "omega_max", "rho_eps", "saturation", "goal",
              "backend")
_TRACKER_KEYS = ("kp", "kd", "poles", "v_min", "a_max", "omega_max", "v_max", "direction",
                 "backend")
#: The value of a limit option that turns the limit off (None means "the default").


def build_controller(kind: str, **options):
    """The controller ``flatctl codegen KIND`` compiles; None values mean "default".

    ``kind='pose'`` takes k1, k2, k3, v_max, omega_max, rho_eps, saturation, goal;
    ``kind='tracker'`` takes kp and kd (a number or an (x, y) pair) or poles (one pole
    set, or two for per-axis gains), v_min, a_max, omega_max, v_max (a limit given as
    ``'off'`` is turned off; the tracker's v and omega limits are on by default),
    direction; both take backend (see :class:`~flatctl.compile.CompiledLaw`).

    Raises
    ------
    ModelError
        Unknown kind or option, kp/kd together with poles, or bad values.

    Examples
    --------
    >>> build_controller("tracker", poles=[-1, -2]).params["kd_y"]
    3.0
    """
    from ..compile import FlatTracker, PoseController
    keys = {"pose": _POSE_KEYS, "tracker": _TRACKER_KEYS}.get(kind)
    if keys is None:
        raise ModelError(f"codegen knows the controllers 'pose' and 'tracker'; got {kind!r}.")
    given = {k: v for k, v in options.items() if v is not None}
    unknown = sorted(set(given) - set(keys))
    if unknown:
        raise ModelError(f"codegen {kind}: unknown options {unknown}; known: {list(keys)}.")
    off = [k for k, v in given.items() if isinstance(v, str) and v == OFF]
    if off and kind == "pose":
        raise ModelError(f"codegen pose: {off[0]} cannot be turned off (the pose law "
                         "saturates by construction). Fix: give a number.")
    given.update(dict.fromkeys(off))
    if kind == "pose":
        if "goal" in given:
            given["goal"] = tuple(given["goal"])
        return PoseController(**given)
    poles = given.pop("poles", None)
    if poles is not None:
        if "kp" in given or "kd" in given:
            raise ModelError("codegen tracker: give either --kp/--kd or --poles, not both.")
        return FlatTracker.from_poles(poles, **given)
    if "kp" not in given or "kd" not in given:
        raise ModelError("codegen tracker needs --kp and --kd (e.g. --kp 2,2 --kd 2,2) or "
                         "--poles (e.g. --poles=-1,-2).")
    return FlatTracker(**given)


def codegen_report(kind: str, out, *, name: str | None = None, force: bool = False,
                   check: bool = False, build_dir=None, precision: str = "double",
                   **options) -> CodegenOutcome:
    """``flatctl codegen KIND --out DIR [--name N] [--precision P] [--force] [--check]``.

    Builds the controller (:func:`build_controller`), writes the files
    (:func:`flatctl.codegen.generate_c`) and, with ``check``, runs :func:`verify_c`,
    which fails when C and Python differ or when the law itself has no finite command
    for the given gains in its operating range. Print ``outcome.report()`` (or
    ``outcome.to_json()``, always valid JSON) and exit with ``outcome.exit_code``; a
    :class:`~flatctl.errors.FlatctlError` or ``ValueError`` is bad input (exit 2).
    """
    from ..codegen import generate_c, verify_c
    controller = build_controller(kind, **options)
    name = name or ("pose_controller" if kind == "pose" else "tracker")
    result = generate_c(controller, out, name=name, force=force, precision=precision)
    report = verify_c(out, name, controller=controller, build_dir=build_dir) if check else None
    return CodegenOutcome(result, report)


# ---------------------------------------------------------------- the command
_OPTIONAL = ("k1", "k2", "k3", "rho_eps", "saturation", "v_max", "omega_max", "kp", "kd",
             "poles", "v_min", "a_max", "law", "param", "dt")
_ALLOWED = {
    "pose": {"k1", "k2", "k3", "rho_eps", "saturation", "v_max", "omega_max"},
    "tracker": {"kp", "kd", "poles", "v_min", "a_max", "omega_max", "v_max"},
    "file": {"law", "param"},
}
_REASONS = {"law": "--law chooses the controller of a model file",
            "param": "the course controllers have no model parameters",
            "dt": "--dt is the sample time of --law lqr and --law mpc, which sample"}


def _numbers(text: str | None, what: str):
    """``"2"`` -> 2.0, ``"2,3"`` -> (2.0, 3.0), None -> None."""
    if text is None:
        return None
    vals = parse_floats(text, what)
    if len(vals) > 2:
        raise UsageError(f"{what}: one number, or two for the (x, y) axes; got {text!r}.")
    return vals[0] if len(vals) == 1 else tuple(vals)


def _course_options(args) -> dict:
    if args.target == "pose":
        return {"k1": args.k1, "k2": args.k2, "k3": args.k3,
                "v_max": parse_limit(args.v_max, "--v-max"),
                "omega_max": parse_limit(args.omega_max, "--omega-max"),
                "rho_eps": args.rho_eps,
                "saturation": args.saturation}
    if args.poles and (args.kp or args.kd):
        raise UsageError("give --kp/--kd or --poles, not both.")
    if not args.poles and (args.kp is None or args.kd is None):
        raise UsageError("codegen tracker needs --kp and --kd (e.g. --kp 2 --kd 2) or "
                         "--poles \"-1,-2\" (';' between the x and y sets).")
    return {"kp": _numbers(args.kp, "--kp"), "kd": _numbers(args.kd, "--kd"),
            "poles": pole_sets(args.poles) if args.poles else None, "v_min": args.v_min,
            "a_max": parse_limit(args.a_max, "--a-max"),
            "omega_max": parse_limit(args.omega_max, "--omega-max"),
            "v_max": parse_limit(args.v_max, "--v-max")}


def _file_outcome(args, sys_, model) -> CodegenOutcome:
    from ..codegen import generate_c, verify_c
    spec = choose_law(model, args.law)
    sampled = {"dt"} if spec.name in ("lqr", "mpc") else set()
    refuse_inapplicable(args, _ALLOWED["file"] | spec.options | sampled,
                        f"codegen {Path(args.target).name} --law {spec.name}",
                        (*_OPTIONAL, *LAW_OPTIONS), _REASONS)
    if args.dt is not None and not (math.isfinite(args.dt) and args.dt > 0):
        raise UsageError(f"--dt must be a finite number > 0 (s); got {args.dt}. Fix: e.g. "
                         "--dt 0.1.")
    values = resolve_params(sys_, model, args.param)
    built = spec.build(LawContext(model, args, values, "codegen"))
    name = args.name or c_name(sys_.name, spec.name)
    result = generate_c(built.controller, args.out, name=name, force=args.force,
                        precision=args.precision)
    report = verify_c(args.out, name, controller=built.controller) if args.check else None
    return CodegenOutcome(result, report)


def cmd_codegen(args) -> int:
    check_output_dir(args.out)
    if args.target in ("pose", "tracker"):
        refuse_inapplicable(args, _ALLOWED[args.target], f"codegen {args.target}",
                            (*_OPTIONAL, *LAW_OPTIONS), _REASONS)
        outcome = codegen_report(args.target, args.out, name=args.name, force=args.force,
                                 check=args.check, precision=args.precision,
                                 **_course_options(args))
    else:
        sys_, model = load_system_arg(args.target)
        if model is None:
            raise UsageError(f"codegen takes 'pose', 'tracker' or a model file FILE.toml; got "
                             f"the built-in model {args.target!r}.")
        outcome = _file_outcome(args, sys_, model)
    outputs_complete()          # the files are written (and checked): Ctrl-C is ignored now
    emit(outcome.to_json(), outcome.report(), args.json)
    return outcome.exit_code


def register(sub) -> None:
    p = sub.add_parser(
        "codegen", help="generate self-contained C99 (double or float) for a compiled law, "
        "with self-test and build kit", formatter_class=HelpFormatter,
        description="Write NAME.c, NAME.h, the self-test NAME_test.c, the sidecar NAME.json "
        "and the folder's build kit (CMakeLists.txt, library.json, README.md) for a "
        "controller; --check builds the C with strict warnings and compares it with the "
        "Python law on 10^4 random and edge inputs (exit 1 when they differ).\n\n"
        "  pose       the pose law (3.11) with --k1 .. --rho-eps\n"
        "  tracker    the course's flatness tracker (3.4) and its kinematic form, gains\n"
        "             from --kp/--kd or --poles\n"
        "  FILE.toml  a model file's controller: --law lyapunov, --law tracker (gains\n"
        "             from --poles or --kp/--kd), --law lqr or --law mpc (--Q, --R,\n"
        "             --horizon, --dt), with --param values")
    p.add_argument("target", metavar="TARGET", help="'pose', 'tracker' or a model file "
                   "FILE.toml")
    p.add_argument("--out", required=True, help="output directory (created if missing)")
    p.add_argument("--name", help="C name of the entry point (default: pose_controller, "
                   "tracker, or <model>_<law> for a file)")
    for name, what in (("k1", "gain k1 (default 0.4)"), ("k2", "gain k2 (default 0.8)"),
                       ("k3", "gain k3 (default 0.8)"),
                       ("rho-eps", "final-approach radius, m (default 1e-4)")):
        p.add_argument(f"--{name}", type=float, default=None, help=f"pose: {what}")
    p.add_argument("--saturation", choices=("clip", "scale"), default=None,
                   help="pose: clip v and omega independently, or scale both (default clip)")
    p.add_argument("--precision", choices=("double", "float"), default="double",
                   help="C floating-point type (float: single-precision FPUs, AVR)")
    p.add_argument("--v-max", default=None, help="limit of |v|, m/s (default: pose 0.5, "
                   "tracker 1; tracker: 'off' turns it off)")
    p.add_argument("--omega-max", default=None, help="limit of |omega|, rad/s (default: pose "
                   "1, tracker 2; tracker: 'off' turns it off)")
    p.add_argument("--kp", help="tracker, --law tracker: position gain(s), '2' or '2,3' per "
                   "output")
    p.add_argument("--kd", help="tracker, --law tracker: velocity gain(s)")
    p.add_argument("--poles", help="tracker, --law tracker: poles of the error dynamics (3.5), "
                   "e.g. \"-1,-2\" for every output, ';' between per-output sets")
    p.add_argument("--v-min", type=float, default=None,
                   help="tracker: floor on |v|, m/s (default 1e-4); --law tracker: floor of "
                   "the vanishing denominators of J^-1 (default 1e-3 where J has a singular "
                   "set)")
    p.add_argument("--a-max", default=None, help="tracker: limit of |a|, m/s^2 (default off)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="FILE: a parameter value (repeatable; wins over the file's "
                   "[parameters])")
    add_law_options(p, reference=False)
    p.add_argument("--dt", type=float, default=None,
                   help="FILE.toml --law lqr|mpc: the sample time of the gains and of the "
                   "prediction, s (default 0.1)")
    p.add_argument("--force", action="store_true", help="overwrite existing files")
    p.add_argument("--check", action="store_true", help="build and compare C with Python")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_codegen)
