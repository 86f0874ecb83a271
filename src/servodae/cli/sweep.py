"""``servodae sweep``: one model, many parameter sets and maneuvers.

A thin layer over :func:`servodae.sweep`: grids from the command line
(``--param m=50:200:16``, ``--from 5,0,-6:-3:8``), an estimate of memory
and run time before any work (refused over the limits of ``solve``), a
progress bar, a netCDF file and a figure, both written atomically.  The
shared conventions -- one-line errors with exit code 2, output checks,
limits -- are those of :mod:`servodae.cli.main`, passed in as ``cli`` (this
module does not import it: imports flow one way).
"""

from __future__ import annotations

import argparse
import math
import os

__all__ = ["add_sweep_parser", "parse_range", "cmd_sweep", "Values"]

class Values:
    """The values of one swept axis, counted before they are made: a range
    ``START:STOP:COUNT`` of a hundred million values is refused by the size
    of the sweep it would give, not after enumerating it."""

    def __init__(self, start: float, stop: float, count: int):
        self.start, self.stop, self.count = start, stop, count

    def values(self) -> list[float]:
        if self.count == 1:
            return [self.start]
        return _linspace(self.start, self.stop, self.count)

    def __eq__(self, other):
        return list(other) == self.values() if isinstance(other, list) else NotImplemented

    def __repr__(self) -> str:
        return f"Values({self.start:g}:{self.stop:g}:{self.count})"


def parse_range(text: str, what: str) -> Values:
    """``"a"`` -> one value ``a``; ``"a:b:n"`` -> ``n`` values from ``a`` to ``b``
    (:class:`Values`, counted, made by ``values()``); ``"a,b,c"`` is not a range."""
    parts = text.split(":")
    try:
        if len(parts) == 1:
            vals = Values(float(parts[0]), float(parts[0]), 1)
        elif len(parts) == 3:
            a, b, n = float(parts[0]), float(parts[1]), parts[2].strip()
            if not n.isdigit() or int(n) < 1:
                raise argparse.ArgumentTypeError(f"{what}: the number of values in {text!r} must be a positive integer, e.g. 50:200:16")
            vals = Values(a, b, int(n))
        else:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: expected a number or a range START:STOP:COUNT such as 50:200:16, got {text!r}") from None
    if not (math.isfinite(vals.start) and math.isfinite(vals.stop)):
        raise argparse.ArgumentTypeError(f"{what}: values must be finite numbers, got {text!r}")
    return vals


def _linspace(a: float, b: float, n: int):
    import numpy as np

    return np.linspace(a, b, n).tolist()


def _param(text: str):
    name, eq, rng = text.partition("=")
    if not eq or not name.strip():
        raise argparse.ArgumentTypeError(f"--param expects NAME=START:STOP:COUNT (e.g. m=50:200:16) or NAME=VALUE, got {text!r}")
    return name.strip(), parse_range(rng.strip(), f"--param {name.strip()}")


def _point_grid(text: str):
    """``5,0,-6:-3:8``: per component a number or a range."""
    comps = text.replace(" ", "").split(",")
    if not all(comps):
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers or ranges such as 5,0,-6:-3:8, got {text!r}")
    return [parse_range(c, "--from/--to") for c in comps]


def add_sweep_parser(sub, cli) -> None:
    """Register ``servodae sweep`` on the subparsers ``sub`` of the main parser (module ``cli``)."""
    p = sub.add_parser(
        "sweep",
        help="solve many parameter sets and maneuvers at once, write netCDF / plot",
        description=cli._para(
            "Solve MODEL with one method for every combination of the swept values: parameters (--param, repeated) "
            "and the start or end of the load's rest-to-rest maneuver (--from, --to; per component a number or a range "
            "START:STOP:COUNT). Every case is solved by the compiled loops in parallel; a case that fails (infeasible, "
            "Newton failure) is recorded with its reason and the others go on. Writes an xarray/netCDF file with "
            "dimensions (case, time), every quantity by name with its unit, the swept values as coordinates, the "
            "status and the errors against the exact solution per case; and a figure of the envelope of every control "
            "and of its peak over the grid."
        ),
        epilog=(
            "examples:\n"
            "  servodae sweep rotary --param m=50:200:16 --from 5,0,-6:-3:16 --dt 0.1 --out study.nc --plot study.png\n"
            "  servodae sweep planar --param m=50:150:5 --param m_t=5:20:4 --keep F_t,M_w --out masses.nc\n"
            "  servodae sweep rotary --param m=50:200:8 --scheduler local --workers 2 --out study.nc"
        ),
        formatter_class=cli._Formatter,
    )
    p.add_argument("model", metavar="MODEL", help=cli.MODEL_HELP)
    p.add_argument("--param", action="append", type=_param, default=[], metavar="NAME=A:B:N", help="sweep parameter NAME over N values from A to B (or one value); repeat for a grid")
    p.add_argument("--from", dest="start", type=_point_grid, metavar="X0,..", help="start of the load's maneuver, per component a number or a range, e.g. 5,0,-6:-3:8")
    p.add_argument("--to", dest="end", type=_point_grid, metavar="XF,..", help="end of the maneuver, the same way")
    p.add_argument("--method", default=None, metavar="M", help="solution method, as for 'servodae solve' (default: be-redundant for a crane, be-minimal for a servo problem)")
    p.add_argument("--dt", type=cli._positive_float("--dt"), default=0.1, metavar="DT", help="step size in s (default: 0.1)")
    p.add_argument("--keep", metavar="NAMES", help="comma-separated quantities to store (default: all)")
    p.add_argument("--no-errors", action="store_true", help="do not solve the exact inverse per case (half the work; no err_* figures)")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="threads, or Dask workers with --scheduler local (default: the number of cores)")
    p.add_argument("--scheduler", metavar="ADDR", help="'local' for an embedded Dask LocalCluster, or a scheduler address tcp://host:port")
    p.add_argument("--out", metavar="FILE.nc", help="write the study as netCDF")
    p.add_argument("--plot", metavar="FILE.png", help="envelope of every control and its peak over the grid; .png, .svg or .pdf")
    p.add_argument("--no-progress", action="store_true", help="do not show the progress bar on stderr")
    p.add_argument("--max-time", type=cli._positive_float("--max-time"), default=None, metavar="SECONDS",
                   help="refuse a sweep estimated to take longer (default: one hour; the estimate times one case)")
    p.set_defaults(func=lambda args: cmd_sweep(args, cli))


def _maneuvers(problem, start, end, option_names=("--from", "--to")):
    comps = list(problem.output_names)
    out = {}
    for opt, spec, key in zip(option_names, (start, end), ("start", "end")):
        if spec is None:
            continue
        if len(spec) != len(comps):
            raise ValueError(f"{opt} needs {len(comps)} components ({', '.join(comps)}) for {problem.name}, got {len(spec)}")
        out[key] = {c: v for c, v in zip(comps, spec)}
    return out


def cmd_sweep(args, cli) -> int:
    import numpy as np

    from ..solving import METHOD_SPECS, default_method
    from ..studies.sweep import estimate, sweep, write_dataset

    problem = cli.load_model(args.model)
    if args.method is None:
        args.method = default_method(problem)
    if args.method not in METHOD_SPECS:
        raise cli.UserError(f"unknown method {args.method!r}; choose one of {', '.join(METHOD_SPECS)} (see 'servodae solve --help')")
    if args.workers is not None and args.workers < 1:
        raise cli.UserError(f"--workers must be a positive number, got {args.workers}")
    cli._check_output(args.out, "--out", (".nc",))
    cli._check_output(args.plot, "--plot", (".png", ".svg", ".pdf"))
    cli._check_distinct(("--out", args.out), ("--plot", args.plot))
    if args.out is not None:
        import importlib.util

        if importlib.util.find_spec("xarray") is None:  # before the solves, not after them
            raise cli.UserError("--out writes the study as a netCDF Dataset, which needs xarray: pip install 'servodae[data]'")
    if args.out is None and args.plot is None:
        print("(use --out FILE.nc to save the study, --plot FILE.png for its figure)")
    names = [n for n, _ in args.param]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise cli.UserError(f"--param {twice[0]} is given twice; give each parameter once")
    if problem.reference is None:
        raise cli.UserError(f"model {args.model} has no reference trajectory; give problem() a reference=... (e.g. servodae.rest_to_rest)")
    maneuvers = _maneuvers(problem, args.start, args.end)
    keep = None
    if args.keep:
        keep = [k.strip() for k in args.keep.split(",") if k.strip()]
        if args.plot:
            missing = [c.name for c in problem.u if c.name not in keep]
            if missing:  # before the sweep, not after it
                raise cli.UserError(f"--plot draws every control, but --keep leaves out {', '.join(missing)}; keep them too (--keep {','.join(keep + missing)})")
    counts = [v.count for v in dict(args.param).values()] + [v.count for m in maneuvers.values() for v in m.values()]
    ncases = math.prod(counts)  # Python integers: no overflow, nothing enumerated yet
    est = estimate(problem, args.method, args.dt, ncases, keep)
    nw = args.workers or os.cpu_count() or 1
    need = est["bytes"] * 1.5  # the result and its copy in the dataset
    limit = cli._memory_limit()
    max_time = cli.TIME_LIMIT if args.max_time is None else args.max_time
    if need > limit:
        raise cli.UserError(
            f"{ncases} cases x {est['points']} points need about {cli._size(need)} of memory (limit {cli._size(limit)}); "
            "sweep fewer values, a larger --dt, or keep fewer quantities (--keep F_t,M_w; SERVODAE_MEMORY_LIMIT=GB raises the limit)"
        )
    # the time from one case solved by the path every case takes (kernels loaded first)
    secs = estimate(problem, args.method, args.dt, ncases, keep, errors=not args.no_errors, workers=nw, measure=True)["seconds"]
    if secs > max_time:
        raise cli.UserError(
            f"{ncases} cases x {est['points']} points take about {cli._time(secs)} on {nw} threads (one case measured), "
            f"more than the limit of {cli._time(max_time)}; sweep fewer values or a larger --dt, or raise the limit (--max-time SECONDS)"
        )
    params = {k: v.values() for k, v in args.param}
    maneuvers = {e: {c: v.values() for c, v in m.items()} for e, m in maneuvers.items()}
    print(
        f"sweep {problem.name}: {ncases} cases x {est['points']} points with {args.method} at dt = {args.dt:g} s; "
        f"estimate about {cli._time(secs)} on {nw} {'Dask workers' if args.scheduler else 'threads'} and {cli._size(need)} of memory",
        flush=True,
    )
    scheduler = args.scheduler
    if scheduler is not None and scheduler != "local" and "://" not in scheduler:
        raise cli.UserError(f"--scheduler {scheduler!r}: give 'local' or a scheduler address such as tcp://127.0.0.1:8786")
    import time

    t_start = time.perf_counter()
    res = sweep(
        problem, args.method, args.dt, params=params, maneuvers=maneuvers, keep=keep, errors=not args.no_errors,
        workers=args.workers, scheduler=scheduler, progress=not args.no_progress,
    )
    elapsed = time.perf_counter() - t_start
    ds = res.to_dataset()
    ok = res.ok
    lines = [f"solved {int(ok.sum())} of {ok.size} cases in {cli._time(elapsed)}"]
    for st in sorted(set(res.status) - {"ok"}):
        sel = np.flatnonzero(res.status == st)
        lines.append(f"  {sel.size} {st}: e.g. case {sel[0]}: {res.reason[sel[0]]}")
    for c in [s.name for s in problem.u]:
        if c in res.values and ok.any():
            peak = np.max(np.abs(res.values[c][ok]), axis=1)
            unit = ds[c].attrs.get("units", "")
            lines.append(f"peak |{c}| over the cases: {peak.min():.4g} ... {peak.max():.4g}{' ' + unit if unit else ''}")
    if res.errors and ok.any():
        worst = {n: float(np.nanmax(v)) for n, v in res.errors.items() if n in [s.name for s in problem.u]}
        if worst:
            lines.append("max |NUM - REF| over the cases: " + ", ".join(f"{k} {v:.3g}" for k, v in worst.items()))
    if args.out:
        write_dataset(ds, args.out)
        lines.append(f"wrote {args.out}: dimensions case {ok.size}, time {res.t.size}; variables {', '.join(list(res.values)[:6])}{', ...' if len(res.values) > 6 else ''}")
    if args.plot:
        from ..report.sweep_figures import plot_sweep

        plot_sweep(ds, args.plot)
        lines.append(f"wrote {args.plot}")
    print("\n".join(lines))
    return 0
