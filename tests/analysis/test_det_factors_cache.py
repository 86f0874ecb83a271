"""The factors of det H_bar are cached on disk beside the kernels: a second
process runs no SymPy for them, and a damaged entry is derived again
(issue 13, item 5b)."""

from __future__ import annotations

import pytest

import servodae
from servodae.analysis import assumption1
from servodae.analysis.assumption1 import det_factors


def _factors_path_of(crane):
    from servodae.analysis.assumption1 import _factors_key, _factors_path

    return _factors_path(_factors_key(crane))


@pytest.fixture()
def fresh(monkeypatch, tmp_path):
    """An empty kernel cache and no factors in the process."""
    monkeypatch.setenv("SERVODAE_CACHE", str(tmp_path))
    monkeypatch.setattr(assumption1, "_FACTORS", {})
    return tmp_path


def _no_sympy(*_args, **_kwargs):
    raise AssertionError("det H_bar was derived again")


@pytest.mark.parametrize("model", ["planar", "rotary"])
def test_factors_come_from_disk_without_sympy(fresh, monkeypatch, model):
    crane = servodae.models.get(model)
    derived = det_factors(crane)
    path = _factors_path_of(crane)
    assert path.parent == fresh and path.exists()
    monkeypatch.setattr(assumption1, "_FACTORS", {})  # a new process
    monkeypatch.setattr(assumption1, "_derive_factors", _no_sympy)
    loaded = det_factors(crane)
    assert loaded == derived and [f.text for f in loaded] == [f.text for f in derived]
    # the loaded expressions are in the crane's own symbols
    syms = set(crane.p) | set(crane.gamma_symbols) | set(crane.params)
    assert all(f.expr.free_symbols <= syms for f in loaded)


@pytest.mark.parametrize("damage", [b"", b"garbage", None])
def test_a_damaged_entry_is_derived_again(fresh, monkeypatch, damage):
    crane = servodae.models.planar()
    derived = det_factors(crane)
    path = _factors_path_of(crane)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2] if damage is None else damage)
    monkeypatch.setattr(assumption1, "_FACTORS", {})
    assert det_factors(crane) == derived
    assert path.read_bytes() == data  # rewritten whole
