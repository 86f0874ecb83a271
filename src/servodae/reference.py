"""The exact inverse ("REF"): the flat index-1 form (13a)-(13d) solved
pointwise along the time grid by the compiled block solve, with
continuation from ``t0``; every time-stepping method takes its consistent
initial values from it."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import sympy as sp

from .errors import ConvergenceError, InfeasibleTrajectoryError, ModelError
from .formulations import Formulation, formulation
from .problems import CraneProblem
from .symbolic import derivative
from .symbolic import matrix_function as _matrix_function

__all__ = ["FlatReference", "minimal_state"]

class FlatReference:
    """The exact inverse from the index-1 form (13a)-(13d) ("REF").

    Purely algebraic when ``a = n - a``: at each time the ``4a`` equations
    are solved by Newton's method, continued from the previous time (the
    times are visited in increasing order, with extra points where they are
    far apart, so that Newton never jumps to the mirror branch
    ``(l, phi) -> (-l, phi + pi)``).  The loop is compiled.
    """

    def __init__(self, crane: CraneProblem):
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
        for s in self.crane.p:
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
        dense = t.size > 1 and t[0] <= ref.t0 and np.all(np.diff(t) > 0) and np.max(np.diff(t)) <= span / 400
        if dense:
            # a sorted grid from t0 on is its own continuation path
            grid, order, idx = t, None, None
        else:
            # continuation grid: requested times plus a fine uniform grid from t0
            lo = min(ref.t0, t.min())
            order = np.argsort(t, kind="stable")
            ts = t[order]
            fine = np.linspace(ref.t0, max(ts.max(), ref.t0), 401) if ts.max() > ref.t0 else np.array([ref.t0])
            grid = np.union1d(np.concatenate([[lo], fine]), ts)
            idx = np.searchsorted(grid, ts)
        gam = crane.reference_jets(grid)
        Y = np.empty((grid.size, self.form.n))
        info = np.zeros(4, dtype=np.int64)
        finfo = np.zeros(2)
        stats = np.zeros(3, dtype=np.int64)
        mod = self.form.kernels.module
        if mod.NBLK:
            self._block_solve(grid, gam, Y, info, finfo, stats)
        else:
            mod.bdf_run(np.array([1.0, -1.0]), 1.0, self._guess()[None, :], gam, crane.param_values(), 1e-12, 30, Y, info, finfo, stats)
        if info[0] != 0:
            from .analysis.feasibility import check_feasibility

            check_feasibility(crane, reference_only=True)  # the clearer message, if it applies
            _raise(self.form, info, finfo, grid, "flat reference (13a)-(13d)")
        if dense:
            return t, Y, gam
        Yt = np.empty((t.size, Y.shape[1]))
        Yt[order] = Y[idx]
        gt = np.empty((t.size, gam.shape[1]))
        gt[order] = gam[idx]
        return t, Yt, gt

    def _block_solve(self, grid, gam, Y, info, finfo, stats) -> None:
        """The compiled block solve of (13) along ``grid``.

        Long grids are cut into one chunk per core; each chunk starts from
        the solution at its first time, continued there from ``t0`` on a
        coarse grid, and the chunks run in threads (the loop releases the
        GIL).  Newton's tolerance 1e-10 is on the increments of a
        quadratically convergent iteration, so the result is at round-off.
        """
        mod, par, tol = self.form.kernels.module, self.crane.param_values(), 1e-10
        ncpu = min(os.cpu_count() or 1, 8)
        if grid.size < 200_000 or ncpu < 2:
            mod.block_run(grid, gam, par, self._guess(), tol, 30, Y, info, finfo, stats)
            return
        cuts = np.linspace(0, grid.size, ncpu + 1).astype(int)
        starts = []
        for c in cuts[:-1]:
            if c == 0:
                starts.append(self._guess())
                continue
            path = np.linspace(grid[0], grid[c], 401)
            Yc = np.empty((path.size, Y.shape[1]))
            mod.block_run(path, self.crane.reference_jets(path), par, self._guess(), tol, 30, Yc, info, finfo, stats)
            if info[0] != 0:  # report it on the full grid, sequentially
                info[:] = 0
                mod.block_run(grid, gam, par, self._guess(), tol, 30, Y, info, finfo, stats)
                return
            starts.append(Yc[-1].copy())
        infos = [np.zeros(4, dtype=np.int64) for _ in starts]
        finfos = [np.zeros(2) for _ in starts]
        statss = [np.zeros(3, dtype=np.int64) for _ in starts]

        def run(k):
            a, b = cuts[k], cuts[k + 1]
            mod.block_run(grid[a:b], gam[a:b], par, starts[k], tol, 30, Y[a:b], infos[k], finfos[k], statss[k])

        with ThreadPoolExecutor(len(starts)) as pool:
            list(pool.map(run, range(len(starts))))
        for k, (inf, finf, st) in enumerate(zip(infos, finfos, statss)):
            stats += st
            if inf[0] != 0 and info[0] == 0:
                info[:] = inf
                info[1] += cuts[k]
                finfo[:] = finf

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
        crane = self.crane
        t0 = crane.reference.t0 if t0 is None else t0
        t, Y, gam = self.solve([t0])
        vals = self.form.named(Y, gam)
        st = {}
        for s in crane.p:
            st[s] = vals[s.name][0]
            st[derivative(s)] = vals[s.name + "_hat"][0]
            st[derivative(s, 2)] = vals[s.name + "_tilde"][0]
        jets = gam[0].reshape(-1, crane.a)
        for i, s in enumerate(crane.x):
            for k in range(3):
                st[derivative(s, k)] = jets[k, i]
        for s in crane.u + crane.lam:
            st[s] = vals[s.name][0]
        if crane.minimal is not None:
            st.update(minimal_state(crane, st))
        return st


def _lambdified(crane: CraneProblem):
    hit = getattr(crane, "_inverse_map_fns", None)
    if hit is None:
        mu, phi = crane.minimal
        Dphi = phi.jacobian(sp.Matrix(mu))
        mud = sp.Matrix([derivative(s) for s in mu])
        gdot = (Dphi * mud).jacobian(sp.Matrix(mu)) * mud  # d/dt(Dphi) mu', (20)
        args = list(mu) + list(mud)
        hit = tuple(_matrix_function(args, e) for e in (phi, Dphi, gdot))
        crane._inverse_map_fns = hit
    return hit


def minimal_state(crane: CraneProblem, st: dict) -> dict:
    """``mu, mu', mu''`` from ``q, q', q''`` by Gauss-Newton on ``phi(mu) = q``."""
    mu, _ = crane.minimal
    f_phi, f_D, f_g = _lambdified(crane)
    q = np.array([st[s] for s in crane.q])
    qd = np.array([st[derivative(s)] for s in crane.q])
    qdd = np.array([st[derivative(s, 2)] for s in crane.q])
    m = np.array([crane.initial_guess.get(s, 0.0) for s in mu])
    z = np.zeros(len(mu))
    for _ in range(50):
        r = np.asarray(f_phi(*m, *z), dtype=float).ravel() - q
        D = np.asarray(f_D(*m, *z), dtype=float)
        dm = np.linalg.lstsq(D, -r, rcond=None)[0]
        m += dm
        if np.max(np.abs(dm)) < 1e-14 * (1 + np.max(np.abs(m))):
            break
    r = np.asarray(f_phi(*m, *z), dtype=float).ravel() - q
    if np.max(np.abs(r)) > 1e-8 * (1 + np.max(np.abs(q))):
        raise ModelError(f"the configuration q = {q} is not in the range of the coordinate map phi (residual {np.max(np.abs(r)):.3g})")
    D = np.asarray(f_D(*m, *z), dtype=float)
    md = np.linalg.lstsq(D, qd, rcond=None)[0]
    gd = np.asarray(f_g(*m, *md), dtype=float).ravel()
    mdd = np.linalg.lstsq(D, qdd - gd, rcond=None)[0]
    out = {}
    for i, s in enumerate(mu):
        out[s], out[derivative(s)], out[derivative(s, 2)] = m[i], md[i], mdd[i]
    return out


def _raise(form: Formulation, info, finfo, times, what: str):
    code, step = int(info[0]), int(info[1])
    t = times[step] if step < len(times) else float("nan")
    if code == 2:
        k = int(info[3])
        name = form.condition_names[k]
        if form.index > 1:
            # the exact (flat) solution decides: infeasible path or a Newton jump
            try:
                FlatReference(form.crane).solve([t])
            except InfeasibleTrajectoryError:
                raise
            raise ConvergenceError(
                f"{what}: Newton's method jumped to the mirror branch at t = {t:.6g} s ({name} became negative, "
                "while the exact solution keeps it positive); reduce dt"
            )
        raise InfeasibleTrajectoryError(
            f"{what}: {name} is not positive at t = {t:.6g} s; {form.condition_remedies[k]}"
        )
    eq = form.equation_name(int(info[2]))
    if code == 4:
        raise ConvergenceError(
            f"{what}: the Newton iterate became non-finite at t = {t:.6g} s (in {eq}, e.g. a division by a rope "
            "length l = 0); reduce dt or check the trajectory's feasibility"
        )
    if code == 3:
        raise ConvergenceError(
            f"{what}: singular Newton matrix at t = {t:.6g} s (largest residual in {eq}); "
            "Assumption 1 may fail there (check with servodae analyze), or reduce dt"
        )
    raise ConvergenceError(
        f"{what}: Newton's method did not converge at t = {t:.6g} s (residual {finfo[0]:.3g}, largest in {eq}); "
        "reduce dt or check the trajectory's feasibility"
    )
