"""A chain of masses coupled by springs, the textbook servo problem (Blajer
and Kolodziejczyk; Altmann and Heiland 2017): a force on the first mass, the
position of the last one prescribed.  Purely tangential realization: the
servo constraint of ``n`` masses has relative degree ``2n`` and the DAE (1)
index ``2n + 1``; it is differentially flat, with the exact inverse given by
the recursion ``x_n = y``, ``x_(k-1) = x_k + (m_k x_k'' + k (x_k - x_(k+1))) / k``,
``F = m_1 x_1'' + k (x_1 - x_2)`` (``F = (m1 m2 / k) y'''' + (m1 + m2) y''``
for two masses)."""

from __future__ import annotations

from ..problems import ServoProblem
from ..symbolic import derivative as _d
from ..symbolic import symbol as _s

__all__ = ["chain", "two_mass_chain"]


def chain(
    n: int = 3,
    *,
    start: tuple = (0.0,),
    end: tuple = (1.0,),
    t0: float = 0.0,
    tf: float = 5.0,
    profile: str = "smoothstep",
    rest_order: int | None = None,
    masses=None,
    k: float = 4.0,
) -> ServoProblem:
    """``n`` masses on a line, springs of stiffness ``k`` between neighbours.

    Minimal coordinates ``x1 .. xn`` (positions, measured from the rest
    positions), control ``F`` on mass 1, output ``y = xn``.  Default masses
    ``1, 1.5, 2, ...``.  The reference moves the last mass from ``start`` to
    ``end``; by default a smoothstep at rest to the order ``2n`` of the
    servo constraint's relative degree, so that every mass is at rest at
    both ends (``profile="poly9"`` gives the seed's (29), at rest to order 4
    only: the force then jumps at t0 for n >= 3).
    """
    from ..trajectories import rest_to_rest

    if int(n) != n or n < 1:
        raise ValueError(f"a chain needs n >= 1 masses, got n = {n!r}")
    n = int(n)
    x = [_s(f"x{i + 1}") for i in range(n)]
    m = [_s(f"m{i + 1}") for i in range(n)]
    ks = _s("k")
    T = sum(mi * _d(xi) ** 2 for mi, xi in zip(m, x)) / 2
    V = sum(ks * (x[i + 1] - x[i]) ** 2 for i in range(n - 1)) / 2
    F = _s("F")
    masses = [1.0 + 0.5 * i for i in range(n)] if masses is None else [float(v) for v in masses]
    if len(masses) != n:
        raise ValueError(f"give {n} masses, got {len(masses)}")
    params = {f"m{i + 1}": v for i, v in enumerate(masses)}
    params["k"] = float(k)
    if rest_order is None and profile == "smoothstep":
        rest_order = 2 * n  # the relative degree of x_n
    kw = {} if rest_order is None else {"rest_order": rest_order}
    problem = ServoProblem.from_energies(
        x,
        T,
        V,
        outputs=[x[-1]],
        controls=[F],
        generalized_forces=[F] + [0] * (n - 1),
        params=params,
        reference=rest_to_rest(start, end, t0, tf, profile=profile, **kw),
        initial_guess={xi.name: float(start[0]) for xi in x},
        name=f"chain{n}",
    )
    problem.description = f"{n} masses coupled by springs, force F on mass 1, position of mass {n} prescribed (index {2 * n + 1})"
    return problem


def two_mass_chain(
    *,
    start: tuple = (0.0,),
    end: tuple = (1.0,),
    t0: float = 0.0,
    tf: float = 5.0,
    profile: str = "smoothstep",
    rest_order: int | None = None,
    masses=None,
    k: float = 4.0,
) -> ServoProblem:
    """The two-mass chain (index 5): :func:`chain` with ``n = 2``; its exact
    inverse is ``F = (m1 m2 / k) y'''' + (m1 + m2) y''``."""
    return chain(2, start=start, end=end, t0=t0, tf=tf, profile=profile, rest_order=rest_order, masses=masses, k=k)
