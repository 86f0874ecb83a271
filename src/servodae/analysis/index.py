"""The differentiation index of a problem or of any of its forms.

The computation itself (derivative array, truncated Taylor arithmetic on a
random path) is :func:`servodae.symbolic.index.dae_index`; here a problem
stands for its unreduced form.  References: those of
:mod:`servodae.symbolic.index`.
"""

from __future__ import annotations

from ..problems import CraneProblem, ServoProblem
from ..symbolic import DAE
from ..symbolic.index import dae_index

__all__ = ["differentiation_index"]


def differentiation_index(dae_or_problem: DAE | CraneProblem | ServoProblem, max_index: int = 7, seed: int = 0) -> int:
    """Differentiation index of a DAE, from its derivative array
    (:func:`servodae.symbolic.index.dae_index`).

    Parameters
    ----------
    dae_or_problem : DAE, CraneProblem or ServoProblem
        A problem means its unreduced form, (2a)-(2c) resp. (23a)-(23b).
    max_index : int
        Largest index looked for.
    seed : int
        Seed of the random points.

    Returns
    -------
    int

    Raises
    ------
    ModelError
        If no ``nu <= max_index`` works: the index is higher, or the DAE is
        not uniquely solvable (singular).

    Examples
    --------
    >>> import servodae
    >>> differentiation_index(servodae.models.planar())
    5
    >>> differentiation_index(servodae.redundant_form(servodae.models.planar()))
    3
    """
    if isinstance(dae_or_problem, DAE):
        dae = dae_or_problem
    elif getattr(dae_or_problem, "unreduced_form", ""):
        from ..reductions import REDUCTIONS

        dae = REDUCTIONS[dae_or_problem.unreduced_form].build(dae_or_problem)  # the problem as stated
    else:
        raise TypeError(f"differentiation_index needs a DAE or a problem (CraneProblem, ServoProblem), got {type(dae_or_problem).__name__}")
    return dae_index(dae, max_index=max_index, seed=seed)
