"""Checking a loop: closed loop, characteristic polynomial, stability, ultimate gain.

The functions a student uses to check a design before running it (python-control's
``bdalg`` and ``margins`` do the same jobs for continuous loops):
:func:`closed_loop` (the reference-to-output loop), :func:`characteristic_polynomial`,
:func:`is_stable` and :func:`radius_is_stable` (the one stability threshold of labkit),
and :func:`ultimate_gain` (where a proportional loop loses stability). Controllers are
taken through :func:`labkit.controllers.as_controller`.
"""

from __future__ import annotations

import math

import control
import numpy as np

from labkit import _checks
from labkit._checks import number
from labkit.controllers import DifferenceEquation, as_controller
from labkit.controllers._base import _num_den
from labkit.polynomials import as_poly, loop_polynomial, spectral_radius

__all__ = [
    "STABILITY_MARGIN",
    "closed_loop",
    "characteristic_polynomial",
    "is_stable",
    "radius_is_stable",
    "ultimate_gain",
]

#: Range of the plant numerator's largest coefficient within which :func:`ultimate_gain`
#: works on the plant as given; outside, it works on the plant scaled to 1 (a gain near
#: 1e-200 loses every digit in the crossing polynomial otherwise).
GAIN_SCALES = (1e-100, 1e100)

#: Tolerance on the pole radius for asymptotic stability of a discrete loop: poles
#: with ``|p| >= 1 - STABILITY_MARGIN`` count as not stable (a pole on the unit circle
#: never settles).
STABILITY_MARGIN = 1e-9


def closed_loop(controller, plant) -> control.TransferFunction:
    """The reference-to-output loop ``C·P/(1 + C·P)`` (negative unit feedback).

    With ``P = models.design_plant(n)`` this is the camera's response to the object,
    ``x_c/x_o`` at the T2 instants: the object is seen through the same vision delay
    as the camera, so the delay in ``P`` is also the delay from ``x_o`` to the error.

    Parameters
    ----------
    controller : Controller, control.TransferFunction, or float
        Anything :func:`~labkit.controllers.as_controller` takes (a number is a
        proportional gain); a transfer function is used as it is.
    plant : control.TransferFunction
        Discrete SISO, same ``dt`` as the controller.

    Returns
    -------
    control.TransferFunction

    Raises
    ------
    TypeError
        If ``controller`` is none of the above, or ``plant`` not a python-control system.
    ValueError
        If the periods differ, or a system is not discrete SISO.
    """
    P = _checks.discrete_siso(plant, "plant")
    return control.feedback(_controller_tf(controller, float(P.dt)) * P, 1)


def _controller_tf(controller, dt: float) -> control.TransferFunction:
    """The controller's transfer function at the plant's period ``dt``, or raise.

    A transfer function is used as given (its poles and zeros at z = 0 included); any
    other controller goes through :func:`~labkit.controllers.as_controller`.
    """
    if isinstance(controller, (control.TransferFunction, control.StateSpace)):
        C = _checks.discrete_siso(controller, "controller")
    else:
        C = _checks.discrete_siso(as_controller(controller, dt).to_tf(), "controller.to_tf()")
    if not math.isclose(float(C.dt), dt, rel_tol=1e-9):
        raise ValueError(f"controller dt = {C.dt} s and plant dt = {dt} s differ; design at the plant's dt")
    return C


def characteristic_polynomial(controller, plant) -> np.ndarray:
    """``A·P_c + B·Q_c``: the closed loop's characteristic polynomial, monic, descending powers.

    Computed from the numerators and denominators directly
    (:func:`labkit.polynomials.loop_polynomial`), not from ``control.feedback`` (which
    need not cancel anything, but also need not keep the factors in a form that is
    easy to compare).

    Parameters
    ----------
    controller : Controller, control.TransferFunction, or float (a gain)
        As in :func:`closed_loop`.
    plant : control.TransferFunction
        Discrete SISO, same ``dt`` as the controller.

    Returns
    -------
    ndarray
        Coefficients in descending powers of z, leading coefficient 1.

    Raises
    ------
    TypeError, ValueError
        As :func:`closed_loop`.
    """
    P = _checks.discrete_siso(plant, "plant")
    dt = float(P.dt)
    if isinstance(controller, DifferenceEquation):
        # from the coefficients, so that a pole of the controller at z = 0 that
        # python-control would drop along with a zero numerator is kept
        Bq, Pc = as_controller(controller, dt)._z_polys()
    else:
        Bq, Pc = _num_den(_controller_tf(controller, dt))
    B, A = _num_den(P)
    return loop_polynomial(Bq, Pc, B, A)


def _check_loop(T) -> control.TransferFunction:
    T = _checks.discrete_siso(T, "the closed loop")
    num = np.trim_zeros(np.asarray(T.num[0][0], float), "f")
    if len(num) > len(np.asarray(T.den[0][0])):
        raise ValueError("the closed loop is improper (deg num > deg den): it cannot be simulated causally")
    return T


def radius_is_stable(rho):
    """Whether a spectral radius (largest pole modulus) means an asymptotically stable loop.

    ``rho < 1 - STABILITY_MARGIN``: a pole on the unit circle never settles. The one
    stability threshold of labkit (:func:`is_stable`, :func:`ultimate_gain`,
    :attr:`labkit.batch.BatchResult.stable`).

    Parameters
    ----------
    rho : float or ndarray
        Largest pole modulus of one loop, or of each of many.

    Returns
    -------
    bool or ndarray of bool

    Raises
    ------
    TypeError
        If ``rho`` is not a number or an array of numbers.
    ValueError
        If it is NaN, negative, or a ragged sequence.
    """
    rho = _checks.real_values("rho", rho, allow_inf=True)
    if np.any(rho < 0):
        raise ValueError(f"rho is a pole modulus and must be >= 0, got {rho.min()!r}")
    out = rho < 1 - STABILITY_MARGIN
    return bool(out) if out.ndim == 0 else out


def is_stable(T) -> bool:
    """Whether a discrete SISO system is asymptotically stable (all poles inside the unit circle).

    Parameters
    ----------
    T : control.TransferFunction
        Discrete SISO system.

    Returns
    -------
    bool
        :func:`radius_is_stable` of its largest pole modulus.

    Raises
    ------
    TypeError
        If ``T`` is not a python-control system.
    ValueError
        If it is not discrete SISO with finite coefficients, or improper.
    """
    T = _check_loop(T)
    p = control.poles(T)
    return radius_is_stable(float(np.max(np.abs(p))) if p.size else 0.0)


def _p_loop_radius(A, B, K) -> float:
    """Spectral radius of the loop ``K·B/A`` in unit feedback (characteristic ``A + K·B``)."""
    return spectral_radius(loop_polynomial([1.0], [1.0], B, A, gain=K))


def _crossing_gains(A, B) -> np.ndarray:
    """Every real gain ``K > 0`` at which a root of ``A + K·B`` can lie on the unit circle.

    On ``|z| = 1`` with real coefficients, ``A(z) + K·B(z) = 0`` implies the same for
    the reciprocal polynomials ``Ã(z) = z^d A(1/z)``, ``B̃(z) = z^d B(1/z)``
    (``d = deg A``), so such a ``z`` is a root of ``A·B̃ - Ã·B``; each of its roots near the
    unit circle gives a candidate ``K = -A(z)/B(z)``. The set is finite and contains
    every crossing (it may contain a few gains where nothing crosses, which is harmless:
    the caller tests the intervals between them). ``z = ±1`` (a real root crossing)
    are added explicitly, being the roots most sensitive to round-off.
    """
    d = len(A) - 1
    Bp = np.concatenate([np.zeros(d + 1 - len(B)), B])  # B padded to degree d
    At, Bt = A[::-1], Bp[::-1]
    W = np.polysub(np.polymul(A, Bt), np.polymul(At, Bp))
    zs = [1.0 + 0j, -1.0 + 0j]
    W = as_poly(W, "crossing polynomial")
    if np.any(W) and len(W) > 1:
        r = np.roots(W)
        zs += [z for z in r if abs(abs(z) - 1) < 1e-3]
    ks = []
    for z in zs:
        z = z / abs(z)
        bz = np.polyval(Bp, z)
        if abs(bz) < 1e-12 * max(1.0, float(np.max(np.abs(Bp)))):
            continue
        k = -np.polyval(A, z) / bz
        if k.real > 0 and abs(k.imag) <= 1e-6 * max(1.0, abs(k)):
            ks.append(float(k.real))
    return np.unique(np.asarray(ks, float))


def ultimate_gain(plant, k_max: float = 1e6) -> float:
    """The gain at which the loop ``K·P/(1+K·P)`` loses stability as ``K`` grows.

    The upper end of the first interval of positive gains with a stable loop. The
    closed-loop roots are those of ``A + K·B``; they can cross the unit circle only at
    a finite set of gains (:func:`_crossing_gains`: on ``|z| = 1``, ``K = -A(z)/B(z)``
    must be real, a polynomial condition). Stability is constant between two
    consecutive candidates, so one test per interval finds the first stable one, however
    narrow, and bisection (to 1e-12 relative) pins its end. No frequency grid is
    involved, and plants with poles on the unit circle are fine (an integrator: the
    loop is marginal at ``K = 0`` and stable just above).

    Parameters
    ----------
    plant : control.TransferFunction
        Discrete SISO plant ``B/A`` (or a loop gain ``C·P``).
    k_max : float
        Largest gain considered; ``inf`` is returned if the loop is still stable there.

    Returns
    -------
    float
        ``K_u`` in the controller's gain unit, > 0 (``inf`` if the first stable
        interval reaches ``k_max``).

    Raises
    ------
    TypeError
        If ``plant`` is not a python-control system or ``k_max`` not a number.
    ValueError
        If no positive gain up to ``k_max`` gives a stable loop (for example a plant
        whose gain is negative: use ``-P`` and a negative ``K``), or ``k_max <= 0``.
    """
    P = _checks.discrete_siso(plant, "plant")
    k_max = number("k_max", k_max, minimum=0.0, strict=True, unit="the gain's unit")
    B, A = _num_den(P)
    B, A = B / A[0], A / A[0]
    if not np.any(B):
        raise ValueError("the plant's numerator is zero: no gain moves its poles")
    scale = float(np.max(np.abs(B)))
    if not GAIN_SCALES[0] <= scale <= GAIN_SCALES[1]:
        # a plant scaled far from 1: find the gain of B/scale, then scale it back
        # (past 1e12 the root finder misjudges loops whose gain dwarfs the plant's poles)
        k_u = ultimate_gain(control.tf(B / scale, A, P.dt), min(k_max * scale, 1e12))
        if math.isfinite(k_u) and not 0 < k_u / scale < math.inf:
            raise ValueError(f"the plant's gain {scale:.3g} is outside what a float gain can "
                             "compensate; rescale the plant's units")
        return k_u / scale
    stable = lambda k: radius_is_stable(_p_loop_radius(A, B, k))  # noqa: E731
    cand = _crossing_gains(A, B)
    cand = cand[cand < k_max]
    edges = np.concatenate([[0.0], cand, [k_max]])
    mids = [math.sqrt(lo * hi) if lo > 0 else 0.5 * hi for lo, hi in zip(edges[:-1], edges[1:])]
    ok = [stable(m) for m in mids]
    if any(ok):
        first = ok.index(True)
        # a candidate where nothing crosses separates two stable intervals: merge them
        last = first
        while last + 1 < len(ok) and ok[last + 1]:
            last += 1
        if last == len(ok) - 1:
            return math.inf
        # one crossing between the two midpoints (at the candidate edges[last + 1])
        a, b = mids[last], mids[last + 1]
        while b - a > 1e-12 * b:
            m = 0.5 * (a + b)
            if stable(m):
                a = m
            else:
                b = m
        return float(b)
    raise ValueError(
        f"no positive gain up to {k_max:g} gives a stable loop with this plant (the roots "
        "of A + K·B stay on or outside the unit circle); if the plant's gain is negative, "
        "design for -P and use a negative gain"
    )
