"""Rest-to-rest maneuvers ``gamma = g0 + (gf - g0) s(t)`` of the seed paper,
for any order of rest.

Profiles ``s`` from 0 to 1, built in exact rational arithmetic and rounded
once, coefficient by coefficient:

================================  =========================  ===============  ==========
profile                           ``s`` on ``[t0, tf]``      smoothness       rest order
================================  =========================  ===============  ==========
:func:`smoothstep_profile` (k)    degree ``2k + 1``          analytic         k
:func:`poly9_profile`             the k = 4 member, (29)     analytic         4
:func:`three_phase_profile` (k)   accelerate, cruise, stop   C^k              k
================================  =========================  ===============  ==========

A problem whose servo constraints have relative degree ``rho`` (4 for the
cranes of the seed, ``2n`` for a chain of ``n`` masses) needs ``gamma`` up to
order ``rho``, and starts and ends in equilibrium only if derivatives 1..rho
vanish at both ends: use ``rest_to_rest(..., rest_order=rho)``.

Why pieces: the monomial form of a smoothstep of high degree cancels badly
(the terms of ``S_12`` sum to 1.5e10 for a value of 1), so the profiles of an
explicit rest order are cut at Chebyshev-spaced times, and each piece holds
the exact Taylor coefficients of the same polynomial at its left end.  Horner's
terms then stay within a factor 40 of each derivative's peak for k <= 16
(tests measure this), so every derivative is accurate to about 1e-14 of its
peak.  The seed's own profiles (``rest_order=None``) stay one polynomial per
phase, as printed: for them the factor is 6500 (poly9) and 700 (three-phase).
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from math import comb, gcd

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ParameterError
from .base import _as_vector, _check_interval, _check_order
from .polynomial import PiecewisePolynomial, _chebyshev_cuts

__all__ = ["RestToRest", "poly9_profile", "rest_to_rest", "smoothstep_profile", "three_phase_profile"]


def _smoothstep_coefficients(k: int) -> tuple[int, ...]:
    """Integer coefficients of ``S_k``, ascending powers of tau, length ``2k + 2``.

    ``S_k(tau) = sum_{j=0}^{k} binom(-k-1, j) binom(2k+1, k-j) tau^(k+1+j)``,
    ``binom(-k-1, j) = (-1)^j binom(k+j, j)``: the polynomial of degree
    ``2k + 1`` with ``S_k(0) = 0``, ``S_k(1) = 1`` and derivatives 1..k zero at
    both ends.  ``S_4`` is seed eq. (29).
    """
    coefs = [0] * (2 * k + 2)
    for j in range(k + 1):
        coefs[k + 1 + j] = (-1) ** j * comb(k + j, j) * comb(2 * k + 1, k - j)
    return tuple(coefs)


# One phase of a profile: s(t) = poly((t - origin) / scale) for start <= t < end,
# cut into `pieces` Chebyshev-spaced pieces; all numbers but the times exact.
_Phase = tuple[Sequence[Fraction], Fraction, Fraction, float, float, int]


def _taylor_at(poly: Sequence[Fraction], origin: Fraction, scale: Fraction, at: float, complement: bool = False) -> list[float]:
    """Coefficients of ``t -> poly((t - origin)/scale)`` in powers of ``t - at``,
    exact and then correctly rounded.

    In integers: with ``u_at = N/D``, ``poly = sum a_i u^i / E`` and ``u = u_at + z/D``,
    ``E D^n poly = sum_i a_i D^(n-i) (N + z)^i``, shifted by repeated synthetic
    division; the coefficient of ``(t - at)^p`` is then
    ``q_p / (E D^(n-p) scale^p)``.  Python's int division rounds correctly.
    """
    u_at = (Fraction(at) - origin) / scale
    big_n, big_d = u_at.numerator, u_at.denominator
    common = 1
    for c in poly:
        common = common * c.denominator // gcd(common, c.denominator)
    n = len(poly) - 1
    q = [int(c * common) * big_d ** (n - i) for i, c in enumerate(poly)]
    for i in range(n):
        for j in range(n - 1, i - 1, -1):
            q[j] += big_n * q[j + 1]
    if complement:  # the coefficients of 1 - poly, rounded once
        q = [common * big_d**n - q[0]] + [-c for c in q[1:]]
    num, den = scale.numerator, scale.denominator
    return [q[p] * den**p / (common * big_d ** (n - p) * num**p) for p in range(n + 1)]


def _exact_profile(phases: Sequence[_Phase]) -> PiecewisePolynomial:
    """The piecewise polynomial of the phases, with every piece's coefficients
    taken exactly at its own floating-point breakpoint (so pieces join to
    round-off, whatever t0 and the rounding of the breakpoints)."""
    breaks: list[float] = []
    rows: list[list[float]] = []
    complements: list[list[float]] = []
    for poly, origin, scale, start, end, pieces in phases:
        for b in _chebyshev_cuts(start, end, pieces).tolist():
            if not breaks or b > breaks[-1]:
                try:
                    rows.append(_taylor_at(poly, origin, scale, b))
                    complements.append(_taylor_at(poly, origin, scale, b, complement=True))
                except OverflowError:
                    raise ParameterError(
                        f"a maneuver of {float(end - start):g} s is too short (or long) for the "
                        f"derivatives of a degree-{len(poly) - 1} profile in floating point; "
                        "rescale time or lower the rest order"
                    ) from None
                breaks.append(b)
    breaks.append(phases[-1][4])
    degree = max(len(r) for r in rows)
    coefs = np.array([r + [0.0] * (degree - len(r)) for r in rows])
    path = PiecewisePolynomial(breaks, coefs[:, None, :], exact=True)
    # 1 - s, each coefficient exactly rounded: rest_to_rest uses it near the end
    path._complement = np.array([r + [0.0] * (degree - len(r)) for r in complements])[:, None, :]
    return path


def _check_pieces(pieces: int) -> int:
    pieces = _check_order(pieces, "pieces")
    if pieces < 1:
        raise ParameterError("pieces must be at least 1")
    return pieces


def smoothstep_profile(
    k: int, t0: float = 0.0, tf: float = 1.0, pieces: int | None = None
) -> PiecewisePolynomial:
    """Rest-to-rest profile ``s = S_k(tau)`` of degree ``2k + 1``, at rest to order k.

    ``S_k`` is the polynomial of degree ``2k + 1`` with ``S_k(0) = 0``,
    ``S_k(1) = 1`` and derivatives 1..k zero at both ends, ``tau = (t - t0)/(tf - t0)``:

    .. math::

        S_k(\\tau) = \\sum_{j=0}^{k} \\binom{-k-1}{j} \\binom{2k+1}{k-j} \\tau^{k+1+j}
                   = \\frac{(2k+1)!}{k!^2} \\int_0^\\tau v^k (1 - v)^k \\, dv.

    ``k = 1`` is ``3 tau^2 - 2 tau^3``; ``k = 4`` is seed eq. (29).

    Parameters
    ----------
    k : int
        Order of rest, ``k >= 0`` (``k = 0`` is the ramp ``s = tau``).
    t0, tf : float
        Start and end time, ``t0 < tf``.
    pieces : int, optional
        Number of Chebyshev-spaced pieces holding the same polynomial (default
        ``max(k, 1)``, which keeps the round-off of every derivative near
        1e-14 of its peak); 1 gives the single monomial form, whose round-off
        grows like ``8^k`` (measured 2e-13 of the peaks at k = 4, 1e-9 at
        k = 8, 1e-5 at k = 12).

    Returns
    -------
    PiecewisePolynomial
        ``dim = 1``, degree ``2k + 1``, ``smoothness = ANALYTIC``,
        ``rest_start = rest_end = k``.  Derivatives above ``2k + 1`` are 0.

    References
    ----------
    Seed paper, eq. (29) (the case k = 4).

    Examples
    --------
    >>> s = smoothstep_profile(6, 0.0, 2.0)
    >>> s.degree, s.rest_start, s.rest_end, float(s(1.0)[0])
    (13, 6, 6, 0.5)
    """
    k = _check_order(k, "k")
    t0, tf = _check_interval(t0, tf)
    pieces = max(k, 1) if pieces is None else _check_pieces(pieces)
    coefs = [Fraction(c) for c in _smoothstep_coefficients(k)]
    return _exact_profile([(coefs, Fraction(t0), Fraction(tf) - Fraction(t0), t0, tf, pieces)])


def poly9_profile(t0: float = 0.0, tf: float = 1.0) -> PiecewisePolynomial:
    """Degree-9 rest-to-rest profile s(t) of seed eq. (29).

    ``s = 70 tau^9 - 315 tau^8 + 540 tau^7 - 420 tau^6 + 126 tau^5`` with
    ``tau = (t - t0) / (tf - t0)`` (the seed prints ``t / (tf - t0)``, which
    is the same for its ``t0 = 0``).  ``s(t0) = 0``, ``s(tf) = 1`` and
    derivatives 1..4 vanish at both ends.  It is ``smoothstep_profile(4, t0,
    tf, pieces=1)``: one polynomial, as printed.

    Parameters
    ----------
    t0, tf : float
        Start and end time, ``t0 < tf``.

    Returns
    -------
    PiecewisePolynomial
        One piece, ``dim = 1``, ``smoothness = ANALYTIC``, rest order 4 at
        both ends.

    References
    ----------
    Seed paper, eq. (29).
    """
    return smoothstep_profile(4, t0, tf, pieces=1)


def _three_phase_acceleration(k: int) -> list[Fraction]:
    """``P(x) = int_0^x S_{k-1}``, ascending powers: the acceleration phase in units
    of ``tau0`` and the cruise speed (degree ``2k``)."""
    return [Fraction(0)] + [Fraction(c, p + 1) for p, c in enumerate(_smoothstep_coefficients(k - 1))]


def three_phase_profile(
    t0: float = 0.0,
    tf: float = 20.0,
    tau0: float | None = None,
    rest_order: int | None = None,
    pieces: int | None = None,
) -> PiecewisePolynomial:
    """Three-phase profile s(t) of seed Sect. 7.4, as corrected in the errata,
    and its versions of any order of rest.

    With ``T = tf - t0``, local time ``t' = t - t0``, cruise speed
    ``v = 1/(T - tau0)`` and ``k = rest_order``:

    * acceleration, ``0 <= t' < tau0``: the speed rises as a smoothstep,
      ``s_I' = v S_{k-1}(t'/tau0)``, so ``s_I = v tau0 P(t'/tau0)`` with
      ``P = int_0 S_{k-1}`` of degree ``2k``; for k = 4
      ``s_I = (-5 t'^8/(2 tau0^7) + 10 t'^7/tau0^6 - 14 t'^6/tau0^5 + 7 t'^5/tau0^4) / (T - tau0)``;
    * constant speed, ``tau0 <= t' < T - tau0``: ``s_II = v (t' - tau0/2)``;
    * deceleration, ``T - tau0 <= t' <= T``: ``s_III = 1 - s_I(T - t')``.

    The printed seed formulas (halved t'^6 and t'^5 terms, ``1 + ...`` in
    s_III) are not even continuous; the corrected ones are C^k at both phase
    boundaries (the (k+1)-th derivative jumps), which :attr:`smoothness`
    confirms.

    Parameters
    ----------
    t0, tf : float
        Start and end time, ``t0 < tf``; the seed has 0 and 20.
    tau0 : float, optional
        Length of the acceleration (and deceleration) phase,
        ``0 < tau0 <= (tf - t0)/2``; default ``(tf - t0)/4`` (5 s in the seed).
        ``tau0 = (tf - t0)/2`` drops the constant-speed phase.
    rest_order : int, optional
        ``k >= 1``.  Default: the seed's profile, k = 4 with one polynomial per
        phase.  Given (also 4), each acceleration phase is cut into
        ``max(k - 1, 1)`` Chebyshev-spaced pieces of the same polynomial to
        keep round-off near 1e-14 of each derivative's peak (see the module
        docstring).
    pieces : int, optional
        Override that number of pieces per acceleration phase.

    Returns
    -------
    PiecewisePolynomial
        ``dim = 1``, degree ``2k``; ``smoothness = k`` (``k + 1`` if
        ``2 tau0 = tf - t0``), rest order ``k`` at both ends.  The seed's:
        three pieces (two without cruise).

    References
    ----------
    Seed paper, Sect. 7.4; the errata of the seed's transcription, rows on Sect. 7.4.
    """
    t0, tf = _check_interval(t0, tf)
    span = tf - t0
    tau0 = span / 4 if tau0 is None else float(tau0)
    if not (0 < tau0 <= span / 2):
        raise ParameterError(
            f"tau0 = {tau0} s must satisfy 0 < tau0 <= (tf - t0)/2 = {span / 2:g} s, "
            "so that acceleration and deceleration fit into the maneuver"
        )
    if rest_order is None:
        k, default_pieces = 4, 1
    else:
        k = _check_order(rest_order, "rest_order")
        if k < 1:
            raise ParameterError("rest_order must be at least 1 for a path that is at rest at its ends")
        default_pieces = max(k - 1, 1)
    pieces = default_pieces if pieces is None else _check_pieces(pieces)
    t0e, tfe, tau0e = Fraction(t0), Fraction(tf), Fraction(tau0)
    speed = 1 / (tfe - t0e - tau0e)
    accel = [speed * tau0e * c for c in _three_phase_acceleration(k)]
    # s_III(t) = 1 - s_I(tf - t): the same polynomial in u = (t - tf) / (-tau0).
    decel = [1 - accel[0]] + [-c for c in accel[1:]]
    cruise = [-speed * tau0e / 2, speed]  # in t - t0
    # Phase limits as the seed's code would compute them; the polynomials are
    # exact, so a rounded limit shifts nothing but the switch (by an ulp).
    t1, t2 = t0 + tau0, tf - tau0
    phases: list[_Phase] = [(accel, t0e, tau0e, t0, t1, pieces)]
    if 2 * tau0 < span:
        phases.append((cruise, t0e, Fraction(1), t1, t2, 1))
    else:
        t2 = t1
    phases.append((decel, tfe, -tau0e, t2, tf, pieces))
    return _exact_profile(phases)


_PROFILES = ("poly9", "smoothstep", "three_phase")


#: Profiles by (profile, t0, tf, tau0, rest_order): built in exact rational
#: arithmetic, they cost milliseconds, and a sweep over maneuvers moves one
#: profile to every case's end points.
_PROFILES_MADE: dict = {}


def _profile(profile: str, t0: float, tf: float, tau0, rest_order) -> PiecewisePolynomial:
    key = (profile, float(t0), float(tf), None if tau0 is None else float(tau0), rest_order)
    s = _PROFILES_MADE.get(key)
    if s is None:
        if profile == "three_phase":
            s = three_phase_profile(t0, tf, tau0, rest_order)
        elif rest_order is None:
            s = poly9_profile(t0, tf)
        else:
            s = smoothstep_profile(rest_order, t0, tf)
        if len(_PROFILES_MADE) >= 64:
            _PROFILES_MADE.pop(next(iter(_PROFILES_MADE)))
        _PROFILES_MADE[key] = s
    return s


class RestToRest(PiecewisePolynomial):
    """The path of :func:`rest_to_rest`, which keeps how it was made: its
    end points :attr:`start`, :attr:`end` and the profile's settings.

    :meth:`moved` gives the same maneuver between other end points by the
    same function, so a sweep over maneuvers solves exactly the reference
    that a problem built for those end points has (a catalogue factory's
    ``start=``, ``end=``), not a second construction of it.
    """

    start: np.ndarray
    end: np.ndarray
    settings: dict

    def moved(self, start: ArrayLike | None = None, end: ArrayLike | None = None) -> "RestToRest":
        """:func:`rest_to_rest` with the same times and profile from ``start``
        to ``end`` (default: this path's).

        Examples
        --------
        >>> path = rest_to_rest([0.0, -4.0], [5.0, -1.0], 0.0, 3.0)
        >>> other = path.moved(end=[2.0, -1.0])
        >>> bool(np.array_equal(other.coefficients, rest_to_rest([0.0, -4.0], [2.0, -1.0], 0.0, 3.0).coefficients))
        True
        """
        return rest_to_rest(self.start if start is None else start, self.end if end is None else end, self.t0, self.tf, **self.settings)

    def __repr__(self) -> str:
        return super().__repr__().replace("PiecewisePolynomial(", f"RestToRest({self.settings['profile']}, ", 1)


def rest_to_rest(
    start: ArrayLike,
    end: ArrayLike,
    t0: float,
    tf: float,
    profile: str = "poly9",
    tau0: float | None = None,
    rest_order: int | None = None,
) -> PiecewisePolynomial:
    """Straight-line rest-to-rest maneuver ``gamma = g0 + (gf - g0) s(t)``, seed eq. (28).

    Derivatives 1..k of gamma vanish at both ends (k = ``rest_order``), so a
    problem whose servo constraints have relative degree ``rho`` starts and
    ends in equilibrium when ``k >= rho``: ``rest_order=4`` for the cranes of
    the seed, ``2n`` for a chain of ``n`` masses.

    Parameters
    ----------
    start, end : array_like, shape (dim,)
        ``g0 = gamma(t0)`` and ``gf = gamma(tf)``; a scalar means ``dim = 1``.
    t0, tf : float
        Start and end time, ``t0 < tf``.
    profile : {"poly9", "smoothstep", "three_phase"}, optional
        ``"poly9"`` (default) or its synonym ``"smoothstep"``: the polynomial
        of degree ``2k + 1`` (:func:`smoothstep_profile`; for k = 4 seed eq.
        (29), :func:`poly9_profile`), analytic on ``[t0, tf]``.
        ``"three_phase"``: accelerate, cruise, decelerate as in Sect. 7.4
        (:func:`three_phase_profile`), C^k with constant speed in the middle.
    tau0 : float, optional
        Acceleration-phase length for ``"three_phase"`` (default ``(tf - t0)/4``).
    rest_order : int, optional
        ``k >= 1``.  Default: the seed's profiles exactly as printed (k = 4,
        one polynomial per phase).  Given, the profile of that order, cut into
        pieces for round-off (for k = 4 the seed's function, to the 2e-13 of
        the peaks that its one-piece form loses).

    Returns
    -------
    RestToRest
        A :class:`PiecewisePolynomial` of dimension ``dim``, ``rest_start =
        rest_end >= k``; held at its end values outside ``[t0, tf]`` up to
        derivative order k; :meth:`RestToRest.moved` makes the same maneuver
        between other end points.

    Raises
    ------
    DimensionError
        If ``start`` and ``end`` are not vectors of the same shape.
    ParameterError
        If ``tf <= t0``, a value is not finite, ``profile`` is unknown,
        ``rest_order < 1``, or ``tau0`` is out of range or given for a
        polynomial profile.

    References
    ----------
    Seed paper, eqs. (28)-(29) and Sect. 7.4.

    Examples
    --------
    >>> gamma = rest_to_rest([5, 0, -5], [-2, 2, -2], 0.0, 20.0, "three_phase")
    >>> gamma.evaluate(10.0, order=1)[1, :, 0] * 15
    array([-7.,  2.,  3.])

    A 4-mass chain (relative degree 8) needs rest to order 8:

    >>> gamma = rest_to_rest([0.0], [1.0], 0.0, 5.0, rest_order=8)
    >>> gamma.rest_start, gamma.rest_end, gamma.jets([2.5], order=8).shape
    (8, 8, (1, 9))
    """
    g0 = _as_vector(start, "start")
    gf = _as_vector(end, "end", dim=g0.size)
    if profile not in _PROFILES:
        raise ParameterError(f"profile must be one of {', '.join(map(repr, _PROFILES))}, got {profile!r}")
    if rest_order is not None:
        rest_order = _check_order(rest_order, "rest_order")
        if rest_order < 1:
            raise ParameterError(
                "rest_order must be at least 1 for a rest-to-rest maneuver "
                "(use the relative degree of the servo constraints)"
            )
    if tau0 is not None and profile != "three_phase":
        raise ParameterError(f"tau0 applies only to profile='three_phase'; drop it for {profile!r}")
    s = _profile(profile, t0, tf, tau0, rest_order)
    # gamma = g0 + (gf - g0) s where s < 1/2 at the start of a piece, else
    # gf - (gf - g0) (1 - s): each piece relative to its nearer end, so that
    # near the end gamma - gf is not the round-off of 1 - s times |gf - g0|
    # (the coefficients of 1 - s are rounded exactly, as those of s).  Else a path ending at 0
    # differs from 0 by that round-off on its last pieces, far above their
    # own terms, which measure as a jump (rest_order=12 from 1 to 0 was
    # "discontinuous").
    coefs = s.coefficients
    late = coefs[:, 0, 0] >= 0.5
    coefs[late] = -s._complement[late]
    with np.errstate(over="ignore", invalid="ignore"):  # end points near the float limits: refused as not finite below
        coefs = coefs * (gf - g0)[None, :, None]
        coefs[:, :, 0] += np.where(late[:, None], gf[None, :], g0[None, :])
    path = RestToRest(s.breakpoints, coefs, exact=True)
    path.start, path.end = g0.copy(), gf.copy()
    path.settings = dict(profile=profile, tau0=tau0, rest_order=rest_order)
    return path
