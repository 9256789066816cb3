"""``flatctl verify``: Lyapunov verification of the pose law or of a model file.

Regions come from the model file (``[lyapunov] region``) or the command line (``--region
"V <= 2"``, ``--ball R``, ``--box x=-1:1,y=-2:2``, which win over the file);
``--estimate-region`` certifies the largest sublevel set {V <= c} instead. Parameters
stay symbolic (claims for every value the declarations allow) unless ``--param`` fixes
some (substituted exactly: the claims are then for those values); ``--estimate-region``
needs every value (the file's ``[parameters]`` and ``--param``). Exit status: 0 proven
(and, with ``--estimate-region``, a certified c), 1 refuted, 3 unknown, 2 bad input.
"""

from __future__ import annotations

import re
from fractions import Fraction

from ._common import (
    EXIT_OK,
    EXIT_REFUTED,
    EXIT_UNKNOWN,
    UsageError,
    emit,
    load_system_arg,
    parse_range,
)
from ._edges import HelpFormatter
from ._params import fixed_model, resolve_params

__all__ = ["cmd_verify", "register"]

_SUBLEVEL = re.compile(r"^\s*V\s*<=\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*$")


def _parse_region(args, model):
    """The Region from --region / --ball / --box, else the model file's, else global."""
    from ..verify import Region
    given = [f for f in ("region", "ball", "box") if getattr(args, f) is not None]
    if len(given) > 1:
        raise UsageError(f"give one of --region, --ball and --box; got {given}.")
    if args.region is not None:
        m = _SUBLEVEL.match(args.region)
        if not m:
            raise UsageError(f"--region: expected a sublevel set like \"V <= 2\"; got "
                             f"{args.region!r}. Fix: --region \"V <= 2\", or use --ball R / "
                             "--box x=-1:1,y=-2:2.")
        return Region.sublevel(Fraction(m.group(1)))
    if args.ball is not None:
        if not args.ball > 0:
            raise UsageError(f"--ball: the radius must be > 0; got {args.ball}.")
        return Region.ball(Fraction(str(args.ball)))
    if args.box is not None:
        bounds = {}
        for item in args.box.split(","):
            name, (lo_v, hi_v) = parse_range(item, "--box")
            bounds[name] = (Fraction(str(lo_v)), Fraction(str(hi_v)))
        return Region.box(bounds)
    return Region.parse(getattr(model, "region", None))


def _report(result, polar=None) -> str:
    lines = []
    if polar is not None:
        lines.append("Polar coordinates (3.8) -> dynamics (3.9), derived by the chain rule:")
        lines += [f"  d{s}/dt = {e}" for s, e in zip(polar.state_names, polar.f)]
        lines += [f"  ({n})" for n in polar.notes]
    sysj = result.system
    lines.append(f"System {sysj.name!r}: states {list(sysj.state_names)}; claims on "
                 f"{result.region.describe()}")
    if result.law:
        lines.append("Law:")
        lines += [f"  {u} = {e}" for u, e in result.law.items()]
    change = "Delta V" if sysj.is_discrete else "V-dot"   # V(f(x)) - V(x) for x[k+1] = f
    if sysj.is_discrete:
        lines.append(f"Discrete-time (dt = {sysj.dt:g} s): the claims named V-dot are about "
                     "Delta V = V(f(x)) - V(x)")
    lines += [f"V          = {result.V}", f"{change + ' raw':<10} = {result.vdot_raw}",
              f"{change:<10} = {result.vdot}",
              f"V positive definite: {result.V_positive_definite} ({result.V_reason})",
              "Certificate (every claim re-checked by the independent checker):"]
    lines += [f"  {c}" for c in result.certificate]
    lines.append(f"Verdict: {change} is {result.verdict.value}")
    if result.counterexample is not None:
        lines.append(f"Counterexample: {result.counterexample.to_json()}")
    if result.lasalle is not None:
        lines.append(f"LaSalle: largest invariant set in {{V-dot = 0}}: "
                     f"{result.lasalle.invariant_set}")
    verdict = {"proven": "PROVEN", "refuted": "REFUTED", "unknown": "UNKNOWN"}[result.status]
    tail = {True: " - asymptotically stable", False: " - stable, NOT asymptotically stable",
            None: ""}[result.asymptotically_stable if result.proven else None]
    lines.append(f"Result: {verdict}{tail}")
    return "\n".join(lines)


def _status(result) -> int:
    return {"proven": EXIT_OK, "refuted": EXIT_REFUTED, "unknown": EXIT_UNKNOWN}[result.status]


def cmd_verify(args) -> int:
    from ..verify import estimate_region, verify_lyapunov
    if args.target == "pose":
        from ..laws import pose_law, pose_lyapunov, pose_system
        if args.estimate_region or args.param:
            raise UsageError("'verify pose' takes no --estimate-region or --param (the pose "
                             "law's claims are global). Fix: drop them, or verify a model "
                             "file.")
        polar = pose_system()
        result = verify_lyapunov(polar, pose_lyapunov(polar), pose_law(polar),
                                 region=_parse_region(args, None), timeout=args.timeout)
        data = result.to_json()
        data["polar_dynamics"] = {s: str(e) for s, e in zip(polar.state_names, polar.f)}
        emit(data, _report(result, polar), args.json)
        return _status(result)
    sys_, model = load_system_arg(args.target)
    if model is None or model.V is None:
        raise UsageError(f"{args.target!r} has no [lyapunov] section with V and a law; "
                         "add one (see the README's model-file example) or use "
                         "'flatctl verify pose'.")
    common = {"equilibrium": model.equilibrium, "timeout": args.timeout,
              "domain": model.domain,
              "assumptions": list(model.assumptions) if model.assumptions else None}
    if args.estimate_region:
        if any(getattr(args, f) is not None for f in ("region", "ball", "box")):
            raise UsageError("--estimate-region finds the region itself; drop --region, "
                             "--ball and --box.")
        est = estimate_region(sys_, model.V, model.law,
                              params=resolve_params(sys_, model, args.param), **common)
        result = verify_lyapunov(sys_, model.V, model.law, **common)
        data = result.to_json()
        data["region"] = est.to_json()["region"]
        data["estimate"] = est.to_json()
        text = _report(result) + "\nRegion of attraction: " + (
            f"{{V <= {est.c}}} (= {float(est.c):.6g}), certified by {est.method}; {est.note}"
            if est.c is not None else f"none certified ({est.note})")
        emit(data, text, args.json)
        return EXIT_OK if est.checked and est.c is not None else EXIT_UNKNOWN
    if args.param:  # claims for these values: substitute them exactly
        fixed = fixed_model(model, resolve_params(sys_, model, args.param, use_file=False))
        sys_, V, law = fixed.system, fixed.V, fixed.law
        common.update(equilibrium=fixed.equilibrium, domain=fixed.domain,
                      assumptions=list(fixed.assumptions) or None)
    else:
        V, law = model.V, model.law
    result = verify_lyapunov(sys_, V, law, region=_parse_region(args, model), **common)
    data = result.to_json()
    if args.param:
        data["fixed_parameters"] = {n: str(v) for n, v in resolve_params(
            model.system, model, args.param, use_file=False).items()}
    emit(data, _report(result), args.json)
    return _status(result)


def register(sub) -> None:
    p = sub.add_parser(
        "verify", help="verify a Lyapunov function (pose, or FILE.toml)",
        formatter_class=HelpFormatter,
        description="Verify V > 0 and V-dot <= 0 (and asymptotic stability by LaSalle) for "
        "the pose law (3.10)/(3.11) or a model file's [lyapunov] section. Every claim is "
        "backed by a certificate that an independent checker re-verifies exactly; without a "
        "region the claims are global (all states within the declared domains).")
    p.add_argument("target", help="'pose' (Example 3.2.1) or a model file FILE.toml")
    p.add_argument("--region", help="claims on the sublevel set, e.g. \"V <= 2\"")
    p.add_argument("--ball", type=float, help="claims on |x - x_eq| <= R")
    p.add_argument("--box", help="claims on a box, e.g. x=-1:1,y=-2:2")
    p.add_argument("--estimate-region", action="store_true",
                   help="certify the largest sublevel set {V <= c} that is a region of "
                   "attraction (SOS, interval arithmetic or LaSalle on a box)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="FILE: fix a parameter to a value, substituted exactly (repeatable; "
                   "default: parameters stay symbolic; --estimate-region also uses the "
                   "file's [parameters])")
    p.add_argument("--timeout", type=float, default=20.0,
                   help="seconds for the whole verification; what runs out is 'unknown'")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_verify)
