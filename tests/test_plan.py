"""Solve plans (servodae.plan): a second ``servodae solve`` of a recipe
prints and writes what the full path prints and writes, byte for byte,
without importing SymPy; what the recipe does not decide (a step at which
Newton fails, a damaged plan) goes down the full path with its messages.

Each case runs three processes on one cache: the full path with plans off,
the full path that keeps the plan, and the planned solve.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

#: Runs the command line, then says on stderr whether SymPy was imported.
WRAPPER = (
    "import atexit, sys\n"
    "atexit.register(lambda: sys.stderr.write(f\"SYMPY-IMPORTED {'sympy' in sys.modules}\\n\"))\n"
    "from servodae.cli import main\n"
    "raise SystemExit(main(sys.argv[1:]))\n"
)


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("plan-cache")


def _run(cache: Path, cwd: Path, *args: str, plans: bool = True) -> tuple[int, str, str, bool]:
    env = dict(os.environ, SERVODAE_CACHE=str(cache), SERVODAE_PLANS="1" if plans else "0", MPLBACKEND="Agg")
    res = subprocess.run([sys.executable, "-c", WRAPPER, *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=600)
    err, _, flag = res.stderr.rpartition("SYMPY-IMPORTED ")
    return res.returncode, res.stdout, err, flag.strip() == "True"


def _three(cache: Path, tmp_path: Path, *args: str):
    """(full path, recording run, planned run), each (rc, stdout, stderr, sympy imported, csv bytes)."""
    out = []
    for k, plans in (("full", False), ("record", True), ("planned", True)):
        csv = tmp_path / f"{k}.csv"
        rc, so, se, sym = _run(cache, tmp_path, *args, "--out", str(csv), plans=plans)
        out.append((rc, so.replace(str(csv), "OUT"), se, sym, csv.read_bytes() if csv.exists() else None))
    return out


CASES = {
    "rotary, backward Euler, to t = 5 s": ("solve", "rotary", "--method", "be-redundant", "--dt", "0.005", "--t-end", "5"),
    "planar, exact inverse": ("solve", "planar", "--method", "flat", "--dt", "0.01"),
    "planar, BDF2 on a maneuver of its own": ("solve", "planar", "--method", "bdf2", "--dt", "0.01", "--from", "0,-4", "--to", "3,-2", "--duration", "4"),
    "two-mass chain (servo problem), default method": ("solve", "chain2", "--dt", "0.01"),
    "rotary, Radau IIA": ("solve", "rotary", "--method", "radau", "--dt", "0.05"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_planned_solve_prints_and_writes_what_the_full_path_does(cache, tmp_path, case):
    full, record, planned = _three(cache, tmp_path, *CASES[case])
    assert full[0] == 0, full[2]
    assert full[3] and record[3]  # the full path derives the model
    assert not planned[3], "the planned solve imported SymPy"
    for run in (record, planned):
        assert run[:3] == full[:3]  # exit code, stdout, stderr
        assert run[4] == full[4]  # the CSV, byte for byte
    assert "max |NUM - REF|" in full[1] or "exact inverse" in case


def test_no_plan_without_plans_and_one_per_recipe(tmp_path):
    cache = tmp_path / "cache"
    args = ("solve", "planar", "--method", "flat", "--dt", "0.5")
    _run(cache, tmp_path, *args, plans=False)
    assert not list(cache.glob("plan_*.pkl"))
    _run(cache, tmp_path, *args)
    assert len(list(cache.glob("plan_*.pkl"))) == 1
    _run(cache, tmp_path, *args[:-1], "0.25")  # the step size is not part of the recipe
    assert len(list(cache.glob("plan_*.pkl"))) == 1
    _run(cache, tmp_path, *args, "--duration", "4")  # the maneuver is
    assert len(list(cache.glob("plan_*.pkl"))) == 2


def test_an_infeasible_maneuver_is_never_planned_and_says_so_each_time(cache, tmp_path):
    args = ("solve", "planar", "--dt", "0.01", "--from", "0,-1", "--to", "0,-9", "--duration", "1")
    before = set(cache.glob("plan_*.pkl"))
    runs = [_run(cache, tmp_path, *args) for _ in range(2)]
    assert set(cache.glob("plan_*.pkl")) == before
    for rc, so, se, sym in runs:
        assert rc != 0 and "cable force lambda*l would turn negative" in se and sym


def test_what_the_recipe_does_not_decide_takes_the_full_path(cache, tmp_path):
    """A plan of the recipe exists; a step that does not divide the interval
    and one at which the solve is below the round-off floor (--strict) are
    refused as on the full path."""
    _run(cache, tmp_path, "solve", "planar", "--method", "be-redundant", "--dt", "0.01")
    for dt, extra, words in (("0.7", (), "not a multiple of dt"), ("1e-6", ("--t-end", "0.01", "--strict"), "round-off floor")):
        args = ("solve", "planar", "--method", "be-redundant", "--dt", dt, *extra)
        full = _run(cache, tmp_path, *args, plans=False)
        planned = _run(cache, tmp_path, *args)
        assert full[0] != 0 and words in full[2]
        assert planned[:3] == full[:3]


@pytest.mark.parametrize("damage", ["truncated", "garbled"])
def test_a_damaged_plan_is_made_again_with_one_notice(cache, tmp_path, damage):
    from servodae.plan import recipe_key

    args = ("solve", "planar", "--method", "flat", "--dt", "0.1")
    _run(cache, tmp_path, *args)
    plan = cache / f"plan_{recipe_key('planar', None, None, None, 'flat')}.pkl"
    data = plan.read_bytes()
    plan.write_bytes(data[: len(data) // 2] if damage == "truncated" else data[:40] + bytes(range(256)))
    full = _run(cache, tmp_path, *args, plans=False)
    healed = _run(cache, tmp_path, *args)
    assert healed[0] == 0 and healed[1] == full[1]
    assert healed[2].count("warning: solve plan") == 1 and "is damaged" in healed[2], healed[2]
    again = _run(cache, tmp_path, *args)
    assert again[:3] == full[:3] and not again[3]  # healed: planned, quiet
