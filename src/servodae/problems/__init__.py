"""Servo-constraint problems: the crane form (2a)-(2c) in redundant
coordinates and the minimal-coordinate form (1a)-(1b), both derived from
energies by Lagrange's equations."""

from .model import GAMMA_ORDER, Condition, CraneProblem, ServoProblem, gamma_jets, lagrange_equations

__all__ = ["GAMMA_ORDER", "Condition", "CraneProblem", "ServoProblem", "gamma_jets", "lagrange_equations"]
