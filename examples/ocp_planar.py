"""Shortest rest-to-rest maneuver of the planar crane with bounded controls.

The planar overhead crane of the seed paper (Sect. 6) moves its load from
(0, -4) to (5, -1) m, at rest at both ends.  How fast can it go when the
trolley force is limited, ``|F_t| <= F_MAX``, the winch torque too,
``|M_w| <= M_MAX``, and the cable must stay taut (``lambda*l > 0``)?

The crane is differentially flat: the load path ``gamma(t)`` determines the
controls through the exact inverse (13a)-(13d), exported by
:func:`servodae.casadi.export` as a CasADi SX function of the t-jets of
``gamma``.  So the optimal-control problem needs no integration at all:

* the flat output is ``gamma_i(t) = g0_i + (gf_i - g0_i) sigma_i(t / T)``, with
  ``sigma_i = S9 + sum_k c_ik b_k``: ``S9`` the seed's rest-to-rest polynomial
  (29) and ``b_k = 2^10 tau^5 (1 - tau)^5 (2 tau - 1)^k``, which keep the
  first four derivatives zero at both ends (the relative degree of the
  crane's servo constraints), so every choice of ``c`` starts and ends at rest;
* unknowns the duration ``T`` and the coefficients ``c``, minimise ``T``
  subject to the bounds at ``N`` grid times, with CasADi's ``Opti`` and IPOPT.

Against it: bisection on the duration of the seed's profile (``c = 0``) with
servodae's exact inverse.  The optimised path and the bisection's are then
checked by servodae's flat solution on a fine grid (independently of
CasADi): both keep every bound at every point.

    python examples/ocp_planar.py [--plot FILE.png]
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Polynomial

import servodae
from servodae.errors import AssumptionError, InfeasibleTrajectoryError
from servodae.symbolic import base_of, order_of
from servodae.trajectories import PiecewisePolynomial, rest_to_rest

START, END = (0.0, -4.0), (5.0, -1.0)
F_MAX = 1000.0  # N, trolley force
M_MAX = 250.0  # N m, winch torque
#: Bounds used inside the optimisation, tightened by this fraction, so that
#: the exact bounds also hold between its grid points.
MARGIN = 0.01
#: Smallest admitted cable force lambda*l (N m) in the optimisation.
TAUT = 20.0


def rest_polynomials(K: int) -> tuple[Polynomial, list[Polynomial]]:
    """``S9`` (29) and the ``K`` bumps ``b_k`` on ``tau in [0, 1]``.

    ``S9' ~ tau^4 (1 - tau)^4``, normalised to ``S9(1) = 1``: the
    polynomial of degree 9 with ``S9(0) = 0``, ``S9(1) = 1`` and derivatives
    1..4 zero at both ends.
    """
    tau, one_minus = Polynomial([0.0, 1.0]), Polynomial([1.0, -1.0])
    s9 = (tau**4 * one_minus**4).integ()
    s9 = s9 / s9(1.0)
    bump = 2.0**10 * tau**5 * one_minus**5
    return s9, [bump * Polynomial([-1.0, 2.0]) ** k for k in range(K)]


def path(T: float, c: np.ndarray) -> PiecewisePolynomial:
    """The load path for duration ``T`` and coefficients ``c`` (shape (2, K)) as a servodae trajectory."""
    s9, bumps = rest_polynomials(c.shape[1])
    deg = 9 + 5 + c.shape[1]
    coef = np.zeros((1, 2, deg + 1))
    for i in range(2):
        sigma = s9 + sum((c[i, k] * b for k, b in enumerate(bumps)), Polynomial([0.0]))
        p = (END[i] - START[i]) * sigma.coef
        p[0] += START[i]
        coef[0, i, : p.size] = p / T ** np.arange(p.size)  # gamma(t) = sum p_j (t / T)^j
    return PiecewisePolynomial([0.0, T], coef)


@dataclass
class Check:
    """Peaks of one maneuver from servodae's exact inverse on a fine grid."""

    duration: float
    F_t: float  # max |F_t|
    M_w: float  # max |M_w|
    cable: float  # min lambda*l

    @property
    def within_bounds(self) -> bool:
        return self.F_t <= F_MAX and self.M_w <= M_MAX and self.cable > 0.0


def check(crane, trajectory, points: int = 2000) -> Check | None:
    """servodae's flat solution along ``trajectory``; ``None`` if the cable would push
    (the flat solution (13) then does not exist: Assumption 1 fails where ``g + z''`` changes sign)."""
    T = trajectory.tf - trajectory.t0
    try:
        sol = servodae.solve(crane.with_reference(trajectory), "flat", dt=T / points)
    except (InfeasibleTrajectoryError, AssumptionError):
        return None
    return Check(T, float(np.max(np.abs(sol["F_t"]))), float(np.max(np.abs(sol["M_w"]))), float(np.min(sol["lambda"] * sol["l"])))


def bisection(crane, lo: float = 1.0, hi: float = 4.0, tol: float = 1e-4) -> Check:
    """Shortest duration of the seed's profile (28)-(29) within the bounds."""
    best = check(crane, rest_to_rest(START, END, 0.0, hi))
    if best is None or not best.within_bounds:
        raise ValueError(f"the seed's profile breaks the bounds even in {hi} s")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        c = check(crane, rest_to_rest(START, END, 0.0, mid))
        if c is not None and c.within_bounds:
            hi, best = mid, c
        else:
            lo = mid
    return best


def optimal(crane, T0: float, K: int = 4, N: int = 100):
    """Minimal duration over the coefficients ``c`` (Opti + IPOPT), started from the seed's profile in ``T0``.

    Returns ``(T, c)``.
    """
    import casadi as ca

    import servodae.casadi

    ex = servodae.casadi.export(crane, "flat")
    # the layout of the jets gamma: component and derivative order of each entry
    comp = [list(crane.gamma).index(base_of(s)) for s in ex.dae.input_symbols]
    order = [order_of(s) for s in ex.dae.input_symbols]
    s9, bumps = rest_polynomials(K)
    tau = np.linspace(0.0, 1.0, N)
    opti = ca.Opti()
    T = opti.variable()
    c = opti.variable(2, K)
    rows = []
    for i, k in zip(comp, order):
        V = s9.deriv(k)(tau) if k else s9(tau)
        B = np.array([(b.deriv(k) if k else b)(tau) for b in bumps]).T  # (N, K)
        sigma = V[None, :] + ca.mtimes(c[i, :], B.T)  # (1, N)
        g = (END[i] - START[i]) * sigma / T**k
        rows.append(g + START[i] if k == 0 else g)
    G = ca.vertcat(*rows)  # (n_gamma, N)
    P = np.repeat(ex.params[:, None], N, axis=1)
    _, _, _, u = ex.inverse.map(N)(G, P)
    cond = ex.conditions.map(N)(G, P)
    iF, iM = ex.control_names.index("F_t"), ex.control_names.index("M_w")
    icable = ex.condition_names.index("cable force lambda*l")
    opti.minimize(T)
    opti.subject_to(opti.bounded(-(1 - MARGIN) * F_MAX, u[iF, :], (1 - MARGIN) * F_MAX))
    opti.subject_to(opti.bounded(-(1 - MARGIN) * M_MAX, u[iM, :], (1 - MARGIN) * M_MAX))
    opti.subject_to(cond[icable, :] >= TAUT)
    opti.subject_to(cond[ex.condition_names.index("rope length l"), :] >= 0.1)
    opti.subject_to(opti.bounded(0.3 * T0, T, 2 * T0))
    opti.set_initial(T, T0)
    opti.set_initial(c, 0.0)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-10, "max_iter": 500})
    sol = opti.solve()
    return float(sol.value(T)), np.atleast_2d(sol.value(c)).reshape(2, K)


def plot(crane, ref: Check, T: float, c: np.ndarray, out) -> None:
    """The controls and the cable force of both maneuvers against their bounds, written atomically to ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from servodae.io import atomic_path

    runs = [
        ("seed's profile (29), bisection", rest_to_rest(START, END, 0.0, ref.duration), "0.35", "--"),
        ("optimised flat output", path(T, c), "C3", "-"),
    ]
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.8), layout="constrained")
    for label, traj, color, style in runs:
        dur = traj.tf - traj.t0
        sol = servodae.solve(crane.with_reference(traj), "flat", dt=dur / 1000)
        lab = f"{label}, T = {dur:.3f} s"
        axes[0].plot(sol.t, sol["F_t"], style, color=color, label=lab)
        axes[1].plot(sol.t, sol["M_w"], style, color=color, label=lab)
        axes[2].plot(sol.t, sol["lambda"] * sol["l"], style, color=color, label=lab)
    for ax, bound in ((axes[0], F_MAX), (axes[1], M_MAX)):
        ax.axhline(bound, color="k", linewidth=0.8, linestyle=":")
        ax.axhline(-bound, color="k", linewidth=0.8, linestyle=":")
    axes[2].axhline(0.0, color="k", linewidth=0.8, linestyle=":")
    for ax, name in zip(axes, ["trolley force F_t [N]", "winch torque M_w [N m]", "cable force lambda*l [N m]"]):
        ax.set_xlabel("t [s]")
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=2, fontsize=9, frameon=False)
    fig.suptitle("Planar crane, rest to rest from (0, -4) to (5, -1) m: bounds dotted", fontsize=10)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)



def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description="Shortest rest-to-rest maneuver of the planar crane (CasADi Opti + IPOPT)")
    parser.add_argument("--plot", metavar="FILE.png", help="write the controls of both maneuvers to FILE.png")
    args = parser.parse_args(argv)
    crane = servodae.models.planar()
    ref = bisection(crane)
    print(f"seed's profile (29), bisection: T = {ref.duration:.4f} s  (max |F_t| = {ref.F_t:.1f} N, "
          f"max |M_w| = {ref.M_w:.1f} N m, min lambda*l = {ref.cable:.1f} N m)")
    T, c = optimal(crane, ref.duration)
    opt = check(crane, path(T, c))
    print(f"optimised flat output, IPOPT:   T = {T:.4f} s  (max |F_t| = {opt.F_t:.1f} N, "
          f"max |M_w| = {opt.M_w:.1f} N m, min lambda*l = {opt.cable:.1f} N m)")
    print(f"bounds: |F_t| <= {F_MAX:g} N, |M_w| <= {M_MAX:g} N m, lambda*l > 0; "
          f"{100 * (1 - T / ref.duration):.1f} % shorter")
    if args.plot:
        plot(crane, ref, T, c, args.plot)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
