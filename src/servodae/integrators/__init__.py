"""Integrators for the reduced servo-constraint DAEs.

:data:`INTEGRATORS` is the registry: key -> factory of an
:class:`~servodae.integrators.base.Integrator` (time stepping) or an
:class:`~servodae.integrators.base.AlgebraicSolver` (pointwise, exact).
Adding a time-stepping method is one new file in this package (see the
contract in :mod:`.base`; a Runge-Kutta method is a Butcher tableau,
:mod:`.rk`) and one entry here, or one call of :func:`register` from
anywhere (a user's module, a test); the method names users type are derived
from this table and the reductions' ``methods`` in :mod:`servodae.solving`,
and ``tests/integrators/test_contract.py`` measures its declared orders.
"""

from __future__ import annotations

from typing import Callable

from .base import AlgebraicSolver, IntegrationFailure, Integrator, RunStats, check_status
from .bdf import BDF, BDF_ALPHA, BackwardEuler
from .block import BlockSolve
from .radau import RADAU_A, RADAU_C, RadauIIA
from .rk import RungeKutta

__all__ = [
    "INTEGRATORS",
    "get_integrator",
    "register",
    "Integrator",
    "AlgebraicSolver",
    "IntegrationFailure",
    "RunStats",
    "check_status",
    "BDF",
    "BDF_ALPHA",
    "BackwardEuler",
    "RungeKutta",
    "RadauIIA",
    "RADAU_A",
    "RADAU_C",
    "BlockSolve",
]

INTEGRATORS: dict[str, Callable[[], Integrator | AlgebraicSolver]] = {
    "be": BackwardEuler,
    "bdf2": lambda: BDF(2),
    "bdf3": lambda: BDF(3),
    "bdf4": lambda: BDF(4),
    "bdf5": lambda: BDF(5),
    "radau": RadauIIA,
    "block": BlockSolve,
}


def get_integrator(name: str) -> Integrator | AlgebraicSolver:
    """A new integrator of the registered kind ``name``."""
    try:
        return INTEGRATORS[name]()
    except KeyError:
        raise ValueError(f"unknown integrator {name!r}; choose one of {sorted(INTEGRATORS)}") from None


def register(key: str, factory: Callable[[], Integrator | AlgebraicSolver], methods: dict[str, str] | None = None) -> None:
    """Register the integrator ``factory()`` under ``key``, and offer it as
    the methods ``methods`` (reduction -> method name, e.g. ``{"minimal":
    "lobatto-minimal"}``) in :data:`servodae.METHOD_SPECS`.

    Raises
    ------
    ValueError
        If ``key`` or a method name is taken, a reduction is unknown, or
        ``factory()`` is not an integrator.
    """
    if key in INTEGRATORS:
        raise ValueError(f"integrator {key!r} is registered already ({INTEGRATORS[key]!r}); choose another key")
    made = factory()
    if not isinstance(made, (Integrator, AlgebraicSolver)):
        raise ValueError(f"integrator {key!r}: factory() returned {type(made).__name__}, not an Integrator or AlgebraicSolver")
    if methods:
        from ..reductions import REDUCTIONS

        taken = {name for red in REDUCTIONS.values() for name in red.methods.values()}
        for form, name in methods.items():
            if form not in REDUCTIONS:
                raise ValueError(f"integrator {key!r}: unknown reduction {form!r}; choose one of {', '.join(REDUCTIONS)}")
            if name in taken:
                raise ValueError(f"integrator {key!r}: the method name {name!r} is taken; choose another")
        for form, name in methods.items():
            REDUCTIONS[form].methods[key] = name
    INTEGRATORS[key] = factory
