"""The ``flatctl`` command line.

Subcommands map onto the pipeline: ``verify`` (Lyapunov, 3.9-3.11), ``flatness`` and
``gains`` (3.4-3.6), ``plan`` (open-loop reference), ``simulate``, ``sweep`` (many runs,
threads or Dask), ``codegen`` (C) and ``demo``. Every command prints a report a person can
read, or with ``--json`` one JSON object on stdout; warnings go to stderr. Exit status: 0
success/proven, 1 refuted, solve failed or C check failed, 2 bad input (one line on stderr,
no traceback), 3 unknown, 4 internal error (a defect of flatctl, never an answer), 130
interrupted (Ctrl-C).

Heavy modules are imported inside the command that needs them, so ``flatctl verify``
does not pay for CasADi or python-control.
"""

from __future__ import annotations

import cmath

import argparse
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence

from .._version import __version__
from ..errors import FlatctlError
from ._common import (
    EXIT_BAD_INPUT,
    EXIT_INTERNAL,
    EXIT_OK,
    EXIT_REFUTED,
    EXIT_UNKNOWN,
    UsageError,
)
from ._common import emit as _emit
from ._common import load_system_arg as _load_system_arg
from ._edges import EXIT_INTERRUPTED, HelpFormatter, cli_spelling, os_error_message
from ._params import fixed_system, resolve_params

__all__ = ["EXIT_BAD_INPUT", "EXIT_INTERNAL", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_REFUTED",
           "EXIT_UNKNOWN", "build_parser", "main"]


# ---------------------------------------------------------------- flatness, gains
def cmd_flatness(args) -> int:
    from ..flat import flatness
    sys_, model = _load_system_arg(args.target)
    values = resolve_params(sys_, model, args.param, use_file=False)
    sys_, fixed = fixed_system(sys_, values)
    if args.outputs:
        names = [n.strip() for n in args.outputs.split(",") if n.strip()]
        outputs = [sys_[n] for n in names]
    elif model is not None and model.outputs is not None:
        outputs = [sys_.expr(z.xreplace(fixed), "flat output") for z in model.outputs]
    elif args.target.replace("_", "-") in ("extended-unicycle", "unicycle"):
        outputs = [sys_["x"], sys_["y"]]
    else:
        raise UsageError(f"{args.target!r} names no flat outputs: give --outputs x,y or a "
                         "[flatness] section with outputs = [...].")
    result = flatness(sys_, outputs, reformulate=not args.as_written)
    _emit(result.to_json(), result.report(), args.json)
    return EXIT_OK


def cmd_gains(args) -> int:
    from ..flat import design_gains, poles_from_damping
    from ._laws import pole_sets
    if (args.poles is None) == (args.zeta is None):
        raise UsageError("give either --poles \"-1,-2\" (';' between channels) or --zeta Z "
                         "--omega-n W.")
    if args.zeta is not None:
        if args.omega_n is None:
            raise UsageError("--zeta needs --omega-n.")
        poles = list(poles_from_damping(args.zeta, args.omega_n,
                                        allow_unstable=args.allow_unstable))
        if args.dt is not None:     # the continuous pair mapped to z = exp(s dt)
            poles = [cmath.exp(p * args.dt) for p in poles]
    elif args.omega_n is not None:
        raise UsageError("--omega-n goes with --zeta; with --poles it does not apply. Fix: "
                         "drop --omega-n.")
    else:
        poles = pole_sets(args.poles)
    if args.dt is not None and not args.dt > 0:
        raise UsageError(f"--dt must be > 0 (the sample time, s); got {args.dt}.")
    design = design_gains(poles, allow_unstable=args.allow_unstable, dt=args.dt)
    _emit(design.to_json(), design.report(), args.json)
    return EXIT_OK


def _register_flatness_gains(sub) -> None:
    p = sub.add_parser(
        "flatness", help="flat outputs -> orders, drift b, J, det J, singular set, "
        "parametrization", formatter_class=HelpFormatter,
        description="Differential flatness for chosen outputs z (3.3)-(3.5): the relative "
        "orders r, z^(r) = b + J u with the decoupling matrix J, det J and the singular set "
        "where J loses rank, and the flat parametrization of states and inputs by z and its "
        "derivatives (checked by a round trip). When the model as written is not in that "
        "form -- an input that enters through one invertible map (tan(delta)), or a J that "
        "a dynamic extension makes regular -- flatctl reformulates it (a new input w = "
        "g(u), the extension), says so, and states the inputs as written in z. Exit 2 when "
        "no reformulation helps (with the reason), or with --as-written when the model as "
        "written is not in that form.")
    p.add_argument("target", help="'extended-unicycle', 'unicycle' or FILE.toml")
    p.add_argument("--outputs", help="comma-separated state names, e.g. x,y (default: the "
                   "file's [flatness] outputs, or x,y for the built-in models)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="FILE: fix a parameter to a value, substituted exactly (repeatable; "
                   "default: parameters stay symbolic)")
    p.add_argument("--as-written", action="store_true",
                   help="analyse the model as written: no input substitution, no dynamic "
                   "extension (the error then names the extension to try)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_flatness)
    p = sub.add_parser(
        "gains", help="desired poles -> gains of the error dynamics (3.5), checked with "
        "python-control", formatter_class=HelpFormatter,
        description="Gains k0 .. k(r-1) of e^(r) + k(r-1) e^(r-1) + ... + k0 e = 0 (3.5) "
        "from desired poles, per channel, shown also as kp, kd (the names of --kp/--kd of "
        "simulate and codegen) for second-order channels. The check builds the error "
        "dynamics as a control.StateSpace and compares control.poles() with the desired "
        "poles.")
    p.add_argument("--poles", help="e.g. \"-1,-2\" or \"-1+1j,-1-1j\"; ';' separates channels")
    p.add_argument("--zeta", type=float, help="damping ratio of a second-order channel "
                   "(with --omega-n)")
    p.add_argument("--omega-n", type=float, help="natural frequency, rad/s (with --zeta)")
    p.add_argument("--dt", type=float, default=None, metavar="S",
                   help="discrete error dynamics of a discrete-time model with this sample "
                   "time: --poles are z-plane poles (|z| < 1); --zeta/--omega-n map to "
                   "z = exp(s dt); checked by python-control with dt")
    p.add_argument("--allow-unstable", action="store_true",
                   help="accept poles with Re >= 0 (error dynamics that do not decay)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_gains)


# ---------------------------------------------------------------- demo
def cmd_demo(args) -> int:
    from ._demo import run_demo
    from ._edges import check_output_dir
    check_output_dir(args.out)
    if args.monte_carlo < 1:
        raise UsageError(f"--monte-carlo needs N >= 1; got {args.monte_carlo}.")
    rep = run_demo(args.out, force=args.force, seed=args.seed,
                   monte_carlo_runs=args.monte_carlo)
    _emit(rep.to_json(), rep.report(), args.json)
    codegen = rep.numbers["codegen"]
    failed = [k for k, v in codegen.items() if isinstance(v, dict) and not v["passed"]]
    return EXIT_REFUTED if failed else EXIT_OK


def _register_demo(sub) -> None:
    p = sub.add_parser(
        "demo", help="the whole chain: verify, derive, plan, simulate, generate and check C",
        formatter_class=HelpFormatter,
        description="Run the whole chain on the course examples: verify the pose law, "
        "derive the tracker, gains from poles, plan the reference, simulate both with noise "
        "and a Monte Carlo, write the figures and the C files (in the c/ folder) and check "
        "the C against Python. Nothing is overwritten without --force.")
    p.add_argument("--out", default="flatctl-demo", help="output directory")
    p.add_argument("--force", action="store_true", help="overwrite earlier demo files")
    p.add_argument("--seed", type=int, default=1, help="seed of the noise and Monte Carlo")
    p.add_argument("--monte-carlo", type=int, default=200, metavar="N",
                   help="random starts of the pose Monte Carlo")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_demo)


# ---------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    from ._codegen import register as register_codegen
    from ._compare import register as register_compare
    from ._plan import register as register_plan
    from ._simulate import register as register_simulate
    from ._sweep import register as register_sweep
    from ._verify import register as register_verify
    parser = argparse.ArgumentParser(
        prog="flatctl", formatter_class=HelpFormatter,
        description="Derive, prove, plan, compile and generate C for robot feedback "
        "controllers. Every command takes --json; exit status 0 success, 1 refuted or "
        "failed, 2 bad input, 3 unknown, 4 internal error, 130 interrupted.")
    parser.add_argument("--version", action="version", version=f"flatctl {__version__}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for register in (register_verify, _register_flatness_gains, register_plan,
                     register_simulate, register_codegen, register_compare, register_sweep,
                     _register_demo,
                     *_EXTRA_COMMANDS):
        register(sub)
    return parser


#: Further subcommands register themselves here (each adds its parser to ``sub``).
_EXTRA_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = []

#: Options whose values may start with '-' (negative numbers such as "-1,-2").
_VALUE_OPTIONS = ("--box", "--poles", "--x0", "--xf", "--goal", "--obstacle", "--bound",
                  "--kp", "--kd", "--tf", "--dt", "--noise", "--zeta", "--omega-n", "--k1",
                  "--k2", "--k3", "--v-max", "--omega-max", "--v-min", "--a-max", "--rho-eps",
                  "--time-weight", "--tf-guess", "--N", "--timeout", "--ball", "--seed",
                  "--monte-carlo",
                  "--param", "--limit")


def _join_negative_values(argv: Sequence[str]) -> list[str]:
    """``--poles -1,-2`` -> ``--poles=-1,-2`` so argparse does not read -1,-2 as a flag."""
    out, it = [], iter(argv)
    for a in it:
        if a in _VALUE_OPTIONS:
            nxt = next(it, None)
            out.append(a if nxt is None else f"{a}={nxt}")
        else:
            out.append(a)
    return out


def _flags_of(parser: argparse.ArgumentParser, command: str) -> set[str]:
    for action in parser._subparsers._group_actions if parser._subparsers else ():
        choice = getattr(action, "choices", {}).get(command)
        if choice is not None:
            return set(choice._option_string_actions)
    return set()


def _error(parser, command: str, message: str) -> None:
    text = cli_spelling(message, _flags_of(parser, command))
    print(f"flatctl {command}: error: {text}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``flatctl`` console script; returns the exit status."""
    handler = _sigint_handler()
    try:
        return _main(argv)
    finally:        # a command that finished its outputs ignored Ctrl-C: undo that
        if handler is not None:
            signal.signal(signal.SIGINT, handler)


def _sigint_handler():
    """The current SIGINT handler (main thread only), to restore after the command."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.getsignal(signal.SIGINT)


def _main(argv: Sequence[str] | None) -> int:
    command = None
    try:
        parser = build_parser()
        argv = _join_negative_values(sys.argv[1:] if argv is None else argv)
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # argparse printed the usage message (or --version)
            return EXIT_BAD_INPUT if exc.code else EXIT_OK
        command = args.command
        return _run(parser, args)
    except KeyboardInterrupt:
        label = "flatctl" if command is None else f"flatctl {command}"
        print(f"{label}: interrupted (Ctrl-C)", file=sys.stderr)
        return EXIT_INTERRUPTED


def _run(parser, args) -> int:
    try:
        return int(args.func(args))
    except BrokenPipeError:  # output piped into `head` and closed: not an error
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115
        return EXIT_OK
    except FlatctlError as exc:
        _error(parser, args.command, str(exc))
        status = getattr(exc, "exit_status", None)
        return status if status is not None else _status_for(exc)
    except OSError as exc:  # a file flatctl reads or writes: one line naming the path
        _error(parser, args.command, os_error_message(exc))
        return EXIT_BAD_INPUT
    except ValueError as exc:  # a library's bad-value error that slipped through
        _error(parser, args.command, str(exc))
        return EXIT_BAD_INPUT
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:  # a defect of flatctl's (or a library's panic, which is a
        # BaseException): one line and its own status, the traceback on request
        if os.environ.get("FLATCTL_DEBUG"):
            raise
        first = (str(exc).strip().splitlines() or [""])[0][:300]
        print(f"flatctl {args.command}: internal error: {type(exc).__name__}: {first} -- "
              "a defect of flatctl, not an answer (exit 4); please report it with this "
              "command line (FLATCTL_DEBUG=1 shows the traceback).", file=sys.stderr)
        return EXIT_INTERNAL


def _status_for(exc: Exception) -> int:
    from ..errors import SolveError
    return EXIT_REFUTED if isinstance(exc, SolveError) else EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
