"""``--reference FILE``: a bad reference file is one line naming what is wrong."""

import pytest

from _support import EXAMPLES, run_cli

HOVER = str(EXAMPLES / "hovercraft.toml")
POLES = "-1+1j,-1-1j"


@pytest.mark.parametrize("content, fragment", [
    ("{not json", "is not a JSON document (line 1, column 2)"),
    ('{"time": [0, 1]}', "lacks the key(s) ['states', 'inputs']"),
    ('{"system": "unicycle", "time": [0, 1], "states": {"x": [0, 1], "y": [0, 0], '
     '"theta": [0, 0]}, "inputs": {"v": [1, 1], "omega": [0, 0]}}',
     "it is a trajectory of 'unicycle'"),
])
def test_a_bad_reference_file_is_one_line(capsys, tmp_path, content, fragment):
    ref = tmp_path / "ref.json"
    ref.write_text(content)
    status, _, err = run_cli(capsys, "simulate", HOVER, "--law", "tracker", "--poles", POLES,
                             "--reference", ref)
    assert status == 2 and fragment in err and err.count("\n") == 1, err
