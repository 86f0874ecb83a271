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


def best_time(fn, repeat: int) -> float:
    fn()  # compile and warm the caches
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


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
    print(f"jets(t, order) on {args.points:.0e} points, dim 2, best of {args.repeat}")
    print(f"{'path':36s} {'order 4':>9s} {'order 8':>9s} {'per deriv. 4':>13s} {'per deriv. 8':>13s} {'ratio':>6s}")
    per = {}
    for name, path in paths.items():
        t4 = best_time(lambda path=path: path.jets(t, 4), args.repeat)
        t8 = best_time(lambda path=path: path.jets(t, 8), args.repeat)
        per[name] = (t4, t8)
        d4, d8 = t4 / 5, t8 / 9
        print(f"{name:36s} {t4 * 1e3:7.1f}ms {t8 * 1e3:7.1f}ms {d4 * 1e3:11.2f}ms {d8 * 1e3:11.2f}ms {d8 / d4:6.2f}")
    crane = per["poly9 (seed, 1 piece, deg 9)"][0]
    chain = per["rest_order=8 (8 pieces, deg 17)"][1]
    print(
        f"\nthe reference of a 4-mass chain (rest_order=8, order 8) costs {chain / crane:.2f}x the crane's "
        f"(seed poly9, order 4) for {9 / 5:.2f}x the derivatives"
    )
    out = (args.points * 9 * 2 * 8) / 1e6
    print(f"order-8 output: {out:.0f} MB written per call ({out / (chain * 1e3):.2f} GB/s)")


if __name__ == "__main__":
    main()
