"""The time loops of ``codegen/runtime.c`` with the two kernel backends that
feed them: the C kernels and the Numba kernels (by the address of their C
wrappers), in one process.

    python bench/loops.py

For each case the same kernel module is bound twice to the C loops: with
its C twin (the default) and with its Numba functions (``SERVODAE_KERNELS=numba``).
Each run is checked to give the same numbers bit for bit, then timed (best
of 5); printed: ns a step and the ratio C / Numba.  Then a fresh process,
everything cached, from its first line to the end of its first loop call
(the planar crane's flat form), with each backend: with the C kernels
Numba is never imported.

Until issue 21 the loops had a Numba twin (``codegen/loops.py``); this
script compared the two runtimes then (the figures are in
``codegen/runtime.py`` and ``bench/README.md``).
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
    """A copy of the kernel module ``mod`` with its Numba kernels bound to the C loops."""
    twin = types.ModuleType(mod.__name__ + "_numba_kernels")
    twin.__dict__.update({k: v for k, v in mod.__dict__.items() if k not in ("_KERNELS", "_CLIB")})
    twin._CLIB = None
    kernels._attach_loops(twin)
    assert twin._KERNELS == "Numba"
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


def radau_case(model: str, dt: float):
    crane = servodae.models.get(model)
    f = formulation(crane, METHOD_SPECS["radau"].form)
    t = servodae.solving.time_grid(crane.reference, dt)
    y0 = f.y_from_state(exact_reference(crane).state(t[0]))
    from servodae.integrators.radau import RadauIIA

    W, c = RadauIIA.W, RadauIIA.c
    stages = (t[:-1, None] + dt * c[None, :]).ravel()
    gam = f.jets(stages)

    def run(mod):
        Y = np.empty((t.size - 1, f.n))
        info, finfo, st = np.zeros(4, dtype=np.int64), np.zeros(2), np.zeros(3, dtype=np.int64)
        mod.radau_run(dt, y0, gam, f.params, W, c, 1e-10, 25, Y, info, finfo, st)
        assert info[0] == 0, info
        return Y

    return f"{model} radau dt={dt:g}", t.size - 1, f.kernels.module, run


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
import numpy as np
t = np.linspace(0.0, 1.0, 3)
Y = np.zeros((3, f.n))
f.kernels.module.outputs_run(Y, f.jets(t), f.params, np.empty((3, f.kernels.module.NOUT)))
t3 = time.perf_counter()
print(f"{t3 - t0:.3f} {'numba' in sys.modules}")
"""


def first_call(backend: str) -> tuple[float, bool]:
    env = dict(os.environ, SERVODAE_KERNELS=backend)
    res = subprocess.run([sys.executable, "-c", FIRST_CALL], capture_output=True, text=True, env=env, check=True)
    dt, numba = res.stdout.split()
    return float(dt), numba == "True"


def main() -> None:
    if kernels.c_compiler() is None:
        raise SystemExit("no C compiler: servodae cannot build its loops (install gcc or set CC)")
    cases = [
        bdf_case("planar", "be-redundant", 1e-2),
        bdf_case("planar", "bdf3", 1e-2),
        radau_case("planar", 1e-2),
        bdf_case("rotary", "be-redundant", 1e-4),
        bdf_case("planar", "bdf3", 1e-4),
        bdf_case("chain", "be-minimal", 1e-3),
        block_case("rotary", 1e-4),
    ]
    print(f"{'case (the C loops)':40s} {'steps':>8s} {'C kernels ns/step':>18s} {'Numba kernels ns/step':>22s} {'C/Numba':>8s}")
    for name, steps, mod, run in cases:
        twin = _numba_twin(mod)
        assert mod._KERNELS == "C"
        a, b = run(mod), run(twin)
        assert np.array_equal(a, b), f"{name}: the C and Numba kernels differ"
        tc, tn = _best(lambda: run(mod)), _best(lambda: run(twin))
        print(f"{name:40s} {steps:8d} {1e9 * tc / steps:18.1f} {1e9 * tn / steps:22.1f} {tc / tn:8.2f}")
    for _ in range(2):  # the first run may compile the Numba kernels
        nb, nb_imported = first_call("numba")
    c, c_imported = first_call("c")
    print(f"\nfresh process to its first loop call (everything cached): C kernels {c:.3f} s (Numba imported: {c_imported}), "
          f"Numba kernels {nb:.3f} s (Numba imported: {nb_imported})")


if __name__ == "__main__":
    main()
