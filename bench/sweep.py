"""Design study at scale: 10,000 rotary-crane cases in one call against a Python loop over ``solve``.

    python bench/sweep.py                 # 100 x 100 grid, and on a two-worker LocalCluster
    python bench/sweep.py --n 20 --no-cluster

The grid: load mass ``m`` from 50 to 200 kg times the start height of the
load ``z0`` from -6 to -3 m (the rotary crane's maneuver of Sect. 7.4 from
``(5, 0, z0)``), backward Euler on the index-3 form (25) at dt = 0.01 s
(2,000 steps a case), the three controls kept.  The baseline is the fastest
of three Python loops a user would write over ``servodae.solve`` (a copy
with ``with_params``/``with_reference``, or a new catalogue model per case),
timed on a subsample in the same run and extrapolated per case; its results
must equal the sweep's.  Printed: cases/s, the ratio, the cost per step of
the sweep next to that of one ``solve`` and of its bare compiled loop, the
memory of the result and the peak resident memory, and the same sweep on a
``distributed.LocalCluster`` of two single-thread workers (identical
results, its overhead over the local run).  The last line is
``sweep: cases_per_s=<X> vs_loop=<Y>``.
"""

from __future__ import annotations

import argparse
import os
import resource
import time

import numpy as np

import servodae

DT = 0.01
SUBSAMPLE = 12  # cases of the Python loop (spread over the grid)


def _grid(n: int):
    return np.linspace(50.0, 200.0, n), np.linspace(-6.0, -3.0, n)


def _loops(problem):
    base = {s.name: v for s, v in problem.initial_guess.items()}

    def copies(m, z0):
        ref = servodae.rest_to_rest([5.0, 0.0, z0], [-2.0, 2.0, -2.0], 0.0, 20.0, profile="three_phase")
        return problem.with_params(m=m).with_reference(ref, initial_guess={**base, "l": -z0, "z": z0})

    def catalogue(m, z0):
        return servodae.models.rotary(start=(5.0, 0.0, z0), m=m)

    return {"with_params + with_reference": copies, "models.rotary(start=..., m=...)": catalogue}


def measure(n: int = 100, cluster: bool = True, out=print) -> dict:
    problem = servodae.models.rotary()
    ms, zs = _grid(n)
    kw = dict(params={"m": ms}, maneuvers={"start": {"z": zs}}, keep=["M_b", "F_t", "M_w"], errors=False)
    steps = int(round(20.0 / DT))
    # warm: kernels, the GIL-free loop wrappers, the sweep's model-only work
    servodae.sweep(problem, "be-redundant", DT, params={"m": ms[:2]}, maneuvers={"start": {"z": zs[:2]}}, keep=kw["keep"], errors=False)
    from servodae.studies.sweep import estimate

    est = estimate(problem, "be-redundant", DT, n * n, kw["keep"], errors=False, measure=True)["seconds"]
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    res = servodae.sweep(problem, "be-redundant", DT, **kw)
    t_sweep = time.perf_counter() - t0
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    K = res.status.size
    nok = int(res.ok.sum())
    cps = K / t_sweep
    threads = os.cpu_count() or 1
    out(f"sweep: {K} rotary cases (m x z0 = {n} x {n}), be-redundant, dt = {DT:g} s ({steps} steps each), {threads} threads: "
        f"{t_sweep:.2f} s, {cps:.0f} cases/s, {nok} ok")
    ratio = est / t_sweep
    out(f"  estimate before the sweep (servodae sweep's time limit): {est:.2f} s = {ratio:.2f}x the measured time "
        f"(target within 3x: {'met' if 1 / 3 <= ratio <= 3 else 'MISSED'})")
    out(f"  per step: {t_sweep / (K * steps) * 1e9:.0f} ns wall ({t_sweep * threads / (K * steps) * 1e9:.0f} ns x cores)")
    nbytes = sum(v.nbytes for v in res.values.values())
    out(f"  memory: result {nbytes / 1e6:.0f} MB ({len(res.values)} quantities x {K} cases x {res.t.size} points x 8 B); "
        f"peak resident {max(rss1, rss0) / 1e3:.0f} MB (before the sweep {rss0 / 1e3:.0f} MB)")

    # one solve, and its bare compiled loop
    best = min(_timed(lambda: servodae.solve(problem, "be-redundant", dt=DT)) for _ in range(3))
    from servodae.formulations import formulation
    from servodae.integrators import get_integrator
    from servodae.reference import exact_reference

    f = formulation(problem, "redundant")
    t = servodae.solving.time_grid(problem.reference, DT)
    gam, y0 = f.jets(t), f.y_from_state(exact_reference(problem).state(t[0]))
    be = get_integrator("be")
    bare = min(_timed(lambda: be.integrate(f, t, y0, gam)) for _ in range(5))
    out(f"  one solve: {best * 1e3:.1f} ms = {best / steps * 1e9:.0f} ns a step; its compiled loop alone {bare / steps * 1e9:.0f} ns a step")

    # the Python loops over solve, on a subsample spread over the grid
    pick = np.linspace(0, K - 1, SUBSAMPLE).round().astype(int)
    per_case = {}
    for label, make in _loops(problem).items():
        # warm, on the very cases: a new parameter set derives its formulation
        # once (the pivots depend on the values) and keeps it on disk; the loop
        # is timed at its best, with every record cached
        for k in pick:
            servodae.solve(make(res.params[k, res.param_names.index("m")], res.start[k, 2]), "be-redundant", dt=DT)
        worst = 0.0
        t0 = time.perf_counter()
        for k in pick:
            m, z0 = res.params[k, res.param_names.index("m")], res.start[k, 2]
            sol = servodae.solve(make(m, z0), "be-redundant", dt=DT)
            for c in kw["keep"]:
                worst = max(worst, float(np.max(np.abs(sol[c] - res.values[c][k])) / (1 + np.max(np.abs(sol[c])))))
        per_case[label] = (time.perf_counter() - t0) / pick.size
        out(f"  Python loop, {label}: {per_case[label] * 1e3:.1f} ms a case (on {pick.size} cases; max rel. diff to the sweep {worst:.1e})")
    label = min(per_case, key=per_case.get)
    vs_loop = per_case[label] * K / t_sweep
    out(f"  best loop ({label}) on all {K} cases: {per_case[label] * K:.0f} s extrapolated; the sweep is {vs_loop:.1f}x faster")
    if K == 10_000:
        out(f"  targets: <= 15 s {'met' if t_sweep <= 15 else 'MISSED'}, >= 20x {'met' if vs_loop >= 20 else 'MISSED'}")
    else:
        out("  (the targets, <= 15 s and >= 20x, are for the 100 x 100 grid)")
    result = dict(cases_per_s=cps, vs_loop=vs_loop, t_sweep=t_sweep)

    if cluster:
        import warnings

        from distributed import Client, LocalCluster

        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            lc = LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None)
        client = Client(lc)
        t_up = time.perf_counter() - t0
        try:
            t0 = time.perf_counter()
            dres = servodae.sweep(problem, "be-redundant", DT, scheduler=client, **kw)
            t_first = time.perf_counter() - t0
            t0 = time.perf_counter()
            dres = servodae.sweep(problem, "be-redundant", DT, scheduler=client, **kw)
            t_dask = time.perf_counter() - t0
        finally:
            client.close()
            lc.close()
        same = all(np.array_equal(dres.values[c], res.values[c], equal_nan=True) for c in res.values) and np.array_equal(dres.status, res.status)
        out(f"  LocalCluster (2 workers x 1 thread): start {t_up:.1f} s; first sweep {t_first:.2f} s (workers load the kernels), "
            f"second {t_dask:.2f} s = {t_dask / t_sweep:.2f}x the local run (overhead {t_dask - t_sweep:+.2f} s); "
            f"results identical: {same}")
        result.update(t_cluster=t_dask, identical=same)
    return result


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=100, help="grid size per axis (default 100: 10,000 cases)")
    ap.add_argument("--no-cluster", action="store_true", help="skip the LocalCluster run")
    args = ap.parse_args()
    r = measure(args.n, not args.no_cluster)
    print(f"sweep: cases_per_s={r['cases_per_s']:.0f} vs_loop={r['vs_loop']:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
