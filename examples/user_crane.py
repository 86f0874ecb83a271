"""A crane that is not in the catalogue: a luffing boom crane.

The boom (length L_b, inertia J_b about its pivot, mass m_b) is raised by a
torque M_b; the rope runs from the boom tip to the winch (radius r_w,
inertia J_w, torque M_w).  Crane coordinates p = (beta, l): boom angle and
rope length; load coordinates x = (x, z).  Everything else -- mass matrix,
forces, the reductions, the kernels -- is derived from the energies below.

Run:  python examples/user_crane.py
"""

import math

import sympy as sp

import servodae
from servodae import derivative as d
from servodae import symbol

beta, l, x, z = (symbol(n) for n in "beta l x z".split())
m, m_b, J_b, J_w, r_w, L_b, g = (symbol(n) for n in "m m_b J_b J_w r_w L_b g".split())
M_b, M_w = symbol("M_b"), symbol("M_w")
START, END, TF = (6.0, -2.0), (3.0, 1.0), 4.0


def boom_crane() -> servodae.CraneProblem:
    tip_x, tip_z = L_b * sp.cos(beta), L_b * sp.sin(beta)
    kinetic = (J_b * d(beta) ** 2 + J_w / r_w**2 * d(l) ** 2 + m * (d(x) ** 2 + d(z) ** 2)) / 2
    potential = m * g * z + m_b * g * tip_z / 2  # load, and the boom's centre of mass
    beta0 = math.acos(START[0] / 8.0)  # at rest the rope hangs vertically from the tip
    return servodae.CraneProblem.from_energies(
        [beta, l], [x, z], kinetic, potential,
        constraints=[((x - tip_x) ** 2 + (z - tip_z) ** 2 - l**2) / 2],
        controls=[M_b, M_w], generalized_forces=[M_b, M_w / r_w],
        params=dict(m=50.0, m_b=200.0, J_b=4000.0, J_w=0.2, r_w=0.15, L_b=8.0, g=9.81),
        reference=servodae.rest_to_rest(START, END, 0.0, TF),
        initial_guess={"beta": beta0, "l": 8.0 * math.sin(beta0) - START[1]},
        name="boom", description="luffing boom crane: boom angle beta, rope l, load (x, z)",
    )


problem = boom_crane  # what `servodae solve examples/user_crane.py` looks for


def main(dt: float = 0.01):
    crane = boom_crane()
    sol = servodae.solve(crane, "be-redundant", dt=dt)
    errors = sol.errors(["beta", "l", "beta_dot", "M_b", "M_w"])
    ref = sol.reference()
    print(f"backward Euler on (25), dt = {dt}: max errors against the flat reference (order 1 in dt)")
    for name, err in errors.items():
        print(f"  {name:>8}: {err:.3e}   (max |{name}| = {abs(ref[name]).max():.4g})")
    # the round trip: drive the crane (2a)-(2b) with these controls, no servo constraint
    print(f"forward simulation with the backward Euler controls: {servodae.verify(sol)}")
    print(servodae.analyze(crane))
    return sol, errors


if __name__ == "__main__":
    main()
