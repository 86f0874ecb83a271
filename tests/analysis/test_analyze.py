"""The text summary of ``servodae analyze``."""

from __future__ import annotations

import pytest

from servodae.analysis import analyze


@pytest.mark.parametrize("crane_name", ["planar", "rotary"])
def test_analyze_summary(crane_name, request):
    text = analyze(request.getfixturevalue(crane_name))
    assert "(2a)-(2c): 5" in text and "(25a)-(25c): 3" in text and "(13a)-(13d): 1" in text
    assert "mixed orthogonal-tangential realization: rank P = 1" in text
    assert "Assumption 1 holds" in text and "worst cond(P̄)" in text
