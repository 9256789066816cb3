"""``flatctl demo``'s checks before it runs and its report (its whole run is an e2e test)."""

from pathlib import Path

import pytest

from _support import run_cli


@pytest.mark.parametrize("blocker", ["dangling link", "foreign kit file"])
def test_demo_refuses_before_it_runs_when_anything_is_in_the_way(capsys, tmp_path, blocker,
                                                                  monkeypatch):
    out = tmp_path / "demo"
    (out / "c").mkdir(parents=True)
    if blocker == "dangling link":   # exists() is False for it; the demo must still see it
        (out / "tracking_error.png").symlink_to(tmp_path / "elsewhere.png")
    else:                            # a CMakeLists.txt of the user's own, not flatctl's
        (out / "c" / "CMakeLists.txt").write_text("project(mine)\n")
    from flatctl.cli import _demo

    def no_work():
        raise AssertionError("the demo ran although its pre-check should have refused")

    monkeypatch.setattr(_demo, "_verify_step", no_work)
    status, _, err = run_cli(capsys, "demo", "--out", str(out))
    assert status == 2 and "nothing was written" in err and "--force" in err
    assert sorted(p.name for p in out.rglob("*")) == sorted(
        ["c", "tracking_error.png" if blocker == "dangling link" else "CMakeLists.txt"])
    assert not (tmp_path / "elsewhere.png").exists()


def test_the_demo_lists_its_c_files_in_their_folder():
    from flatctl.cli import DemoReport
    numbers = {"vdot": "-k", "verdict": "negative semidefinite", "lasalle": "x = 0",
               "asymptotically_stable": True, "J": "J", "det": "v", "singular_set": "v = 0",
               "poles": "-1 +/- 1j", "kp": 2.0, "kd": 2.0, "max_pole_error": 0.0,
               "plan_tf": 18.1, "plan_cost": 22.2, "plan_status": "Solve_Succeeded",
               "plan_solve_seconds": 0.02, "parking": {},
               "monte_carlo": {"converged_fraction": 1.0, "runs": 2, "steps_per_second": 1e6},
               "tracking": {"closed_rms": 0.02, "closed_rms_noise_free": 3e-4,
                            "open_rms": 1.2, "noise_std": 0.447},
               "codegen": {"skipped": "no compiler"}}
    out = Path("demo")
    report = DemoReport(out, numbers, (out / "plan.png", out / "c" / "tracker.c"),
                        {"total": 1.0}).report()
    assert "files in demo: plan.png, c/tracker.c" in report
