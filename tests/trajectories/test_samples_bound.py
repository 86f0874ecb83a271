"""Sampled references: derivatives with a stated error bound, or a refusal
(issue 12, item 1).  Interpolating splines through 3001..30001 exact samples
of the planar crane's poly9 path gave flat trolley forces wrong by 18 N to
1.1e5 N (max |F_t| = 509 N)."""

from __future__ import annotations

import numpy as np
import pytest

import servodae
from servodae import TrajectorySmoothnessError, from_samples
from servodae.reference import FlatReference

TIMES = np.linspace(0.0, 3.0, 1501)


@pytest.fixture(scope="module")
def crane():
    return servodae.models.planar()


@pytest.fixture(scope="module")
def exact(crane):
    return FlatReference(crane)(TIMES)


@pytest.mark.parametrize("count, noise", [(3001, 0.0), (30001, 0.0), (3001, 1e-7), (3001, 1e-3)])
def test_sampled_poly9_path_gives_the_flat_force_or_a_refusal(crane, exact, count, noise):
    """Either the flat F_t is within 1 % of its peak of the exact one (each
    derivative is accepted within rtol = 1 % of its peak) and the stated
    bounds hold, or a refusal that states the bound."""
    t = np.linspace(0.0, 3.0, count)
    y = crane.reference(t).T + noise * np.random.default_rng(count).standard_normal((count, 2))
    try:
        path = from_samples(t, y)
    except TrajectorySmoothnessError as err:
        assert noise > 0, "exact dense samples must be accepted"
        assert "known only to within" in str(err) and "allowed" in str(err)
        return
    true = np.abs(path.evaluate(TIMES, 4) - crane.reference.evaluate(TIMES, 4)).max(axis=2)
    assert np.all(true <= path.error_bound), (true, path.error_bound)
    F_t = FlatReference(crane.with_reference(path))(TIMES)["F_t"]
    peak = np.abs(exact["F_t"]).max()
    assert np.abs(F_t - exact["F_t"]).max() <= 1e-2 * peak
    if noise == 0:
        assert np.abs(F_t - exact["F_t"]).max() <= 1e-5 * peak  # measured 1.2e-3 N of 509 N


def test_bound_holds_on_smooth_paths_and_noise_is_refused():
    t = np.linspace(0.0, 3.0, 161)
    tt = np.linspace(0.0, 3.0, 3001)
    path = from_samples(t, np.c_[np.sin(2 * t), np.exp(-t)])
    exact = np.array([[2**j * np.sin(2 * tt + j * np.pi / 2), (-1) ** j * np.exp(-tt)] for j in range(5)])
    assert np.all(np.abs(path.evaluate(tt, 4) - exact).max(axis=2) <= path.error_bound)
    noisy = np.sin(2 * t) + 1e-6 * np.random.default_rng(3).standard_normal(t.size)
    with pytest.raises(TrajectorySmoothnessError, match=r"4th derivative of component 0 is known only to within"):
        from_samples(t, noisy)
    path = from_samples(t, noisy, rtol=1.0)  # a looser tolerance accepts it, with its bound
    assert np.all(np.abs(path.evaluate(tt, 4)[:, 0] - exact[:, 0]).max(axis=1) <= path.error_bound[:, 0])


def test_the_bound_is_carried_to_the_controls_and_refuses_by_them():
    """A derivative known to 1 % of its peak may give controls off by far
    more: the bound is carried through the exact inverse and checked in the
    controls' units (the rotary crane's path from 40001 exact samples gave
    M_b off by 11 % of its peak at t = 20 s, accepted without a word)."""
    from servodae.analysis.bounds import control_bounds

    rotary = servodae.models.rotary()
    grid = np.linspace(0.0, 20.0, 2001)
    exact_u = FlatReference(rotary)(grid)
    t = np.linspace(0.0, 20.0, 4001)
    sampled = rotary.with_reference(from_samples(t, rotary.reference(t).T))
    bounds = control_bounds(sampled)
    got = FlatReference(sampled)(grid)
    for name, (bound, _, peak) in bounds.items():
        assert np.abs(got[name] - exact_u[name]).max() <= bound  # the stated bound holds
        assert bound <= 1e-2 * peak  # and is within rtol: accepted
    servodae.solve(sampled, "flat", dt=0.1)
    t = np.linspace(0.0, 20.0, 8001)
    denser = rotary.with_reference(from_samples(t, rotary.reference(t).T))
    with pytest.raises(TrajectorySmoothnessError, match=r"determine M_b only to within .* N m .*rtol = 0.01 of its peak"):
        servodae.solve(denser, "flat", dt=0.1)
