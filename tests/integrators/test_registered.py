"""An integrator added from outside the package, as a user would add one.

3-stage Lobatto IIIC, given by its Butcher tableau only (a subclass of
:class:`servodae.integrators.rk.RungeKutta`, stepped by the compiled
Runge-Kutta loop) and registered by :func:`servodae.integrators.register`:
it appears in the method table, runs through :func:`servodae.solve` and the
CLI, and passes the contract test with its declared orders.

Its orders on index-3 Hessenberg DAEs, ``2s - 2``, ``s - 1``, ``s - 2`` for
positions, velocities and the index-3 variables (Hairer, Lubich & Roche,
LNM 1409, 1989; Jay, 1993), are 4, 2, 1 for ``s = 3``; measured on the
forced pendulum (step sizes 0.05 ... 0.00625): 4.00, 2.00, 1.01.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from test_contract import check_declared_orders, forced_pendulum

import servodae
from servodae import models
from servodae.integrators import INTEGRATORS, get_integrator, register
from servodae.integrators.rk import RungeKutta
from servodae.reductions import REDUCTIONS

#: The integrator, as a user writes it: the tableau, a name and the orders.
PLUGIN = textwrap.dedent(
    '''
    import numpy as np
    from servodae.integrators import register
    from servodae.integrators.rk import RungeKutta


    class LobattoIIIC(RungeKutta):
        """3-stage Lobatto IIIC (order 4 for ODEs), stiffly accurate."""

        name = "Lobatto IIIC"
        A = np.array([[1 / 6, -1 / 3, 1 / 6], [1 / 6, 5 / 12, -1 / 12], [1 / 6, 2 / 3, 1 / 6]])
        c = np.array([0.0, 0.5, 1.0])
        orders = {"positions": 4, "velocities": 2, "index3": 1}


    register("lobatto3c", LobattoIIIC, methods={"minimal": "lobatto3c-minimal"})
    '''
)


@pytest.fixture
def lobatto():
    """``PLUGIN`` run in this process; the registries restored afterwards."""
    before, methods = dict(INTEGRATORS), dict(REDUCTIONS["minimal"].methods)
    namespace: dict = {}
    exec(compile(PLUGIN, "lobatto_plugin.py", "exec"), namespace)
    yield namespace["LobattoIIIC"]
    INTEGRATORS.clear()
    INTEGRATORS.update(before)
    REDUCTIONS["minimal"].methods.clear()
    REDUCTIONS["minimal"].methods.update(methods)


def test_it_appears_in_the_method_table(lobatto):
    spec = servodae.METHOD_SPECS["lobatto3c-minimal"]
    assert (spec.integrator, spec.form) == ("lobatto3c", "minimal")
    assert spec.description.startswith("Lobatto IIIC on the index-3 form (21a)-(21e) in minimal coordinates; orders 4/2/1")
    assert isinstance(get_integrator("lobatto3c"), lobatto)


def test_it_passes_the_contract_with_its_declared_orders(lobatto):
    check_declared_orders(get_integrator("lobatto3c"), forced_pendulum())


def test_it_runs_through_solve(lobatto):
    """The two-mass chain (index 5, reduced to index 3 in minimal
    coordinates) against its exact inverse (REF): the control F of order 1
    and the velocity x1_dot of order 2 as on the pendulum, fitted over four
    step sizes (measured: 0.95 and 1.94)."""
    chain = models.get("chain2")
    dts = (0.1, 0.05, 0.025, 0.0125)
    errs = [servodae.solve(chain, "lobatto3c-minimal", dt=dt).errors(["F", "x1_dot"]) for dt in dts]
    for name, declared in (("F", 1), ("x1_dot", 2)):
        e = [x[name] for x in errs]
        assert float(np.polyfit(np.log(dts), np.log(e), 1)[0]) == pytest.approx(declared, abs=0.25), (name, e)


def test_it_runs_through_the_cli(tmp_path):
    """``servodae solve chain2 --method lobatto3c-minimal`` in a process that
    imports the plugin first (``main`` is the command's entry point)."""
    (tmp_path / "lobatto_plugin.py").write_text(PLUGIN)
    launcher = "import sys, lobatto_plugin; from servodae.cli.main import main; raise SystemExit(main(sys.argv[1:]))"
    env = dict(os.environ, PYTHONPATH=str(tmp_path), SERVODAE_PLANS="0")
    args = ["solve", "chain2", "--method", "lobatto3c-minimal", "--dt", "0.05"]
    res = subprocess.run([sys.executable, "-c", launcher, *args], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "method lobatto3c-minimal: Lobatto IIIC on the index-3 form (21a)-(21e)" in res.stdout, res.stdout
    assert "100 steps" in res.stdout, res.stdout
    without = subprocess.run([sys.executable, "-m", "servodae", *args], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    assert without.returncode == 2 and "unknown method 'lobatto3c-minimal'" in without.stderr


def test_register_refuses_what_it_cannot_keep(lobatto):
    with pytest.raises(ValueError, match="integrator 'lobatto3c' is registered already"):
        register("lobatto3c", lobatto)
    with pytest.raises(ValueError, match="the method name 'radau-minimal' is taken"):
        register("lobatto-b", lobatto, methods={"minimal": "radau-minimal"})
    with pytest.raises(ValueError, match="unknown reduction 'nope'"):
        register("lobatto-c", lobatto, methods={"nope": "x"})
    assert "lobatto-b" not in INTEGRATORS and "lobatto-c" not in INTEGRATORS


def test_a_tableau_the_loop_cannot_step_is_refused_when_the_class_is_defined():
    with pytest.raises(ValueError, match=r"c\[-1\] = 0.5, not 1; .* stiffly accurate"):

        class Gauss(RungeKutta):  # noqa: F841 -- not stiffly accurate
            A = np.array([[0.25, 0.0, 0.0], [0.25, 0.25, 0.0], [0.25, 0.0, 0.25]])
            c = np.array([0.25, 0.5, 0.5])

    with pytest.raises(ValueError, match=r"the compiled loop takes 3 stages"):

        class Radau2(RungeKutta):  # noqa: F841 -- two stages
            A = np.array([[5 / 12, -1 / 12], [3 / 4, 1 / 4]])
            c = np.array([1 / 3, 1.0])
