"""The integrator contract, measured on DAEs that do not come from a crane.

Every registered integrator (:data:`servodae.integrators.INTEGRATORS`) runs
on a problem with a closed-form solution, as diffrax's ``test_ode_order``
and scipy's ``test_ivp`` run every method:

* stepping methods: a forced pendulum in Cartesian coordinates, an index-3
  Hessenberg DAE whose positions are *not* fixed by the constraint (so their
  error is a discretization error, unlike the servo forms), with a
  manufactured forcing that makes ``theta(t) = sin t``, ``lambda(t) = 2 + cos t``
  its exact solution; the orders declared for positions, velocities and the
  index-3 variable are fitted over four step sizes;
* algebraic methods: a block-triangular nonlinear system solved exactly.

The measurement is a function (:func:`check_declared_orders`) so that an
integrator registered elsewhere (``test_registered.py``) passes the same one.
"""

from __future__ import annotations

import numpy as np
import pytest

from servodae import DAE, Equation, derivative, symbol
from servodae.formulations import Formulation
from servodae.integrators import INTEGRATORS, get_integrator

x, y, lam = symbol("x_pc"), symbol("y_pc"), symbol("lambda_pc")
F1, F2, grav = symbol("F1_pc"), symbol("F2_pc"), symbol("g_pc")
T_END = 1.2
DTS = (0.05, 0.025, 0.0125, 0.00625)
#: Index-3 variables carry a round-off of about 1e3 eps / h^2: an order-5
#: error meets it below h = 0.03, so order 5 is fitted on larger steps.
DTS_INDEX3_ORDER5 = (0.06, 0.05, 0.04, 0.03)
#: BDF's index-3 variables reach their order only after an initial layer
#: (Brenan, Campbell & Petzold 1989, Thm. 3.2.2): measured after it.
LAYER = 0.5


def exact(t):
    th, thd, thdd = np.sin(t), np.cos(t), -np.sin(t)
    X, Y = np.sin(th), -np.cos(th)
    Xd, Yd = np.cos(th) * thd, np.sin(th) * thd
    Xdd = -np.sin(th) * thd**2 + np.cos(th) * thdd
    Ydd = np.cos(th) * thd**2 + np.sin(th) * thdd
    L = 2.0 + np.cos(t)
    return dict(x=X, y=Y, xd=Xd, yd=Yd, xdd=Xdd, ydd=Ydd, lam=L)


def forced_pendulum(g: float = 9.81) -> Formulation:
    """x'' = -lambda x + F1(t), y'' = -lambda y - g + F2(t), x^2 + y^2 = 1
    (index 3), the forcing manufactured for g = 9.81."""
    eqs = [
        Equation("(p1)", derivative(x, 2) + lam * x - F1, "x"),
        Equation("(p2)", derivative(y, 2) + lam * y + grav - F2, "y"),
        Equation("(p3)", (x**2 + y**2 - 1) / 2, "g"),
    ]
    dae = DAE("forced Cartesian pendulum", (x, y), (lam,), eqs, 3, roles={lam: "multiplier"}, inputs=(F1, F2), params=(grav,))

    def jets(t):
        e = exact(np.asarray(t, dtype=float))
        return np.stack([e["xdd"] + e["lam"] * e["x"], e["ydd"] + e["lam"] * e["y"] + 9.81], axis=1)

    return Formulation.from_dae(dae, params={"g_pc": g}, jets=jets)


@pytest.fixture(scope="module")
def pendulum():
    return forced_pendulum()


def _slope(dts, errs) -> float:
    return float(np.polyfit(np.log(dts), np.log(errs), 1)[0])


STEPPING = [k for k in INTEGRATORS if get_integrator(k).kind == "stepping"]
ALGEBRAIC = [k for k in INTEGRATORS if get_integrator(k).kind == "algebraic"]


def test_registry_is_covered():
    assert set(STEPPING) | set(ALGEBRAIC) == set(INTEGRATORS)
    for k in STEPPING:
        assert set(get_integrator(k).orders) == {"positions", "velocities", "index3"}, k


def _start(t):
    e0 = exact(t[:1])
    return np.array([e0["x"][0], e0["y"][0], e0["xd"][0], e0["yd"][0], e0["lam"][0]])


def measured_orders(integ, pendulum) -> dict[str, float]:
    """The orders of ``integ`` for positions, velocities and the index-3
    variable, fitted over the step sizes for its declared orders."""
    errs = {"positions": [], "velocities": [], "index3": []}
    dts = DTS_INDEX3_ORDER5 if integ.orders["index3"] >= 5 else DTS
    for dt in dts:
        t = np.linspace(0.0, T_END, int(round(T_END / dt)) + 1)
        Y, stats = integ.integrate(pendulum, t, _start(t))
        assert Y.shape == (t.size, 5) and stats.steps == t.size - 1
        e = exact(t)
        late = t >= LAYER
        errs["positions"].append(max(np.max(np.abs(Y[:, 0] - e["x"])), np.max(np.abs(Y[:, 1] - e["y"]))))
        errs["velocities"].append(max(np.max(np.abs(Y[:, 2] - e["xd"])), np.max(np.abs(Y[:, 3] - e["yd"]))))
        errs["index3"].append(np.max(np.abs(Y[late, 4] - e["lam"][late])))
    return {what: _slope(dts, e) for what, e in errs.items()}


def check_declared_orders(integ, pendulum) -> None:
    """The contract: every declared order measured within 0.25."""
    assert set(integ.orders) == {"positions", "velocities", "index3"}, integ
    measured = measured_orders(integ, pendulum)
    for what, declared in integ.orders.items():
        assert measured[what] == pytest.approx(declared, abs=0.25), (integ.name, what, measured)


@pytest.mark.parametrize("key", STEPPING)
def test_declared_orders_on_a_forced_pendulum(pendulum, key):
    check_declared_orders(get_integrator(key), pendulum)


@pytest.mark.parametrize("key", STEPPING)
def test_parameters_are_arguments_of_the_call(pendulum, key):
    """``integrate(..., par=)`` steps the same compiled formulation for
    another parameter set: bit for bit what a formulation bound to those
    values gives, and ``par=None`` is ``form.params``."""
    integ = get_integrator(key)
    t = np.linspace(0.0, 0.6, 25)
    y0 = _start(t)
    other = forced_pendulum(g=5.0)
    assert other.kernels is pendulum.kernels  # one compiled formulation
    Y_bound, _ = integ.integrate(other, t, y0)
    Y_par, _ = integ.integrate(pendulum, t, y0, par=np.array([5.0]))
    Y_default, _ = integ.integrate(pendulum, t, y0)
    Y_own, _ = integ.integrate(pendulum, t, y0, par=pendulum.params)
    assert np.array_equal(Y_par, Y_bound) and np.array_equal(Y_default, Y_own)
    assert not np.array_equal(Y_par, Y_default)
    with pytest.raises(ValueError, match=r"par has shape \(2,\), the formulation forced Cartesian pendulum takes 1 parameters"):
        integ.integrate(pendulum, t, y0, par=np.array([5.0, 1.0]))


@pytest.mark.parametrize("key", ALGEBRAIC)
def test_algebraic_methods_are_exact(key):
    """u^3 + u = sin(t) + 2, then w = u^2 + t (block lower triangular)."""
    u, w, s = symbol("u_bt"), symbol("w_bt"), symbol("s_bt")
    eqs = [Equation("(b1)", u**3 + u - s - 2, "u"), Equation("(b2)", w - u**2 - s, "w")]
    dae = DAE("block-triangular test system", (), (u, w), eqs, 1, inputs=(s,))
    form = Formulation.from_dae(dae, jets=lambda t: np.sin(np.asarray(t, dtype=float))[:, None])
    t = np.linspace(0.0, 3.0, 61)
    Y, _ = get_integrator(key).solve(form, t, np.array([1.0, 0.0]))
    want = np.array([np.real(r[np.argmin(np.abs(np.imag(r)))]) for r in (np.roots([1, 0, 1, -(np.sin(ti) + 2)]) for ti in t)])
    assert np.max(np.abs(Y[:, 0] - want)) < 1e-12
    assert np.max(np.abs(Y[:, 1] - (want**2 + np.sin(t)))) < 1e-12


@pytest.mark.parametrize("key", ALGEBRAIC)
def test_algebraic_parameters_are_arguments_of_the_call(key):
    """u^3 + u = a s + 2: ``solve(..., par=)`` equals the formulation bound to ``a``."""
    u, s, a = symbol("u_bp"), symbol("s_bp"), symbol("a_bp")
    dae = DAE("parametrized test system", (), (u,), [Equation("(a1)", u**3 + u - a * s - 2, "u")], 1, inputs=(s,), params=(a,))
    jets = lambda t: np.sin(np.asarray(t, dtype=float))[:, None]  # noqa: E731
    one, three = (Formulation.from_dae(dae, params={"a_bp": v}, jets=jets) for v in (1.0, 3.0))
    t = np.linspace(0.0, 3.0, 31)
    solver = get_integrator(key)
    Y3, _ = solver.solve(three, t, np.array([1.0]))
    assert np.array_equal(solver.solve(one, t, np.array([1.0]), par=np.array([3.0]))[0], Y3)
    assert np.max(np.abs(Y3[:, 0] ** 3 + Y3[:, 0] - 3.0 * np.sin(t) - 2)) < 1e-12


def test_the_two_kinds_have_their_own_base_and_call():
    """``integrate`` means stepping from a consistent state; the algebraic
    solve, from a Newton start, is ``solve`` on its own base."""
    from servodae.integrators import AlgebraicSolver, Integrator

    for k in STEPPING:
        assert isinstance(get_integrator(k), Integrator) and not hasattr(get_integrator(k), "solve")
    for k in ALGEBRAIC:
        assert isinstance(get_integrator(k), AlgebraicSolver) and not isinstance(get_integrator(k), Integrator)


def test_integrators_refuse_a_wrong_start(pendulum):
    with pytest.raises(ValueError, match="unknowns"):
        get_integrator("be").integrate(pendulum, np.linspace(0, 1, 11), np.zeros(3))


def test_block_solve_of_a_coupled_system_without_block_structure():
    """u^3 + w = g1(t), w^3 + u = g2(t): no label group can be solved alone,
    so the block solve runs Newton on the whole system (the BDF loop with
    no differential components); the manufactured g1, g2 make
    u = 1 + sin(t)/2, w = 2 + cos(t) the solution."""
    u, w, g1, g2 = symbol("u_cs"), symbol("w_cs"), symbol("g1_cs"), symbol("g2_cs")
    eqs = [Equation("(c1)", u**3 + w - g1, "u"), Equation("(c2)", w**3 + u - g2, "w")]
    dae = DAE("coupled test system", (), (u, w), eqs, 1, inputs=(g1, g2))

    def exact_uw(t):
        t = np.asarray(t, dtype=float)
        return 1 + np.sin(t) / 2, 2 + np.cos(t)

    def jets(t):
        U, W = exact_uw(t)
        return np.stack([U**3 + W, W**3 + U], axis=1)

    form = Formulation.from_dae(dae, jets=jets)
    assert form.kernels.module.NBLK == 0
    t = np.linspace(0.0, 3.0, 61)
    Y, _ = get_integrator("block").solve(form, t, np.array([0.9, 2.1]))
    U, W = exact_uw(t)
    assert np.max(np.abs(Y[:, 0] - U)) < 1e-12 and np.max(np.abs(Y[:, 1] - W)) < 1e-12


def test_compiled_loops_refuse_arrays_of_the_wrong_size(pendulum):
    """The kernels take raw pointers: every array is checked before a loop
    or a kernel runs, so a wrong size is an error, not a write out of bounds."""
    mod = pendulum.kernels.module
    n, T = pendulum.n, 4
    info, finfo, st = np.zeros(4, dtype=np.int64), np.zeros(2), np.zeros(3, dtype=np.int64)
    gam, par = np.zeros((T, 2)), pendulum.params
    alpha, hist = np.array([1.0, -1.0]), np.zeros((2, n))
    with pytest.raises(ValueError, match="hist has 6 entries per row; the kernels need 5"):
        mod.bdf_run(alpha, 0.1, np.zeros((2, n + 1)), gam, par, 1e-10, 25, np.empty((T, n)), info, finfo, st)
    with pytest.raises(ValueError, match="Y has 4 columns"):
        mod.bdf_run(alpha, 0.1, hist, gam, par, 1e-10, 25, np.empty((T, n - 1)), info, finfo, st)
    with pytest.raises(ValueError, match="gam must have a row for each of the 4 points"):
        mod.bdf_run(alpha, 0.1, hist, gam[:2], par, 1e-10, 25, np.empty((T, n)), info, finfo, st)
    with pytest.raises(TypeError, match="info must be a writable C-contiguous int64"):
        mod.bdf_run(alpha, 0.1, hist, gam, par, 1e-10, 25, np.empty((T, n)), info.astype(float), finfo, st)
    with pytest.raises(ValueError, match="Jy has shape"):
        mod._resjac(np.zeros(n), np.zeros(4), np.zeros(2), par, np.zeros(n), np.zeros((n, n - 1)), np.zeros((n, 4)))
    r = np.zeros(n)
    mod._resjac(np.zeros(n), np.zeros(4), np.ones(2), par, r, np.zeros((n, n)), np.zeros((n, 4)))
    assert r.tolist() == [0.0, 0.0, -1.0, 9.81 - 1.0, -0.5]  # x' - x_dot, y' - y_dot, (p1), (p2), (p3) at rest at 0
