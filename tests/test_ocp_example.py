"""examples/ocp_planar.py: the time-optimal rest-to-rest maneuver of the
planar crane (CasADi Opti + IPOPT on the exported exact inverse) is shorter
than the bisection on the duration of the seed's profile, and both keep
their bounds at every point of a fine grid, checked by servodae's own flat
solution."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ca = pytest.importorskip("casadi", reason="CasADi is not installed (pip install 'servodae[casadi]'); the OCP example needs it")
if not ca.has_nlpsol("ipopt"):
    pytest.skip("this CasADi build has no IPOPT plug-in; the OCP example needs it", allow_module_level=True)

import servodae
from servodae.trajectories import rest_to_rest

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "ocp_planar.py"


@pytest.fixture(scope="module")
def ocp():
    spec = importlib.util.spec_from_file_location("ocp_planar", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # its dataclass looks the module up
    spec.loader.exec_module(mod)
    crane = servodae.models.planar()
    ref = mod.bisection(crane)
    T, c = mod.optimal(crane, ref.duration)
    return mod, crane, ref, T, c


def test_optimal_duration_is_shorter_than_the_bisection(ocp):
    mod, crane, ref, T, c = ocp
    assert T < ref.duration - 0.1  # measured: 1.761 s against 2.256 s
    assert np.max(np.abs(c)) > 1e-3  # the optimum is not the seed's profile


def test_both_maneuvers_keep_their_bounds_on_a_fine_grid(ocp):
    mod, crane, ref, T, c = ocp
    opt = mod.check(crane, mod.path(T, c), points=5000)
    seed = mod.check(crane, rest_to_rest(mod.START, mod.END, 0.0, ref.duration), points=5000)
    for run in (opt, seed):
        assert run is not None and run.within_bounds, run
        assert run.F_t <= mod.F_MAX and run.M_w <= mod.M_MAX and run.cable > 0.0
    assert opt.F_t > 0.95 * mod.F_MAX  # a bound is active at the optimum


def test_the_optimised_path_is_at_rest_at_both_ends(ocp):
    mod, crane, ref, T, c = ocp
    traj = mod.path(T, c)
    jets = traj.jets(np.array([0.0, T]), 4).reshape(2, 5, 2)
    np.testing.assert_allclose(jets[:, 0], [mod.START, mod.END], atol=1e-12)
    # zero to the round-off of a polynomial of degree 18 in monomials, relative to the path's derivatives
    scale = np.max(np.abs(traj.jets(np.linspace(0.0, T, 201), 4).reshape(-1, 5, 2)), axis=(0, 2))
    assert np.all(np.max(np.abs(jets[:, 1:]), axis=(0, 2)) < 1e-10 * scale[1:])


def test_the_bisection_is_tight(ocp):
    """A little shorter, the seed's profile breaks a bound."""
    mod, crane, ref, T, c = ocp
    shorter = mod.check(crane, rest_to_rest(mod.START, mod.END, 0.0, ref.duration - 1e-3))
    assert shorter is None or not shorter.within_bounds
