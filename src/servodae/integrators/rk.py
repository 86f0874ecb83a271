"""Stiffly accurate implicit Runge-Kutta methods, given by their Butcher tableau.

A subclass of :class:`RungeKutta` sets the tableau ``A`` (invertible) and
the nodes ``c``, its ``name`` and its ``orders``; the compiled loop
``radau_run`` (:mod:`servodae.codegen.runtime`) solves the stage equations

.. math::

    F\\bigl(Y_i,\\; \\tfrac{1}{h} \\textstyle\\sum_j W_{ij} (Y_j - y_n),\\;
    t_n + c_i h\\bigr) = 0, \\qquad W = A^{-1}, \\qquad y_{n+1} = Y_s,

by Newton's method on all stages at once, with the inputs at the stage
times.  This is the Runge-Kutta method for an implicit DAE ``F(y, y', t) =
0`` whenever ``b`` is the last row of ``A`` (stiffly accurate: ``c_s = 1``),
as for Radau IIA and Lobatto IIIC (Hairer & Wanner II, Sect. VI.1, VII.4).
The loop takes three stages.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from .base import Integrator, RunStats, check_status

__all__ = ["RungeKutta", "rk_steps", "STAGES"]

#: The number of stages the compiled loop ``radau_run`` takes: the Python
#: wrappers of the loops give it the inputs of three stages per step
#: (:func:`servodae.codegen.loader._attach_loops`).
STAGES = 3


class RungeKutta(Integrator):
    """A stiffly accurate implicit Runge-Kutta method (see the module docstring).

    Subclasses set ``A`` (shape ``(s, s)``, invertible), ``c`` (shape
    ``(s,)``, ``c = A 1``, ``c[-1] = 1``), ``name`` and ``orders``; the
    tableau is checked when the class is defined.

    Examples
    --------
    >>> import numpy as np
    >>> class LobattoIIIC(RungeKutta):
    ...     name = "Lobatto IIIC"
    ...     A = np.array([[1 / 6, -1 / 3, 1 / 6], [1 / 6, 5 / 12, -1 / 12], [1 / 6, 2 / 3, 1 / 6]])
    ...     c = np.array([0.0, 0.5, 1.0])
    ...     orders = {"positions": 4, "velocities": 2, "index3": 1}
    >>> LobattoIIIC.W.shape
    (3, 3)
    """

    A: ClassVar[np.ndarray]
    c: ClassVar[np.ndarray]
    #: ``A^-1``, computed from ``A`` when the class is defined.
    W: ClassVar[np.ndarray]

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "A" not in cls.__dict__ and "c" not in cls.__dict__:
            return  # inherits its tableau
        A = np.asarray(cls.A, dtype=float)
        c = np.asarray(cls.c, dtype=float)
        who = f"Runge-Kutta method {cls.__name__}"
        if A.shape != (STAGES, STAGES) or c.shape != (STAGES,):
            raise ValueError(f"{who}: A has shape {A.shape} and c {c.shape}; the compiled loop takes {STAGES} stages, A (3, 3) and c (3,)")
        if not np.allclose(A.sum(axis=1), c, rtol=0, atol=1e-14):
            raise ValueError(f"{who}: the nodes c = {c.tolist()} are not the row sums of A {A.sum(axis=1).tolist()}; give c = A @ 1")
        if c[-1] != 1.0:
            raise ValueError(f"{who}: c[-1] = {float(c[-1]):g}, not 1; the loop takes y_(n+1) = Y_s, which needs a stiffly accurate method (b = last row of A)")
        if not np.linalg.cond(A) < 1e12:
            raise ValueError(f"{who}: A is singular (condition {np.linalg.cond(A):.3g}); the loop needs W = A^-1")
        cls.A, cls.c, cls.W = A, c, np.linalg.inv(A)

    def _integrate(self, form, t, y0, gam, par, stats):
        return rk_steps(self.W, self.c, self.name, self, form, t, y0, stats, par)


def rk_steps(W, c, name: str, newton, form, t: np.ndarray, y0: np.ndarray, stats: RunStats, par=None, count_steps: bool = True) -> np.ndarray:
    """Steps of the Runge-Kutta method ``(W = A^-1, c)`` along the
    equidistant grid ``t``; the unknowns at ``t[1:]``.

    ``newton`` gives Newton's ``tol`` and ``maxit``; the inputs are
    evaluated at the stage times ``t_n + c_i h`` by ``form.jets``.
    """
    h = t[1] - t[0]
    n = t.size - 1
    Y = np.empty((n, form.n))
    ts = (t[:-1, None] + h * c[None, :]).ravel()
    gam = form.jets(ts)
    info = np.zeros(4, dtype=np.int64)
    finfo = np.zeros(2)
    st = np.zeros(3, dtype=np.int64)
    par = form.params if par is None else par
    form.kernels.module.radau_run(h, y0, gam, par, W, c, newton.tol, newton.maxit, Y, info, finfo, st)
    stats.add(st, n if count_steps else 0)
    check_status(form, info, finfo, t[1:], f"{name} on {form.name}")
    return Y
