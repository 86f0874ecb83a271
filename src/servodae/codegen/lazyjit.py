"""Numba's ``njit`` for the generated kernel modules, applied on first use.

A generated module (:mod:`.kernels`) holds its kernels twice: as Numba
functions and as their C twin.  With the C twin (the loops are always C,
:mod:`.runtime`) the Numba functions are never called, and importing Numba
for them cost 0.15-0.3 s of a cached ``servodae solve`` (its import alone;
``bench/startup.py``).  ``njit(**options)`` here returns a placeholder that
keeps the function and the options; the first attribute access or call of
any placeholder of a module turns all of them into Numba dispatchers at once
(:func:`materialize`), so that one kernel can inline another
(``inline='always'``) as before, and Numba's on-disk cache finds the same
functions (same file, same names, same source).
"""

from __future__ import annotations

import threading

__all__ = ["njit", "materialize"]

_LOCK = threading.RLock()


class Deferred:
    """A function to be compiled by ``numba.njit(**options)`` on first use."""

    __slots__ = ("func", "options")

    def __init__(self, func, options: dict):
        self.func = func
        self.options = options

    def _real(self):
        g = self.func.__globals__
        materialize(g)
        return g[self.func.__name__]

    def __getattr__(self, name):
        return getattr(self._real(), name)

    def __call__(self, *args, **kwargs):
        return self._real()(*args, **kwargs)

    def __repr__(self) -> str:
        return f"<deferred Numba function {self.func.__name__}>"


def njit(**options):
    """``numba.njit(**options)``, deferred until the function is first used."""

    def deco(func):
        return Deferred(func, options)

    return deco


def materialize(module_globals: dict) -> None:
    """Replace every :class:`Deferred` of a module by its Numba dispatcher
    (after checking the module's Numba cache files, which Numba reads at a
    function's first call)."""
    with _LOCK:
        todo = [(k, v) for k, v in module_globals.items() if isinstance(v, Deferred)]
        if not todo:
            return
        import numba

        check = module_globals.get("_BEFORE_NUMBA")  # set by the loader (kernels._exec_module)
        if check is not None:
            check()
        for k, v in todo:
            module_globals[k] = numba.njit(**v.options)(v.func)
