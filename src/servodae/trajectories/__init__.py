"""Reference trajectories ``gamma(t)`` of the servo constraints, with exact derivatives.

A servo constraint of relative degree ``rho`` needs ``gamma`` and its time
derivatives up to order ``rho``: 4 for the cranes of the seed paper (index 5),
``2n`` for a chain of ``n`` masses (index ``2n + 1``).  Every trajectory here
is an exact piecewise polynomial, so its derivatives of any order come from
differentiated coefficients, never from finite differences
(``jets(t, order)``; above the degree they are exactly 0):

* :func:`rest_to_rest` -- the seed's rest-to-rest maneuvers, eqs. (28)-(29)
  and Sect. 7.4, for any order of rest (:mod:`.profiles`);
* :func:`waypoint_path` -- through several waypoints, at rest at both ends
  (:mod:`.waypoints`);
* :func:`from_samples` -- from samples that determine the derivatives
  needed (:mod:`.samples`);
* :func:`derivative_path` -- prescribed derivatives at the waypoints
  (SciPy's ``BPoly.from_derivatives``);
* :class:`PiecewisePolynomial` -- the common representation, which measures
  its own smoothness (:mod:`.polynomial`) and converts to and from SciPy's
  ``PPoly`` (``to_ppoly``, ``from_ppoly``: roots, integrals, and any path a
  user already has as a SciPy piecewise polynomial);
* :class:`Trajectory` -- the contract a new trajectory keeps (:mod:`.base`).

The rule for a problem of relative degree ``rho``:

* ``gamma`` must be C^rho on ``[t0, tf]``: ``reference.require(rho, name)``
  refuses it otherwise, naming the order, the time where continuity is lost
  and a path that has it;
* the system starts and ends in equilibrium (and ``gamma`` may be held at its
  end values outside ``[t0, tf]``) only if derivatives 1..rho vanish at both
  ends: ``rest_to_rest(..., rest_order=k)`` and ``waypoint_path(...,
  continuity=k)`` give exactly that for ``k >= rho``, and
  ``require(rho, name, at_rest=True)`` checks it.

The defaults (``rest_order`` 4 of the seed's profiles, ``continuity=4``,
``order_needed=4``, ``jets(t, order=4)``) are the cranes' ``rho = 4``.
"""

from .base import ANALYTIC, Trajectory
from .polynomial import PiecewisePolynomial
from .profiles import RestToRest, poly9_profile, rest_to_rest, smoothstep_profile, three_phase_profile
from .samples import from_samples
from .waypoints import derivative_path, waypoint_path

__all__ = [
    "ANALYTIC",
    "PiecewisePolynomial",
    "RestToRest",
    "Trajectory",
    "derivative_path",
    "from_samples",
    "poly9_profile",
    "rest_to_rest",
    "smoothstep_profile",
    "three_phase_profile",
    "waypoint_path",
]
