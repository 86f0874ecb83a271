"""Integrators for the reduced servo-constraint DAEs.

:data:`INTEGRATORS` is the registry: key -> factory of an
:class:`~servodae.integrators.base.Integrator`.  Adding an integrator is one
new file in this package (see the contract in :mod:`.base`) and one entry
here; the method names users type are derived from this table and the
reductions' table in :mod:`servodae.solving`, and
``tests/integrators/test_contract.py`` measures its declared orders.
"""

from __future__ import annotations

from typing import Callable

from .base import IntegrationFailure, Integrator, RunStats, check_status
from .bdf import BDF, BDF_ALPHA, BackwardEuler
from .block import BlockSolve
from .radau import RADAU_A, RADAU_C, RadauIIA

__all__ = [
    "INTEGRATORS",
    "get_integrator",
    "Integrator",
    "IntegrationFailure",
    "RunStats",
    "check_status",
    "BDF",
    "BDF_ALPHA",
    "BackwardEuler",
    "RadauIIA",
    "RADAU_A",
    "RADAU_C",
    "BlockSolve",
]

INTEGRATORS: dict[str, Callable[[], Integrator]] = {
    "be": BackwardEuler,
    "bdf2": lambda: BDF(2),
    "bdf3": lambda: BDF(3),
    "bdf4": lambda: BDF(4),
    "bdf5": lambda: BDF(5),
    "radau": RadauIIA,
    "block": BlockSolve,
}


def get_integrator(name: str) -> Integrator:
    """A new integrator of the registered kind ``name``."""
    try:
        return INTEGRATORS[name]()
    except KeyError:
        raise ValueError(f"unknown integrator {name!r}; choose one of {sorted(INTEGRATORS)}") from None
