"""Wall time of `flatctl verify pose`: start-up, import and derivation, separately.

Goal: the derivation (polar dynamics 3.9 + V-dot + certificate + LaSalle) <= 1 s; the
import of flatctl and the interpreter start are reported on their own. Medians of
REPEATS fresh processes (the machines are noisy).

    python benchmarks/bench_verify.py
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

REPEATS = 5

DERIVE = """
import time
t0 = time.perf_counter()
import flatctl as fc
t1 = time.perf_counter()
polar = fc.pose_system()
res = fc.verify_lyapunov(polar, fc.pose_lyapunov(polar), fc.pose_law(polar))
assert res.asymptotically_stable
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def _wall(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t


def main() -> None:
    python = [sys.executable]
    bare = [_wall(python + ["-c", "pass"]) for _ in range(REPEATS)]
    cli = [_wall(python + ["-m", "flatctl.cli", "verify", "pose", "--json"])
           for _ in range(REPEATS)]
    parts = [subprocess.run(python + ["-c", DERIVE], check=True, capture_output=True,
                            text=True).stdout.split() for _ in range(REPEATS)]
    imp = [float(p[0]) for p in parts]
    derive = [float(p[1]) for p in parts]
    med = statistics.median
    print(f"{'measure':44s} {'median s':>9s}")
    print(f"{'python start-up (python -c pass)':44s} {med(bare):9.3f}")
    print(f"{'import flatctl':44s} {med(imp):9.3f}")
    print(f"{'derivation (3.9 + V-dot + certificate + LaSalle)':44s} {med(derive):9.3f}")
    print(f"{'flatctl verify pose --json, whole process':44s} {med(cli):9.3f}")
    print(f"derivation / 1 s goal = {med(derive) / 1.0:.2f}")


if __name__ == "__main__":
    main()
