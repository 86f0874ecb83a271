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


# -- the double-pendulum crane (index 7): a mixed realization ------------------------------------
@pytest.fixture(scope="module")
def double_pendulum():
    return servodae.models.double_pendulum_crane()


@pytest.mark.slow  # 13 s on an empty cache; tests/reductions/test_generic_structure.py finds index 7 for L2 = 1.5 in the suite
def test_double_pendulum_index_seven_found_and_reduced(double_pendulum):
    """Three rounds of minimal extension, each form with its true index; the
    projection form of a mixed realization loses more than two levels
    (``C M^-1 B^T`` has rank 1: 7 -> 3), and says so."""
    forms = servodae.reductions.servo_forms(double_pendulum)
    assert [f.index for f in forms] == [7, 5, 3, 1]
    assert differentiation_index(double_pendulum, max_index=9) == 7
    for name in ("minimal", "projection", "minimal-index5", "index5", "flat"):  # every form that applies
        dae = REDUCTIONS[name].build(double_pendulum)
        assert differentiation_index(dae, max_index=9) == dae.index, (name, dae.name)
    assert REDUCTIONS["minimal"].build(double_pendulum).index == 3
    assert REDUCTIONS["projection"].build(double_pendulum).index == 3
    for name in ("redundant", "extended", "hessenberg"):  # crane forms: refused for a servo problem
        with pytest.raises(ModelError):
            REDUCTIONS[name].check(double_pendulum)
