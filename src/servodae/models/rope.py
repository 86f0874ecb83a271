"""A crane whose rope is discretized into ``n`` segments: the load below
``n - 1`` point masses on segments of fixed length.

Trolley ``s`` (force ``F_t``), winch rope ``l`` to the first mass (torque
``M_w``), then ``n - 1`` segments of length ``L`` (default 0.5 m), each
ending in a point mass; the last mass is the load, whose position is
prescribed.  In minimal coordinates ``(s, l, phi1, ..., phin)`` (rope
angles from the vertical) this is a :class:`~servodae.ServoProblem` of
index ``2n + 3``: ``n = 1`` is the seed's planar crane in the minimal
coordinates of its Sect. 6.3, ``n = 2`` with ``L = 1`` and a hook of 20 kg
the double-pendulum crane (:mod:`.double_pendulum`).

Beside it, the same machine in Cartesian coordinates with one multiplier
per segment (:func:`rope_structure`: Newton's law for every mass, the
segment constraints, the load path and the angles defined from the
positions), for the dummy-derivative reduction
(:mod:`servodae.reductions.dummy`): in minimal coordinates the rope forces
are eliminated and Pryce's structural analysis sees a lower index than the
true one; with the multipliers it sees the true structure, and every
equation stays quadratic in its unknowns.
"""

from __future__ import annotations

import functools

import sympy as sp

from ..problems import ServoProblem
from ..symbolic import derivative as _d
from ..symbolic import diff_t
from ..symbolic import symbol as _s
from ._common import GRAVITY

__all__ = ["rope", "rope_structure", "positions"]


def _names(n: int):
    s, l = _s("s"), _s("l")
    phi = [_s(f"phi{i + 1}") for i in range(n)]
    masses = [_s(f"m{i + 1}") for i in range(n - 1)] + [_s("m")]  # the load is m, as in the seed
    return s, l, phi, masses


def positions(n: int, L=None):
    """The masses' positions ``[(x_i, z_i)]`` in the minimal coordinates
    (trolley at height 0, ``z`` up), ``L`` the segment length (a symbol by default)."""
    s, l, phi, _ = _names(n)
    L = _s("L") if L is None else L
    out, x, z = [], s, sp.S.Zero
    for i, p in enumerate(phi):
        length = l if i == 0 else L
        x, z = x + length * sp.sin(p), z - length * sp.cos(p)
        out.append((x, z))
    return out


def rope(
    n: int = 3,
    *,
    start=(0.0, -5.0),
    end=(3.0, -4.0),
    t0: float = 0.0,
    tf: float = 5.0,
    profile: str = "smoothstep",
    rest_order: int | None = None,
    masses=None,
    **params: float,
) -> ServoProblem:
    """A crane with a rope of ``n`` segments (index ``2n + 3``).

    Parameters
    ----------
    n : int
        Segments; the winch rope ``l`` is the first, ``n - 1`` of length
        ``L`` follow.
    start, end : (float, float)
        Load positions ``(x, z)`` of the rest-to-rest maneuver.
    t0, tf, profile, rest_order
        The maneuver (:func:`servodae.rest_to_rest`); by default a
        smoothstep at rest to the order ``2n + 2`` of the servo
        constraints' relative degree.
    masses : sequence of float, optional
        The ``n - 1`` masses above the load (``m1 .. m(n-1)``), default 20 kg each.
    **params
        ``m_t = 10, J = 0.1, r = 0.1, m = 100`` (load), ``L = 0.5``, ``g = 9.81``.

    Examples
    --------
    >>> rope(2).name, rope(2).description.split(":")[1].strip()
    ('rope2', 'index 7')
    """
    from ..trajectories import rest_to_rest

    if int(n) != n or n < 1:
        raise ValueError(f"a rope needs n >= 1 segments, got n = {n!r}")
    n = int(n)
    s, l, phi, m = _names(n)
    m_t, J, r, g = map(_s, "m_t J r g".split())
    coords = [s, l, *phi]
    P = positions(n)
    vel = [(diff_t(x, coords), diff_t(z, coords)) for x, z in P]
    T = (m_t * _d(s) ** 2 + J / r**2 * _d(l) ** 2 + sum(mi * (vx**2 + vz**2) for mi, (vx, vz) in zip(m, vel))) / 2
    V = g * sum(mi * z for mi, (_, z) in zip(m, P))
    F_t, M_w = _s("F_t"), _s("M_w")
    masses = [20.0] * (n - 1) if masses is None else [float(v) for v in masses]
    if len(masses) != n - 1:
        raise ValueError(f"give n - 1 = {n - 1} masses above the load, got {len(masses)}")
    values = dict(m_t=10.0, J=0.1, r=0.1, m=100.0, g=GRAVITY)
    if n > 1:
        values["L"] = 0.5
        values.update({f"m{i + 1}": v for i, v in enumerate(masses)})
    values.update(params)
    if rest_order is None and profile == "smoothstep":
        rest_order = 2 * n + 2
    winch = -float(start[1]) - (n - 1) * values.get("L", 0.0)
    problem = ServoProblem.from_energies(
        coords,
        T,
        V,
        outputs=list(P[-1]),
        controls=[F_t, M_w],
        generalized_forces=[F_t, M_w / r] + [0] * n,
        params=values,
        reference=rest_to_rest(start, end, t0, tf, profile=profile, **({"rest_order": rest_order} if rest_order else {})),
        initial_guess={"s": start[0], "l": winch, **{p.name: 0.0 for p in phi}},
        gamma=["x_d", "z_d"],
        name=f"rope{n}",
    )
    problem.description = f"crane with a rope of {n} segment(s), load (x, z) prescribed: index {2 * n + 3}"
    problem.__dict__["_dummy_structure"] = functools.partial(rope_structure, n)  # called with the problem (or its copy)
    # from n = 3 on (index 9) its exact inverse ("flat") by structural analysis and dummy
    # derivatives (reductions/dummy.py): repeated minimal extension does not finish there
    problem.exact_by_structure = n >= 3
    if n >= 3:  # no index-3 form of minimal extension there: the exact inverse is the method
        problem.default_method = "flat"
    return problem


def rope_structure(n: int, problem):
    """The rope in Cartesian coordinates with multipliers, for
    :func:`servodae.reductions.dummy.dummy_form`.

    Coordinates ``q = (s, l, x1, z1, ..., xn, zn)`` with the kinetic energy
    ``(m_t s'^2 + J/r^2 l'^2 + sum m_i (x_i'^2 + z_i'^2)) / 2``, potential
    ``g sum m_i z_i``, segment constraints
    ``((x1 - s)^2 + z1^2 - l^2) / 2 = 0`` and
    ``((x_i - x_(i-1))^2 + (z_i - z_(i-1))^2 - L^2) / 2 = 0`` with
    multipliers ``lambda_i``; Lagrange's equations
    ``d/dt dT/dq' - dT/dq + dV/dq - Q + G^T lambda = 0`` (the sign of the
    crane form (2a)); the load path ``(xn, zn) = (x_d, z_d)``; and the rope
    angles ``phi_i`` defined by ``sin(phi_i) dz - cos(phi_i) dx = 0`` for the
    segment's ``(dx, -dz)``, so that the minimal coordinates and their
    velocities are unknowns of the reduced form too.
    """
    from ..reductions.dummy import Structure
    from ..symbolic import Equation

    s, l, phi, m = _names(n)
    m_t, J, r, g, L = map(_s, "m_t J r g L".split())
    F_t, M_w = _s("F_t"), _s("M_w")
    X = [(_s(f"x{i + 1}"), _s(f"z{i + 1}")) for i in range(n)]
    lam = [_s(f"lambda{i + 1}") for i in range(n)]
    q = [s, l] + [c for xz in X for c in xz]
    T = (m_t * _d(s) ** 2 + J / r**2 * _d(l) ** 2 + sum(mi * (_d(x) ** 2 + _d(z) ** 2) for mi, (x, z) in zip(m, X))) / 2
    V = g * sum(mi * z for mi, (_, z) in zip(m, X))
    above = [(s, sp.S.Zero)] + X[:-1]
    cons = [((x - xa) ** 2 + (z - za) ** 2 - (l if i == 0 else L) ** 2) / 2 for i, ((x, z), (xa, za)) in enumerate(zip(X, above))]
    Q = {s: F_t, l: M_w / r}
    eqs = []
    for c in q:
        lag = diff_t(sp.diff(T, _d(c)), q) - sp.diff(T, c) + sp.diff(V, c) - Q.get(c, 0)
        lag += sum(lk * sp.diff(gk, c) for lk, gk in zip(lam, cons))
        eqs.append(Equation("(eom)", sp.expand(lag), c.name))
    eqs += [Equation("(seg)", sp.expand(gk), str(i + 1)) for i, gk in enumerate(cons)]
    eqs += [Equation("(path)", X[-1][0] - _s("x_d"), "x_d"), Equation("(path)", X[-1][1] - _s("z_d"), "z_d")]
    for p, (x, z), (xa, za) in zip(phi, X, above):
        eqs.append(Equation("(angle)", sp.sin(p) * (za - z) - sp.cos(p) * (x - xa), p.name))
    roles = {F_t: "control", M_w: "control", **{lk: "multiplier" for lk in lam}}
    # the rope at rest: every mass straight below the trolley; multipliers from statics
    x0, z0 = (float(v) for v in problem.reference.jets([problem.reference.t0], 0)[0])
    guess = {s: x0, l: problem.initial_guess[l]}
    depth = z0 + (n - 1) * problem.params.get(L, 0.0)
    for i, (x, z) in enumerate(X):
        guess[x], guess[z] = x0, depth - i * problem.params.get(L, 0.0)
    return Structure(
        variables=tuple(q) + (F_t, M_w) + tuple(lam) + tuple(phi),
        equations=tuple(eqs),
        roles=roles,
        least={c: 1 for c in [s, l, *phi]},
        guess={**guess, **{p: 0.0 for p in phi}},
        problem=problem,
    )

