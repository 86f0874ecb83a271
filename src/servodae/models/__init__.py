"""Catalogue of example systems with the seed paper's data.

``planar()`` -- planar overhead crane (Sect. 6), ``rotary()`` -- rotary crane
(Sect. 7).  Both are derived from their kinetic and potential energies by
Lagrange's equations, with the minimal coordinates of Sects. 6.3 and 7.3 as
coordinate maps.  ``get(name)`` looks a model up by name; ``CATALOGUE`` lists
them for the command line and the report.

Each model is one module here whose factory returns the problem with its
``presentation`` (:class:`servodae.report.presentation.Presentation`: the
drawing, the units, the report's study and captions).  A new catalogue
crane is one new module and one line in :data:`CATALOGUE`; the report and
the command line pick it up from there.  A factory takes keyword arguments
only, with defaults: ``start``, ``end`` (load positions of the rest-to-rest
maneuver), ``t0``, ``tf``, ``profile`` and parameter values, which
``servodae models`` lists and ``servodae solve --from/--to/--duration`` set.
"""

from __future__ import annotations

from typing import Callable

from ..problems import CraneProblem
from ._common import GRAVITY
from .planar import planar
from .rotary import rotary

__all__ = ["planar", "rotary", "get", "CATALOGUE", "GRAVITY"]

#: Name -> factory, in the order of the paper (``servodae models``, the
#: report's sections; ``servodae reproduce --quick`` uses the first).
CATALOGUE: dict[str, Callable[..., CraneProblem]] = {
    "planar": planar,
    "rotary": rotary,
}


def get(name: str, **kw) -> CraneProblem:
    """A catalogue model by name (``"planar"``, ``"rotary"``); ``kw`` go to
    its factory (maneuver ``start``, ``end``, ``t0``, ``tf``, ``profile``,
    parameter values)."""
    try:
        factory = CATALOGUE[name]
    except KeyError:
        raise KeyError(f"unknown model {name!r}; the catalogue has {sorted(CATALOGUE)}") from None
    return factory(**kw)
