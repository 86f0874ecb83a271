"""The status codes of the compiled loops come from one table,
:class:`servodae.errors.Status`, and their messages from its
:data:`~servodae.errors.MESSAGES`, decoded in one place
(:func:`servodae.integrators.base.check_status`)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from servodae import DAE, Equation, symbol
from servodae.codegen import runtime
from servodae.errors import MESSAGES, Status
from servodae.formulations import Formulation
from servodae.integrators import BackwardEuler, BlockSolve, IntegrationFailure

CODEGEN = Path(runtime.__file__).parent
FIELDS = dict(what="BDF2 on a test DAE", t=1.25, equation="(t1)[u]", residual=0.5, condition="rope length l", remedy="shorten the path")


def test_every_code_the_loops_write_is_a_status_member():
    """No number in the loop runtime: the C loops name ``STATUS_<NAME>``
    (defined from Status when runtime.c is compiled) and write the four
    failures."""
    c = (CODEGEN / "runtime.c").read_text()
    assert not re.search(r"info\[0\] = \d", c)
    args = re.findall(r"newton_status\(info, finfo, ([^,]+),", c)
    assert len(args) == 6 and not any(re.search(r"\d", a) for a in args), args
    c_codes = set(re.findall(r"\bSTATUS_([A-Z_]+)\b", c))
    assert c_codes <= {s.name for s in Status}
    assert c_codes - {"SUCCESS"} == {"NEWTON_FAILED", "CONDITION_FAILED", "SINGULAR", "NONFINITE"}
    defines = runtime.source()
    for s in Status:
        assert f"#define STATUS_{s.name} {int(s)}\n" in defines
    assert not (CODEGEN / "loops.py").exists()  # one loop runtime (issue 21, item 3)


def test_the_cache_names_carry_the_codes():
    """The compiled runtime is named by the SHA-256 of a text that holds
    the codes, so a change of Status compiles it again."""
    assert runtime.source().startswith("/* generated from servodae.errors.Status */\n" + runtime.status_defines())


def test_every_status_has_a_message():
    assert set(MESSAGES) == set(Status)
    for s in Status:
        text = s.message(**FIELDS)
        assert text and "{" not in text and "\n" not in text, s
        if s is not Status.SUCCESS:
            assert text.startswith("BDF2 on a test DAE: ") and ("1.25 s" in text), s


def _algebraic(name, residual, guess_free=False):
    u, s = symbol(f"u_{name}"), symbol(f"s_{name}")
    dae = DAE(f"{name} test system", (), (u,), [Equation("(t1)", residual(u, s), "u")], 1, inputs=(s,))
    return Formulation.from_dae(dae, jets=lambda t: (1.0 + np.asarray(t, dtype=float))[:, None])


def test_a_singular_jacobian_gives_the_status_message(monkeypatch):
    """u^2 = 1 + t from u = 0: the Newton matrix 2u is zero at the start."""
    form = _algebraic("sg", lambda u, s: u**2 - s)
    t = np.linspace(0.0, 1.0, 5)
    with pytest.raises(IntegrationFailure) as e:
        BlockSolve().solve(form, t, np.array([0.0]))
    eq = form.equation_name(0)
    assert e.value.status is Status.SINGULAR and e.value.time == 0.0 and e.value.equation == eq
    assert str(e.value) == Status.SINGULAR.message(what=f"block solve of {form.name}", t=0.0, equation=eq)
    assert str(e.value).startswith("block solve of sg test system: singular Newton matrix at t = 0 s (largest residual in ")
    # the message is the table's, not a copy of it
    monkeypatch.setitem(MESSAGES, Status.SINGULAR, "from the table: t = {t:g} s, {equation}")
    with pytest.raises(IntegrationFailure, match=r"^block solve of sg test system: from the table: t = 0 s, "):
        BlockSolve().solve(form, t, np.array([0.0]))


def test_a_newton_failure_in_a_time_step_gives_the_status_message(monkeypatch):
    """Backward Euler with one Newton iteration on a nonlinear DAE
    (u' = v, v^3 + v = s): the first step does not converge."""
    u, v, s = symbol("u_nf"), symbol("v_nf"), symbol("s_nf")
    from servodae import derivative

    eqs = [Equation("(n1)", derivative(u, 1) - v, "u"), Equation("(n2)", v**3 + v - s, "v")]
    dae = DAE("Newton test DAE", (u,), (v,), eqs, 1, inputs=(s,))
    form = Formulation.from_dae(dae, jets=lambda t: (2.0 + 50.0 * np.asarray(t, dtype=float))[:, None])
    be = BackwardEuler()
    be.maxit, be.tol = 1, 1e-14
    t = np.linspace(0.0, 1.0, 11)
    with pytest.raises(IntegrationFailure) as e:
        be.integrate(form, t, np.array([0.0, 0.0, 1.0]))
    f = e.value
    assert f.status is Status.NEWTON_FAILED and f.time == 0.1
    residual = float(re.search(r"\(residual ([^,]+),", str(f)).group(1))
    assert str(f) == Status.NEWTON_FAILED.message(what=f"backward Euler on {form.name}", t=0.1, equation=f.equation, residual=residual)
    monkeypatch.setitem(MESSAGES, Status.NEWTON_FAILED, "from the table at t = {t:g} s")
    with pytest.raises(IntegrationFailure, match=r"^backward Euler on Newton test DAE: from the table at t = 0.1 s$"):
        be.integrate(form, t, np.array([0.0, 0.0, 1.0]))


def test_an_unknown_code_is_one_clear_line():
    from servodae.integrators import check_status

    form = _algebraic("uc", lambda u, s: u - s)
    with pytest.raises(RuntimeError, match=r"^solve: the compiled loop returned status 9, not a member of servodae.errors.Status$"):
        check_status(form, np.array([9, 0, 0, 0]), np.zeros(2), np.zeros(1), "solve")
