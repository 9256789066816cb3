"""The JSON sidecar beside generated C: the law, its parameters, entry points, hashes."""

from __future__ import annotations

import json

import flatctl.codegen as codegen


def test_sidecar_names_the_law_and_parameters(generated):
    directory, made = generated
    data = json.loads((directory / "tracker.json").read_text())
    assert data["format"] == codegen.SIDECAR_FORMAT and data["name"] == "tracker"
    assert data["controller"] == made["tracker"].to_spec()
    assert [e["function"] for e in data["entry_points"]] == ["tracker", "tracker_step"]
    assert set(data["sha256"]) == {"tracker.c", "tracker.h", "tracker_test.c"}
    assert data["precision"] == "double" and data["shift_pairs"] == [["x", "x_d"], ["y", "y_d"]]
    assert [e["init_from_ref"] for e in data["entry_points"]] == [False, True]
