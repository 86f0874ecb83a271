"""The realization type of a servo-constraint problem (seed Sect. 2).

:func:`realization` builds the matrix ``P = S M^-1 B^T`` that couples the
controls to the servo constraints, takes its numerical rank at a generic
point and names Blajer's realization type: orthogonal (``rank P = a``,
index 3 like holonomic constraints), mixed orthogonal-tangential
(``0 < rank P < a``) or purely tangential (``rank P = 0``), the last two of
index above 3.

References
----------
Seed paper, Sect. 2 (matrix P and the realization types), eq. (15) (the
coordinate map of the minimal form).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Mapping

import numpy as np
import sympy as sp

from ..errors import ModelError
from ..problems import CraneProblem, ServoProblem
from ..reductions import null_space_basis, sample_point
from ..symbolic import matrix_function as _matrix_function

__all__ = ["Realization", "realization"]


_KINDS = {"orthogonal": "orthogonal realization", "mixed": "mixed orthogonal-tangential realization", "tangential": "purely tangential realization"}


@dataclass
class Realization:
    """The matrix ``P = S M^-1 B^T`` of Sect. 2 and the realization type.

    Attributes
    ----------
    P : Matrix, shape (a, a)
        Symbolic ``P`` in the problem's (minimal) coordinates (built on
        first access: it can be large).
    rank : int
        Numerical rank of ``P`` at ``point``.
    a : int
        Number of servo constraints (= controls).
    kind : {"orthogonal", "mixed", "tangential"}
        ``rank = a`` (index 3, like holonomic constraints), ``0 < rank < a``
        or ``rank = 0`` (index above 3 in both cases) [Blajer].
    point : dict
        Coordinates and parameters where the rank was taken.
    singular_values : ndarray, shape (a,)
    """

    rank: int
    a: int
    kind: str
    point: dict
    singular_values: np.ndarray
    blocks: tuple = field(repr=False, default=())  # (S, M, B^T)

    @cached_property
    def P(self) -> sp.Matrix:
        S, M, BT = self.blocks
        P = S * M.LUsolve(BT)
        # simplification pays only for small models (planar: a 2 x 2 rational matrix)
        if sum(sp.count_ops(X) for X in self.blocks) < 300:
            P = P.applyfunc(sp.simplify)
        return P

    def __str__(self) -> str:
        return f"{_KINDS[self.kind]}: rank P = {self.rank} of a = {self.a}"


def _servo_blocks(problem):
    """``(coordinates, M, B^T, S, constraints)`` of Sect. 2 for either problem form."""
    if isinstance(problem, ServoProblem):
        return list(problem.mu), problem.M, problem.B.T, problem.S, None
    if not isinstance(problem, CraneProblem):
        raise TypeError(f"realization needs a ServoProblem or CraneProblem, got {type(problem).__name__}")
    k = len(problem.p)
    BT = sp.Matrix.vstack(problem.B1.T, sp.zeros(len(problem.x), problem.a))
    if problem.minimal is not None:
        # minimal velocities through the map (15), without the (slow) simplification of to_minimal()
        mu, phi = problem.minimal
        D = phi.jacobian(sp.Matrix(mu))
        M = D.T * problem.M.xreplace(dict(zip(problem.q, phi))) * D
        return list(mu), M, D.T * BT.xreplace(dict(zip(problem.q, phi))), D[k:, :], None
    # null-space basis N of G: q' = N w; P = S N (N^T M N)^-1 N^T B^T does not depend on the basis
    N = null_space_basis(problem.G, sample_point(problem, problem.q), fixed=problem.params)
    S = sp.Matrix.hstack(sp.zeros(problem.a, k), sp.eye(problem.a)) * N
    return list(problem.q), N.T * problem.M * N, N.T * BT, S, problem.g


def _consistent_point(coords, g, point: dict, params: dict, rng) -> dict:
    pt = {s: point.get(s, float(rng.uniform(0.3, 1.3))) for s in coords}
    if g is None or g.shape[0] == 0:
        return pt
    f_g = _matrix_function(list(coords) + list(params), g)
    f_G = _matrix_function(list(coords) + list(params), g.jacobian(sp.Matrix(coords)))
    x = np.array([pt[s] for s in coords])
    pv = [params[s] for s in params]
    for _ in range(50):  # Gauss-Newton onto g = 0 (minimum-norm steps)
        r = f_g(*x, *pv).ravel()
        if np.max(np.abs(r)) < 1e-13:
            break
        x = x - np.linalg.lstsq(f_G(*x, *pv), r, rcond=None)[0]
    return dict(zip(coords, x))


def realization(servo: ServoProblem | CraneProblem, point: Mapping | None = None, seed: int = 0) -> Realization:
    """The matrix ``P = S M^-1 B^T`` (Sect. 2), its rank and the realization type.

    Parameters
    ----------
    servo : ServoProblem or CraneProblem
        A crane is taken in minimal coordinates through its map (15), or,
        without one, in minimal velocities ``q' = N w`` from a null-space
        basis ``N`` of ``G`` (``P`` does not depend on the basis).
    point : mapping, optional
        Coordinate values (symbols or names) for the numerical rank; the
        others are random (a generic point).  For a crane without a map the
        point is projected onto ``g = 0``.
    seed : int
        Seed of the random coordinates.

    Returns
    -------
    Realization

    References
    ----------
    Seed paper, Sect. 2: ``rank P = a`` orthogonal (index 3), ``rank P < a``
    mixed or tangential (index above 3).

    Examples
    --------
    >>> import servodae
    >>> str(realization(servodae.models.planar()))
    'mixed orthogonal-tangential realization: rank P = 1 of a = 2'
    """
    coords, M, BT, S, g = _servo_blocks(servo)
    byname = {s.name: s for s in coords}
    given = {}
    for k, v in (point or {}).items():
        key = byname.get(k, k) if isinstance(k, str) else k
        if key not in set(coords):
            raise ModelError(f"point: {k} is not a coordinate of the problem; coordinates are {[s.name for s in coords]}")
        given[key] = float(v)
    params = dict(servo.params)
    pt = _consistent_point(coords, g, given, params, np.random.default_rng(seed))
    args = list(coords) + list(params)
    vals = [pt[s] for s in coords] + [params[s] for s in params]
    Sn, Mn, Bn = (_matrix_function(args, X)(*vals) for X in (S, M, BT))
    Pn = Sn @ np.linalg.solve(Mn, Bn)
    sv = np.linalg.svd(Pn, compute_uv=False)
    scale = max(np.linalg.norm(Sn) * np.linalg.norm(np.linalg.inv(Mn)) * np.linalg.norm(Bn), 1e-300)
    rank = int(np.sum(sv > 1e-10 * scale))
    a = servo.a
    kind = "orthogonal" if rank == a else ("tangential" if rank == 0 else "mixed")
    pt.update(params)
    return Realization(rank, a, kind, pt, sv, (S, M, BT))

