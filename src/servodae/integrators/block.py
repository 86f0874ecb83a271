"""Pointwise solution of a purely algebraic DAE along a time grid.

For a differentially flat problem the index-1 form (13a)-(13d) has no
differential variables left (seed Sect. 3.3.1): at each time its equations
are solved for all unknowns.  When the generated kernels expose a block
lower-triangular structure (:func:`servodae.codegen.kernels.block_triangular`:
(13b) ``h_bar(t, p) = 0`` for ``p``, then (13c), (13d), (13a), each linear in
its unknowns) the compiled ``block_run`` solves the blocks one after another,
Newton only on the nonlinear block; otherwise Newton runs on the whole
system (``bdf_run`` with no differential components).  Each time starts from
the solution at the previous one (continuation), so the grid must be
increasing and fine enough not to jump between solution branches.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .base import AlgebraicSolver, check_status

__all__ = ["BlockSolve"]

#: Grids at least this long are cut into one chunk per core (the loop
#: releases the GIL); below it the threads cost more than they save.
PARALLEL_POINTS = 200_000


class BlockSolve(AlgebraicSolver):
    """Exact (to Newton's tolerance) pointwise solve of an algebraic DAE.

    ``guess`` is the Newton start at ``t[0]``, not a consistent value: the
    solution at ``t[0]`` is computed too.  Newton's tolerance 1e-10 is on the
    increments of a quadratically convergent iteration, so the result is at
    round-off.
    """

    name = "block solve"
    tol = 1e-10
    maxit = 30

    def _solve(self, form, t, guess, gam, par, stats, what):
        Y = np.empty((t.size, form.n))
        info = np.zeros(4, dtype=np.int64)
        finfo = np.zeros(2)
        st = np.zeros(3, dtype=np.int64)
        mod = form.kernels.module
        if mod.NBLK:
            self._blocks(form, t, gam, guess, Y, info, finfo, st, par)
        else:
            mod.bdf_run(np.array([1.0, -1.0]), 1.0, guess[None, :], gam, par, 1e-12, self.maxit, Y, info, finfo, st)
        stats.add(st, t.size)
        check_status(form, info, finfo, t, what)
        return Y

    def integrate(self, form, t, y0, gam=None, par=None, what: str | None = None):
        """The former name of :meth:`solve`, for the callers in
        ``reference.py`` and ``studies/sweep.py`` until they call ``solve``."""
        return self.solve(form, t, y0, gam, par, what)

    def _blocks(self, form, grid, gam, y0, Y, info, finfo, stats, par=None) -> None:
        """``block_run`` along ``grid``; long grids in one chunk per core,
        each chunk started from the solution at its first time, continued
        there from ``grid[0]`` on a coarse path."""
        mod, tol, maxit = form.kernels.module, self.tol, self.maxit
        par = form.params if par is None else par
        ncpu = min(os.cpu_count() or 1, 8)
        if grid.size < PARALLEL_POINTS or ncpu < 2:
            mod.block_run(grid, gam, par, y0, tol, maxit, Y, info, finfo, stats)
            return
        cuts = np.linspace(0, grid.size, ncpu + 1).astype(int)
        starts = []
        for c in cuts[:-1]:
            if c == 0:
                starts.append(y0)
                continue
            path = np.linspace(grid[0], grid[c], 401)
            Yc = np.empty((path.size, Y.shape[1]))
            mod.block_run(path, form.jets(path), par, y0, tol, maxit, Yc, info, finfo, stats)
            if info[0] != 0:  # report it on the full grid, sequentially
                info[:] = 0
                mod.block_run(grid, gam, par, y0, tol, maxit, Y, info, finfo, stats)
                return
            starts.append(Yc[-1].copy())
        infos = [np.zeros(4, dtype=np.int64) for _ in starts]
        finfos = [np.zeros(2) for _ in starts]
        statss = [np.zeros(3, dtype=np.int64) for _ in starts]

        def run(k):
            a, b = cuts[k], cuts[k + 1]
            mod.block_run(grid[a:b], gam[a:b], par, starts[k], tol, maxit, Y[a:b], infos[k], finfos[k], statss[k])

        with ThreadPoolExecutor(len(starts)) as pool:
            list(pool.map(run, range(len(starts))))
        for k, (inf, finf, st) in enumerate(zip(infos, finfos, statss)):
            stats += st
            if inf[0] != 0 and info[0] == 0:
                info[:] = inf
                info[1] += cuts[k]
                finfo[:] = finf
