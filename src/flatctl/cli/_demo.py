"""The whole chain in one call — what ``flatctl demo`` runs.

1. Verify the pose law: (3.9) derived from (3.7) + (3.8), V-dot of (3.10) under (3.11),
   its certificate and LaSalle (Example 3.2.1).
2. Derive the tracker: flatness of the extended unicycle (3.6), J and det J = v.
3. Gains from poles: -1 +/- 1j per axis gives kp = kd = 2, the course's gains (3.5).
4. Plan the reference: the course problem for the extended unicycle (CasADi + IPOPT).
5. Simulate: parking forward, in reverse and parallel with the pose controller, a Monte
   Carlo of random starts, and open- versus closed-loop tracking with input noise
   (std sqrt(0.2) on both inputs, as in the course).
6. Generate C for both laws and check it against Python (when a C compiler exists).

Everything is written under one output directory; nothing there is overwritten unless
asked (``force=True``). The course's scenario numbers are the module's constants.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import OutputExistsError

__all__ = ["COURSE_X0", "COURSE_XF", "COURSE_BOUNDS", "TRACK_X0", "TRACK_XF",
           "TRACK_BOUNDS", "PARKING", "course_reference", "run_demo", "DemoReport"]

#: The course's planning problem (section 3.1, step 1): unicycle, |v| <= 0.5, |omega| <= 1.
COURSE_X0, COURSE_XF = (0.0, 0.0, -math.pi / 2), (5.0, 5.0, -math.pi / 2)
COURSE_BOUNDS = {"v": (-0.5, 0.5), "omega": (-1.0, 1.0)}
#: The same for the extended unicycle, with the course's boundary speed 0.5 m/s (the
#: tracker's J is singular at v = 0) and |a| <= 0.5 m/s^2.
TRACK_X0, TRACK_XF = (0.0, 0.0, 0.5, -math.pi / 2), (5.0, 5.0, 0.5, -math.pi / 2)
TRACK_BOUNDS = {"v": (-0.5, 0.5), "a": (-0.5, 0.5), "omega": (-1.0, 1.0)}
#: Parking manoeuvres to the goal (0, 0, 0): (name, start pose).
PARKING = (("forward", (-3.0, -1.0, 0.0)), ("reverse", (3.0, 1.0, 0.0)),
           ("parallel", (0.0, 1.5, 0.0)))
#: Input noise of the tracking runs: std sqrt(0.2) on both inputs (the course's value).
NOISE_STD = math.sqrt(0.2)

_FIGURES = ("plan.png", "parking_paths.png", "parking_lyapunov.png", "tracking_paths.png",
            "tracking_error.png")
_C_NAMES = ("pose_controller", "tracker")


@dataclass(frozen=True)
class DemoReport:
    """Key numbers of a demo run and where its files are."""

    out: Path
    numbers: dict
    files: tuple[Path, ...]
    seconds: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        return {"out": str(self.out), **self.numbers,
                "files": [str(p) for p in self.files], "seconds": dict(self.seconds)}

    def report(self) -> str:
        n = self.numbers
        lines = [
            "flatctl demo: the whole chain",
            f"1. pose law (3.11): V-dot = {n['vdot']}  -> {n['verdict']}; LaSalle: "
            f"{n['lasalle']} -> asymptotically stable: {n['asymptotically_stable']}",
            f"2. tracker: J = {n['J']}, det J = {n['det']}, singular where {n['singular_set']}",
            f"3. gains from poles {n['poles']}: kp = {n['kp']:.4g}, kd = {n['kd']:.4g} "
            f"(python-control pole error {n['max_pole_error']:.1e})",
            f"4. reference: tf = {n['plan_tf']:.3f} s, cost {n['plan_cost']:.4f}, "
            f"{n['plan_status']} in {1e3 * n['plan_solve_seconds']:.0f} ms",
            "5. parking (goal 0, 0, 0): " + ", ".join(
                f"{k} {v['position_error']:.1e} m / {v['heading_error']:.1e} rad"
                for k, v in n["parking"].items()),
            f"   Monte Carlo: {n['monte_carlo']['converged_fraction']:.1%} of "
            f"{n['monte_carlo']['runs']} random starts converged "
            f"({n['monte_carlo']['steps_per_second']:.3g} steps/s)",
            f"   tracking RMS error: closed loop {n['tracking']['closed_rms']:.4f} m "
            f"(noise-free {n['tracking']['closed_rms_noise_free']:.2e} m), open loop "
            f"{n['tracking']['open_rms']:.4f} m, noise std {n['tracking']['noise_std']:.3f}",
        ]
        c = n["codegen"]
        lines.append("6. C code: " + (c["skipped"] if "skipped" in c else ", ".join(
            f"{k} max error {v['max_error']:.1e} on {v['points']} points "
            f"({'passed' if v['passed'] else 'FAILED'})" for k, v in c.items())))
        lines.append(f"files in {self.out}: " + ", ".join(
            p.relative_to(self.out).as_posix() for p in self.files))
        lines.append(f"wall time {self.seconds.get('total', float('nan')):.1f} s")
        return "\n".join(lines)


def course_reference(N: int = 50):
    """The tracker's reference: the course problem for the extended unicycle."""
    from ..symbolic import extended_unicycle
    from ..planning import plan
    return plan(extended_unicycle(), list(TRACK_X0), list(TRACK_XF), bounds=TRACK_BOUNDS, N=N)


def _targets(out: Path) -> list[Path]:
    c = [out / "c" / f"{n}{ext}" for n in _C_NAMES for ext in (".c", ".h", "_test.c", ".json")]
    return [out / f for f in _FIGURES] + c


def _verify_step() -> dict:
    from ..flat import flatness
    from ..laws import pose_law, pose_lyapunov, pose_system
    from ..verify import verify_lyapunov
    from ..symbolic import extended_unicycle
    polar = pose_system()
    res = verify_lyapunov(polar, pose_lyapunov(polar), pose_law(polar))
    flat = flatness(extended_unicycle(), ["x", "y"])
    return {"vdot": str(res.vdot), "verdict": res.verdict.value,
            "lasalle": str(res.lasalle.invariant_set) if res.lasalle else None,
            "asymptotically_stable": res.asymptotically_stable,
            "J": str(flat.J.tolist()), "det": str(flat.det),
            "singular_set": str(flat.singular_set)}


def _gains_step() -> dict:
    from ..flat import design_gains
    poles = [-1 + 1j, -1 - 1j]
    design = design_gains(poles)
    k0, k1 = design.gains[0]
    return {"poles": "-1 +/- 1j", "kp": k0, "kd": k1, "max_pole_error": design.max_pole_error}


def _pose_step(pose, runs: int, seed: int):
    from ..symbolic import unicycle
    from ..sim import monte_carlo, simulate
    parking = {name: simulate(unicycle(), pose, x0, tf=60.0, dt=0.005) for name, x0 in PARKING}
    rng = np.random.default_rng(seed)
    x0s = np.column_stack([rng.uniform(-5, 5, runs), rng.uniform(-5, 5, runs),
                           rng.uniform(-np.pi, np.pi, runs)])
    mc = monte_carlo(unicycle(), pose, x0s, tf=60.0, dt=0.01, progress=False)
    numbers = {k: {"position_error": float(r.final_position_error),
                   "heading_error": float(r.final_heading_error)} for k, r in parking.items()}
    mc_numbers = {"runs": runs, "converged_fraction": mc.converged_fraction,
                  "steps_per_second": mc.steps_per_second}
    return parking, numbers, mc_numbers


def _tracking_step(traj, trk, seed: int):
    from ..symbolic import extended_unicycle
    from ..sim import simulate
    x0 = traj.states[:, 0]
    kw: dict[str, Any] = {"tf": traj.tf, "dt": 0.01, "reference": traj}
    noisy: dict[str, Any] = {"noise_std": NOISE_STD, "seed": seed}
    runs = {"open loop (u_d)": simulate(extended_unicycle(), None, x0, **kw, **noisy,
                                        outputs=("x", "y")),
            "closed loop (tracker)": simulate(extended_unicycle(), trk, x0, **kw, **noisy)}
    clean = simulate(extended_unicycle(), trk, x0, **kw)
    numbers = {"open_rms": runs["open loop (u_d)"].rms_error,
               "closed_rms": runs["closed loop (tracker)"].rms_error,
               "closed_rms_noise_free": clean.rms_error, "noise_std": NOISE_STD}
    return runs, numbers


def _codegen_step(out: Path, pose, trk, force: bool) -> dict:
    from .._c import find_compiler
    from ..codegen import generate_c, verify_c
    generate_c(pose, out / "c", "pose_controller", force=force)
    generate_c(trk, out / "c", "tracker", force=force)
    if find_compiler() is None:
        return {"skipped": "C files written; not checked: no C compiler (cc/gcc) found"}
    numbers = {}
    for name in _C_NAMES:
        rep = verify_c(out / "c", name)
        numbers[name] = {"max_error": rep.max_mixed_error,
                         "points": rep.n_points + rep.n_edge, "passed": rep.passed}
    return numbers


def _figures(out: Path, traj, parking, tracking, force: bool) -> None:
    """Render the five figures in memory, then write them as one set (all or none)."""
    from .. import plot as plotting
    from .._files import figure_bytes, write_files
    figures = {
        "plan.png": plotting.plot_trajectory(traj),
        "parking_paths.png": plotting.plot_paths(list(parking.values()), labels=list(parking),
                                                 goal=(0.0, 0.0, 0.0)),
        "parking_lyapunov.png": plotting.plot_lyapunov(list(parking.values()),
                                                       labels=list(parking)),
        "tracking_paths.png": plotting.plot_paths(list(tracking.values()),
                                                  labels=list(tracking), reference=traj),
        "tracking_error.png": plotting.plot_tracking_error(list(tracking.values()),
                                                           labels=list(tracking))}
    write_files({out / name: figure_bytes(fig, "png", dpi=plotting.SAVE_DPI)
                 for name, fig in figures.items()}, force=force, force_name="--force")


def run_demo(out="flatctl-demo", *, force: bool = False, seed: int = 1,
             monte_carlo_runs: int = 200) -> DemoReport:
    """Run the whole chain and write its figures and C files under ``out``.

    Raises
    ------
    OutputExistsError
        When a file the demo would write exists and ``force`` is False (checked before
        anything runs, so nothing is lost).
    """
    out = Path(out)
    from ..codegen import c_conflicts
    # links count (a dangling one too), and so do kit files flatctl did not write
    existing = [p for p in _targets(out) if os.path.lexists(p)] \
        + [p for n in _C_NAMES for p in c_conflicts(out / "c", n)]
    existing = list(dict.fromkeys(existing))
    if existing and not force:
        raise OutputExistsError(f"{existing[0]} exists (and {len(existing) - 1} more demo "
                              "files); nothing was written. Fix: pass --force to overwrite "
                              "or choose another --out directory.")
    from ..compile import FlatTracker, PoseController
    seconds, t_all = {}, time.perf_counter()
    t = time.perf_counter()
    numbers = _verify_step()
    numbers.update(_gains_step())
    seconds["derive"] = time.perf_counter() - t
    t = time.perf_counter()
    traj = course_reference()
    numbers.update(plan_tf=traj.tf, plan_cost=traj.cost, plan_status=traj.stats["status"],
                   plan_solve_seconds=traj.stats["solve_seconds"])
    seconds["plan"] = time.perf_counter() - t
    t = time.perf_counter()
    pose = PoseController(k1=0.4, k2=0.8, k3=0.8, v_max=0.5, omega_max=1.0)
    trk = FlatTracker(kp=(numbers["kp"],) * 2, kd=(numbers["kd"],) * 2, v_min=1e-3)
    parking, numbers["parking"], numbers["monte_carlo"] = _pose_step(pose, monte_carlo_runs,
                                                                     seed)
    tracking, numbers["tracking"] = _tracking_step(traj, trk, seed)
    seconds["simulate"] = time.perf_counter() - t
    t = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    _figures(out, traj, parking, tracking, force)
    seconds["plots"] = time.perf_counter() - t
    t = time.perf_counter()
    numbers["codegen"] = _codegen_step(out, pose, trk, force)
    seconds["codegen"] = time.perf_counter() - t
    seconds["total"] = time.perf_counter() - t_all
    files = tuple(p for p in _targets(out) if p.exists())
    return DemoReport(out, numbers, files, seconds)
