"""The compiled loops in C (``servodae.codegen.runtime``) against their Numba
twins (``servodae.codegen.loops``): the same numbers bit for bit, on crane
and servo problems, every loop (BDF, Radau IIA, the flat block solve, the
pointwise outputs, the polynomial jets), and on the failures the loops
report (Newton failing, a condition failing after a step), with the same
status, step, equation and residual norm.

Each backend runs in its own interpreter (the loops are chosen when a
kernel module is loaded); the kernels are the same C twins in both.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from servodae.codegen import cbuild

pytestmark = pytest.mark.skipif(cbuild.c_compiler() is None, reason="no C compiler: the loops are Numba's")

SCRIPT = textwrap.dedent(
    """
    import sys, warnings
    import numpy as np
    import servodae
    from servodae import models
    from servodae.formulations import formulation
    from servodae.solving import METHOD_SPECS

    warnings.simplefilter("ignore")
    out = {}
    cases = [
        ("rotary", "be-redundant", 0.02),
        ("planar", "bdf3", 0.05),
        ("planar", "radau", 0.1),
        ("rotary", "flat", 0.05),
        ("chain", "be-minimal", 0.05),
        ("chain", "radau-minimal", 0.1),
        ("absorber", "bdf2", 0.05),
    ]
    for model, method, dt in cases:
        sol = servodae.solve(models.get(model), method, dt=dt)
        for k in sol.columns():
            out[f"{model}/{method}/{k}"] = np.asarray(sol[k], dtype=float)
        if sol.stats is not None:
            out[f"{model}/{method}/newton"] = np.array([sol.stats.newton_iterations, sol.stats.steps])

    # failures reported by the loops themselves (no checks before them)
    crane = models.planar()
    f = formulation(crane, METHOD_SPECS["be-redundant"].form)
    t = np.linspace(0.0, 1.0, 101)
    from servodae.reference import exact_reference
    y0 = f.y_from_state(exact_reference(crane).state(0.0))
    bad = models.planar(start=(0, -1), end=(0, -9), tf=1)  # the cable turns slack at t = 0.09 s
    gam = f.jets(t)
    gam_bad = formulation(bad, METHOD_SPECS["be-redundant"].form).jets(t)
    mod = f.kernels.module
    for name, g, maxit, tol in (("slack", gam_bad, 25, 1e-10), ("newton", gam, 1, 1e-14)):
        Y = np.zeros((100, f.n)); info = np.zeros(4, dtype=np.int64); finfo = np.zeros(2); st = np.zeros(3, dtype=np.int64)
        mod.bdf_run(np.array([1.0, -1.0]), 0.01, np.array([y0, y0]), g[1:], f.params, tol, maxit, Y, info, finfo, st)
        out[f"fail/{name}/bdf"] = np.r_[info, finfo, st, Y[: info[1]].ravel()]
        Y = np.zeros((100, f.n)); info[:] = 0; finfo[:] = 0; st[:] = 0
        g3 = np.repeat(g[1:], 3, axis=0)
        mod.radau_run(0.01, y0, g3, f.params, np.eye(3) * 2.0, np.zeros(3), tol, maxit, Y, info, finfo, st)
        out[f"fail/{name}/radau"] = np.r_[info, finfo, st, Y[: info[1]].ravel()]

    # the polynomial jets
    ref = models.rotary().reference
    tt = np.random.default_rng(3).uniform(ref.t0, ref.tf, 5000)
    out["jets"] = ref.jets(np.r_[ref.t0, tt, ref.tf], 4)
    from servodae.codegen.kernels import _LOADED
    out["loops"] = np.array([sorted({k.module._LOOPS for k in _LOADED.values()}) == [EXPECT]])
    out["numba imported"] = np.array(["numba" in sys.modules])
    np.savez(sys.argv[1], **out)
    """
)


def _run(tmp_path, loops: str) -> dict:
    target = tmp_path / f"{loops}.npz"
    env = dict(os.environ, SERVODAE_LOOPS=loops)
    script = SCRIPT.replace("EXPECT", repr("C" if loops == "c" else "Numba"))
    res = subprocess.run([sys.executable, "-c", script, str(target)], capture_output=True, text=True, env=env, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    with np.load(target) as z:
        return dict(z)


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    d = tmp_path_factory.mktemp("runtime")
    return _run(d, "c"), _run(d, "numba")


def test_the_c_loops_are_used_and_numba_is_never_imported(both):
    c, _ = both
    assert c["loops"].all()
    assert not c["numba imported"].any()


def test_the_c_and_numba_loops_give_the_same_numbers_bit_for_bit(both):
    c, nb = both
    assert nb["loops"].all() and nb["numba imported"].all()
    keys = sorted(k for k in c if k not in ("loops", "numba imported"))
    assert keys == sorted(k for k in nb if k not in ("loops", "numba imported"))
    assert len([k for k in keys if k.endswith("/newton")]) == 6  # every time-stepping case ran
    different = [k for k in keys if not np.array_equal(c[k], nb[k], equal_nan=True)]
    assert not different, [(k, float(np.nanmax(np.abs(c[k] - nb[k])))) for k in different[:5]]


def test_the_failures_are_reported_alike(both):
    c, _ = both
    slack, newton = c["fail/slack/bdf"], c["fail/newton/bdf"]
    assert slack[0] == 2 and slack[1] < 20  # a condition fails after a step, before t = 0.2 s
    assert newton[0] == 1 and newton[1] == 0 and newton[5] > 1e-14  # Newton stops at step 0: one iteration is not enough
    assert c["fail/newton/radau"][0] == 1
