"""What code generation returns: the verification report's JSON is valid whatever it
holds (no inf or nan tokens).
"""

from __future__ import annotations

import json
import math

import flatctl.codegen as codegen


def test_verify_report_json_is_always_valid():
    rep = codegen.VerifyReport("t", ("law",), 0.0, 0.0, 0.0, 1, 1, "cc", (), False,
                               {"python": [-math.inf, math.nan]}, ("x",))
    text = json.dumps(rep.to_json(), allow_nan=False)
    assert json.loads(text)["worst_input"]["python"] == ["-inf", "nan"]
