r"""Stable inversion: the bounded, non-causal exact inverse of a
non-minimum-phase problem, with pre- and post-actuation.

When the index-1 form (13) of a problem keeps internal dynamics (seed
Remark 6) and they are unstable, integrating them forward from rest at
``t0`` diverges (:class:`~servodae.reference.InternalDynamicsReference`
refuses it).  They still have one bounded solution on the whole time axis
when the path is held at its end values outside ``[t0, tf]`` and the
internal dynamics are *hyperbolic* at the start and end equilibria (no
eigenvalue of their linearization on the imaginary axis; Devasia, Chen and
Paden 1996): before ``t0`` it lies on the unstable manifold of the start
equilibrium, after ``tf`` on the stable manifold of the end equilibrium.
The controls then start before the maneuver (pre-actuation) and go on after
it (post-actuation).

Here that solution is computed as a two-point boundary-value problem on the
extended interval ``[t0 - T_pre, tf + T_post]`` (Taylor and Li 2002: the
whole horizon as one nonlinear system):

* the differential equations are the index-1 form (13) itself, all its
  unknowns ``y = (q, q_dot, z)`` (internal states ``q``, ``q_dot``; the
  algebraic part ``z``: the driven coordinates, their derivatives, the
  controls, the multipliers) at the collocation points of the 3-stage Radau
  IIA method on every interval of the mesh (order 5 in every component of an
  index-1 DAE), residuals and Jacobians from the compiled kernel of (13);
* at the left end the internal state ``x = (q, q_dot)`` has no component
  along the stable invariant subspace of the start equilibrium's
  linearization ``A0`` (``Z_s0^T (x - x_0) = 0`` with ``Z`` from the ordered
  real Schur form of ``A0``, unstable block first), at the right end none
  along the unstable subspace of ``A1`` at the end equilibrium;
  for a linear problem both conditions are exact (the bounded solution lies
  in these subspaces outside ``[t0, tf]``), for a nonlinear one they are
  the tangent spaces of the manifolds, whose error is quadratic in the
  deviation from rest that the horizon leaves;
* all ``3 N n + 2 nq`` equations are solved at once by Newton's method with
  a sparse LU factorization (:func:`scipy.sparse.linalg.splu`) and a
  backtracking line search, from the two equilibria.

The horizon: ``T_pre = ln(1 / tol) / min Re(lambda)`` over the unstable
eigenvalues at the start equilibrium, ``T_post = ln(1 / tol) / min
|Re(lambda)|`` over the stable ones at the end, so that the internal state
at both ends of the extended grid is within ``tol`` (relative to its
deviation at ``t0`` and ``tf``) of rest: the problem starts at rest at
``t0 - T_pre`` up to that.  The default ``tol`` is :data:`HORIZON_TOL`; a
problem overrides it, or the horizon itself, by attributes::

    problem.stable_tol = 1e-10       # the cut-off
    problem.pre_actuation = 4.0      # T_pre in s (then tol is not used for it)
    problem.post_actuation = 4.0     # T_post in s
    problem.stable_steps = 1000      # Radau steps per maneuver (default: see _step)

Hyperbolicity and the sign of every eigenvalue are decided with the scaled
tolerance :func:`hyperbolic_tolerance` (:data:`HYPERBOLIC_RTOL` times the
largest eigenvalue modulus or ``1 / (tf - t0)``).  Where the method does not
apply it says so (:func:`classify`): an eigenvalue on the imaginary axis next
to an unstable one, or a different number of unstable eigenvalues at the
start and at the end (the problem changes phase along the path), is refused
naming the eigenvalue and the time; internal dynamics that are stable or
have a center at both equilibria keep the causal route.

What is taken from where: the bounded solution and its boundary conditions
on the stable/unstable subspaces from Devasia, Chen and Paden; the
finite-horizon discretization as one nonlinear system from Taylor and Li;
the formulation through the servo-constraint DAE, and the horizon from the
decay rates of the internal dynamics, from Seifried (2014, Ch. 5) and
Drücker and Seifried (who state the boundary conditions on the full
coordinates of the DAE, with no explicit normal form: here the internal
states of (13) carry them).

References
----------
.. [1] S. Devasia, D. Chen, B. Paden, "Nonlinear inversion-based output
   tracking", IEEE Trans. Automatic Control 41 (1996) 930-942.
.. [2] D. G. Taylor, S. Li, "Stable inversion of continuous-time nonlinear
   systems by finite-difference methods", IEEE Trans. Automatic Control 47
   (2002) 537-542.
.. [3] R. Seifried, *Dynamics of Underactuated Multibody Systems*, Springer
   (2014), Ch. 5 (servo constraints, stable inversion, the mass-on-car).
.. [4] S. Drücker, R. Seifried, "Trajectory-tracking control from a
   multibody system dynamics perspective", arXiv:2210.01555 (2022).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from .errors import ConvergenceError, ModelError, ParameterError
from .reference import InternalDynamicsReference, format_mode

__all__ = [
    "HORIZON_TOL",
    "HYPERBOLIC_RTOL",
    "Equilibria",
    "StableInverse",
    "classify",
    "extended_grid",
    "hyperbolic_tolerance",
]

#: Relative deviation from rest left at the ends of the extended horizon.
HORIZON_TOL = 1e-8
#: An eigenvalue with ``|Re| <= HYPERBOLIC_RTOL * scale`` is on the imaginary axis.
HYPERBOLIC_RTOL = 1e-8
#: Mesh: at least this many Radau steps per maneuver, and ``|lambda| h <= BVP_RATE``.
BVP_STEPS = 500
BVP_RATE = 0.05


def hyperbolic_tolerance(eigenvalues: np.ndarray, span: float) -> float:
    """The real part below which an eigenvalue counts as on the imaginary axis:
    :data:`HYPERBOLIC_RTOL` times ``max(max |lambda|, 1 / span)`` (1/s), so the
    decision does not depend on the units of time."""
    ev = np.asarray(eigenvalues)
    scale = max(float(np.max(np.abs(ev))) if ev.size else 0.0, 1.0 / max(span, 1e-300))
    return HYPERBOLIC_RTOL * scale


@dataclass(frozen=True)
class Equilibria:
    """The internal dynamics at the start and end equilibria of a path held at rest.

    Attributes
    ----------
    times : (float, float)
        ``t0`` and ``tf``.
    states : (ndarray, ndarray)
        Unknowns of (13) at rest at ``t0`` and at ``tf``, shape (n,).
    matrices : (ndarray, ndarray)
        Linearizations ``A = d(q, q')'/d(q, q')``, shape (2 nq, 2 nq).
    eigenvalues : (ndarray, ndarray)
    tol : float
        The scaled tolerance of :func:`hyperbolic_tolerance`.
    """

    times: tuple
    states: tuple
    matrices: tuple
    eigenvalues: tuple
    tol: float

    def unstable(self, end: int) -> np.ndarray:
        ev = self.eigenvalues[end]
        return ev[ev.real > self.tol]

    def stable(self, end: int) -> np.ndarray:
        ev = self.eigenvalues[end]
        return ev[ev.real < -self.tol]

    def center(self, end: int) -> np.ndarray:
        ev = self.eigenvalues[end]
        return ev[np.abs(ev.real) <= self.tol]

    @property
    def non_minimum_phase(self) -> bool:
        return bool(self.unstable(0).size or self.unstable(1).size)


def _fmt(lam: complex) -> str:
    return f"{lam.real:.4g}{lam.imag:+.4g}j"


def equilibria(ref: InternalDynamicsReference) -> Equilibria:
    """The start and end equilibria of ``ref``'s internal dynamics and their eigenvalues."""
    path = ref.crane.reference
    t0, tf = float(path.t0), float(path.tf)
    y0 = ref.rest_state(t0, initial={})
    y1 = ref.rest_state(tf, guess=y0, initial={})
    gam = ref.form.jets([t0, tf])
    A = (ref.linearization(t0, y0, gam[0]), ref.linearization(tf, y1, gam[1]))
    ev = tuple(np.linalg.eigvals(a) for a in A)
    tol = hyperbolic_tolerance(np.concatenate(ev), tf - t0)
    return Equilibria((t0, tf), (y0, y1), A, ev, tol)


def classify(ref: InternalDynamicsReference) -> Equilibria | None:
    """The equilibria when the stable inverse applies, ``None`` for the causal route.

    Raises
    ------
    ModelError
        When neither applies: an eigenvalue on the imaginary axis while
        another one is unstable (stable inversion needs hyperbolic
        equilibria, causal integration diverges), or a different number of
        unstable eigenvalues at ``t0`` and at ``tf`` (the problem changes
        between minimum and non-minimum phase along the path).
    """
    name = ref.crane.name
    memo = ref.crane.cache("_internal_solutions", dict)
    key = ("stable-phase", tuple(ref.crane.param_values()), id(ref.crane.reference), _guess_key(ref.crane))
    if key not in memo:
        memo[key] = equilibria(ref)
    eq = memo[key]
    if not eq.non_minimum_phase:
        return None  # stable or a center at both ends: causal, checked along the path
    for end in (0, 1):
        if eq.center(end).size:
            lam = eq.center(end)[0]
            raise ModelError(
                f"the internal dynamics of {name!r} have eigenvalue {_fmt(lam)} on the imaginary axis "
                f"(|Re| <= {eq.tol:.2g} 1/s) at the equilibrium at t = {eq.times[end]:g} s and an unstable one "
                f"({_fmt(eq.unstable(0).tolist()[0] if eq.unstable(0).size else eq.unstable(1)[0])}): causal integration "
                "diverges and stable inversion needs hyperbolic equilibria (no eigenvalue on the imaginary axis); "
                "add damping to the mode or choose another output"
            )
    nu0, nu1 = eq.unstable(0).size, eq.unstable(1).size
    if nu0 == 0:
        return None  # minimum phase at t0: the causal route, whose check names the time it turns unstable
    if nu0 != nu1:
        when, lam = (eq.times[1], eq.unstable(1)[0]) if nu1 > nu0 else (eq.times[0], eq.unstable(0)[0])
        raise ModelError(
            f"the internal dynamics of {name!r} change phase along the path: {nu0} unstable eigenvalue(s) at "
            f"t0 = {eq.times[0]:g} s, {nu1} at tf = {eq.times[1]:g} s (eigenvalue {_fmt(lam)} at t = {when:g} s): "
            "neither causal integration nor stable inversion applies; choose a path that keeps the phase"
        )
    return eq


def _guess_key(problem) -> tuple:
    return tuple(sorted((s.name, float(v)) for s, v in problem.initial_guess.items()))


def _seconds(problem, attr: str):
    v = getattr(problem, attr, None)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v < 0:
        raise ParameterError(
            f"{attr} = {v!r} of {problem.name!r} must be a time in s >= 0; set problem.{attr} to a "
            "non-negative number, or delete it to take the horizon from the eigenvalues"
        )
    return float(v)


class StableInverse(InternalDynamicsReference):
    """The bounded, non-causal exact inverse of a non-minimum-phase problem
    (see the module docstring).

    :meth:`solve` on a solution's grid (equidistant, starting at ``t0``:
    what :func:`servodae.solve` asks for) returns the grid extended by whole
    steps to ``[t0 - T_pre, tf + T_post]`` (:meth:`horizon`), which the
    :class:`~servodae.Solution` then covers; on any other times, and when
    the reference is called (``ref(t)``, :func:`servodae.flat_solution`,
    ``Solution.reference()``), the values at exactly the times asked for,
    computed on a mesh through them over the whole horizon.  Time stepping from ``t0`` is refused (:meth:`start`): the
    internal dynamics are unstable, and the start of the maneuver is not at
    rest.

    Parameters
    ----------
    problem : CraneProblem or ServoProblem
    eq : Equilibria
        From :func:`classify`.
    """

    def __init__(self, problem, eq: Equilibria, initial: dict | None = None):
        super().__init__(problem, initial)
        self.eq = eq

    # -- the horizon -------------------------------------------------------------------
    def horizon(self) -> tuple[float, float]:
        """``(T_pre, T_post)`` in s: the problem's ``pre_actuation`` and
        ``post_actuation`` if set, else from the decay rates with
        ``problem.stable_tol`` (default :data:`HORIZON_TOL`)."""
        tol = getattr(self.crane, "stable_tol", None)
        if tol is None:
            tol = HORIZON_TOL
        if isinstance(tol, bool) or not isinstance(tol, numbers.Real) or not 0 < tol < 1:
            raise ParameterError(f"stable_tol = {tol!r} of {self.crane.name!r} must be a number in (0, 1), e.g. 1e-8")
        cut = math.log(1.0 / tol)
        pre, post = _seconds(self.crane, "pre_actuation"), _seconds(self.crane, "post_actuation")
        if pre is None:
            rates = self.eq.unstable(0).real
            pre = cut / float(np.min(rates)) if rates.size else 0.0
        if post is None:
            rates = -self.eq.stable(1).real
            post = cut / float(np.min(rates)) if rates.size else 0.0
        return pre, post

    def _grid(self, t: np.ndarray) -> np.ndarray:
        """The output times: a solution's grid extended by whole steps, else ``t``."""
        path = self.crane.reference
        span = path.tf - path.t0
        d = np.diff(t)
        if t.size < 2 or abs(t[0] - path.t0) > 1e-9 * span or not np.all(np.abs(d - d[0]) <= 1e-9 * d[0]):
            return t
        dt = float(d[0])
        pre, post = self.horizon()
        n_pre = int(math.ceil(pre / dt - 1e-9))
        left = path.t0 - dt * np.arange(n_pre, 0, -1)
        right = np.empty(0)
        if t[-1] >= path.tf - 1e-9 * span:
            n_post = int(math.ceil((path.tf + post - t[-1]) / dt - 1e-9))
            right = t[-1] + dt * np.arange(1, max(n_post, 0) + 1)
        return np.concatenate([left, t, right])

    # -- the reference interface -------------------------------------------------------
    def start(self, form, t0: float) -> np.ndarray:
        """Refused: time stepping from ``t0`` integrates unstable internal dynamics causally."""
        lam = self.eq.unstable(0)[0]
        A = self.eq.matrices[0]
        ev, vec = np.linalg.eig(A)
        v = vec[:, int(np.argmin(np.abs(ev - lam)))]
        raise ModelError(
            f"the internal dynamics of {self.crane.name!r} are unstable (non-minimum phase): eigenvalue {_fmt(lam)} "
            f"at t = {self.eq.times[0]:g} s, mode ({format_mode(self.form.variable_names[: 2 * self.nq], v)}); time "
            "stepping from t0 diverges and its start is not at rest: method 'flat' gives the bounded, non-causal "
            "inverse (stable inversion with pre- and post-actuation, servodae.stable)"
        )

    def __call__(self, t) -> dict[str, np.ndarray]:
        """All quantities by name at exactly the times ``t`` (never extended)."""
        t, Y, gam = self.solve(t, extend=False)
        out = self.form.named(Y, gam)
        out["t"] = t
        return out

    def solve(self, t, extend: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unknowns of (13) of the bounded solution: ``(times, Y, gam)``; with
        ``extend``, on the extended grid for a solution's grid (see the class
        docstring)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self.initial:
            raise ModelError(
                f"initial values {sorted(self.initial)} of the internal states of {self.crane.name!r} cannot be given: "
                "for a non-minimum-phase problem the boundary conditions of the stable inverse fix them; drop them"
            )
        if t.size > 1 and not np.all(np.diff(t) > 0):
            ts, inverse = np.unique(t, return_inverse=True)
            _, Ys, _ = self.solve(ts, extend=False)
            return t, Ys[inverse], self.form.jets(t)
        out = self._grid(t) if extend else t
        memo = self.crane.cache("_internal_solutions", dict)
        key = ("stable-bvp", tuple(self.crane.param_values()), id(self.crane.reference), self.horizon(), self._step(), out.tobytes())
        if key not in memo:
            Y = self._bvp(out)
            while len(memo) >= 4 * self.MEMO_ENTRIES:  # a few solutions kept, as the causal reference does
                memo.pop(next(iter(memo)))
            memo[key] = Y
        if out is not t:  # the grid the Solution of this solve takes (extended_grid)
            memo[("stable-grid", t.tobytes())] = (out, (float(self.crane.reference.t0), float(self.crane.reference.tf)))
        Y = memo[key]
        return out, Y.copy(), self.form.jets(out)

    # -- the boundary-value problem ----------------------------------------------------
    def _step(self) -> float:
        """The longest Radau step: ``(tf - t0) / problem.stable_steps`` if set, else
        ``min((tf - t0) / BVP_STEPS, BVP_RATE / max |lambda|)``."""
        path = self.crane.reference
        span = path.tf - path.t0
        steps = getattr(self.crane, "stable_steps", None)
        if steps is not None:
            if isinstance(steps, bool) or not isinstance(steps, numbers.Integral) or steps < 1:
                raise ParameterError(
                    f"stable_steps = {steps!r} of {self.crane.name!r} must be a whole number of Radau steps per "
                    f"maneuver >= 1 (default: {BVP_STEPS}, or more for fast internal dynamics); delete it for the default"
                )
            return span / int(steps)
        ev = np.concatenate(self.eq.eigenvalues)
        return min(span / BVP_STEPS, BVP_RATE / max(float(np.max(np.abs(ev))), 1e-300))

    def _mesh(self, out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The Radau mesh over the horizon through every output time; the output's indices in it."""
        path = self.crane.reference
        pre, post = self.horizon()
        a, b = min(path.t0 - pre, out[0]), max(path.tf + post, out[-1])
        h = self._step()
        knots = np.unique(np.concatenate([[a], out, [b]]))
        pieces = [knots[:1]]
        for lo, hi in zip(knots[:-1], knots[1:]):
            m = max(1, int(math.ceil((hi - lo) / h - 1e-9)))
            pieces.append(lo + (hi - lo) * np.arange(1, m + 1) / m)
            pieces[-1][-1] = hi
        mesh = np.concatenate(pieces)
        return mesh, np.searchsorted(mesh, out)

    def _bvp(self, out: np.ndarray) -> np.ndarray:
        from scipy import sparse
        from scipy.linalg import schur
        from scipy.sparse.linalg import splu

        from .integrators import RadauIIA

        f, nq = self.form, self.nq
        n, m = f.n, 2 * nq
        mesh, idx = self._mesh(out)
        N = mesh.size - 1
        h = np.diff(mesh)
        c, W = RadauIIA.c, RadauIIA.W
        ts = (mesh[:-1, None] + c[None, :] * h[:, None]).ravel()  # stage times, (3N,)
        gam = f.jets(ts)
        par = f.params
        (t0, tf), (ye0, ye1) = self.eq.times, self.eq.states
        # boundary rows: no stable component at the left end, no unstable one at the right end
        Z0 = schur(self.eq.matrices[0], output="real", sort=lambda x, y=0.0: x > 0)[1]
        Z1 = schur(self.eq.matrices[1], output="real", sort=lambda x, y=0.0: x < 0)[1]
        nu, ns = self.eq.unstable(0).size, self.eq.stable(1).size
        L, R = Z0[:, nu:].T, Z1[:, ns:].T
        # unknowns: x at mesh[0], then the three stage values of every interval
        U = np.empty(m + 3 * N * n)
        U[:m] = ye0[:m]
        w = np.clip((ts - t0) / max(tf - t0, 1e-300), 0.0, 1.0)[:, None]
        U[m:] = ((1 - w) * ye0[None, :] + w * ye1[None, :]).ravel()
        nst = 3 * N
        # sparsity: stage block b = 3j + i; its columns: itself, the stages of interval j, the previous end
        blk = np.arange(nst)
        j_of = blk // 3
        col0 = m + blk * n  # first column of stage b
        prev0 = np.where(j_of == 0, 0, m + (3 * j_of - 1) * n)  # first column of the previous end's x
        rr, cc = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        rm, cm = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
        Wsum = W.sum(axis=1)
        r = np.empty(n)
        Jy = np.empty((n, n))
        Jyp = np.empty((n, m))
        JY = np.empty((nst, n, n))
        JP = np.empty((nst, n, m))
        Rv = np.empty((nst, n))
        res = self._mod._resjac

        def evaluate(U):
            Y = U[m:].reshape(nst, n)
            X = Y[:, :m].reshape(N, 3, m)
            Xprev = np.vstack([U[None, :m], X[:-1, 2]])  # (N, m)
            Xp = (np.einsum("ik,jkm->jim", W, X) - Wsum[None, :, None] * Xprev[:, None, :]) / h[:, None, None]
            Xp = Xp.reshape(nst, m)
            for b in range(nst):
                Jy.fill(0.0)
                Jyp.fill(0.0)
                res(Y[b], Xp[b], gam[b], par, r, Jy, Jyp)
                Rv[b] = r
                JY[b] = Jy
                JP[b] = Jyp
            F = np.concatenate([Rv.ravel(), L @ (U[:m] - ye0[:m]), R @ (X[-1, 2] - ye1[:m])])
            return F

        def jacobian():
            rows, cols, vals = [], [], []
            base = (blk * n)[:, None, None]
            rows.append((base + rr[None]).ravel())
            cols.append((col0[:, None, None] + cc[None]).ravel())
            vals.append(JY.ravel())
            i_of = blk % 3
            for k in range(3):
                scale = W[i_of, k] / h[j_of]
                rows.append((base + rm[None]).ravel())
                cols.append(((m + (3 * j_of + k) * n)[:, None, None] + cm[None]).ravel())
                vals.append((JP * scale[:, None, None]).ravel())
            rows.append((base + rm[None]).ravel())
            cols.append((prev0[:, None, None] + cm[None]).ravel())
            vals.append((JP * (-Wsum[i_of] / h[j_of])[:, None, None]).ravel())
            nb = nst * n
            rows.append(nb + np.repeat(np.arange(L.shape[0]), m))
            cols.append(np.tile(np.arange(m), L.shape[0]))
            vals.append(L.ravel())
            last = m + (nst - 1) * n
            rows.append(nb + L.shape[0] + np.repeat(np.arange(R.shape[0]), m))
            cols.append(last + np.tile(np.arange(m), R.shape[0]))
            vals.append(R.ravel())
            size = U.size
            return sparse.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(size, size))

        Fv = evaluate(U)
        norm = np.max(np.abs(Fv))
        for _ in range(self.NEWTON_ITERATIONS):
            try:
                step = splu(jacobian()).solve(-Fv)
            except RuntimeError:
                raise ConvergenceError(
                    f"stable inverse of {self.crane.name!r}: the Jacobian of the boundary-value problem is singular "
                    "(the boundary conditions do not fix the internal dynamics; check with servodae analyze)"
                ) from None
            lam = 1.0
            while True:
                trial = U + lam * step
                Ft = evaluate(trial)
                nt = np.max(np.abs(Ft))
                if nt < norm or lam < 1e-3 or nt <= 1e-13 * (1 + np.max(np.abs(trial))):
                    break
                lam /= 2
            U, Fv, norm = trial, Ft, nt
            if np.max(np.abs(lam * step)) <= 1e-10 * (1 + np.max(np.abs(U))):
                break
        else:
            b = int(np.argmax(np.max(np.abs(Fv[: nst * n].reshape(nst, n)), axis=1)))
            raise ConvergenceError(
                f"stable inverse of {self.crane.name!r}: Newton's method on the boundary-value problem did not converge "
                f"(largest residual {norm:.3g} at t = {ts[b]:.6g} s); check the trajectory's feasibility or set a "
                "shorter pre_actuation/post_actuation"
            )
        Y = U[m:].reshape(nst, n)
        ends = np.empty((N + 1, n))
        ends[1:] = Y[2::3]
        z, _ = self._algebraic(float(mesh[0]), U[:nq], U[nq:m], ye0[m:].copy(), np.zeros(nq), f.jets([mesh[0]])[0])
        ends[0, :m], ends[0, m:] = U[:m], z
        return ends[idx]

    NEWTON_ITERATIONS = 30


def extended_grid(problem, t: np.ndarray) -> tuple[np.ndarray, tuple[float, float]]:
    """The extended grid that the stable inverse of ``problem`` gave for
    the grid ``t``, and the maneuver's ``(t0, tf)`` (for
    :class:`~servodae.Solution`)."""
    memo = problem.cache("_internal_solutions", dict)
    try:
        return memo[("stable-grid", np.asarray(t, dtype=float).tobytes())]
    except KeyError:
        raise ValueError(f"values of {problem.name!r} do not match the grid of {len(t)} times") from None
