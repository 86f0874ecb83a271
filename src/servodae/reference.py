"""The exact inverse ("REF"): the flat index-1 form (13a)-(13d) solved
pointwise along the time grid by the block solve, with continuation from
``t0``; every time-stepping method takes its consistent initial values from
it (:func:`servodae.solving.solve`).
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from .errors import ModelError
from .formulations import formulation
from .integrators import BlockSolve
from .problems import CraneProblem, ServoProblem
from .symbolic import derivative
from .symbolic import matrix_function as _matrix_function

__all__ = ["FlatReference", "minimal_coordinates"]

#: Continuation points on ``[t0, max t]`` when the requested times are sparse
#: or unsorted: fine enough that Newton never jumps to the mirror branch.
CONTINUATION_POINTS = 401


class FlatReference:
    """The exact inverse from the index-1 form (13a)-(13d) ("REF").

    Purely algebraic when ``a = n - a``: at each time the ``4a`` equations
    are solved by the compiled block solve, continued from the previous time
    (the times are visited in increasing order, with extra points where they
    are far apart, so that Newton never jumps to the mirror branch
    ``(l, phi) -> (-l, phi + pi)``).
    """

    def __init__(self, crane):
        if isinstance(crane, ServoProblem):
            if crane.reference is None:
                raise ModelError("the problem has no reference trajectory")
            self.crane = crane
            self.form = formulation(crane, "flat")
            if self.form.nq:
                raise ModelError(
                    f"{crane.name!r} is not differentially flat: its index-1 form keeps internal dynamics in "
                    f"{', '.join(self.form.variable_names[: self.form.nq])} (Remark 6); servodae cannot yet "
                    "compute the exact inverse of such servo problems in minimal coordinates"
                )
            return
        if not isinstance(crane, CraneProblem):
            raise ModelError(f"the exact inverse needs a CraneProblem or a ServoProblem; got {type(crane).__name__}")
        if crane.a != len(crane.p):
            raise ModelError(
                f"the flat reference needs a = n - a (got a = {crane.a}, n - a = {len(crane.p)}); "
                "with a < n - a the index-1 form keeps internal dynamics (Remark 6): servodae derives it (flat_form) "
                "but cannot yet compute the consistent start or integrate such problems"
            )
        if crane.reference is None:
            raise ModelError("the problem has no reference trajectory")
        self.crane = crane
        self.form = formulation(crane, "flat")

    def _guess(self) -> np.ndarray:
        st = {}
        coords = self.crane.mu if isinstance(self.crane, ServoProblem) else self.crane.p
        for s in coords:
            st[s] = self.crane.initial_guess.get(s, 1.0)
            st[derivative(s)] = 0.0
            st[derivative(s, 2)] = 0.0
        for s in self.crane.u:
            st[s] = 0.0
        return self.form.y_from_state(st)

    def solve(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unknowns of (13) at times ``t``; returns ``(t, Y, gam)``."""
        crane = self.crane
        t = np.atleast_1d(np.asarray(t, dtype=float))
        ref = crane.reference
        span = ref.tf - ref.t0
        dense = t.size > 1 and t[0] <= ref.t0 and np.all(np.diff(t) > 0) and np.max(np.diff(t)) <= span / (CONTINUATION_POINTS - 1)
        if dense:
            # a sorted grid from t0 on is its own continuation path
            grid, order, idx = t, None, None
        else:
            lo = min(ref.t0, t.min())
            order = np.argsort(t, kind="stable")
            ts = t[order]
            fine = np.linspace(ref.t0, max(ts.max(), ref.t0), CONTINUATION_POINTS) if ts.max() > ref.t0 else np.array([ref.t0])
            grid = np.union1d(np.concatenate([[lo], fine]), ts)
            idx = np.searchsorted(grid, ts)
        gam = self.form.jets(grid)
        Y, _ = BlockSolve().integrate(self.form, grid, self._guess(), gam, what="flat reference (13a)-(13d)")
        if dense:
            return t, Y, gam
        Yt = np.empty((t.size, Y.shape[1]))
        Yt[order] = Y[idx]
        gt = np.empty((t.size, gam.shape[1]))
        gt[order] = gam[idx]
        return t, Yt, gt

    def __call__(self, t) -> dict[str, np.ndarray]:
        """All quantities by name (``s, l, x, z, F_t, M_w, lambda, s_dot, ...``)."""
        t, Y, gam = self.solve(t)
        out = self.form.named(Y, gam)
        out["t"] = t
        return out

    def state(self, t0: float | None = None) -> dict:
        """Consistent values ``symbol -> value`` at ``t0``: positions,
        velocities, accelerations of ``p`` and ``x``, controls, multipliers,
        and the minimal coordinates with their derivatives."""
        t0 = self.crane.reference.t0 if t0 is None else t0
        t, Y, gam = self.solve([t0])
        return state_from(self.crane, self.form.named(Y, gam), gam[0, : 3 * self.crane.a])


def state_from(crane, vals: dict, jets: np.ndarray, k: int = 0) -> dict:
    """Consistent values ``symbol -> value`` from row ``k`` of the flat
    solution ``vals`` (by name) and the reference jets at that time."""
    st = {}
    if isinstance(crane, ServoProblem):
        for s in crane.mu:
            st[s] = vals[s.name][k]
            st[derivative(s)] = vals[s.name + "_hat"][k]
            st[derivative(s, 2)] = vals[s.name + "_tilde"][k]
        for s in crane.u:
            st[s] = vals[s.name][k]
        return st
    for s in crane.p:
        st[s] = vals[s.name][k]
        st[derivative(s)] = vals[s.name + "_hat"][k]
        st[derivative(s, 2)] = vals[s.name + "_tilde"][k]
    jets = np.asarray(jets).reshape(-1, crane.a)
    for i, s in enumerate(crane.x):
        for j in range(3):
            st[derivative(s, j)] = jets[j, i]
    for s in crane.u + crane.lam:
        st[s] = vals[s.name][k]
    if crane.minimal is not None:
        mu = crane.minimal[0]
        Q = np.array([[st[derivative(s, j)] for s in crane.q] for j in range(3)])[:, :, None]
        guess = np.array([[crane.initial_guess.get(s, 0.0)] for s in mu])
        M = minimal_coordinates(crane, Q, guess)
        for i, s in enumerate(mu):
            for j in range(3):
                st[derivative(s, j)] = M[j, i, 0]
    return st


def _lambdified(crane: CraneProblem):
    """``phi``, ``Dphi`` and ``d/dt(Dphi) mu'`` (20) of the coordinate map (15), vectorized."""
    def build():
        mu, phi = crane.minimal
        Dphi = phi.jacobian(sp.Matrix(mu))
        mud = sp.Matrix([derivative(s) for s in mu])
        gdot = (Dphi * mud).jacobian(sp.Matrix(mu)) * mud
        args = list(mu) + list(mud) + list(crane.param_symbols)
        return tuple(_matrix_function(args, e) for e in (phi, Dphi, gdot))

    return crane.cache("_inverse_map_fns", build)


def minimal_coordinates(crane: CraneProblem, Q: np.ndarray, guess: np.ndarray, order: int = 2) -> np.ndarray:
    """``mu, mu', mu''`` from ``q, q', q''`` through the coordinate map ``q = phi(mu)`` (15).

    Gauss-Newton on ``phi(mu) = q``, vectorized over time, started from
    ``guess`` (so the branch is the one the caller follows); then
    ``Dphi mu' = q'`` and ``Dphi mu'' = q'' - d/dt(Dphi) mu'`` by least
    squares (18)-(20).  The one implementation for the consistent start and
    for the reference of a solution.

    Parameters
    ----------
    Q : ndarray, shape (order + 1, n, T)
        ``q`` and its derivatives (rows beyond those given may be omitted:
        ``Q.shape[0] - 1`` is the highest order computed).
    guess : ndarray, shape (f, T) or (f, 1)

    Returns
    -------
    ndarray, shape (Q.shape[0], f, T)
    """
    mu, _ = crane.minimal
    f_phi, f_D, f_g = _lambdified(crane)
    par = list(crane.param_values())
    q = Q[0]
    T = q.shape[1]
    M = np.broadcast_to(np.asarray(guess, dtype=float), (len(mu), T)).copy()
    Z = np.zeros_like(M)

    def ev(fn, a, b):  # (T, rows, cols)
        return fn(*a, *b, *par)

    for _ in range(50):
        r = ev(f_phi, M, Z)[:, :, 0].T - q
        D = ev(f_D, M, Z)  # (T, n, f)
        step = -_lstsq(D, r)
        M = M + step
        if np.max(np.abs(step)) < 1e-14 * (1 + np.max(np.abs(M))):
            break
    r = ev(f_phi, M, Z)[:, :, 0].T - q
    if not np.all(np.abs(r) <= 1e-8 * (1 + np.max(np.abs(q)))):
        raise ModelError(
            f"the configuration q is not in the range of the coordinate map phi (residual {np.nanmax(np.abs(r)):.3g}); "
            "check the coordinate map or the initial guess"
        )
    out = [M]
    if Q.shape[0] > 1:
        D = ev(f_D, M, Z)
        Md = _lstsq(D, Q[1])
        out.append(Md)
        if Q.shape[0] > 2:
            gd = ev(f_g, M, Md)[:, :, 0].T
            out.append(_lstsq(D, Q[2] - gd))
    return np.array(out)


def _lstsq(D: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Least-squares solutions of ``D[t] x[:, t] = r[:, t]`` for every ``t``
    (``D``: (T, n, f) of full column rank, ``r``: (n, T)); returns (f, T)."""
    DtD = np.einsum("tni,tnj->tij", D, D)
    Dtr = np.einsum("tni,nt->ti", D, r)
    return np.linalg.solve(DtD, Dtr[..., None])[..., 0].T
