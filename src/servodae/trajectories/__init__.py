"""Reference trajectories ``gamma(t)`` of the servo constraints, with exact derivatives."""

from .core import ANALYTIC, PiecewisePolynomial, Trajectory, from_samples, poly9_profile, rest_to_rest, three_phase_profile, waypoint_path

__all__ = ["ANALYTIC", "Trajectory", "PiecewisePolynomial", "poly9_profile", "three_phase_profile", "rest_to_rest", "waypoint_path", "from_samples"]
