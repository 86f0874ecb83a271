"""Property test over random maneuvers of the planar crane (issue 12, "Done
when"): random rest-to-rest maneuvers, random three-phase ``tau0``, random
sampled references and random step sizes.  Every solve either raises a
package error or gives controls that agree with the exact inverse computed
here independently, in closed form from Newton's laws for the load and the
trolley (no DAE, no servodae derivation); never a NaN, never a wrong curve.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import servodae
from servodae import ServoDAEError, from_samples, rest_to_rest

from _strategies import PROPERTY  # noqa: E402

G = servodae.models.GRAVITY
M_T, M = 10.0, 100.0  # trolley and load mass of the planar crane


def closed_form(path, t):
    """Exact inverse of the planar crane along ``path`` (load ``(x, z)``):
    the load is pulled by the rope towards the trolley, ``m (x'', z'' + g) =
    c (s - x, -z)`` with ``c = -m (z'' + g)/z`` (the tension per length), so
    ``s = x - z q``, ``q = x''/(g + z'')``, ``l = sqrt((x - s)^2 + z^2)``, and
    the trolley's ``m_t s'' = F_t + c (x - s)``.  ``s''`` from the quotient rule."""
    d = path.evaluate(t, 4)
    x, z = d[0]
    x1, z1 = d[1]
    a, a1, a2 = d[2, 0], d[3, 0], d[4, 0]
    b, b1, b2 = G + d[2, 1], d[3, 1], d[4, 1]
    q = a / b
    q1 = (a1 * b - a * b1) / b**2
    q2 = (a2 * b - a * b2) / b**2 - 2 * b1 * (a1 * b - a * b1) / b**3
    s = x - z * q
    s2 = a - (d[2, 1] * q + 2 * z1 * q1 + z * q2)
    c = -M * b / z
    return {"s": s, "l": np.hypot(x - s, z), "F_t": M_T * s2 - c * (x - s), "cable": b}


#: Outcomes of the property tests above the share test (a property test
#: that passes by refusing every case proves nothing).
OUTCOMES: dict = {"solved": 0, "refused": 0}


def _outcome(crane, method, dt, exact_path, tol):
    """Solve; a package error is a valid outcome, anything else must match."""
    try:
        sol = servodae.solve(crane, method, dt=dt)
    except ServoDAEError:
        OUTCOMES["refused"] += 1
        return "refused"
    OUTCOMES["solved"] += 1
    ref = closed_form(exact_path, sol.t)
    assert np.all(ref["cable"] > 0), "a maneuver with a slack cable was solved"
    F_t = sol["F_t"]
    assert np.all(np.isfinite(F_t)) and np.all(np.isfinite(sol["M_w"]))
    peak = np.abs(ref["F_t"]).max()
    assert np.abs(F_t - ref["F_t"]).max() <= tol * peak + 1e-6, (method, dt)
    assert np.abs(sol["l"] - ref["l"]).max() <= tol * np.abs(ref["l"]).max() + 1e-9
    return "solved"


# The start is fixed: it steers the pivoting of the derivation, so each new
# start would derive and compile the formulations again (the ends and
# durations are free: the cached kernels serve them all).
START = (0.0, -4.0)
maneuver = dict(
    dx=st.floats(-8, 8),
    dz=st.floats(-8, 3.5),
    tf=st.floats(0.5, 6),
)


def _planar(dx, dz, tf):
    return servodae.models.planar(start=START, end=(START[0] + dx, START[1] + dz), tf=tf)


@PROPERTY
@given(**maneuver, method=st.sampled_from(["flat", "be-redundant", "radau"]), steps=st.integers(200, 2000))
def test_rest_to_rest_maneuvers(dx, dz, tf, method, steps):
    crane = _planar(dx, dz, tf)
    dt = tf / steps
    # exact for flat; backward Euler's error is first order in dt, Radau's higher
    tol = 1e-7 if method == "flat" else 50 * dt / tf
    _outcome(crane, method, dt, crane.reference, tol)


@PROPERTY
@given(**maneuver, fraction=st.floats(-4, np.log10(0.5)), steps=st.integers(20, 2000))
def test_three_phase_tau0(dx, dz, tf, fraction, steps):
    base = _planar(dx, dz, tf)
    start, end = base.reference(0.0), base.reference(tf)
    gamma = rest_to_rest(start, end, 0.0, tf, "three_phase", tau0=10**fraction * tf)
    crane = base.with_reference(gamma)
    dense = np.linspace(0.0, tf, 20001)
    outcome = _outcome(crane, "flat", tf / steps, gamma, 1e-7)
    if np.min(closed_form(gamma, dense)["cable"]) <= 0:
        assert outcome == "refused"  # a slack cable anywhere, at any dt


@settings(PROPERTY, max_examples=6)
@given(**maneuver, count=st.integers(200, 6000), noise=st.sampled_from([0.0, 1e-9, 1e-6, 1e-3]))
def test_sampled_references(dx, dz, tf, count, noise):
    base = _planar(dx, dz, tf)
    t = np.linspace(0.0, tf, count)
    y = base.reference(t).T + noise * np.random.default_rng(count).standard_normal((count, 2))
    try:
        path = from_samples(t, y)
    except ServoDAEError:
        return
    crane = base.with_reference(path)
    # each derivative within 1 % of its peak: the trolley force within a few %
    _outcome(crane, "flat", tf / 400, base.reference, 5e-2)


def test_a_share_of_the_maneuvers_solves():
    """Runs after the property tests of this module (pytest keeps the file's
    order): at least a third of their cases solved and matched the closed
    form, so they did not pass by refusing."""
    total = OUTCOMES["solved"] + OUTCOMES["refused"]
    if total < 10:
        pytest.skip("the property tests of this module did not run before this one")
    assert OUTCOMES["solved"] >= total / 3, OUTCOMES
