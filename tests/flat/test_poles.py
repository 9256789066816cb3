"""Desired poles from text (flatctl.flat.parse_poles): literals read exactly, refusals
that name the item.
"""

from __future__ import annotations

import pytest

from flatctl.errors import PoleError
from flatctl.flat import MAX_ITEM_CHARS, MAX_POLES, gains_from_poles, parse_poles


def test_parse_poles_reads_literals():
    assert parse_poles("-1+1j,-1-1j") == [-1 + 1j, -1 - 1j]
    assert parse_poles(" -2 , -1 + 1j, -1 - 1j ,-3e-1") == [-2, -1 + 1j, -1 - 1j, -0.3]
    assert gains_from_poles(parse_poles("-1+1j,-1-1j")) == (2.0, 2.0)


@pytest.mark.parametrize("text, needle", [
    ("-1, abc", "'abc'"),
    ("-1,,-2", "item 1"),
    ("", "item 0"),
    ("__import__('os').system('true')", "not a finite number"),
    ("-1, nan", "'nan'"),
    ("inf", "'inf'"),
    (",".join(["-1"] * (MAX_POLES + 1)), str(MAX_POLES)),
    ("-1," + "1" * (MAX_ITEM_CHARS + 1), str(MAX_ITEM_CHARS)),
])
def test_parse_poles_refuses_with_the_item(text, needle):
    with pytest.raises(PoleError) as info:
        parse_poles(text)
    assert needle in str(info.value)


def test_parse_refuses_non_text():
    with pytest.raises(PoleError, match="expects text"):
        parse_poles([-1, -2])
