"""Cost of the symbolic work against the index: chains of 2, 4 and 8 masses.

A chain of n masses has index 2n + 1 and needs n minimal extensions
(servodae.reductions.servo_forms).  Printed per chain: the time of the
symbolic reduction, of generating the kernels of the exact inverse (SymPy
Jacobians, CSE, printing; empty cache), of Numba's compilation with the first
solve, the size of the
equations (operation count) and the ratio of each to the 2-mass chain, in one
process so that the figures are comparable.

    python bench/servo_scaling.py
"""

from __future__ import annotations

import os
import tempfile
import time

os.environ.setdefault("SERVODAE_CACHE", tempfile.mkdtemp(prefix="servodae-bench-"))

import sympy as sp  # noqa: E402

import servodae  # noqa: E402
from servodae.models.chain import chain  # noqa: E402
from servodae.reductions import servo_forms  # noqa: E402


def main() -> None:
    servo_forms(chain(1))  # warm-up: imports and SymPy's caches
    rows = []
    for n in (2, 4, 8):
        prob = chain(n)
        t0 = time.perf_counter()
        forms = servo_forms(prob)
        t1 = time.perf_counter()
        servodae.formulation(prob, "flat")
        t2 = time.perf_counter()
        sol = servodae.solve(prob, "flat", dt=0.005)
        t3 = time.perf_counter()
        ops = sum(sp.count_ops(e.expr) for e in forms[-1].equations)
        rows.append((n, 2 * n + 1, len(forms) - 1, t1 - t0, t2 - t1, t3 - t2, ops, sol["F"].size))
    base = rows[0]
    print(f"{'masses':>6} {'index':>5} {'rounds':>6} {'reduce s':>9} {'codegen s':>9} {'JIT+solve s':>11} {'ops':>6}   ratios to n = 2 (reduce, codegen, JIT+solve, ops)")
    for n, idx, r, tr, tc, ts, ops, _ in rows:
        print(f"{n:>6} {idx:>5} {r:>6} {tr:>9.2f} {tc:>9.2f} {ts:>11.3f} {ops:>6}   {tr / base[3]:.1f} {tc / base[4]:.1f} {ts / base[5]:.1f} {ops / base[6]:.1f}")
    print(f"servo_scaling: reduce_8_vs_2={rows[-1][3] / base[3]:.1f} codegen_8_vs_2={rows[-1][4] / base[4]:.1f} jit_solve_8_vs_2={rows[-1][5] / base[5]:.1f}")


if __name__ == "__main__":
    main()
