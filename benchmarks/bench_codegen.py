"""Generated C in double and float: speed, code size (host and Cortex-M4F), float accuracy.

All in one run, with the baseline measured in the same run:

- **ns per call** on this machine: a C loop over 10^5 fixed pseudo-random rows calling the
  generated ``pose``, ``trk`` and ``trk_step`` in double and in float, and, as the
  baseline, CasADi's own generated C of the same pose function (what flatctl's previous
  generator wrapped), all ``cc -std=c99 -O2``; medians over passes, ratios against the
  double build and against CasADi's C.
- **code size**: ``.text`` of the objects on the host (-O2), and with ``arm-none-eabi-gcc``
  (where installed) for a Cortex-M4F (``-mcpu=cortex-m4 -mthumb -mfloat-abi=hard
  -mfpu=fpv4-sp-d16``): the object at -O2 and -Os, and a minimal firmware (newlib-nano,
  ``--gc-sections``) that calls the pose controller once, text + data, with the number
  of soft-double helpers linked (``__aeabi_d*``). Goal: the float pose firmware <= 8 KB
  with no soft-double helper.
- **float against double**: the float C against the double law (numpy) -- the pose
  controller on goal-relative states within 100 m of the goal, the same states in
  absolute coordinates 1 km and 10 km from the map origin, and the tracker on its
  random test rows; max |error| as a fraction of each output's range over the rows that
  are well-conditioned at float resolution, and how many rows are not (a switch or a
  wrap cut within 16 float ulps).

    python benchmarks/bench_codegen.py [--rows 100000] [--passes 9]
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from flatctl.codegen import build_c, generate_c
from flatctl.compile import FlatTracker, PoseController, generic_function
from flatctl._c import casadi_source, find_compiler

POSE = {"k1": 0.4, "k2": 0.8, "k3": 0.8, "v_max": 0.5, "omega_max": 1.0}
TRACKER = {"kp": 2.0, "kd": 2.0, "v_min": 1e-4}
CORTEX_M4F = ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16")
FLOAT_TOL = 1e-4

LOOP = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "pose_d.h"
#include "pose_f.h"
#include "trk_d.h"
#include "trk_f.h"
int casadi_pose(const double **arg, double **res, long long *iw, double *w, int mem);

#define ROWS %(rows)d
#define PASSES %(passes)d
static double x3[ROWS][3], x4[ROWS][4], ref[ROWS][6];
static float x3f[ROWS][3], x4f[ROWS][4], reff[ROWS][6];

static double uniform(unsigned long *state, double lo, double hi)
{
  *state = (*state * 6364136223846793005UL + 1442695040888963407UL) & 0xffffffffffffUL;
  return lo + (hi - lo) * (double)(*state) / (double)0xffffffffffffUL;
}
static double seconds(void)
{
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}
static int by_value(const void *a, const void *b)
{
  double d = *(const double *)a - *(const double *)b;
  return (d > 0) - (d < 0);
}
static double median(double *t)
{
  qsort(t, PASSES, sizeof(double), by_value);
  return 1e9 * t[PASSES / 2] / ROWS;
}
#define CASES 7
static const char *const label[CASES] = {"casadi_pose", "pose_d", "pose_f", "trk_d", "trk_f",
                                          "trk_step_d", "trk_step_f"};

int main(void)
{
  const double goal[3] = {0.0, 0.0, 0.0};
  const float goalf[3] = {0.0f, 0.0f, 0.0f};
  double u[2], t[CASES][PASSES], t0, w[64];
  float uf[2];
  long long iw[8];
  const double *arg[3];
  double *res[1];
  volatile double sink = 0.0;
  unsigned long state = 12345UL;
  int i, j, c, p, rc = 0;
  trk_d_state s;
  trk_f_state sf;
  const double pose_p[6] = {%(pose_params)s};
  for (i = 0; i < ROWS; ++i) {
    for (j = 0; j < 3; ++j) x3f[i][j] = (float)(x3[i][j] = uniform(&state, -3.0, 3.0));
    for (j = 0; j < 4; ++j) x4f[i][j] = (float)(x4[i][j] = uniform(&state, -3.0, 3.0));
    for (j = 0; j < 6; ++j) reff[i][j] = (float)(ref[i][j] = uniform(&state, -2.0, 2.0));
  }
  arg[1] = goal; arg[2] = pose_p; res[0] = u;
  trk_d_init(&s, 0.5);
  trk_f_init(&sf, 0.5f);
  /* passes outermost: every case is timed in every pass, so drifting machine load
     affects them alike */
  for (p = 0; p < PASSES; ++p) {
    for (c = 0; c < CASES; ++c) {
      t0 = seconds();
      for (i = 0; i < ROWS; ++i) {
        switch (c) {
        case 0: arg[0] = x3[i]; rc |= casadi_pose(arg, res, iw, w, 0); break;
        case 1: rc |= pose_d(x3[i], goal, u); break;
        case 2: rc |= pose_f(x3f[i], goalf, uf); u[0] = (double)uf[0]; break;
        case 3: rc |= trk_d(x4[i], ref[i], u); break;
        case 4: rc |= trk_f(x4f[i], reff[i], uf); u[0] = (double)uf[0]; break;
        case 5: rc |= trk_d_step(&s, x3[i], ref[i], 0.01, u); break;
        default: rc |= trk_f_step(&sf, x3f[i], reff[i], 0.01f, uf); u[0] = (double)uf[0];
        }
        sink += u[0];
      }
      t[c][p] = seconds() - t0;
    }
  }
  for (c = 0; c < CASES; ++c) printf("%%s %%.2f\n", label[c], median(t[c]));
  printf("rc %%d sink %%g\n", rc, (double)sink);
  return 0;
}
"""

FIRMWARE = r"""
#include "%(name)s.h"
volatile %(t)s in_[6];
volatile %(t)s out_[2];
int main(void)
{
  %(t)s x[3], g[3], u[2];
  int i, rc;
  for (i = 0; i < 3; ++i) { x[i] = in_[i]; g[i] = in_[3 + i]; }
  rc = %(name)s(x, g, u);
  out_[0] = u[0]; out_[1] = u[1];
  return rc;
}
"""
EMPTY = "int main(void) { return 0; }\n"


def generate(out: Path):
    pose, trk = PoseController(**POSE), FlatTracker(**TRACKER)
    for prec in ("double", "float"):
        generate_c(pose, out, f"pose_{prec[0]}", precision=prec)
        generate_c(trk, out, f"trk_{prec[0]}", precision=prec)
    # the baseline: CasADi's C of the same law, parameters as an input (what the previous
    # generator wrapped)
    gen = generic_function(pose.law)
    ins = gen.sx_in()
    base = ca.Function("casadi_pose", ins, gen.call(ins))
    (out / "casadi_pose.c").write_text(casadi_source([base], "cb_"))
    return pose, trk


def speed(out: Path, rows: int, passes: int, pose) -> dict[str, float]:
    cc = find_compiler()
    params = ", ".join(repr(v) for v in pose.params.values())
    (out / "loop.c").write_text(LOOP % {"rows": rows, "passes": passes, "pose_params": params})
    exe = out / "loop"
    sources = [out / f"{n}.c" for n in ("pose_d", "pose_f", "trk_d", "trk_f", "casadi_pose")]
    subprocess.run([cc, "-std=c99", "-O2", f"-I{out}", out / "loop.c", *sources, "-o", exe,
                    "-lm"], check=True)
    text = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    return {k: float(v) for k, v in (ln.split()[:2] for ln in text.splitlines()) if k != "rc"}


def _text_size(tool: str, obj: Path) -> tuple[int, int]:
    """(text, data) bytes of an object or ELF (``size``, Berkeley format)."""
    line = subprocess.run([tool, str(obj)], check=True, capture_output=True,
                          text=True).stdout.splitlines()[1].split()
    return int(line[0]), int(line[1])


def sizes(out: Path) -> dict:
    cc = find_compiler()
    host = {}
    for n in ("pose_d", "pose_f", "trk_d", "trk_f", "casadi_pose"):
        obj = out / f"{n}.host.o"
        subprocess.run([cc, "-std=c99", "-O2", "-c", out / f"{n}.c", "-o", obj], check=True)
        host[n] = _text_size("size", obj)[0]
    arm = {}
    if shutil.which("arm-none-eabi-gcc"):
        link = ["--specs=nano.specs", "--specs=nosys.specs", "-ffunction-sections",
                "-fdata-sections", "-Wl,--gc-sections"]
        (out / "empty.c").write_text(EMPTY)
        for opt in ("-O2", "-Os"):
            elf = out / f"empty{opt}.elf"
            subprocess.run(["arm-none-eabi-gcc", *CORTEX_M4F, opt, out / "empty.c", *link,
                            "-o", elf], check=True)
            arm[("empty", opt, "firmware")] = sum(_text_size("arm-none-eabi-size", elf))
            for n in ("pose_d", "pose_f", "trk_d", "trk_f"):
                obj = out / f"{n}{opt}.arm.o"
                subprocess.run(["arm-none-eabi-gcc", *CORTEX_M4F, "-std=c99", opt, "-c",
                                out / f"{n}.c", "-o", obj], check=True)
                arm[(n, opt, "object")] = _text_size("arm-none-eabi-size", obj)[0]
            for n, t in (("pose_d", "double"), ("pose_f", "float")):
                main = out / f"fw_{n}.c"
                main.write_text(FIRMWARE % {"name": n, "t": t})
                elf = out / f"fw_{n}{opt}.elf"
                subprocess.run(["arm-none-eabi-gcc", *CORTEX_M4F, "-std=c99", opt, f"-I{out}",
                                main, out / f"{n}.c", *link, "-lm", "-o", elf], check=True)
                arm[(n, opt, "firmware")] = sum(_text_size("arm-none-eabi-size", elf))
                nm = subprocess.run(["arm-none-eabi-nm", str(elf)], check=True,
                                    capture_output=True, text=True).stdout
                arm[(n, opt, "soft-double helpers")] = len(
                    set(re.findall(r"\b(__aeabi_d\w+|__\w+df\w*)\b", nm)))
    return {"host": host, "arm": arm}


def _steady(ref, X, G, want, scale):
    """Rows where the double law moves by <= the tolerance within 16 float ulps."""
    moved = [np.abs(ref(X * (1 + d * 2.0**-19), G) - want) for d in (-1.0, 1.0)]
    return (np.maximum(*moved) / scale).max(axis=1) <= FLOAT_TOL


def accuracy(out: Path, pose, trk, rows: int) -> dict:
    rng = np.random.default_rng(3)
    n = rows
    r = 10 ** rng.uniform(-3, 2, n)
    phi = rng.uniform(-np.pi, np.pi, n)
    rel = np.column_stack([r * np.cos(phi), r * np.sin(phi), rng.uniform(-np.pi, np.pi, n)])
    G0 = np.column_stack([np.zeros(n), np.zeros(n), rng.uniform(-np.pi, np.pi, n)])
    scale = np.array([2 * POSE["v_max"], 2 * POSE["omega_max"]])
    res = {}
    with build_c(out, "pose_f") as built:
        for label, origin in (("pose, goal-relative, <= 100 m", 0.0),
                              ("pose, absolute, goal 1 km from origin", 1e3),
                              ("pose, absolute, goal 10 km from origin", 1e4)):
            X, G = rel + [origin, origin, 0.0], G0 + [origin, origin, 0.0]
            U, _, rc = built.run("pose_f", X, G)
            want = pose.batch(X, G)       # the exact law, inputs in double
            err = np.abs(U - want) / scale
            steady = _steady(pose.batch, X, G, want, scale)
            res[label] = (float(err[steady].max()), float(1 - steady.mean()),
                          int((rc != 0).sum()))
    X = rng.uniform(-1, 1, (n, 4)) * [5, 5, 2, 2 * np.pi]
    R = rng.uniform(-1, 1, (n, 6)) * [5, 5, 2, 2, 1, 1]
    with build_c(out, "trk_f") as built:
        U, _, rc = built.run("trk_f", X, R)
    X32, R32 = (a.astype(np.float32).astype(float) for a in (X, R))
    want = trk.batch(X32, R32)
    tscale = np.ptp(want, axis=0)
    err = np.abs(U - want) / tscale
    steady = _steady(trk.batch, X32, R32, want, tscale)
    res["tracker, random rows in its spans"] = (float(err[steady].max()),
                                                float(1 - steady.mean()), int((rc != 0).sum()))
    return res


def report(t: dict, s: dict, a: dict) -> str:
    lines = ["| entry point | double ns | float ns | float / double |", "|---|---|---|---|"]
    for n in ("pose", "trk", "trk_step"):
        d, f = t[f"{n}_d"], t[f"{n}_f"]
        lines.append(f"| {n} | {d:.1f} | {f:.1f} | {f / d:.2f} |")
    lines.append(f"\nbaseline: CasADi's own C of the pose function {t['casadi_pose']:.1f} ns; "
                 f"flatctl double {t['pose_d'] / t['casadi_pose']:.2f}x, float "
                 f"{t['pose_f'] / t['casadi_pose']:.2f}x of it (ours adds the input, range "
                 "and output checks)")
    lines += ["", "| object (host, -O2) | .text bytes |", "|---|---|"]
    lines += [f"| {n} | {v} |" for n, v in s["host"].items()]
    if s["arm"]:
        lines += ["", "| Cortex-M4F | -O2 | -Os |", "|---|---|---|"]
        keys = sorted({(n, kind) for n, _, kind in s["arm"]}, key=str)
        for n, kind in keys:
            lines.append(f"| {n} {kind} | {s['arm'].get((n, '-O2', kind))} | "
                         f"{s['arm'].get((n, '-Os', kind))} |")
    else:
        lines.append("\narm-none-eabi-gcc not installed: Cortex-M4F sizes skipped")
    lines += ["", "| float vs double | max error / range (well-conditioned) | "
              "ill-conditioned rows | refused |", "|---|---|---|---|"]
    lines += [f"| {k} | {e:.2e} | {100 * f:.3f} % | {r} |" for k, (e, f, r) in a.items()]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=100_000)
    ap.add_argument("--passes", type=int, default=9)
    args = ap.parse_args()
    if find_compiler() is None:
        raise SystemExit("no C compiler found: nothing to measure")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        pose, trk = generate(out)
        t = speed(out, args.rows, args.passes, pose)
        s = sizes(out)
        a = accuracy(out, pose, trk, args.rows)
    print(report(t, s, a))


if __name__ == "__main__":
    main()
