"""Analysis of servo-constraint problems (seed Sects. 2 and 3.2): what can be
said about a model and its reference before, and without, solving it."""

# differentiation index from the derivative array
from .index import differentiation_index

# realization type (Sect. 2)
from .realization import Realization, realization

# Assumption 1 along the trajectory (Sect. 3.2.1)
from .assumption1 import Assumption1Report, check_assumption1, det_factors

# before solving
from .feasibility import check_feasibility

# a sampled reference's error bound in the controls
from .bounds import check_control_bounds, control_bounds

# the text report of ``servodae analyze``
from .summary import analyze

__all__ = [
    "differentiation_index",
    "Realization",
    "realization",
    "Assumption1Report",
    "check_assumption1",
    "det_factors",
    "check_feasibility",
    "check_control_bounds",
    "control_bounds",
    "analyze",
]
