"""Rest-to-rest maneuvers ``gamma = g0 + (gf - g0) s(t)`` of the seed paper:
the degree-9 profile of eqs. (28)-(29) (Sect. 6.4) and the three-phase
profile of Sect. 7.4, as corrected in the errata of the seed's transcription."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ParameterError
from .base import _as_vector, _check_interval
from .polynomial import PiecewisePolynomial

__all__ = ["poly9_profile", "rest_to_rest", "three_phase_profile"]

_POLY9 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0])


def poly9_profile(t0: float = 0.0, tf: float = 1.0) -> PiecewisePolynomial:
    """Degree-9 rest-to-rest profile s(t) of seed eq. (29).

    ``s = 70 tau^9 - 315 tau^8 + 540 tau^7 - 420 tau^6 + 126 tau^5`` with
    ``tau = (t - t0) / (tf - t0)`` (the seed prints ``t / (tf - t0)``, which
    is the same for its ``t0 = 0``).  ``s(t0) = 0``, ``s(tf) = 1`` and
    derivatives 1..4 vanish at both ends.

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
    t0, tf = _check_interval(t0, tf)
    coefs = _POLY9 / (tf - t0) ** np.arange(_POLY9.size)
    return PiecewisePolynomial([t0, tf], coefs[None, None, :])


def three_phase_profile(
    t0: float = 0.0, tf: float = 20.0, tau0: float | None = None
) -> PiecewisePolynomial:
    """Three-phase profile s(t) of seed Sect. 7.4, as corrected in the errata.

    With ``T = tf - t0`` and local time ``t' = t - t0``:

    * acceleration, ``0 <= t' < tau0``:
      ``s_I = (-5 t'^8/(2 tau0^7) + 10 t'^7/tau0^6 - 14 t'^6/tau0^5 + 7 t'^5/tau0^4) / (T - tau0)``;
    * constant speed ``1/(T - tau0)``, ``tau0 <= t' < T - tau0``:
      ``s_II = (t' - tau0/2) / (T - tau0)``;
    * deceleration, ``T - tau0 <= t' <= T``: ``s_III = 1 - s_I(T - t')``.

    The printed seed formulas (halved t'^6 and t'^5 terms, ``1 + ...`` in
    s_III) are not even continuous; the corrected ones are C^4 at both phase
    boundaries (the 5th derivative jumps), which :attr:`smoothness` confirms.

    Parameters
    ----------
    t0, tf : float
        Start and end time, ``t0 < tf``; the seed has 0 and 20.
    tau0 : float, optional
        Length of the acceleration (and deceleration) phase,
        ``0 < tau0 <= (tf - t0)/2``; default ``(tf - t0)/4`` (5 s in the seed).
        ``tau0 = (tf - t0)/2`` drops the constant-speed phase.

    Returns
    -------
    PiecewisePolynomial
        ``dim = 1``, degree 8, three pieces (two if ``2 tau0 = tf - t0``),
        ``smoothness = 4`` (5 if ``2 tau0 = tf - t0``), rest order 4 at both ends.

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
    cruise = span - tau0
    accel = np.zeros(9)
    accel[5:] = np.array([7 / tau0**4, -14 / tau0**5, 10 / tau0**6, -5 / (2 * tau0**7)]) / cruise
    pieces = [accel]
    breaks = [t0, t0 + tau0]
    if 2 * tau0 < span:
        pieces.append(np.pad([tau0 / (2 * cruise), 1 / cruise], (0, 7)))
        breaks.append(tf - tau0)
    # s_III(x) = 1 - s_I(w - x) in the local time x of the last piece.  Reflecting
    # about its floating-point width w (not tau0) makes gamma rest exactly at t = tf.
    width = tf - breaks[-1]
    decel = -np.polynomial.Polynomial(accel)(np.polynomial.Polynomial([width, -1.0])).coef
    decel[0] += 1.0
    pieces.append(np.pad(decel, (0, 9 - decel.size)))
    breaks.append(tf)
    return PiecewisePolynomial(breaks, np.array(pieces)[:, None, :])


def rest_to_rest(
    start: ArrayLike,
    end: ArrayLike,
    t0: float,
    tf: float,
    profile: str = "poly9",
    tau0: float | None = None,
) -> PiecewisePolynomial:
    """Straight-line rest-to-rest maneuver ``gamma = g0 + (gf - g0) s(t)``, seed eq. (28).

    Parameters
    ----------
    start, end : array_like, shape (dim,)
        ``g0 = gamma(t0)`` and ``gf = gamma(tf)``; a scalar means ``dim = 1``.
    t0, tf : float
        Start and end time, ``t0 < tf``.
    profile : {"poly9", "three_phase"}, optional
        ``"poly9"``: the degree-9 polynomial of eq. (29) (analytic on
        ``[t0, tf]``); ``"three_phase"``: accelerate, cruise, decelerate as in
        Sect. 7.4 (C^4, constant speed in the middle phase).  Both are at rest
        to order 4 at the ends; see :func:`poly9_profile`,
        :func:`three_phase_profile`.
    tau0 : float, optional
        Acceleration-phase length for ``"three_phase"`` (default ``(tf - t0)/4``).

    Returns
    -------
    PiecewisePolynomial
        Path of dimension ``dim``; held at its end values outside ``[t0, tf]``.

    Raises
    ------
    DimensionError
        If ``start`` and ``end`` are not vectors of the same shape.
    ParameterError
        If ``tf <= t0``, a value is not finite, ``profile`` is unknown, or
        ``tau0`` is out of range or given for ``"poly9"``.

    References
    ----------
    Seed paper, eqs. (28)-(29) and Sect. 7.4.

    Examples
    --------
    >>> gamma = rest_to_rest([5, 0, -5], [-2, 2, -2], 0.0, 20.0, "three_phase")
    >>> gamma.evaluate(10.0, order=1)[1, :, 0] * 15
    array([-7.,  2.,  3.])
    """
    g0 = _as_vector(start, "start")
    gf = _as_vector(end, "end", dim=g0.size)
    if profile == "poly9":
        if tau0 is not None:
            raise ParameterError("tau0 applies only to profile='three_phase'; drop it for 'poly9'")
        s = poly9_profile(t0, tf)
    elif profile == "three_phase":
        s = three_phase_profile(t0, tf, tau0)
    else:
        raise ParameterError(f"profile must be 'poly9' or 'three_phase', got {profile!r}")
    coefs = s.coefficients * (gf - g0)[None, :, None]
    coefs[:, :, 0] += g0
    return PiecewisePolynomial(s.breakpoints, coefs)
