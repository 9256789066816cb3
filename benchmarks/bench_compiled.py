"""Compiled controllers and generated C: nanoseconds per call, every path in one run.

The pose law (3.11) (``PoseController(k1=0.4, k2=0.8, k3=0.8, v_max=0.5,
omega_max=1.0)``, goal (0, 0, 0)) and the tracker of Example 3.1.1 (``FlatTracker(kp=2,
kd=2, v_min=1e-4)``), each through

- naive CasADi: ``controller.function(x, r)`` (a plain ``casadi.Function`` call);
- compiled fast path: ``controller(x)`` (FunctionBuffer over the law's C);
- numpy scalar: the hand-written numpy version below on one row;
- numpy batch: the same on 10^5 rows (per row);
- our batch: ``controller.batch(states)`` on the same rows (per row), with the default
  threads and with one thread;
- C loop: the generated ``NAME.c`` called from ``bench_c_loop.c`` (cc -std=c99 -O2).

Medians over repeats; ratios against the baselines of the same run. Goals: fast path
<= 1 us; batch within 1.5x of numpy; generated pose C <= 120 ns per call.

    python benchmarks/bench_compiled.py [--rows 100000] [--repeats 9]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

from flatctl._c import STRICT_FLAGS, find_compiler
from flatctl.codegen import generate_c
from flatctl.compile import FlatTracker, PoseController

HERE = Path(__file__).resolve().parent
TWO_PI = 2.0 * np.pi
POSE = {"k1": 0.4, "k2": 0.8, "k3": 0.8, "v_max": 0.5, "omega_max": 1.0}
#: The tracker with its default v and omega limits turned off: the same law as the
#: hand-written numpy baseline below (the limits cost two clips and one switch).
TRACKER = {"kp": 2.0, "kd": 2.0, "v_min": 1e-4, "omega_max": None, "v_max": None}


# ---------------------------------------------------------------- numpy baselines
def wrap(a):
    return a - TWO_PI * np.ceil((a - np.pi) / TWO_PI)


def pose_numpy(X, goal, k1, k2, k3, v_max, omega_max, rho_eps):
    """(3.11) in the goal frame, as a numpy user writes it (same guards as the law)."""
    xg, yg, tg = goal
    c, s = np.cos(tg), np.sin(tg)
    dx, dy = X[:, 0] - xg, X[:, 1] - yg
    xe, ye, the = c * dx + s * dy, c * dy - s * dx, X[:, 2] - tg
    rho = np.sqrt(xe * xe + ye * ye)
    alpha = wrap(np.arctan2(ye, xe) - the + np.pi)
    delta = wrap(alpha + the)
    cos_a = np.cos(alpha)
    v = k1 * rho * cos_a
    w = k2 * alpha + k1 * np.sinc(alpha / np.pi) * cos_a * (alpha + k3 * delta)
    far = rho >= rho_eps
    v, w = np.where(far, v, 0.0), np.where(far, w, -k2 * wrap(the))
    return np.column_stack([np.clip(v, -v_max, v_max), np.clip(w, -omega_max, omega_max)])


def tracker_numpy(X, R, kp_x, kp_y, kd_x, kd_y, v_min):
    """Example 3.1.1: w from (3.4), then J^-1 w with the signed floor on v."""
    x, y, v, th = X.T
    xd, yd, xdd, ydd, xddd, yddd = R.T
    c, s = np.cos(th), np.sin(th)
    w1 = xddd - kp_x * (x - xd) - kd_x * (v * c - xdd)
    w2 = yddd - kp_y * (y - yd) - kd_y * (v * s - ydd)
    vf = np.where(v >= 0, np.maximum(v, v_min), np.minimum(v, -v_min))
    return np.column_stack([c * w1 + s * w2, (c * w2 - s * w1) / vf])


# ---------------------------------------------------------------- timing
def per_call(fn, repeats: int, target: float = 0.2) -> float:
    """Median seconds per call of ``fn()`` over ``repeats`` blocks of ~target s."""
    number = max(1, int(target / max(timeit.timeit(fn, number=3) / 3, 1e-9)))
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeats)) / number


def c_loop(pose, trk) -> dict[str, float] | None:
    cc = find_compiler()
    if cc is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        generate_c(pose, out, "pose_controller")
        generate_c(trk, out, "tracker")
        exe = out / "bench_c_loop"
        subprocess.run([cc, *STRICT_FLAGS, f"-I{out}", str(HERE / "bench_c_loop.c"),
                        str(out / "pose_controller.c"), str(out / "tracker.c"), "-o",
                        str(exe), "-lm"], check=True)
        text = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    return {k: float(v) for k, v in (ln.split()[:2] for ln in text.splitlines())
            if k != "rc"}


def measure(rows: int, repeats: int) -> dict:
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    pose, trk = PoseController(**POSE), FlatTracker(**TRACKER)
    kin = trk.kinematic
    build = time.perf_counter() - start
    X3, X4, R6 = rng.uniform(-3, 3, (rows, 3)), rng.uniform(-3, 3, (rows, 4)), \
        rng.uniform(-2, 2, (rows, 6))
    g = np.zeros(3)
    p, t = dict(pose.params), dict(trk.params)
    err = {"pose": float(np.abs(pose_numpy(X3, g, **p) - pose.batch(X3)).max()),
           "tracker": float(np.abs(tracker_numpy(X4, R6, **t) - trk.batch(X4, R6)).max())}
    x3, x4, r6 = X3[0].copy(), X4[0].copy(), R6[0].copy()
    res = {"pose": {
        "naive CasADi call": per_call(lambda: pose.function(x3, g), repeats),
        "compiled fast path": per_call(lambda: pose(x3), repeats),
        "numpy scalar": per_call(lambda: pose_numpy(x3[None], g, **p), repeats),
        "numpy batch": per_call(lambda: pose_numpy(X3, g, **p), repeats) / rows,
        "our batch": per_call(lambda: pose.batch(X3), repeats) / rows,
        "our batch, 1 thread": per_call(lambda: _one_thread(pose, X3), repeats) / rows,
    }, "tracker": {
        "naive CasADi call": per_call(lambda: trk.function(x4, r6), repeats),
        "compiled fast path": per_call(lambda: trk(x4, r6), repeats),
        "numpy scalar": per_call(lambda: tracker_numpy(x4[None], r6[None], **t), repeats),
        "numpy batch": per_call(lambda: tracker_numpy(X4, R6, **t), repeats) / rows,
        "our batch": per_call(lambda: trk.batch(X4, R6), repeats) / rows,
        "our batch, 1 thread": per_call(lambda: _one_thread(trk, X4, R6), repeats) / rows,
    }, "tracker step": {
        # the kinematic form, built once outside the timed calls
        # dt tiny: the carried v must not converge (to subnormals) over 10^6 identical calls
        "compiled fast path": per_call(lambda: kin.step(x3, r6, 1e-6), repeats),
    }}
    loop = c_loop(pose, trk)
    if loop:
        res["pose"]["C loop"] = loop["pose_controller"] * 1e-9
        res["tracker"]["C loop"] = loop["tracker"] * 1e-9
        res["tracker step"]["C loop"] = loop["tracker_step"] * 1e-9
    return {"times": res, "numpy_vs_compiled_max_abs": err, "build_seconds": build,
            "backend": pose.backend, "threads": pose._threads}


def _one_thread(controller, *args):
    saved, controller._threads = controller._threads, 1
    try:
        return controller.batch(*args)
    finally:
        controller._threads = saved


def table(m: dict) -> str:
    lines = ["| law | path | ns per call (batch: per row) | ratio |", "|---|---|---|---|"]
    for law, paths in m["times"].items():
        naive, fast = paths.get("naive CasADi call"), paths["compiled fast path"]
        for path, sec in paths.items():
            ratio = ""
            if path == "compiled fast path" and naive:
                ratio = f"{naive / fast:.0f}x faster than naive"
            elif path.startswith("our batch"):
                ratio = f"{sec / paths['numpy batch']:.2f}x numpy batch"
            elif path == "C loop":
                ratio = f"{fast / sec:.1f}x faster than fast path"
            lines.append(f"| {law} | {path} | {sec * 1e9:.0f} | {ratio} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args()
    m = measure(args.rows, args.repeats)
    print(table(m))
    print(f"\nbackend {m['backend']}, {m['threads']} batch threads, first build "
          f"{m['build_seconds']:.2f} s; numpy baseline vs compiled, max |diff|: "
          f"{m['numpy_vs_compiled_max_abs']}")


if __name__ == "__main__":
    main()
