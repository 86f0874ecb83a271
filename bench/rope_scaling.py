"""Cost of the exact inverse by dummy derivatives against the index: ropes of n segments.

A rope of n segments (servodae.models.rope) has index 2n + 3.  The repeated
minimal extension (servodae.reductions.servo_forms) reduces n = 1 and 2 and
does not finish n = 3 (issue 25); the dummy-derivative form
(servodae.reductions.dummy) keeps every derivative as an unknown.  Printed
per n, on an empty kernel cache (one temporary SERVODAE_CACHE for the run,
each n's kernels new):

* model s     -- the ServoProblem in the angles from its energies (Lagrange's
                 equations; what verify simulates), not part of the reduction
* reduce s    -- structural analysis, system Jacobian at random points, the
                 differentiated equations and their block triangular order
* codegen s   -- kernel generation and C compilation (formulation() minus
                 the reduction it repeats)
* solve s     -- the exact inverse on the grid dt = 0.01 s over the 5 s
                 maneuver (501 points, kernels loaded; best of 5)
* step us     -- solve s per grid point
* ops         -- operations (SymPy count_ops) of what the block solve's
                 kernels evaluate: each block's residuals and its Jacobian
                 in the block's unknowns; max eq: the largest residual
* unknowns, blocks, largest block -- of the index-1 form
* minimal ext s -- servo_forms, today's reduction, where it runs (n <= 2)
* verify m    -- the forward check (quintic controls into (1a) in the angles)

and the growth exponent of each column, fitted in n by least squares on
log-log scale (n = 2 .. N: n = 1 carries fixed costs).  Then the controls of
one heavy rope lumped into n masses, converging as n grows (:func:`converge`).

    python bench/rope_scaling.py [N]          # N = 8 by default
"""

from __future__ import annotations

import os
import sys
import tempfile
import time

os.environ["SERVODAE_CACHE"] = tempfile.mkdtemp(prefix="servodae-rope-")

import numpy as np  # noqa: E402
import sympy as sp  # noqa: E402

import servodae  # noqa: E402
from servodae.formulations import formulation  # noqa: E402
from servodae.models.chain import chain  # noqa: E402
from servodae.models.rope import rope  # noqa: E402
from servodae.reductions import REDUCTIONS, servo_forms  # noqa: E402
from servodae.reductions.dummy import dummy_form  # noqa: E402
from servodae.studies.dummy import dummy_inverse  # noqa: E402
from servodae.solution import Solution  # noqa: E402
from servodae.solving import time_grid  # noqa: E402

VERIFY_UP_TO = 5  # the forward model in the angles is the slow part beyond (dense M of n + 2 angles)
MINIMAL_UP_TO = 2


def _ops(dae) -> tuple[int, int]:
    from servodae.codegen.kernels import block_triangular

    total, biggest = 0, 0
    for rows, cols in block_triangular(dae):
        unknowns = [dae.z[j] for j in cols]
        for i in rows:
            e = dae.equations[i].expr
            n = sp.count_ops(e)
            biggest = max(biggest, n)
            total += n + sum(sp.count_ops(sp.diff(e, u)) for u in unknowns)
    return total, biggest


def measure(n: int) -> dict:
    t0 = time.perf_counter()
    prob = rope(n)
    t1 = time.perf_counter()
    REDUCTIONS["dummy"].check(prob)  # the structural analysis (kept on the problem)
    dae = dummy_form(prob)
    t2 = time.perf_counter()
    rebuild = time.perf_counter()
    dummy_form(prob)
    rebuild = time.perf_counter() - rebuild
    t3 = time.perf_counter()
    formulation(prob, "dummy")
    t4 = time.perf_counter()
    t = time_grid(prob.reference, 0.01)
    solves = []
    for _ in range(5):
        a = time.perf_counter()
        values = dummy_inverse(prob, t)
        solves.append(time.perf_counter() - a)
    ops, biggest = _ops(dae)
    blocks = {}
    for e in dae.equations:
        blocks[e.label] = blocks.get(e.label, 0) + 1
    row = dict(
        n=n,
        index=2 * n + 3,
        model=t1 - t0,
        reduce=t2 - t1,
        codegen=max(t4 - t3 - rebuild, 0.0),
        solve=min(solves),
        step=min(solves) / t.size * 1e6,
        ops=ops,
        max_eq=biggest,
        unknowns=len(dae.z),
        blocks=len(blocks),
        largest=max(blocks.values()),
        minimal=None,
        verify=None,
    )
    if n <= MINIMAL_UP_TO:
        a = time.perf_counter()
        servo_forms(rope(n))
        row["minimal"] = time.perf_counter() - a
    if n <= VERIFY_UP_TO:
        row["verify"] = servodae.verify(Solution(t, values, prob)).max_deviation
    return row


def exponent(ns, ys) -> float:
    ns, ys = np.asarray(ns, dtype=float), np.asarray(ys, dtype=float)
    keep = (ns >= 2) & (ys > 0)
    return float(np.polyfit(np.log(ns[keep]), np.log(ys[keep]), 1)[0])


def main() -> None:
    N = int(sys.argv[1]) if len(sys.argv) > 1 else 8
    formulation(chain(2), "dummy")  # warm-up: imports, SymPy's caches, the shared C loops
    rows = []
    head = (
        f"{'n':>2} {'index':>5} {'unknowns':>8} {'blocks':>6} {'largest':>7} {'model s':>8} {'reduce s':>8} {'codegen s':>9} "
        f"{'solve s':>8} {'step us':>8} {'ops':>7} {'max eq':>6} {'min.ext s':>9} {'verify m':>9}"
    )
    print(head, flush=True)
    for n in range(1, N + 1):
        r = measure(n)
        rows.append(r)
        mext = f"{r['minimal']:9.2f}" if r["minimal"] is not None else f"{'-':>9}"
        ver = f"{r['verify']:9.1e}" if r["verify"] is not None else f"{'-':>9}"
        print(
            f"{r['n']:>2} {r['index']:>5} {r['unknowns']:>8} {r['blocks']:>6} {r['largest']:>7} {r['model']:8.2f} {r['reduce']:8.2f} "
            f"{r['codegen']:9.2f} {r['solve']:8.3f} {r['step']:8.1f} {r['ops']:>7} {r['max_eq']:>6} {mext} {ver}",
            flush=True,
        )
    ns = [r["n"] for r in rows]
    fits = {k: exponent(ns, [r[k] for r in rows]) for k in ("unknowns", "model", "reduce", "codegen", "solve", "step", "ops", "max_eq")}
    print("growth exponents p in cost ~ n^p (least squares on log-log, n = 2 .." + f" {N}): " + ", ".join(f"{k} {v:.2f}" for k, v in fits.items()))
    total = [r["reduce"] + r["codegen"] + r["solve"] for r in rows]
    print("rope_scaling: " + " ".join(f"n{r['n']}_reduce_codegen_solve_s={t:.1f}" for r, t in zip(rows, total)))


def converge(ns=(1, 2, 3, 4, 6), Lc=2.0, M=100.0, tf=5.0) -> None:
    """Controls converging as n grows: one uniform heavy rope (length ``Lc``
    below the trolley, mass ``M``) lumped into ``n`` equal masses on ``n``
    segments, its free end moved 3 m horizontally (nonlinear, large swing;
    the winch rope keeps its length to second order), the maneuver the same
    for every n (at rest to order 14)."""
    sols = {}
    t = np.linspace(0.0, tf, 501)
    for n in ns:
        kw = dict(masses=[M / n] * (n - 1), L=Lc / n) if n > 1 else {}
        prob = rope(n, start=(0.0, -Lc), end=(3.0, -Lc), tf=tf, rest_order=14, m=M / n, **kw)
        sols[n] = dummy_inverse(prob, t)
    print(f"\ncontrols of a {Lc:g} m, {M:g} kg heavy rope lumped into n masses, against n = {ns[-1]} (max |difference|, and relative to max |u|)")
    last = sols[ns[-1]]
    print(f"{'n':>2} {'F_t N':>10} {'M_w N m':>10} {'s m':>10} {'rel F_t':>9} {'rel M_w':>9}")
    for n in ns[:-1]:
        d = {k: float(np.max(np.abs(sols[n][k] - last[k]))) for k in ("F_t", "M_w", "s")}
        rel = {k: d[k] / float(np.max(np.abs(last[k]))) for k in ("F_t", "M_w")}
        print(f"{n:>2} {d['F_t']:10.4g} {d['M_w']:10.4g} {d['s']:10.4g} {rel['F_t']:9.2e} {rel['M_w']:9.2e}")
    e = [float(np.max(np.abs(sols[n]["s"] - last["s"]))) for n in ns[:-1]]
    # error ~ C (1/n - 1/N): the order of s in 1/n from the differences to the finest
    x = np.array([1 / n - 1 / ns[-1] for n in ns[:-1]])
    print(f"trolley s: max |s_n - s_{ns[-1]}| / (1/n - 1/{ns[-1]}) = " + ", ".join(f"{v / xv:.3f}" for v, xv in zip(e, x)) + " m (tending to a constant: order 1/n)")


if __name__ == "__main__":
    main()
    converge()
