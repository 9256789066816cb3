"""The MPC's QPs are solved, and solved means solved: checked against independent solvers.

Every step of three closed loops (the extended unicycle on the course, python-control's
``mpc_aircraft`` example converted to continuous time, a planar quadrotor between set
points) is replayed from the solver's pieces by the loop rule (and checked against the
tracker's own step); its QP is rebuilt from flatctl's linearization -- the data vector d
of ``StageQP``, read here by its documented layout, not by flatctl's unpacking --,
condensed (the states eliminated), and solved with the state bounds *hard* by DAQP (a
dual active-set method) and by OSQP (ADMM, polish on). The two agree with each other;
every step flatctl reports solved has the same first input and the same active set (so
the soft state bounds' exact penalty gives the hard answer wherever that is feasible);
the generated C, built once per model, gives the same inputs on the same rows and passes
its own self-test. Also here: the iteration cap (``max_iterations``), the fallback that
keeps the last iterate, the recovery from a start outside a state bound, and the C's
error path (a safe command inside the bounds, a dt that is not the step's refused).
"""

from __future__ import annotations

import ctypes
import re
import subprocess
import warnings

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sps
import sympy as sp

import flatctl as fc
from flatctl.codegen import STRICT_C_FLAGS, find_compiler, generate_c
from flatctl.errors import ModelError
from flatctl.trackers import mpc_tracker
from flatctl.trackers.mpc import EXIT_MU, MU_TOL, POLISH_ROUNDS, RES_TOL, STAT_TOL

daqp = pytest.importorskip("daqp")
osqp = pytest.importorskip("osqp")

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")

#: DAQP against OSQP on z (the issue's bar; both reach ~1e-10 on these QPs).
INDEPENDENT_ATOL = 1e-8
#: flatctl's first input against DAQP's on every step flatctl reports solved (the
#: polished steps agree to ~1e-10; the bar is the issue's).
U0_ATOL = 1e-6
#: An entry is on its bound when within this (the polish lands exactly; DAQP to ~1e-12).
ON_BOUND = 1e-7
#: "A good fraction of the steps" with an active bound, on every model.
ACTIVE_FRACTION = 0.25
#: The C against DAQP (the C equals the VM to ~1e-12; the bar is U0_ATOL's).
C_ATOL = U0_ATOL
#: Where a bound is "infinite" for DAQP.
DAQP_INF = 1e30


# ---------------------------------------------------------------- the QP, read independently
def qp_data(qp, d):
    """(x0, A, B, c, q, r, P) of one QP from its data vector, by StageQP's documented layout:
    [x0, per stage the varying entries of A and B (column-major) and c, q_1..q_N,
    r_0..r_N-1, P (column-major)]."""
    nx, nu, N = qp.nx, qp.nu, qp.N
    d, pos = np.asarray(d, float).ravel(), 0

    def take(n):
        nonlocal pos
        pos += n
        return d[pos - n:pos]

    def matrix(fixed, values):
        M = np.where(np.isnan(fixed), 0.0, fixed).T.copy()     # column-major fill
        M[np.isnan(fixed).T] = values
        return M.T
    na, nb = int(np.isnan(qp.A_fixed).sum()), int(np.isnan(qp.B_fixed).sum())
    x0, A, B, c = take(nx), [], [], []
    for _ in range(N):
        A.append(matrix(qp.A_fixed, take(na)))
        B.append(matrix(qp.B_fixed, take(nb)))
        c.append(take(nx))
    q = [take(nx) for _ in range(N)]
    r = [take(nu) for _ in range(N)]
    assert pos + nx * nx == d.size
    return x0, A, B, c, q, r, take(nx * nx).reshape(nx, nx).T


def condensed(qp, d):
    """(H, f, G, g, iu, ix): the QP in the inputs U alone, the states X = G U + g; iu, ix
    the positions of U and X in z = [u_0, x_1, u_1, ...]."""
    x0, A, B, c, q, r, P = qp_data(qp, d)
    nx, nu, N = qp.nx, qp.nu, qp.N
    Gx, gx, G, g = np.zeros((nx, N * nu)), x0.copy(), [], []
    for k in range(N):
        Gx = A[k] @ Gx
        Gx[:, k * nu:(k + 1) * nu] += B[k]
        gx = A[k] @ gx + c[k]
        G.append(Gx.copy())
        g.append(gx.copy())
    G, g = np.vstack(G), np.concatenate(g)
    W = sla.block_diag(*([qp.Q] * (N - 1)), 0.5 * (P + P.T))
    H = np.kron(np.eye(N), qp.R) + G.T @ W @ G
    f = np.concatenate(r) + G.T @ (W @ g + np.concatenate(q))
    w = nx + nu
    iu = np.array([k * w + i for k in range(N) for i in range(nu)])
    ix = np.array([k * w + nu + i for k in range(N) for i in range(nx)])
    return 0.5 * (H + H.T), f, G, g, iu, ix


def z_bounds(qp):
    lo, hi = np.full(qp.nz, -np.inf), np.full(qp.nz, np.inf)
    (il, lv), (ih, hv) = qp.lower, qp.upper
    lo[il], hi[ih] = lv, hv
    return lo, hi


def hard_solutions(qp, d):
    """The QP with every bound hard: (z by DAQP, z by OSQP, DAQP's exit flag, the largest
    |multiplier| DAQP gives a state bound)."""
    H, f, G, g, iu, ix = condensed(qp, d)
    lo, hi = z_bounds(qp)
    rows = np.flatnonzero(np.isfinite(lo[ix]) | np.isfinite(hi[ix]))
    bl = np.r_[lo[iu], (lo[ix] - g)[rows]]
    bu = np.r_[hi[iu], (hi[ix] - g)[rows]]
    Ag = np.ascontiguousarray(G[rows])
    U, _, flag, info = daqp.solve(H, f, Ag, np.where(np.isfinite(bu), bu, DAQP_INF),
                                  np.where(np.isfinite(bl), bl, -DAQP_INF),
                                  np.zeros(bu.size, dtype=np.intc), primal_tol=1e-12,
                                  dual_tol=1e-12)
    lam = np.asarray(info["lam"]).ravel()
    solver = osqp.OSQP()
    solver.setup(sps.csc_matrix(np.triu(H)), f,
                 sps.csc_matrix(np.vstack([np.eye(H.shape[0]), Ag])), bl, bu, verbose=False,
                 eps_abs=1e-13, eps_rel=1e-13, polishing=True, max_iter=400000,
                 polish_refine_iter=50, delta=1e-10)
    Uo = solver.solve(raise_error=False).x
    z_of = lambda U: np.array([*np.zeros(0)]) if U is None else _z(qp, U, G, g, iu, ix)
    state_lam = float(np.abs(lam[iu.size:]).max()) if rows.size else 0.0
    return z_of(U), z_of(Uo), int(flag), state_lam


def _z(qp, U, G, g, iu, ix):
    z = np.zeros(qp.nz)
    z[iu], z[ix] = U, G @ U + g
    return z


def active_set(qp, z):
    lo, hi = z_bounds(qp)
    return (np.abs(z - lo) <= ON_BOUND) | (np.abs(z - hi) <= ON_BOUND)


# ---------------------------------------------------------------- the step, from its pieces
def _polish(S, z, ll, lu, d, rounds, act=None):
    first, act = (1.0, np.zeros(S.sizes["na"])) if act is None else (0.0, act)
    for _ in range(rounds):
        out = [np.asarray(v, float).ravel() for v in S.polish(z, ll, lu, d, act, first)]
        first, act = 0.0, out[4]
        if out[3][0]:
            return out[:3], True, act
    return [z, ll, lu], False, act


def step_from_pieces(S, x, row, m):
    """One step by the loop rule of flatctl._c.IterativeStep: after every iteration a
    polish round (all of them after the last iteration); the iterations end at the exit
    test, or after ``iterations`` at the solved test, or at the cap. A dict with the final
    iterate, u, the next memory, the data d, the iterations and whether it was solved."""
    f = lambda v: np.asarray(v, float).ravel()
    n = S.sizes
    nz, nl, nh = n["nz"], n["nl"], n["nh"]
    z, ll, lu = m[:nz], m[nz:nz + nl], m[nz + nl:nz + nl + nh]
    early, its = S.exit_mu is not None, 0
    mu = res = stat = np.inf
    for _ in range(S.outer):
        d = f(S.linearize(z, x, row))
        z, ll, lu = (f(v) for v in S.start(z, ll, lu))
        polished = False
        for k in range(S.cap + 1):
            if k > 0 and (early or k == S.cap):
                last = k == S.cap or (res <= RES_TOL and stat <= STAT_TOL and (
                    mu <= EXIT_MU or (k >= S.iterations and mu <= MU_TOL)))
                out, polished, act = _polish(S, z, ll, lu, d, 1)
                if not polished and last:
                    out, polished, act = _polish(S, z, ll, lu, d, POLISH_ROUNDS - 1, act)
                z, ll, lu = out
                if polished or last:
                    break
            z, ll, lu, mu, res, stat = (f(v) for v in S.iteration(z, ll, lu, d))
            mu, res, stat, its = float(mu[0]), float(res[0]), float(stat[0]), its + 1
    finite = bool(np.isfinite(np.r_[z, ll, lu]).all())
    ok = finite and (polished or (mu <= MU_TOL and res <= RES_TOL and stat <= STAT_TOL))
    u, m_next = (f(v) for v in S.finish(z, ll, lu, m, float(ok), float(finite and
                                                                       res <= RES_TOL)))
    return {"z": z[:S.qp.nz], "u": u, "m_next": m_next, "d": d, "its": its, "ok": ok,
            "polished": polished}


def closed_loop(mpc, x0, steps, plant, noise=0.0, seed=0):
    """Records of a closed loop: per step x, row, m, flatctl's step (from its pieces, equal
    to the tracker's), and the hard QP's DAQP and OSQP solutions."""
    rows = mpc.reference_rows(None, np.arange(steps) * mpc.dt)
    rng = np.random.default_rng(seed)
    x, m, out = np.array(x0, float), mpc.initial_memory(rows[0]), []
    for k in range(steps):
        st = step_from_pieces(mpc.solver, x, rows[k], m)
        mpc.reset(m)
        u = mpc.step(x, rows[k], mpc.dt)       # the tracker's own step (the MX one)
        assert np.abs(u - st["u"]).max() <= 1e-9 and \
            np.abs(mpc.memory - st["m_next"]).max() <= 1e-9, k
        zd, zo, flag, state_lam = hard_solutions(mpc.solver.qp, st["d"])
        out.append({"x": x.copy(), "row": rows[k], "m": m.copy(), **st, "daqp": zd,
                    "osqp": zo, "feasible": flag == 1, "state_lam": state_lam})
        m = st["m_next"]
        x = plant(x, u + (rng.normal(0.0, noise, u.size) if noise else 0.0))
    return out


# ---------------------------------------------------------------- the models
def aircraft():
    """python-control's mpc_aircraft: x+ = A x + B u at dt = 0.2 as continuous dynamics
    (A_c = logm(A) / dt, B_c = (int_0^dt e^{A_c s} ds)^-1 B), the target x_d = (I - A)^-1 B u_d."""
    dt = 0.2
    A = np.array([[0.99, 0.01, 0.18, -0.09, 0], [0, 0.94, 0, 0.29, 0],
                  [0, 0.14, 0.81, -0.9, 0], [0, -0.2, 0, 0.95, 0], [0, 0.09, 0, 0, 0.9]])
    B = np.array([[0.01, -0.02], [-0.14, 0], [0.05, -0.2], [0.02, 0], [-0.01, 0]])
    C = np.array([[0, 1, 0, 0, -1], [0, 0, 1, 0, 0], [0, 0, 0, 1, 0], [1, 0, 0, 0, 0]])
    Q, R = C.T @ np.diag([10.0] * 4) @ C, np.diag([3.0, 2.0])
    Ac = np.real(sla.logm(A)) / dt
    E = sla.expm(np.block([[Ac, np.eye(5)], [np.zeros((5, 10))]]) * dt)
    Bc = np.linalg.solve(E[:5, 5:], B)
    ud = np.array([0.8, -0.3])
    xd = np.linalg.solve(np.eye(5) - A, B @ ud)
    xs, us = sp.symbols("x1:6", real=True), sp.symbols("u1:3", real=True)
    f = sp.Matrix(Ac) * sp.Matrix(xs) + sp.Matrix(Bc) * sp.Matrix(us)
    sys_ = fc.System.create("aircraft", xs, us, list(f))
    T = np.arange(61) * dt          # 12 s
    ref = fc.Trajectory(sys_, T, np.tile(xd[:, None], (1, T.size)),
                        np.tile(ud[:, None], (1, T.size)))
    return sys_, ref, Q, R, (A, B, xd), dict(N=5, dt=dt, terminal=Q,
                                             bounds={"u1": (-5, 5), "u2": (-6, 6)})


def quadrotor():
    """A planar quadrotor (x, y, theta, vx, vy, omega; thrusts u1, u2 in [0.5, 4], |theta|
    <= 0.3) hopping between four hover points, one a second."""
    m_, g_, l_, J_ = 0.5, 9.81, 0.2, 0.01
    X, Y, th, vx, vy, om, u1, u2 = sp.symbols("X Y th vx vy om u1 u2", real=True)
    sys_ = fc.System.create("planar-quadrotor", [X, Y, th, vx, vy, om], [u1, u2],
                            [vx, vy, om, -(u1 + u2) * sp.sin(th) / m_,
                             (u1 + u2) * sp.cos(th) / m_ - g_, (u2 - u1) * l_ / J_])
    dt, hover = 0.05, m_ * g_ / 2
    T = np.arange(160) * dt
    points = np.array([[1.0, 1.0], [-0.5, 1.5], [0.5, -0.5], [0.0, 0.0]])
    XY = points[(T // 1.0).astype(int) % 4].T
    ref = fc.Trajectory(sys_, T, np.vstack([XY, np.zeros((4, T.size))]),
                        np.full((2, T.size), hover))
    bounds = {"u1": (0.5, 4.0), "u2": (0.5, 4.0), "th": (-0.3, 0.3)}
    return sys_, ref, [10, 10, 1, 1, 1, 0.1], [0.1, 0.1], dict(N=10, dt=dt, bounds=bounds)


def _loop(name):
    if name == "unicycle":
        eu, course = fc.extended_unicycle(), fc.course_reference()
        mpc = mpc_tracker(eu, course, [10, 10, 1, 1], [1, 1], N=20, dt=0.1,
                          bounds={"a": (-0.5, 0.5), "omega": (-1.0, 1.0), "v": (0.0, 0.47)},
                          backend="vm")
        step = fc.compile.rk4_function(eu)
        x0 = course.states[:, 0] + np.array([0.3, -0.3, 0.05, 0.2])
        plant = lambda x, u: np.asarray(step(x, u, [], 0.1)).ravel()
        return mpc, closed_loop(mpc, x0, 120, plant, noise=0.2, seed=1)
    if name == "aircraft":
        sys_, ref, Q, R, (A, B, _), kw = aircraft()
        mpc = mpc_tracker(sys_, ref, Q, R, backend="vm", **kw)
        return mpc, closed_loop(mpc, np.zeros(5), 60, lambda x, u: A @ x + B @ u)
    sys_, ref, Q, R, kw = quadrotor()
    mpc = mpc_tracker(sys_, ref, Q, R, backend="vm", **kw)
    step = fc.compile.rk4_function(sys_)
    return mpc, closed_loop(mpc, np.zeros(6), 120,
                            lambda x, u: np.asarray(step(x, u, [], 0.05)).ravel())


MODELS = ("unicycle", "aircraft", "quadrotor")


@pytest.fixture(scope="module")
def course():
    return fc.course_reference()


@pytest.fixture(scope="module", params=MODELS)
def run(request):
    return request.param, *_loop(request.param)


# ---------------------------------------------------------------- the claims
def test_every_qp_matches_two_independent_solvers(run):
    name, mpc, steps = run
    qp = mpc.solver.qp
    feasible = [s for s in steps if s["feasible"]]
    # the hard QP is feasible at (nearly) every step; where it is not (the unicycle's
    # speed bound after a push), flatctl's soft QP is still solved
    assert len(feasible) >= len(steps) - 3, name
    assert all(s["ok"] for s in steps), name
    gap = max(float(np.abs(s["daqp"] - s["osqp"]).max()) for s in feasible)
    assert gap <= INDEPENDENT_ATOL, (name, gap)
    du = max(float(np.abs(s["z"][:qp.nu] - s["daqp"][:qp.nu]).max()) for s in feasible)
    assert du <= U0_ATOL, (name, du)
    differ = [k for k, s in enumerate(steps) if s["feasible"]
              and not np.array_equal(active_set(qp, s["z"]), active_set(qp, s["daqp"]))]
    assert differ == [], (name, differ)
    active = np.mean([active_set(qp, s["daqp"]).any() for s in feasible])
    assert active >= ACTIVE_FRACTION, (name, active)
    # exact penalty: every state-bound multiplier of the hard QP is below the soft weight
    weight = qp.soft_weight
    assert max(s["state_lam"] for s in feasible) < weight, name
    # the polish is what lands them: every step with a feasible hard QP was polished (a
    # violated soft bound is not: its iterate is the answer)
    assert all(s["polished"] for s in feasible), name


@needs_cc
@pytest.mark.parametrize("run", [
    "unicycle", "aircraft",
    # its C (6 states, 40 steps) takes gcc about 10 s: thorough tier, which CI runs
    pytest.param("quadrotor", marks=pytest.mark.thorough)], indirect=True)
def test_the_generated_c_gives_the_same_inputs_and_passes_its_selftest(run, tmp_path):
    name, mpc, steps = run
    cname = f"{name}_mpc"
    generate_c(mpc, tmp_path, cname)
    cc = find_compiler()
    # the strict flags, at -O1: the same C, built in a third of -O2's time
    flags = [("-O1" if f == "-O2" else f) for f in STRICT_C_FLAGS] + ["-fPIC"]
    obj = tmp_path / f"{cname}.o"
    subprocess.run([cc, *flags, "-c", str(tmp_path / f"{cname}.c"), "-o", str(obj)],
                   check=True, capture_output=True)
    exe = tmp_path / "selftest"
    subprocess.run([cc, *flags, f"-D{cname.upper()}_SELFTEST_MAIN", f"-I{tmp_path}",
                    str(tmp_path / f"{cname}_test.c"), str(obj), "-lm", "-o", str(exe)],
                   check=True, capture_output=True)
    done = subprocess.run([str(exe)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout
    lib = _harness(tmp_path, cname, obj, cc, flags)
    header = (tmp_path / f"{cname}.h").read_text()
    code = {k: int(v) for k, v in re.findall(rf"#define {cname.upper()}_(\w+) (\d+)\n",
                                              header)}
    X, R, M = (np.array([s[k] for s in steps]) for k in ("x", "row", "m"))
    U, rc = _run_c(lib, mpc, X, R, M, np.full(len(steps), mpc.dt))
    assert (rc == code["OK"]).all(), name
    qp = mpc.solver.qp
    for k, s in enumerate(steps):
        assert np.abs(U[k] - s["u"]).max() <= 1e-9, (name, k)
        if s["feasible"]:
            assert np.abs(U[k] - s["daqp"][:qp.nu]).max() <= C_ATOL, (name, k)
    # the error path: u inside the input bounds (0 clipped into them), the memory kept;
    # a dt that is not the tracker's (beyond a relative 1e-9) refused
    law = mpc.law
    safe = np.clip(0.0, law.u_lo, law.u_hi)
    bad_x = X[:1].copy()
    bad_x[0, 0] = np.nan
    for x, dt, want in ((bad_x, mpc.dt, "ERR_STATE"), (X[:1], mpc.dt * (1 + 1e-6), "ERR_DT"),
                        (X[:1], 0.0, "ERR_DT")):
        Ub, rcb = _run_c(lib, mpc, x, R[:1], M[:1], [dt])
        assert rcb[0] == code[want] and np.array_equal(Ub[0], safe), (name, want)
    Ub, rcb = _run_c(lib, mpc, X[:1], R[:1], M[:1], [mpc.dt * (1 + 1e-12)])
    assert rcb[0] == code["OK"] and np.abs(Ub[0] - U[0]).max() <= 1e-9


def _harness(folder, cname, obj, cc, flags):
    src = folder / "harness.c"
    up = cname.upper()
    src.write_text(
        f'#include "{cname}.h"\n'
        "void run_rows(long n, const double *x, const double *r, const double *m, "
        "const double *dt, double *u, int *rc);\n"
        "void run_rows(long n, const double *x, const double *r, const double *m, "
        "const double *dt, double *u, int *rc)\n{\n"
        f"  long k;\n  static {cname}_state s;\n  for (k = 0; k < n; ++k) {{\n"
        f"    {cname}_init(&s, m + k * {up}_NM);\n"
        f"    rc[k] = {cname}_step(&s, x + k * {up}_NX, r + k * {up}_NR, dt[k], "
        f"u + k * {up}_NU);\n  }}\n}}\n")
    lib = folder / "libharness.so"
    subprocess.run([cc, *flags, "-shared", f"-I{folder}", str(src), str(obj), "-lm", "-o",
                    str(lib)], check=True, capture_output=True)
    return ctypes.CDLL(str(lib))


def _run_c(lib, mpc, X, R, M, DT):
    X, R, M, DT = (np.ascontiguousarray(a, dtype=float) for a in (X, R, M, DT))
    U, rc = np.zeros((len(X), mpc.law.nu)), np.zeros(len(X), dtype=np.intc)
    ptr = lambda a: a.ctypes.data_as(ctypes.c_void_p)
    lib.run_rows(ctypes.c_long(len(X)), ptr(X), ptr(R), ptr(M), ptr(DT), ptr(U), ptr(rc))
    return U, rc


def test_the_aircraft_example_is_solved_at_every_step_with_the_defaults():
    # python-control's mpc_aircraft ends 0.19 from the target; before the cap and the
    # polish, flatctl's RTI failed 59 of 59 steps here and ended 15.0 away
    sys_, ref, Q, R, (A, B, xd), kw = aircraft()
    for backend in ("vm", "c") if find_compiler() else ("vm",):
        mpc = mpc_tracker(sys_, ref, Q, R, backend=backend, **kw)
        rows = mpc.reference_rows(None, np.arange(60) * kw["dt"])
        x = np.zeros(5)
        for k in range(60):
            x = A @ x + B @ mpc.step(x, rows[k], kw["dt"])
        assert mpc.counters == {"status": 0, "fails": 0, "clips": 0}, backend
        assert np.linalg.norm(x - xd) <= 0.25, backend


def test_a_qp_not_solved_after_iterations_goes_on_up_to_max_iterations():
    sys_, ref, Q, R, _, kw = aircraft()
    row = mpc_tracker(sys_, ref, Q, R, backend="vm", **kw).reference_rows(None, [0.0])[0]
    x = np.zeros(5)

    def first_step(**options):
        mpc = mpc_tracker(sys_, ref, Q, R, backend="vm", **kw, **options)
        m0 = mpc.initial_memory(row)
        st = step_from_pieces(mpc.solver, x, row, m0)
        mpc.reset(m0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            assert np.array_equal(mpc.step(x, row, kw["dt"]), st["u"])
        return mpc.counters["status"], st["its"]
    # the cold start needs more than 4 interior-point iterations: with iterations=4 it
    # goes on (max_iterations defaults to 50) and is solved ...
    status, its = first_step(iterations=4)
    assert status == 0 and 4 < its <= 50
    # ... with the cap at 4 it is not (the fallback), and early_exit=False runs exactly 4
    assert first_step(iterations=4, max_iterations=4) == (1, 4)
    assert first_step(iterations=4, early_exit=False) == (1, 4)
    with pytest.raises(ModelError, match="max_iterations must be an integer in iterations"):
        mpc_tracker(sys_, ref, Q, R, backend="vm", iterations=8, max_iterations=5, **kw)


@pytest.mark.parametrize("backend", [
    "vm",
    # the same claim on the native step (gcc builds its C, about 10 s): thorough tier
    pytest.param("c", marks=[pytest.mark.thorough, needs_cc])])
def test_a_feasible_last_iterate_is_the_fallback(eu, course, backend):
    # the finish on a real iterate: the aircraft's cold start after five iterations meets
    # the dynamics (full steps) but is not solved
    sys_, ref, Q, R, _, kw = aircraft()
    S = mpc_tracker(sys_, ref, Q, R, backend="vm", **kw).solver
    row = mpc_tracker(sys_, ref, Q, R, backend="vm", **kw).reference_rows(None, [0.0])[0]
    f = lambda v: np.asarray(v, float).ravel()
    n = S.sizes
    m0 = np.zeros(n["nm"])
    m0[:S.qp.nz] = np.tile(np.r_[0.8, -0.3, row[5:10]], kw["N"])   # the cold start
    d = f(S.linearize(m0[:n["nz"]], np.zeros(5), row))
    z, ll, lu = (f(v) for v in S.start(m0[:n["nz"]], np.zeros(n["nl"]), np.zeros(n["nh"])))
    for _ in range(5):
        z, ll, lu, mu, res, _ = (f(v) for v in S.iteration(z, ll, lu, d))
    assert res[0] <= RES_TOL and mu[0] > MU_TOL
    w = S.qp.nx + S.qp.nu
    u, m1 = (f(v) for v in S.finish(z, ll, lu, m0, 0.0, 1.0))
    assert np.array_equal(u, z[:2]) and np.array_equal(m1[:S.qp.nz - w], z[w:S.qp.nz])
    assert m1[-3:].tolist() == [1.0, 1.0, 0.0]        # status 1, fails 1, no clip
    u, m1 = (f(v) for v in S.finish(z, ll, lu, m0, 0.0, 0.0))
    assert np.array_equal(u, [0.8, -0.3]) and m1[-3:].tolist() == [1.0, 1.0, 0.0]
    # end to end: a unicycle pushed past its speed bound, three iterations in all after
    # three solved steps: not solved, its last iterate feasible -- the command (on both
    # backends) is that iterate's, and the next warm start is that iterate, shifted
    bounds = {"a": (-0.5, 0.5), "omega": (-1.0, 1.0), "v": (-0.52, 0.52)}
    full = mpc_tracker(eu, course, [10, 10, 1, 1], [1, 1], N=20, dt=0.1, bounds=bounds,
                       backend="vm")
    rows = full.reference_rows(None, np.arange(4) * 0.1)
    step = fc.compile.rk4_function(eu)
    x = course.states[:, 0].copy()
    x[2] = 0.93
    m = full.initial_memory(rows[0])
    for k in range(3):
        st = step_from_pieces(full.solver, x, rows[k], m)
        m, x = st["m_next"], np.asarray(step(x, st["u"], [], 0.1)).ravel()
    short = mpc_tracker(eu, course, [10, 10, 1, 1], [1, 1], N=20, dt=0.1,
                        bounds=bounds, iterations=3, max_iterations=3, backend=backend)
    st = step_from_pieces(short.solver, x, rows[3], m)
    short.reset(m)
    with pytest.warns(fc.ControllerFallbackWarning):
        u = short.step(x, rows[3], 0.1)
    assert short.counters == {"status": 1, "fails": 1, "clips": 0} and not st["ok"]
    assert np.abs(u - st["z"][:2]).max() <= 1e-12 and np.abs(u - m[:2]).max() > 1e-9
    nz = short.law.nz
    assert np.abs(short.memory[:nz - 6] - st["z"][6:nz]).max() <= 1e-12, backend
    assert np.abs(short.memory[:nz - 6] - m[6:nz]).max() > 1e-6


def test_a_start_outside_a_state_bound_recovers(eu, course):
    # v = 0.93 against v <= 0.52: with hard state bounds every QP was infeasible; soft
    # (an exact L1 penalty), every QP is solved and v comes back inside within a few steps
    mpc = mpc_tracker(eu, course, [10, 10, 1, 1], [1, 1], N=20, dt=0.1,
                      bounds={"a": (-0.5, 0.5), "omega": (-1.0, 1.0), "v": (-0.52, 0.52)},
                      backend="vm")
    rows = mpc.reference_rows(None, np.arange(40) * 0.1)
    step = fc.compile.rk4_function(eu)
    x = course.states[:, 0].copy()
    x[2] = 0.93
    status, v = [], []
    for k in range(40):
        u = mpc.step(x, rows[k], 0.1)
        status.append(mpc.counters["status"])
        x = np.asarray(step(x, u, [], 0.1)).ravel()
        v.append(x[2])
    assert status == [0] * 40 and mpc.counters == {"status": 0, "fails": 0, "clips": 0}
    back = next(k for k, vk in enumerate(v) if vk <= 0.52 + 1e-9)
    assert back <= 10 and max(v[back:]) <= 0.52 + 1e-6
    assert abs(v[0] - 0.88) < 1e-9          # braking at the input bound -0.5 at once


def test_the_cli_takes_max_iterations(tmp_path, capsys):
    from flatctl.cli import main
    model = tmp_path / "di.toml"
    model.write_text(DI)
    assert main(["codegen", str(model), "--law", "mpc", "--horizon", "5", "--iterations", "8",
                 "--max-iterations", "30", "--out", str(tmp_path / "c")]) == 0
    assert "up to 30" in (tmp_path / "c" / "di_mpc.h").read_text()
    capsys.readouterr()
    assert main(["codegen", str(model), "--law", "mpc", "--iterations", "8",
                 "--max-iterations", "5", "--out", str(tmp_path / "d")]) == 2
    assert "--max-iterations must be in 8..500" in capsys.readouterr().err


DI = """
name = "di"
states = ["p", "v"]
inputs = ["f"]

[dynamics]
p = "v"
v = "f"

[plan]
x0 = [0, 0]
xf = [1, 0]
bounds = {f = [-1, 1]}
N = 20
tf = 4.0
"""
