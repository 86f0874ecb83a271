"""The time loops in C (``codegen/runtime.c``) against their Numba twins
(``codegen/loops.py``), both calling the same C kernels, in one process.

    python bench/loops.py

For each case the same kernel module is bound twice: to the C loops (the
default with a C compiler) and to the Numba loops (what servodae used with
the C kernels before).  Each run is checked to give the same numbers bit
for bit, then timed (best of 5); printed: ns a step and the ratio
C / Numba.  Then a fresh process, everything cached, from its first line to the end of
its first loop call (the planar crane's flat form): with the C loops Numba
is never imported, with the Numba loops its import and the load of its
cached loop come first.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
import types

import numpy as np

import servodae
from servodae.codegen import kernels
from servodae.formulations import formulation
from servodae.integrators.bdf import BDF_ALPHA
from servodae.reference import exact_reference
from servodae.solving import METHOD_SPECS

REPEATS = 5


def _numba_twin(mod):
    """A copy of the kernel module ``mod`` bound to the Numba loops."""
    twin = types.ModuleType(mod.__name__ + "_numba_loops")
    twin.__dict__.update({k: v for k, v in mod.__dict__.items() if k not in ("_LOOPS", "_FIRST_CLASS")})
    old = os.environ.get("SERVODAE_LOOPS")
    os.environ["SERVODAE_LOOPS"] = "numba"
    try:
        kernels._attach_loops(twin)
    finally:
        if old is None:
            del os.environ["SERVODAE_LOOPS"]
        else:
            os.environ["SERVODAE_LOOPS"] = old
    assert twin._LOOPS == "Numba"
    return twin


def _best(fn) -> float:
    fn()
    best = np.inf
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bdf_case(model: str, method: str, dt: float):
    crane = servodae.models.get(model)
    spec = METHOD_SPECS[method]
    f = formulation(crane, spec.form)
    t = servodae.solving.time_grid(crane.reference, dt)
    y0 = f.y_from_state(exact_reference(crane).state(t[0]))
    gam = f.jets(t)
    k = {"be-redundant": 1, "bdf2": 2, "bdf3": 3, "be-minimal": 1}[method]
    alpha = np.array(BDF_ALPHA[k])
    hist = np.array([y0] * max(k, 2))

    def run(mod):
        Y = np.empty((t.size - 1, f.n))
        info, finfo, st = np.zeros(4, dtype=np.int64), np.zeros(2), np.zeros(3, dtype=np.int64)
        mod.bdf_run(alpha, dt, hist, gam[1:], f.params, 1e-10, 25, Y, info, finfo, st)
        assert info[0] == 0, info
        return Y

    return f"{model} {method} dt={dt:g}", t.size - 1, f.kernels.module, run


def block_case(model: str, dt: float):
    crane = servodae.models.get(model)
    f = formulation(crane, "flat")
    t = servodae.solving.time_grid(crane.reference, dt)
    gam = f.jets(t)
    y0 = f.y_from_state(exact_reference(crane).state(t[0]))

    def run(mod):
        Y = np.empty((t.size, f.n))
        info, finfo, st = np.zeros(4, dtype=np.int64), np.zeros(2), np.zeros(3, dtype=np.int64)
        mod.block_run(t, gam, f.params, y0, 1e-12, 25, Y, info, finfo, st)
        assert info[0] == 0, info
        return Y

    return f"{model} flat (block solve) dt={dt:g}", t.size, f.kernels.module, run


FIRST_CALL = r"""
import os, sys, time
t0 = time.perf_counter()
import servodae
from servodae.formulations import formulation
f = formulation(servodae.models.get("planar"), "flat")
t1 = time.perf_counter()
import numpy as np
t = np.linspace(0.0, 1.0, 3)
Y = np.zeros((3, f.n))
t2 = time.perf_counter()
f.kernels.module.outputs_run(Y, f.jets(t), f.params, np.empty((3, f.kernels.module.NOUT)))
t3 = time.perf_counter()
print(f"{t3 - t0:.3f} {'numba' in sys.modules}")
"""


def first_call(loops: str) -> tuple[float, bool]:
    env = dict(os.environ, SERVODAE_LOOPS=loops)
    res = subprocess.run([sys.executable, "-c", FIRST_CALL], capture_output=True, text=True, env=env, check=True)
    dt, numba = res.stdout.split()
    return float(dt), numba == "True"


def main() -> None:
    if kernels.c_compiler() is None:
        raise SystemExit("no C compiler: the C loops are not built")
    cases = [bdf_case("rotary", "be-redundant", 1e-4), bdf_case("planar", "bdf3", 1e-4), bdf_case("chain", "be-minimal", 1e-3), block_case("rotary", 1e-4)]
    print(f"{'case':40s} {'steps':>8s} {'C ns/step':>10s} {'Numba ns/step':>14s} {'C/Numba':>8s}")
    for name, steps, mod, run in cases:
        twin = _numba_twin(mod)
        assert mod._LOOPS == "C"
        a, b = run(mod), run(twin)
        assert np.array_equal(a, b), f"{name}: the C and Numba loops differ"
        tc, tn = _best(lambda: run(mod)), _best(lambda: run(twin))
        print(f"{name:40s} {steps:8d} {1e9 * tc / steps:10.1f} {1e9 * tn / steps:14.1f} {tc / tn:8.2f}")
    for _ in range(2):  # the first run may compile the Numba loop
        nb, nb_imported = first_call("numba")
    c, c_imported = first_call("c")
    print(f"\nfresh process to its first loop call (everything cached): C {c:.3f} s (Numba imported: {c_imported}), Numba {nb:.3f} s (Numba imported: {nb_imported})")


if __name__ == "__main__":
    main()
