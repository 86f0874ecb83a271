"""Every form of every catalogue model carries its true index: the label a
reduction stores equals the differentiation index computed from the
derivative array (never a nominal label)."""

from __future__ import annotations

import pytest

import servodae
from servodae.analysis import differentiation_index
from servodae.errors import ModelError
from servodae.models.absorber import absorber_crane
from servodae.models.chain import chain
from servodae.reductions import REDUCTIONS

MODELS = {
    "planar": servodae.models.planar,
    "rotary": servodae.models.rotary,
    "chain2": lambda: chain(2),
    "chain3": lambda: chain(3),
    "absorber": absorber_crane,
}


@pytest.fixture(scope="module")
def problems():
    return {name: make() for name, make in MODELS.items()}


@pytest.mark.parametrize("model", list(MODELS))
@pytest.mark.parametrize("form", list(REDUCTIONS))
def test_stored_index_is_the_differentiation_index(problems, model, form):
    problem = problems[model]
    red = REDUCTIONS[form]
    try:
        red.check(problem)
    except ModelError:
        pytest.skip(f"{form} does not apply to {model}")
    dae = red.build(problem)
    assert differentiation_index(dae, max_index=9) == dae.index, dae.name
