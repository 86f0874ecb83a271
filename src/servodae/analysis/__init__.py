"""Analysis of a problem and its reductions: index, realization, Assumption 1, feasibility."""

from .feasibility import check_feasibility
from .index import Assumption1Report, Realization, analyze, check_assumption1, differentiation_index, realization

__all__ = ["check_feasibility", "Assumption1Report", "Realization", "analyze", "check_assumption1", "differentiation_index", "realization"]
