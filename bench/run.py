"""Benchmarks of servodae's fast path against the peers a user would pick.

    python bench/run.py              # everything, ~2-3 minutes on 2 cores
    python bench/run.py --quick      # fewer repeats, no cold start
    python bench/run.py --profile    # also: where the cold start and the fast path spend time

Backward Euler (26a)-(26d) on the index-3 form (25), redundant coordinates:

* ``servodae.solve(crane, "be-redundant", dt)`` -- the whole call (consistent
  initial values, reference jets, the compiled loop, derived outputs);
* the bare compiled loop ``bdf_run`` with exactly the arguments the
  integrator passes (captured from one ``solve`` call);
* :class:`peers.NaiveFsolve` -- per-step ``scipy.optimize.fsolve``;
* :class:`peers.CasadiJit` -- CasADi ``fast_newton`` in ``mapaccum``, JIT gcc -O2
  (skipped with a message when CasADi or gcc is missing).

Every peer starts from servodae's consistent initial values, gets the same
reference jets and must reproduce servodae's unknowns to a printed relative
tolerance before it is timed.  Times are the best of several runs (the
machine is shared).  The flat reference (13) at 10^6 points is compared with
the same SymPy equations evaluated by ``lambdify(..., "numpy")`` in a
vectorized Newton (:mod:`flat_peer`).  The design study of :mod:`sweep`
(10,000 rotary cases in one ``servodae.sweep`` call against a Python loop
over ``solve``) prints ``sweep: cases_per_s=<X> vs_loop=<Y>`` before the
last line.  The last line is
``ratios: vs_naive=<X> vs_casadi_jit=<Y>``: the peer's time over servodae's
whole ``solve`` for the rotary crane at dt = 1e-4 (200,000 steps).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import servodae  # noqa: E402
from servodae.formulations import formulation  # noqa: E402

from flat_peer import NumpyFlat  # noqa: E402
from peers import CasadiJit, NaiveFsolve, casadi_available  # noqa: E402

EPS = np.finfo(float).eps
#: (crane, dt) -> label; the last one is the ratio case
CASES = [("planar", 1e-3), ("rotary", 1e-2), ("rotary", 1e-4)]
RATIO_CASE = ("rotary", 1e-4)
NAIVE_MAX_STEPS = 3000  # the naive peer is timed on at most this many steps


# -- helpers -----------------------------------------------------------------------
def best_of(fn, repeats: int) -> tuple[float, object]:
    """Smallest wall time of ``repeats`` calls and the last result."""
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def peak_mb(fn) -> float:
    """Peak memory traced by ``tracemalloc`` during ``fn()`` (NumPy and Python
    allocations; Numba's and CasADi's internal work arrays are not traced)."""
    tracemalloc.start()
    tracemalloc.reset_peak()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


def check_tol(dt: float) -> float:
    """Agreement required between two converged solutions of (26): 1e-8
    relative, or the round-off floor of the index-3 step (the controls
    carry ~400 eps / dt^2 relative noise, measured) when that is larger."""
    return max(1e-8, 400 * EPS / dt**2)


def rel_diff(Y: np.ndarray, Yref: np.ndarray) -> float:
    scale = np.maximum(1.0, np.abs(Yref).max(axis=0))
    return float((np.abs(Y - Yref) / scale).max())


class Case:
    """One crane and step size: servodae's solution, the REF, the loop's arguments."""

    def __init__(self, name: str, dt: float, repeats: int):
        self.name, self.dt, self.repeats = name, dt, repeats
        self.crane = servodae.models.get(name)
        ref = self.crane.reference
        self.nsteps = int(round((ref.tf - ref.t0) / dt))
        self.form = formulation(self.crane, "redundant")
        self.var_names = list(getattr(self.form, "variable_names", None) or [s.name for s in self.form.dae.variables])
        self.u_idx = [self.var_names.index(s.name) for s in self.crane.u]
        self.error: str | None = None
        self.loop_args = None
        try:
            self.sol = self._solve_capturing()
        except servodae.ServoDAEError as e:
            self.error = f"{type(e).__name__}: {e}"
            return
        self.t = self.sol.t
        Yall = np.column_stack([self.sol[n] for n in self.var_names])
        self.y0, self.Y = Yall[0], Yall[1:]
        self.gam = self.crane.reference_jets(self.t[1:])
        ref_vals = servodae.FlatReference(self.crane)(self.t)
        self.u_ref = np.column_stack([ref_vals[s.name] for s in self.crane.u])

    def _solve_capturing(self):
        """``servodae.solve`` once, recording the arguments of the compiled loop."""
        mod = self.form.kernels.module
        real = mod.bdf_run
        calls = []

        def spy(*args):
            calls.append([a.copy() if isinstance(a, np.ndarray) else a for a in args])
            return real(*args)

        mod.bdf_run = spy
        try:
            sol = servodae.solve(self.crane, "be-redundant", self.dt)
        finally:
            mod.bdf_run = real
        if len(calls) == 1:
            self.loop_args = calls[0]
        return sol

    def u_error(self, Y: np.ndarray, upto: int | None = None) -> float:
        """max |u - u_REF| over the controls and the steps ``1..upto``."""
        n = Y.shape[0]
        return float(np.abs(Y[:, self.u_idx] - self.u_ref[1 : n + 1]).max())

    def bare_loop(self):
        """Run the captured ``bdf_run`` call on fresh output arrays."""
        a = self.loop_args
        args = list(a)
        args[7] = np.empty_like(a[7])  # Y
        args[8], args[9], args[10] = np.zeros_like(a[8]), np.zeros_like(a[9]), np.zeros_like(a[10])
        self.form.kernels.module.bdf_run(*args)
        return args[7], args[10]


# -- the comparison table ----------------------------------------------------------------
def run_case(case: Case, quick: bool, casadi_reason: str | None) -> list[dict]:
    rows = []
    label = f"{case.name} dt={case.dt:g}"
    if case.error:
        rows.append(dict(case=label, steps=case.nsteps, impl="servodae.solve", note="FAILED: " + case.error[:150]))
        return rows
    N, R = case.nsteps, case.repeats
    tol = check_tol(case.dt)

    # servodae, whole call
    servodae.solve(case.crane, "be-redundant", case.dt)
    t_solve, sol = best_of(lambda: servodae.solve(case.crane, "be-redundant", case.dt), R)
    its = sol.stats.newton_iterations / N if sol.stats else float("nan")
    rows.append(dict(case=label, steps=N, impl="servodae.solve (whole call)", seconds=t_solve,
                     per_step=t_solve / N, its=its,
                     mem=peak_mb(lambda: servodae.solve(case.crane, "be-redundant", case.dt)),
                     err=case.u_error(case.Y), diff=0.0))
    case.t_solve = t_solve

    # servodae, bare loop
    if case.loop_args is not None:
        t_bare, (Yb, st) = best_of(case.bare_loop, R)
        rows.append(dict(case=label, steps=N, impl="servodae bare loop bdf_run", seconds=t_bare,
                         per_step=t_bare / N, its=st[0] / N, mem=peak_mb(case.bare_loop),
                         err=case.u_error(Yb), diff=rel_diff(Yb, case.Y)))
        case.t_bare = t_bare
    else:
        case.t_bare = None

    # naive fsolve (on a prefix when the run is long)
    nv = NaiveFsolve(case.crane)
    n_naive = min(N, NAIVE_MAX_STEPS)
    gam_n = case.gam[:n_naive]
    reps = 1 if quick else 2
    t_nv, res = best_of(lambda: nv.run(case.y0, gam_n, case.dt), reps)
    d = rel_diff(res.Y, case.Y[:n_naive])
    mem = peak_mb(lambda: nv.run(case.y0, gam_n[: min(n_naive, 300)], case.dt))
    scaled = n_naive < N
    rows.append(dict(case=label, steps=N, impl="naive: scipy fsolve per step", seconds=t_nv * N / n_naive,
                     per_step=t_nv / n_naive, its=float("nan"), mem=mem,
                     err=case.u_error(res.Y), diff=d, ok=d <= tol,
                     note=(f"timed on the first {n_naive} steps, scaled x{N / n_naive:g}; " if scaled else "")
                     + f"{res.evaluations / n_naive:.1f} residual evaluations/step; memory on 300 steps"))
    case.t_naive = t_nv * N / n_naive

    # CasADi JIT
    if casadi_reason is None:
        cj = CasadiJit(case.crane)
        t_comp = cj.prepare(N, case.dt)
        t_cj, res = best_of(lambda: cj.run(case.y0, case.gam, case.dt), R)
        d = rel_diff(res.Y, case.Y)
        rows.append(dict(case=label, steps=N, impl="CasADi fast_newton+mapaccum JIT", seconds=t_cj,
                         per_step=t_cj / N, its=float("nan"), mem=peak_mb(lambda: cj.run(case.y0, case.gam, case.dt)),
                         err=case.u_error(res.Y), diff=d, ok=d <= tol, note=f"+{t_comp:.2f} s codegen and gcc -O2"))
        case.t_casadi = t_cj
    else:
        rows.append(dict(case=label, steps=N, impl="CasADi fast_newton+mapaccum JIT", note="skipped: " + casadi_reason))
        case.t_casadi = None
    for r in rows:
        r.setdefault("tol", tol)
    return rows


def print_table(rows: list[dict]) -> None:
    head = f"{'case':<16} {'steps':>7}  {'implementation':<34} {'total':>9} {'per step':>10} {'it/step':>7} {'peak MB':>8} {'max|u-u_REF|':>12} {'rel.diff':>9}  check"
    print(head)
    print("-" * len(head))
    for r in rows:
        if "seconds" not in r:
            print(f"{r['case']:<16} {r['steps']:>7}  {r['impl']:<34} {r.get('note', '')}")
            continue
        ok = r.get("ok", True)
        check = "ok" if ok else f"FAIL (> {r['tol']:.0e})"
        if r["diff"] == 0.0:
            check = "(reference)"
        its = "" if np.isnan(r["its"]) else f"{r['its']:.2f}"
        print(
            f"{r['case']:<16} {r['steps']:>7}  {r['impl']:<34} {fmt_s(r['seconds']):>9} {r['per_step'] * 1e6:>8.2f}us "
            f"{its:>7} {r['mem']:>8.2f} {r['err']:>12.3e} {r['diff']:>9.1e}  {check}"
        )
        if r.get("note"):
            print(f"{'':<26}  {r['note']}")
    print("rel.diff: max over the unknowns (p, v, u, lambda) of |Y - Y_servodae| / max(1, max|Y_servodae|); "
          "check tolerance max(1e-8, 400 eps/dt^2)")


def fmt_s(s: float) -> str:
    return f"{s * 1e3:.1f} ms" if s < 1 else f"{s:.2f} s"


# -- per-step cost against the number of steps ---------------------------------------------
def flatness(repeats: int) -> None:
    print("\ntime per step against the number of steps (should stay flat)")
    print(f"{'crane':<8} {'steps':>7} {'dt':>9}  {'solve us/step':>13} {'bare loop us/step':>17} {'it/step':>7}")
    for name in ("planar", "rotary"):
        crane = servodae.models.get(name)
        span = crane.reference.tf - crane.reference.t0
        for n in (1_000, 10_000, 100_000):
            dt = span / n
            try:
                case = Case(name, dt, repeats)
            except Exception as e:  # noqa: BLE001 - report and go on
                print(f"{name:<8} {n:>7} {dt:>9.2g}  FAILED: {e}")
                continue
            if case.error:
                print(f"{name:<8} {n:>7} {dt:>9.2g}  FAILED: {case.error[:120]}")
                continue
            t_solve, sol = best_of(lambda: servodae.solve(case.crane, "be-redundant", dt), repeats)
            bare = "n/a"
            if case.loop_args is not None:
                t_bare, _ = best_of(case.bare_loop, repeats)
                bare = f"{t_bare / n * 1e6:.2f}"
            print(f"{name:<8} {n:>7} {dt:>9.2g}  {t_solve / n * 1e6:>13.2f} {bare:>17} {sol.stats.newton_iterations / n:>7.2f}")


# -- flat reference ----------------------------------------------------------------------------
def flat_reference(points: int, repeats: int) -> list[float]:
    print(f"\nflat reference (13a)-(13d) at {points:.0e} time points")
    print(f"{'crane':<8} {'servodae FlatReference':>22} {'numpy lambdify Newton':>22} {'ratio':>7}  check")
    ratios = []
    for name in ("planar", "rotary"):
        crane = servodae.models.get(name)
        ref = crane.reference
        t = np.linspace(ref.t0, ref.tf, points)
        flat = servodae.FlatReference(crane)
        flat.solve(t[:10])
        t_sd, (_, Ysd, _) = best_of(lambda: flat.solve(t), repeats)
        peer = NumpyFlat(crane)
        t_np, (Yn, its) = best_of(lambda: peer.solve(t), 1)
        d = rel_diff(Yn, Ysd)
        ratios.append(t_np / t_sd)
        print(f"{name:<8} {fmt_s(t_sd):>22} {fmt_s(t_np):>22} {t_np / t_sd:>7.1f}  rel.diff {d:.1e} "
              f"(numpy: {its} vectorized iterations, lambdify setup {peer.setup_seconds:.2f} s not counted)")
    print(f"both on all {points:.0e} points, including the reference jets; numpy in chunks of 1e5 points, "
          "guesses from a 401-point continuation (counted)")
    return ratios


# -- cold start ------------------------------------------------------------------------------------------
def cold_start(cold_runs: int, warm_runs: int) -> tuple[float, float, float]:
    """Whole-process times of ``servodae solve`` (:func:`startup.measure`):
    a fresh machine (empty ``SERVODAE_CACHE`` and ``SERVODAE_LOOPS_CACHE``:
    everything compiled, the shared loops included), an empty kernel cache
    on a machine that has run servodae before (the loops compiled once per
    machine; the model's kernels compiled), and the second run (nothing
    compiled)."""
    from startup import SOLVE, measure

    tmp = Path(tempfile.mkdtemp(prefix="servodae_bench_"))
    print(f"\nwhole process: servodae {' '.join(SOLVE('x'))}")
    try:
        best = measure("solve", SOLVE, tmp, cold_runs, warm_runs)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    cold, model, warm = best["fresh machine"], best["empty kernel cache"], best["cached"]
    print(f"  cold (fresh machine: empty SERVODAE_CACHE and SERVODAE_LOOPS_CACHE): {cold:.2f} s   (best of {cold_runs})")
    print(f"  empty kernel cache (the loops compiled once per machine): {model:.2f} s   (best of {cold_runs})")
    print(f"  cached (second run, same cache): {warm:.2f} s   (best of {warm_runs})")
    return cold, model, warm


# -- profiles ------------------------------------------------------------------------------------------------
PROFILE_COLD = r"""
import sys, time, functools
T0 = time.perf_counter()
from numba.core import event as ev
rows = []
class L(ev.Listener):
    def __init__(self): self.stack = []
    def on_start(self, e): self.stack.append([time.perf_counter(), 0.0])
    def on_end(self, e):
        t0, child = self.stack.pop(); dt = time.perf_counter() - t0
        if self.stack: self.stack[-1][1] += dt
        d = e.data["dispatcher"]
        rows.append((d.py_func.__module__, d.py_func.__qualname__, dt - child, dt, len(self.stack)))
ev.register("numba:compile", L())
import sympy as sp
import servodae
from servodae.codegen import kernels as C
T1 = time.perf_counter()
tm = {}
def wrap(mod, name, label):
    f = getattr(mod, name)
    @functools.wraps(f)
    def g(*a, **k):
        t = time.perf_counter()
        try: return f(*a, **k)
        finally: tm[label] = tm.get(label, 0) + time.perf_counter() - t
    setattr(mod, name, g)
wrap(sp, "cse", "sympy.cse (inside codegen)")
wrap(C, "kernel_source", "codegen: Jacobians + cse + printing")
import dataclasses
from servodae.reductions import REDUCTIONS
def timed_build(red):
    def build(c, f=red.build, k=red.name):
        t = time.perf_counter()
        try: return f(c)
        finally: tm["derivation " + k] = tm.get("derivation " + k, 0) + time.perf_counter() - t
    return dataclasses.replace(red, build=build)
for k in list(REDUCTIONS): REDUCTIONS[k] = timed_build(REDUCTIONS[k])
try:
    from servodae.cli.main import main
    sys.argv = ["servodae", "solve", "rotary", "--method", "be-redundant", "--dt", "1e-3", "--out", sys.argv[1]]
    try: main()
    except SystemExit: pass
except ImportError:
    servodae.solve(servodae.models.rotary(), "be-redundant", 1e-3).to_csv(sys.argv[1])
T2 = time.perf_counter()
out = sys.stderr
print(f"  total {T2 - T0:.2f} s; import servodae {T1 - T0:.2f} s", file=out)
for k, v in tm.items(): print(f"  {k:<42} {v:6.2f} s", file=out)
mods = {}
for m, q, ex, inc, depth in rows:
    key = m.rsplit("_", 1)[-1][:8] if m.startswith("servodae_kernels") else m.split(".")[0]
    mods.setdefault(key, {}); mods[key][q] = mods[key].get(q, 0) + ex
total = sum(r[2] for r in rows)
print(f"  numba compilation {total:.2f} s in all, exclusive per function:", file=out)
for key, d in mods.items():
    items = sorted(d.items(), key=lambda x: -x[1])
    print(f"    module {key}: " + ", ".join(f"{q} {v:.2f}" for q, v in items if v >= 0.02), file=out)
"""


PROFILE_CACHED = r"""
import cProfile, pstats, sys
pr = cProfile.Profile()
pr.enable()
import servodae
try:
    from servodae.cli.main import main
    sys.argv = ["servodae", "solve", "rotary", "--method", "be-redundant", "--dt", "1e-3", "--out", sys.argv[1]]
    try: main()
    except SystemExit: pass
except ImportError:
    servodae.solve(servodae.models.rotary(), "be-redundant", 1e-3).to_csv(sys.argv[1])
pr.disable()
sys.stdout = sys.__stdout__
st = pstats.Stats(pr)
st.sort_stats("cumulative").print_stats(r"servodae/_|numba/core/dispatcher.py.*compile|sympy/matrices|lambdify", 18)
"""


def profile(quick: bool) -> None:
    import cProfile
    import pstats

    print("\nprofile: cold start, instrumented (empty cache)")
    tmp = Path(tempfile.mkdtemp(prefix="servodae_prof_"))
    try:
        env = dict(os.environ, SERVODAE_CACHE=str(tmp / "cache"))
        p = subprocess.run([sys.executable, "-c", PROFILE_COLD, str(tmp / "x.csv")], env=env, capture_output=True, text=True)
        print(p.stderr.strip() if p.returncode == 0 else p.stderr[-2000:])
        print("\nprofile: cached start (same cache), cProfile, top entries by cumulative time")
        p = subprocess.run([sys.executable, "-c", PROFILE_CACHED, str(tmp / "x.csv")], env=env, capture_output=True, text=True)
        print(p.stdout.strip() if p.returncode == 0 else p.stderr[-2000:])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    crane = servodae.models.rotary()
    for dt in (1e-4, 1e-3):
        try:
            servodae.solve(crane, "be-redundant", dt)
        except servodae.ServoDAEError as e:
            print(f"\nprofile: fast path at dt = {dt:g} fails: {str(e)[:100]}")
            continue
        print(f"\nprofile: fast path, servodae.solve(rotary, be-redundant, dt={dt:g}), cProfile by own time")
        pr = cProfile.Profile()
        pr.enable()
        servodae.solve(crane, "be-redundant", dt)
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(8)
        break


# -- main ------------------------------------------------------------------------------------------
def fixed_cost(calls: int) -> float:
    """The fixed cost of a call (issue 21): ``servodae.solve`` of the planar
    crane at dt = 0.01 s (300 steps) against its compiled loop alone, the
    best of five batches of ``calls`` calls each; target: at most twice."""
    case = Case("planar", 0.01, 3)
    batch = lambda fn: best_of(lambda: [fn() for _ in range(calls)], 5)[0] / calls  # noqa: E731
    t_solve = batch(lambda: servodae.solve(case.crane, "be-redundant", case.dt))
    t_bare = batch(case.bare_loop)
    ratio = t_solve / t_bare
    print(f"fixed cost: planar dt=0.01 (300 steps): solve {t_solve * 1e3:.3f} ms, its compiled loop alone {t_bare * 1e3:.3f} ms, "
          f"ratio {ratio:.2f} (target <= 2: {'met' if ratio <= 2 else 'MISSED'})")
    return ratio


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, no cold start, smaller flat grid")
    ap.add_argument("--profile", action="store_true", help="also profile the cold start and the fast path")
    args = ap.parse_args()
    R = 3 if args.quick else 7
    t_start = time.perf_counter()
    reason = casadi_available()
    print(f"servodae {servodae.__version__} from {Path(servodae.__file__).parent}; numpy {np.__version__}; "
          f"CasADi: {'available' if reason is None else reason}")
    print(f"kernel cache: {servodae.codegen.kernels.cache_dir()}\n")

    rows, cases = [], {}
    for name, dt in CASES:
        reps = max(3, R // 2) if dt < 1e-3 else R
        case = Case(name, dt, reps)
        cases[(name, dt)] = case
        rows += run_case(case, args.quick, reason)
    print_table(rows)

    fixed_cost(50 if args.quick else 200)

    flatness(3 if args.quick else 5)
    flat_ratios = flat_reference(10**6 if not args.quick else 10**5, 2 if args.quick else 3)
    print(f"flat reference target >= 10x: {'met' if min(flat_ratios) >= 10 else 'MISSED'} (min ratio {min(flat_ratios):.1f})")

    if not args.quick:
        cold, model, warm = cold_start(2, 3)
        print(
            f"  targets (issue 13): empty kernel cache <= 4 s {'met' if model <= 4 else 'MISSED'}, "
            f"cached <= 0.8 s {'met' if warm <= 0.8 else 'MISSED'} (fresh machine: {cold:.2f} s)"
        )
    if args.profile:
        profile(args.quick)

    print("\ndesign study (bench/sweep.py):")
    from sweep import measure as measure_sweep

    sw = measure_sweep(20 if args.quick else 100, cluster=not args.quick)
    sweep_line = f"sweep: cases_per_s={sw['cases_per_s']:.0f} vs_loop={sw['vs_loop']:.1f}"

    print(f"\nwall time of this benchmark: {time.perf_counter() - t_start:.0f} s")
    rc = cases[RATIO_CASE]
    rest = [c for k, c in cases.items() if k != RATIO_CASE]
    for c in rest:
        if not c.error and c.t_casadi is not None:
            print(f"{c.name} dt={c.dt:g}: vs_naive={c.t_naive / c.t_solve:.0f} vs_casadi_jit={c.t_casadi / c.t_solve:.2f}"
                  + (f" (bare loop: vs_casadi_jit={c.t_casadi / c.t_bare:.2f})" if c.t_bare else ""))
    if rc.error:
        print(sweep_line)
        print("ratios: vs_naive=nan vs_casadi_jit=nan")
        return 1
    vn = rc.t_naive / rc.t_solve
    vc = rc.t_casadi / rc.t_solve if rc.t_casadi is not None else float("nan")
    if rc.t_bare:
        extra = f"bare loop: vs_naive={rc.t_naive / rc.t_bare:.0f}"
        if rc.t_casadi is not None:
            extra += f" vs_casadi_jit={rc.t_casadi / rc.t_bare:.2f}"
        print(f"rotary dt=0.0001 ({extra}); naive timed on {NAIVE_MAX_STEPS} steps and scaled")
    print(sweep_line)
    print(f"ratios: vs_naive={vn:.0f} vs_casadi_jit={vc:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
