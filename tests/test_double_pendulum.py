"""The double-pendulum crane (hook and load on two ropes; index 7) solved:
the exact controls drive the load along the path (forward check), and
backward Euler on the index-3 round converges to them with order 1.

Its exact inverse is large (the second hidden constraint has about 1,700
operations, its second derivative 22,000): on an empty kernel cache this
file takes about a minute, mostly compiling that kernel.  The symbolic part
(index 7 found, every form with its true index) is in
``tests/analysis/test_true_index.py``; ``servodae reproduce`` (full) shows
the same case in its "Beyond the paper" section.
"""

from __future__ import annotations

import numpy as np
import pytest

import servodae


@pytest.fixture(scope="module")
def crane():
    return servodae.models.double_pendulum_crane()


def test_exact_controls_drive_the_load_along_the_path(crane):
    exact = servodae.solve(crane, "flat", dt=0.01)
    # at rest at both ends: the static controls F_t = 0, M_w = -r g (m + m_h)
    g, r, m, m_h = (crane.params[servodae.symbol(n)] for n in ("g", "r", "m", "m_h"))
    for k in (0, -1):
        assert abs(exact["F_t"][k]) < 1e-9
        assert exact["M_w"][k] == pytest.approx(-r * g * (m + m_h), rel=1e-9)
    assert np.ptp(exact["phi1"]) > 0.01 and np.ptp(exact["phi2"]) > 0.01  # both ropes swing
    check = servodae.verify(exact)
    assert check.max_deviation < 1e-6


def test_backward_euler_order_one(crane):
    dts = (0.05, 0.025, 0.0125)
    errs = [max(servodae.solve(crane, "be-minimal", dt=dt).errors()[c] for c in ("F_t", "M_w")) for dt in dts]
    order = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert abs(order - 1.0) < 0.25, (errs, order)
