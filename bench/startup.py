"""What a user waits for (issue 13): whole processes, side by side in one run.

    python bench/startup.py            # ~4 min on 2 cores
    python bench/startup.py --solve    # the solve only (~1 min)

Three states of the caches, each in its own temporary directories:

* fresh machine: empty ``SERVODAE_CACHE`` and ``SERVODAE_LOOPS_CACHE``
  (every kernel and the shared loops compiled);
* empty kernel cache: the shared loops compiled (they are compiled once per
  machine, ``~/.cache/servodae/loops``), the model's kernels and derivations
  not;
* cached: the second run on the same caches (a solve then finds its plan,
  :mod:`servodae.plan`, and imports neither SymPy nor Numba);
* cached, plans off: the same with ``SERVODAE_PLANS=0`` (the model and its
  checks derived again from the cached kernels and functions).

Commands: ``servodae solve rotary --method be-redundant --dt 1e-3 --out
x.csv`` (best of 3 when cached, of 2 otherwise) and ``servodae reproduce``
(one run each).  The floor of a process that imports servodae is printed
first: Python, NumPy, SymPy and Numba's import, and Numba's first load of
a cached function.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGETS = {("solve", "empty kernel cache"): 4.0, ("solve", "cached"): 0.8, ("reproduce", "fresh machine"): 35.0, ("reproduce", "cached"): 12.0}

FLOOR = r"""
import time; t0 = time.perf_counter()
import numpy; t1 = time.perf_counter()
import sympy; t2 = time.perf_counter()
import numba; t3 = time.perf_counter()
@numba.njit(cache=True)
def f(x): return x + 1.0
f(1.0); t4 = time.perf_counter()
print(f"numpy {t1 - t0:.2f} s, sympy {t2 - t1:.2f} s, numba import {t3 - t2:.2f} s, numba first cached call {t4 - t3:.2f} s")
"""


def _run(args: list[str], cache: Path, loops: Path, **extra: str) -> float:
    env = dict(os.environ, SERVODAE_CACHE=str(cache), SERVODAE_LOOPS_CACHE=str(loops), **extra)
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "servodae", *args], env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"servodae {' '.join(args)} failed: {p.stderr.strip().splitlines()[-1:]}")
    return dt


def SOLVE(out) -> list[str]:
    """The solve of the targets, writing ``out``.csv."""
    return ["solve", "rotary", "--method", "be-redundant", "--dt", "1e-3", "--out", str(out) + ".csv"]


def measure(what: str, args, tmp: Path, repeats: int, warm_repeats: int | None = None) -> dict[str, float]:
    """Best whole-process times of ``servodae <args(out)>`` in the three
    states of the caches (``repeats`` runs each, ``warm_repeats`` cached)."""
    out = {}
    fresh = [_run(args(tmp / f"{what}-out{k}"), tmp / f"{what}-cache{k}", tmp / f"{what}-loops{k}") for k in range(repeats)]
    out["fresh machine"] = min(fresh)
    empty = [_run(args(tmp / f"{what}-out-e{k}"), tmp / f"{what}-empty{k}", tmp / f"{what}-loops0") for k in range(repeats)]
    out["empty kernel cache"] = min(empty)
    n = repeats + 1 if warm_repeats is None else warm_repeats
    cached = [_run(args(tmp / f"{what}-out-c{k}"), tmp / f"{what}-cache0", tmp / f"{what}-loops0") for k in range(n)]
    out["cached"] = min(cached)
    if what == "solve":  # the same without the solve plan (servodae.plan): the model derived again
        off = [_run(args(tmp / f"{what}-out-p{k}"), tmp / f"{what}-cache0", tmp / f"{what}-loops0", SERVODAE_PLANS="0") for k in range(n)]
        out["cached, plans off"] = min(off)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solve", action="store_true", help="the solve only, not the report")
    opts = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="servodae_startup_"))
    probe = tmp / "floor_probe.py"
    probe.write_text(FLOOR)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp / "numba"))
    for _ in range(2):  # the second run loads the probe's function from Numba's cache
        floor = subprocess.run([sys.executable, str(probe)], capture_output=True, text=True, env=env)
    print(f"floor of a process that imports servodae's dependencies: {floor.stdout.strip() or floor.stderr.strip()[-200:]}")
    rows = []
    try:
        solve = measure("solve", SOLVE, tmp, 2)
        rows += [("solve", k, v) for k, v in solve.items()]
        if not opts.solve:
            rep = measure("reproduce", lambda d: ["reproduce", "--no-progress", "--out", str(d)], tmp, 1)
            rows += [("reproduce", k, v) for k, v in rep.items()]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"\n{'command':10s} {'caches':20s} {'seconds':>8s}  target")
    for cmd, state, v in rows:
        target = TARGETS.get((cmd, state))
        verdict = "" if target is None else f"<= {target:g} s {'met' if v <= target else 'MISSED'}"
        print(f"{cmd:10s} {state:20s} {v:8.2f}  {verdict}")


if __name__ == "__main__":
    main()
