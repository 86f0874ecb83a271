"""Cost of reference jets against their order: ``jets(t, order)`` on 10^6 points.

A crane needs derivatives up to order 4, a chain of four masses up to 8.  The
compiled Horner kernel has no order limit; this prints what the higher order
costs, per derivative, on the same paths and on the path each problem would
use (``rest_to_rest(..., rest_order=rho)``)::

    python bench/trajectory_jets.py            # 10^6 points, best of 5
    python bench/trajectory_jets.py --points 100000 --repeat 3
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from servodae.trajectories import rest_to_rest


def best_time(fn, repeat: int) -> tuple[float, float]:
    """Best wall-clock and best CPU time (all threads) of ``repeat`` calls; on a
    shared machine the CPU time is the steadier of the two."""
    fn()  # compile and warm the caches
    wall, cpu = [], []
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w)
        cpu.append(time.process_time() - c)
    return min(wall), min(cpu)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=10**6)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    t = np.linspace(0.0, 3.0, args.points)
    g0, gf = [0.0, -4.0], [5.0, -1.0]  # the overhead crane of seed Sect. 6.4, dim 2
    paths = {
        "poly9 (seed, 1 piece, deg 9)": rest_to_rest(g0, gf, 0.0, 3.0),
        "rest_order=4 (4 pieces, deg 9)": rest_to_rest(g0, gf, 0.0, 3.0, rest_order=4),
        "rest_order=8 (8 pieces, deg 17)": rest_to_rest(g0, gf, 0.0, 3.0, rest_order=8),
        "three_phase rest_order=8 (deg 16)": rest_to_rest(g0, gf, 0.0, 3.0, "three_phase", rest_order=8),
    }
    print(f"jets(t, order) on {args.points:.0e} points, dim 2, best of {args.repeat}; wall (CPU) time in ms")
    head = ("path", "order 4", "order 8", "per deriv. 4", "per deriv. 8", "ratio")
    print(f"{head[0]:34s} {head[1]:>15s} {head[2]:>15s} {head[3]:>15s} {head[4]:>15s} {head[5]:>11s}")
    per = {}
    for name, path in paths.items():
        w4, c4 = best_time(lambda path=path: path.jets(t, 4), args.repeat)
        w8, c8 = best_time(lambda path=path: path.jets(t, 8), args.repeat)
        per[name] = (w4, c4, w8, c8)
        cells = [f"{w * 1e3:6.1f} ({c * 1e3:6.1f})" for w, c in ((w4, c4), (w8, c8), (w4 / 5, c4 / 5), (w8 / 9, c8 / 9))]
        print(f"{name:34s} " + " ".join(f"{x:>15s}" for x in cells) + f" {w8 / 9 / (w4 / 5):4.2f} ({c8 / 9 / (c4 / 5):4.2f})")
    # SciPy's PPoly on the same path: one PPoly per derivative order (its
    # derivative() objects built once, outside the timing), evaluated and
    # stacked into the solvers' layout -- what servodae would do without its
    # compiled kernel.  The kernel stays only because it measures faster.
    print("\nagainst scipy.interpolate.PPoly on the same path (order 4, solvers' layout); wall (CPU) time in ms")
    for name, path in paths.items():
        pps = [path.to_ppoly()]
        for _ in range(4):
            pps.append(pps[-1].derivative())
        out = np.empty((t.size, 10))

        def scipy_jets(pps=pps, out=out):
            for j, pp in enumerate(pps):
                out[:, 2 * j : 2 * j + 2] = pp(t)
            return out

        assert np.allclose(scipy_jets(), path.jets(t, 4), rtol=1e-9, atol=1e-9)
        ws, cs = best_time(scipy_jets, args.repeat)
        w4, c4 = per[name][:2]
        print(f"{name:34s} PPoly {ws * 1e3:6.1f} ({cs * 1e3:6.1f})  servodae {w4 * 1e3:6.1f} ({c4 * 1e3:6.1f})  ratio {ws / w4:5.2f} ({cs / c4:5.2f})")
    crane, chain = per["poly9 (seed, 1 piece, deg 9)"], per["rest_order=8 (8 pieces, deg 17)"]
    print(
        f"\nthe reference of a 4-mass chain (rest_order=8, order 8) costs {chain[2] / crane[0]:.2f}x "
        f"({chain[3] / crane[1]:.2f}x CPU) the crane's (seed poly9, order 4) for {9 / 5:.2f}x the derivatives"
    )


if __name__ == "__main__":
    main()
