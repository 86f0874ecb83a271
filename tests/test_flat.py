"""The flat reference (13): block solve, threaded chunks, arbitrary times."""

import numpy as np
import pytest

import servodae
from servodae import models
from servodae.codegen.kernels import block_triangular


@pytest.mark.parametrize("name", ["planar", "rotary"])
def test_flat_form_is_block_triangular_with_one_nonlinear_block(name):
    crane = models.get(name)
    dae = servodae.flat_form(crane)
    blocks = block_triangular(dae)
    labels = [{dae.equations[i].label for i in rows} for rows, _ in blocks]
    assert labels == [{"(13b)"}, {"(13c)"}, {"(13d)"}, {"(13a)"}]  # h_bar, then p_hat, p_tilde, u
    solved = [dae.z[j] for _, cols in blocks for j in cols]
    assert sorted(map(str, solved)) == sorted(map(str, dae.z))


@pytest.mark.parametrize("name", ["planar", "rotary"])
def test_threaded_chunks_equal_the_sequential_continuation(name):
    crane = models.get(name)
    flat = servodae.FlatReference(crane)
    t = np.linspace(crane.reference.t0, crane.reference.tf, 200_001)  # long enough for chunks
    _, Y, gam = flat.solve(t)
    seq = np.empty_like(Y)
    info, finfo, stats = np.zeros(4, dtype=np.int64), np.zeros(2), np.zeros(3, dtype=np.int64)
    flat.form.kernels.module.block_run(t, gam, crane.param_values(), flat._guess(), 1e-10, 30, seq, info, finfo, stats)
    assert info[0] == 0
    np.testing.assert_allclose(Y, seq, rtol=1e-11, atol=1e-11)


def test_unsorted_and_repeated_times_give_the_same_values():
    crane = models.planar()
    flat = servodae.FlatReference(crane)
    t = np.array([2.0, 1.5, 0.0, 1.5, 3.0, 0.3])
    out = flat(t)
    assert out["F_t"][1] == pytest.approx(6.87007, abs=1e-5)
    assert out["F_t"][3] == out["F_t"][1]
    assert out["M_w"][2] == pytest.approx(-98.1, abs=1e-9) and out["M_w"][4] == pytest.approx(-98.1, abs=1e-9)
    dense = flat(np.linspace(0, 3, 3001))
    assert out["M_w"][0] == pytest.approx(dense["M_w"][2000], abs=1e-9)
