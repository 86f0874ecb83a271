"""What a kernel call costs inside a compiled loop, by how the kernel is passed.

    python bench/first_class.py

The measurement behind the kernels' signature (data pointers,
``servodae.codegen.loader.KERNEL_ARGS``), taken when the time loops were
Numba functions that took each model's kernels as first-class functions
(``codegen/loops.py``, removed in issue 21: the loops are ``runtime.c``
now, which calls the same pointer signature, and a Numba kernel is passed
to it by the address of its C wrapper, ``llvm_cfunc_wrapper_name``).  This
script times one Numba loop calling a small residual kernel
``(y, yp, gam, par, r, Jy, Jyp)`` ten million times:

* inlined: the kernel is a global of the loop's module (what each generated
  module did before: the loops compiled again for every model);
* first-class, arrays: ``types.FunctionType`` of a signature with seven
  arrays (each a reference-counted struct of seven words);
* first-class, pointers: the same with data pointers (``_ptr``), the
  signature servodae's kernels have.

The three results are compared (the kernel's output summed) before timing.
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

_P = types.CPointer(types.float64)
RESJAC = types.int64(_P, _P, _P, _P, _P, _P, _P)  # loader.KERNEL_ARGS["_resjac_p"]
A1, A2 = types.float64[::1], types.float64[:, ::1]
ARRAYS = types.int64(A1, A1, A1, A1, A1, A2, A2)
CALLS = 10**7


@intrinsic
def _ptr(typingctx, arr):
    """The data pointer of an array (no reference counting, no copy)."""
    sig = types.CPointer(arr.dtype)(arr)

    def codegen(context, builder, sig, args):
        return context.make_array(sig.args[0])(context, builder, args[0]).data

    return sig, codegen


@njit(ARRAYS)
def kernel_arrays(y, yp, g, p, r, Jy, Jyp):
    r[0] = y[0] * yp[0] + g[0] * p[1]
    Jy[0, 0] = y[1]
    Jyp[0, 3] = 1.0
    return 0


@njit(RESJAC)
def kernel_pointers(y, yp, g, p, r, Jy, Jyp):
    r[0] = y[0] * yp[0] + g[0] * p[1]
    Jy[0] = y[1]
    Jyp[3] = 1.0
    return 0


@njit
def inlined(n, y, yp, gam, par, r, Jy, Jyp):
    s = 0.0
    for i in range(n):
        kernel_arrays(y, yp, gam[i % 10], par, r, Jy, Jyp)
        s += r[0]
    return s


@njit(types.float64(types.FunctionType(ARRAYS), types.int64, A1, A1, A2, A1, A1, A2, A2))
def via_arrays(f, n, y, yp, gam, par, r, Jy, Jyp):
    s = 0.0
    for i in range(n):
        f(y, yp, gam[i % 10], par, r, Jy, Jyp)
        s += r[0]
    return s


@njit(types.float64(types.FunctionType(RESJAC), types.int64, A1, A1, A2, A1, A1, A2, A2))
def via_pointers(f, n, y, yp, gam, par, r, Jy, Jyp):
    s = 0.0
    for i in range(n):
        f(_ptr(y), _ptr(yp), _ptr(gam[i % 10]), _ptr(par), _ptr(r), _ptr(Jy), _ptr(Jyp))
        s += r[0]
    return s


def main() -> None:
    y, yp = np.linspace(1.0, 2.0, 10), np.linspace(0.5, 1.0, 5)
    gam, par = np.linspace(0.0, 1.0, 30).reshape(10, 3), np.array([0.5, 2.0])
    r, Jy, Jyp = np.zeros(10), np.zeros((10, 10)), np.zeros((10, 5))
    runs = {
        "inlined (a loop per model)": lambda n: inlined(n, y, yp, gam, par, r, Jy, Jyp),
        "first-class, 7 arrays": lambda n: via_arrays(kernel_arrays, n, y, yp, gam, par, r, Jy, Jyp),
        "first-class, 7 data pointers": lambda n: via_pointers(kernel_pointers, n, y, yp, gam, par, r, Jy, Jyp),
    }
    ref = None
    for name, run in runs.items():
        got = run(1000)
        ref = got if ref is None else ref
        assert got == ref, (name, got, ref)
        best = min(_timed(run) for _ in range(3))
        print(f"{name:<30} {best / CALLS * 1e9:6.1f} ns a call")


def _timed(run) -> float:
    t0 = time.perf_counter()
    run(CALLS)
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
