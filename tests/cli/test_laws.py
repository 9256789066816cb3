"""``--law`` for model files: the registry of the laws a file can build, the default, the
gains each law needs, and options of another law refused.
"""

import json

from flatctl.cli import LAWS

from _support import EXAMPLES, run_cli

HOVER = str(EXAMPLES / "hovercraft.toml")
POLES = "-1+1j,-1-1j"


def test_the_registry_lists_the_laws_a_file_can_build():
    assert list(LAWS) == ["lyapunov", "tracker", "lqr", "mpc"]
    assert not LAWS["lyapunov"].tracks and LAWS["tracker"].tracks
    assert LAWS["tracker"].options == {"poles", "kp", "kd", "limit", "v_min"}
    assert LAWS["lqr"].tracks and LAWS["lqr"].options == {"Q", "R"}
    assert LAWS["mpc"].tracks and LAWS["mpc"].options == {"Q", "R", "horizon", "iterations",
                                                          "max_iterations", "fixed_iterations"}


def test_options_of_another_law_are_refused(capsys):
    status, _, err = run_cli(capsys, "simulate", HOVER, "--law", "lqr", "--horizon", "10")
    assert status == 2 and "--horizon" in err
    status, _, err = run_cli(capsys, "simulate", HOVER, "--law", "tracker", "--Q", "1")
    assert status == 2 and "--Q" in err


def test_the_law_default_and_the_gains_each_law_needs(capsys):
    status, _, err = run_cli(capsys, "simulate", HOVER, "--x0", "1,0,0,0")
    assert status == 2 and "choose --law lyapunov or --law tracker" in err
    status, _, err = run_cli(capsys, "simulate", HOVER, "--law", "tracker")
    assert status == 2 and "--law tracker needs gains: --poles" in err
    status, _, err = run_cli(capsys, "simulate", HOVER, "--law", "tracker", "--poles", POLES,
                             "--v-min", "0.01")
    assert status == 2 and "J of 'hovercraft' is regular (det J = m**(-2))" in err
    status, _, err = run_cli(capsys, "simulate", HOVER, "--law", "tracker", "--poles", POLES,
                             "--limit", "Fz=1")
    assert status == 2 and "'Fz' is not an input of 'hovercraft'" in err
    status, _, err = run_cli(capsys, "simulate", HOVER, "--law", "tracker", "--kp", "2,3,4",
                             "--kd", "2")
    assert status == 2 and "one per output ['x', 'y'] (2); got 3" in err


ORDER_ONE = '''
name = "drift"
states = ["p"]
inputs = ["u"]
[flatness]
outputs = ["p"]
[plan]
x0 = [0]
xf = [1]
bounds = {u = [-1, 1]}
N = 20
'''


def test_outputs_of_order_one_take_poles_not_kp_kd(capsys, tmp_path):
    model = tmp_path / "drift.toml"
    model.write_text(ORDER_ONE + "[dynamics]\np = \"u\"\n")
    status, _, err = run_cli(capsys, "simulate", model, "--kp", "2", "--kd", "1")
    assert status == 2 and "orders [1]" in err and "--poles" in err
    status, out, err = run_cli(capsys, "simulate", model, "--poles", "-3", "--json")
    assert status == 0, err
    assert json.loads(out)["converged"] is True
