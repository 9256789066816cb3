"""Closed-loop pose simulation: the course's loop against flatctl's compiled rollout.

Same run on both sides: the unicycle (3.7) under the pose law (3.11) (k1 = k2 = k3 = 1,
|v| <= 0.5, |omega| <= 1, goal (1, -2, 0.7)), dt = 0.01, zero-order hold.

- course: ``course_loop.simulate_car_dyn`` (Python loop, odeint per step, Python
  controller), median of REPEATS runs of COURSE_STEPS steps;
- flatctl: ``flatctl.simulate.simulate`` (the rollout compiled to C, or CasADi's VM),
  median of REPEATS runs of 10^5 and 10^6 steps; "rollout" is ``sim_seconds`` (the
  compiled rollout alone), "simulate()" the whole call (checks, noise, V (3.10), result);
- Monte Carlo: 200 starts in a 10 m box, tf = 60 s, steps per second of rollout.

Goal: flatctl's rollout >= 100x faster per step than the course's loop, on the same
machine in the same run.

    python benchmarks/bench_simulate.py
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from course_loop import PoseController, simulate_car_dyn  # next to this script

import flatctl.symbolic as models
from flatctl.codegen import find_compiler
from flatctl.compile import PoseController as CompiledPose
from flatctl.sim import monte_carlo, simulate

REPEATS = 5
COURSE_STEPS = 2000
DT = 0.01
GOAL = (1.0, -2.0, 0.7)
X0 = (5.0, 3.0, -1.0)
GAINS = {"k1": 1.0, "k2": 1.0, "k3": 1.0, "v_max": 0.5, "omega_max": 1.0}


def course_us_per_step() -> tuple[float, np.ndarray]:
    ctrl = PoseController(*GOAL, **{k: v for k, v in GAINS.items() if k.startswith("k")},
                          V_max=GAINS["v_max"], om_max=GAINS["omega_max"])
    times = np.arange(COURSE_STEPS + 1) * DT
    runs = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        states, _ = simulate_car_dyn(*X0, times, controller=ctrl)
        runs.append((time.perf_counter() - start) / COURSE_STEPS * 1e6)
    return statistics.median(runs), states


def flatctl_us_per_step(controller, steps: int, backend: str, repeats: int = REPEATS):
    sys_ = models.unicycle()
    simulate(sys_, controller, X0, tf=10 * DT, dt=DT, reference=GOAL, backend=backend)  # build
    rollout, whole = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        res = simulate(sys_, controller, X0, tf=steps * DT, dt=DT, reference=GOAL,
                       backend=backend)
        whole.append((time.perf_counter() - start) / steps * 1e6)
        rollout.append(res.sim_seconds / steps * 1e6)
    return statistics.median(rollout), statistics.median(whole), res


def monte_carlo_figures(controller, backend: str):
    rng = np.random.default_rng(2024)
    x0s = np.column_stack([GOAL[0] + rng.uniform(-5, 5, 200), GOAL[1] + rng.uniform(-5, 5, 200),
                           rng.uniform(-np.pi, np.pi, 200)])
    return monte_carlo(models.unicycle(), controller, x0s, tf=60.0, dt=DT, reference=GOAL,
                       progress=False, backend=backend)


def main() -> None:
    controller = CompiledPose(**GAINS, goal=GOAL)
    course, course_states = course_us_per_step()
    check = simulate(models.unicycle(), controller, X0, tf=COURSE_STEPS * DT, dt=DT,
                     reference=GOAL)
    gap = float(np.max(np.abs(check.states.T - course_states)))  # (nx, nt) vs rows
    backends = ["c", "vm"] if find_compiler() is not None else ["vm"]
    rows = [("course loop (odeint per step, Python law)", COURSE_STEPS, course, course)]
    for backend in backends:
        for steps in ((10**5, 10**6) if backend == "c" else (10**5,)):
            roll, whole, _ = flatctl_us_per_step(controller, steps, backend,
                                                 REPEATS if backend == "c" else 3)
            rows.append((f"flatctl simulate, backend {backend!r}", steps, roll, whole))
    print(f"{'run':44s} {'steps':>8s} {'rollout us/step':>16s} {'simulate() us/step':>19s} "
          f"{'speed-up':>9s}")
    for name, steps, roll, whole in rows:
        print(f"{name:44s} {steps:8d} {roll:16.3f} {whole:19.3f} {course / roll:8.0f}x")
    print(f"max |state difference| course (odeint) vs flatctl (RK4) over {COURSE_STEPS} steps: "
          f"{gap:.2e}")
    for backend in backends:
        mc = monte_carlo_figures(controller, backend)
        print(f"Monte Carlo ({backend}): {mc.runs} runs x {mc.steps} steps, "
              f"{100 * mc.converged_fraction:.1f}% converged, rollout {mc.sim_seconds:.3f} s "
              f"({mc.steps_per_second:.3g} steps/s), whole call {mc.wall_seconds:.3f} s")
    best = min(r[2] for r in rows[1:])
    print(f"goal: >= 100x per step; measured {course / best:.0f}x (course {course:.1f} us/step, "
          f"flatctl {best:.3f} us/step)")


if __name__ == "__main__":
    main()
