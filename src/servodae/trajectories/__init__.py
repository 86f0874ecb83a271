"""Reference trajectories ``gamma(t)`` of the servo constraints, with exact derivatives.

A servo constraint of relative degree ``r`` needs ``gamma`` and its time
derivatives up to order ``r`` (4 for the cranes of the seed paper).  Every
trajectory here is an exact piecewise polynomial, so its derivatives come from
differentiated coefficients, never from finite differences:

* :func:`rest_to_rest` -- the seed's rest-to-rest maneuvers, eqs. (28)-(29)
  and Sect. 7.4 (:mod:`.profiles`);
* :func:`waypoint_path` -- through several waypoints, at rest at both ends
  (:mod:`.waypoints`);
* :func:`from_samples` -- from samples that determine the derivatives
  needed (:mod:`.samples`);
* :class:`PiecewisePolynomial` -- the common representation, which measures
  its own smoothness (:mod:`.polynomial`);
* :class:`Trajectory` -- the contract a new trajectory keeps (:mod:`.base`).
"""

from .base import ANALYTIC, Trajectory
from .polynomial import PiecewisePolynomial
from .profiles import poly9_profile, rest_to_rest, three_phase_profile
from .samples import from_samples
from .waypoints import waypoint_path

__all__ = ["ANALYTIC", "PiecewisePolynomial", "Trajectory", "from_samples", "poly9_profile", "rest_to_rest", "three_phase_profile", "waypoint_path"]
