"""Polynomial algebra for controller design: the Diophantine equation ``a·x + b·y = c``.

python-control has no polynomial (input-output) design, so this module is written by
hand: pole placement (:func:`labkit.controllers.pole_placement`) reduces to one linear
system, the Sylvester matrix of the plant's denominator and numerator.

Conventions
-----------
Polynomials are 1-D arrays of real coefficients in **descending** powers of ``z``
(numpy's ``np.polyval`` order): ``[1, -1, 0, 0]`` is ``z^3 - z^2``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from labkit import _checks

__all__ = [
    "CommonFactorError",
    "DiophantineSolution",
    "as_poly",
    "common_roots",
    "loop_polynomial",
    "poly_from_roots",
    "spectral_radius",
    "sylvester_matrix",
    "solve_diophantine",
    "MAX_DEGREE",
]

#: Smallest singular value of the (column-scaled) Sylvester matrix, relative to its
#: largest, below which ``a`` and ``b`` are treated as sharing a factor. At 1e-10 the
#: solution would lose more than ten of float64's sixteen digits.
COPRIME_RTOL = 1e-10

#: Relative size below which a leading coefficient counts as zero when trimming.
TRIM_RTOL = 1e-14

#: Highest degree of a polynomial (and of the unknowns of a Diophantine equation). The
#: course's loops are of degree 10 or less, the exact plant at the longest delay
#: :mod:`labkit.models` accepts about 40; at 500 the Sylvester solve or the roots of one
#: polynomial take about a second.
MAX_DEGREE = 500


def _finite(what: str, arr: np.ndarray) -> np.ndarray:
    """``arr``, or a ValueError when it overflowed (coefficients near float's limit)."""
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} is not finite: the coefficients are too large for float64 "
                         "(scale the polynomials)")
    return arr


def _roots(p: np.ndarray, name: str) -> np.ndarray:
    """``np.roots`` of a validated polynomial, with its failures as a ValueError."""
    with np.errstate(all="ignore"):
        try:
            r = np.roots(p)
        except np.linalg.LinAlgError:
            r = np.array([np.nan])
    if not np.all(np.isfinite(r)):
        raise ValueError(f"the roots of {name} cannot be computed in float64: its coefficients span too "
                         f"many orders of magnitude ({np.min(np.abs(p[p != 0])):.3g} to {np.max(np.abs(p)):.3g})")
    return r


class CommonFactorError(ValueError):
    """``a`` and ``b`` share a root, so ``a·x + b·y = c`` has no solution for a general ``c``.

    Parameters
    ----------
    message : str
        What was found, in words.
    roots : array_like of complex
        The (near-)common roots.

    Attributes
    ----------
    roots : ndarray of complex
        The (near-)common roots found, one per shared factor.
    """

    def __init__(self, message: str, roots):
        super().__init__(message)
        self.roots = np.asarray(roots, dtype=complex)


@dataclass(frozen=True)
class DiophantineSolution:
    """The solution of ``a·x + b·y = c`` (coefficients in descending powers of z).

    Attributes
    ----------
    x : ndarray, shape (deg_x + 1,)
        Coefficients of ``x``.
    y : ndarray, shape (deg_y + 1,)
        Coefficients of ``y``.
    residual : float
        ``max |a·x + b·y - c|`` over the coefficients, divided by ``max |c|``.
    condition : float
        2-norm condition number of the Sylvester matrix that was solved (after
        scaling its columns to unit norm): how many digits the solve can lose.
    """

    x: np.ndarray
    y: np.ndarray
    residual: float
    condition: float


def as_poly(p, name: str = "polynomial") -> np.ndarray:
    """Validate a real polynomial and strip its zero leading coefficients.

    Parameters
    ----------
    p : array_like, shape (k,)
        Coefficients in descending powers.
    name : str
        Used in error messages.

    Returns
    -------
    ndarray, shape (deg + 1,)
        Float coefficients with a non-zero leading one (``[0.]`` for the zero polynomial).

    Raises
    ------
    TypeError
        If ``name`` is not a string, or a coefficient is not a real number (strings,
        bools and complex numbers are refused).
    ValueError
        If ``p`` is empty, not 1-D, of degree above :data:`MAX_DEGREE`, or has
        non-finite coefficients.
    """
    _checks.text("name", name)
    arr = _checks.real_values(name, p, allow_nan=True, allow_inf=True, max_size=MAX_DEGREE + 1)
    arr = np.atleast_1d(arr)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D sequence of coefficients, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} has non-finite coefficients: {arr.tolist()}")
    scale = np.max(np.abs(arr))
    if scale == 0:
        return np.zeros(1)
    nz = np.nonzero(np.abs(arr) > TRIM_RTOL * scale)[0]
    return arr[nz[0]:].copy()


def poly_from_roots(roots) -> np.ndarray:
    """The monic real polynomial with the given roots.

    Parameters
    ----------
    roots : array_like of complex, shape (k,)
        The roots, repeated as often as their multiplicity. Complex roots must come in
        conjugate pairs (each with the same multiplicity as its conjugate).

    Returns
    -------
    ndarray, shape (k + 1,)
        Real coefficients in descending powers, leading coefficient 1.

    Raises
    ------
    TypeError
        If a root is not a number (strings and bools are refused).
    ValueError
        If ``roots`` is not 1-D, has more than :data:`MAX_DEGREE` roots, a root that
        is not finite, a complex root without a conjugate partner, or roots so large
        that the coefficients overflow.
    """
    r = _checks.complex_array("roots", roots, max_size=MAX_DEGREE)
    scale = max(1.0, float(np.max(np.abs(r)))) if r.size else 1.0
    tol = 1e-9 * scale
    cplx = r[np.abs(r.imag) > tol]
    unmatched = list(cplx)
    while unmatched:
        z = unmatched.pop(0)
        partner = [i for i, w in enumerate(unmatched) if abs(w - np.conj(z)) <= tol]
        if not partner:
            raise ValueError(
                f"complex root {z:.6g} has no conjugate partner; a real controller needs "
                f"complex poles in conjugate pairs (give both {z:.4g} and its conjugate {np.conj(z):.4g})"
            )
        unmatched.pop(partner[0])
    if not r.size:
        return np.ones(1)
    with np.errstate(all="ignore"):
        poly = np.real(np.poly(r))
    return _finite("the polynomial with these roots", poly)


def sylvester_matrix(a, b, deg_x: int, deg_y: int) -> np.ndarray:
    """The matrix of the linear map ``(x, y) -> a·x + b·y``.

    Parameters
    ----------
    a, b : array_like, shape (deg_a + 1,), (deg_b + 1,)
        Coefficients in descending powers.
    deg_x, deg_y : int
        Degrees of the unknown polynomials ``x`` and ``y``.

    Returns
    -------
    ndarray, shape (N + 1, deg_x + deg_y + 2)
        With ``N = max(deg_a + deg_x, deg_b + deg_y)``. Row ``i`` holds the coefficient
        of ``z^(N - i)``; the first ``deg_x + 1`` columns multiply ``x``'s coefficients,
        the rest ``y``'s (both in descending powers).

    Raises
    ------
    TypeError
        If a coefficient is not a real number, or a degree not an integer.
    ValueError
        If ``a`` or ``b`` is not a valid polynomial (:func:`as_poly`), or a degree is
        negative or above :data:`MAX_DEGREE`.
    """
    a = as_poly(a, "a")
    b = as_poly(b, "b")
    deg_x = _checks.integer("deg_x", deg_x, minimum=0, maximum=MAX_DEGREE)
    deg_y = _checks.integer("deg_y", deg_y, minimum=0, maximum=MAX_DEGREE)
    da, db = len(a) - 1, len(b) - 1
    N = max(da + deg_x, db + deg_y)
    M = np.zeros((N + 1, deg_x + deg_y + 2))
    # column j of the x block: a times z^(deg_x - j), placed so its top power is N - row
    for j in range(deg_x + 1):
        top = N - (da + deg_x - j)
        M[top: top + da + 1, j] = a
    for j in range(deg_y + 1):
        top = N - (db + deg_y - j)
        M[top: top + db + 1, deg_x + 1 + j] = b
    return M


def _near_common_roots(a, b) -> np.ndarray:
    """Roots of ``a`` closest to a root of ``b``: those within 1e-3 (relative), else the nearest."""
    if len(a) < 2 or len(b) < 2:
        return np.zeros(0, dtype=complex)
    try:
        ra, rb = _roots(a, "a"), _roots(b, "b")
    except ValueError:  # only the message's detail is lost
        return np.zeros(0, dtype=complex)
    dist = np.array([np.min(np.abs(rb - z)) / max(1.0, abs(z)) for z in ra])
    close = ra[dist <= 1e-3]
    return close if close.size else ra[[int(np.argmin(dist))]]


def loop_polynomial(num_c, den_c, num_p, den_p, gain: float = 1.0) -> np.ndarray:
    """``den_p·den_c + gain·num_p·num_c``: the characteristic polynomial of a unit-feedback loop.

    The one place where labkit builds a closed loop's characteristic polynomial
    (:func:`labkit.controllers.characteristic_polynomial`, the proportional sweep and
    :func:`labkit.controllers.ultimate_gain`, :meth:`labkit.batch.BatchResult.spectral_radius`).

    Parameters
    ----------
    num_c, den_c : array_like
        Controller numerator and denominator, descending powers of z.
    num_p, den_p : array_like
        Plant numerator and denominator, descending powers of z.
    gain : float
        Extra loop gain (for example a lens-gain ratio, or ``K`` with ``num_c = den_c = 1``).

    Returns
    -------
    ndarray
        Coefficients in descending powers, monic (leading zeros stripped).

    Raises
    ------
    TypeError
        If a coefficient or ``gain`` is not a real number.
    ValueError
        If a polynomial is not valid (:func:`as_poly`), ``gain`` is not finite, the
        coefficients overflow, or the polynomial is zero (the loop has no
        characteristic equation).
    """
    gain = _checks.number("gain", gain)
    den_p = as_poly(den_p, "plant denominator")
    den_c = as_poly(den_c, "controller denominator")
    num_p = as_poly(num_p, "plant numerator")
    num_c = as_poly(num_c, "controller numerator")
    with np.errstate(all="ignore"):
        chi = np.polyadd(np.polymul(den_p, den_c), gain * np.polymul(num_p, num_c))
    chi = as_poly(_finite("the characteristic polynomial", chi), "characteristic polynomial")
    if not np.any(chi):
        raise ValueError("the closed loop's characteristic polynomial is zero (1 + C·P = 0 identically)")
    return chi / chi[0]


def spectral_radius(poly) -> float:
    """Largest root modulus of a polynomial (0 for a constant): the slowest mode of a loop.

    Parameters
    ----------
    poly : array_like
        Coefficients in descending powers.

    Returns
    -------
    float

    Raises
    ------
    TypeError
        If a coefficient is not a real number.
    ValueError
        If ``poly`` is not a valid polynomial (:func:`as_poly`), or its roots cannot be
        computed in float64.
    """
    p = as_poly(poly, "poly")
    return float(np.max(np.abs(_roots(p, "poly")))) if len(p) > 1 else 0.0


def common_roots(a, b, rtol: float = 1e-6) -> np.ndarray:
    """Roots of ``a`` that are also (to ``rtol``) roots of ``b``.

    Parameters
    ----------
    a, b : array_like
        Coefficients in descending powers.
    rtol : float
        Two roots ``z``, ``w`` count as equal when ``|z - w| <= rtol·max(1, |z|)``.

    Returns
    -------
    ndarray of complex
        One entry per root of ``a`` that has a partner in ``b`` (empty if coprime).

    Raises
    ------
    TypeError
        If a coefficient or ``rtol`` is not a real number.
    ValueError
        If a polynomial is not valid (:func:`as_poly`) or its roots cannot be computed,
        or ``rtol`` is negative or not finite.
    """
    a = as_poly(a, "a")
    b = as_poly(b, "b")
    rtol = _checks.number("rtol", rtol, minimum=0.0)
    if len(a) < 2 or len(b) < 2:
        return np.zeros(0, dtype=complex)
    ra, rb = _roots(a, "a"), _roots(b, "b")
    near = [z for z in ra if np.min(np.abs(rb - z)) <= rtol * max(1.0, abs(z))]
    return np.asarray(near, dtype=complex)


def solve_diophantine(a, b, c, deg_x: int, deg_y: int) -> DiophantineSolution:
    """Solve ``a·x + b·y = c`` for polynomials ``x`` of degree ``deg_x`` and ``y`` of ``deg_y``.

    The coefficients of both sides are matched power by power (the Sylvester system):
    ``deg_x + deg_y + 2`` unknowns and ``N + 1`` equations, with
    ``N = max(deg_a + deg_x, deg_b + deg_y)``; ``c`` must have degree at most ``N``.
    The system is square exactly when

    * ``deg_y = deg_a - 1``, if ``deg_a + deg_x >= deg_b + deg_y`` (``a·x`` sets the
      degree: the usual pole-placement case, ``deg_x`` free), or
    * ``deg_x = deg_b - 1``, if ``deg_b + deg_y >= deg_a + deg_x``.

    A square system is non-singular exactly when ``a`` and ``b`` have no common root.
    For pole placement, :func:`labkit.controllers.pole_placement` picks the degrees.

    Parameters
    ----------
    a, b, c : array_like
        Real coefficients in descending powers of z.
    deg_x, deg_y : int
        Degrees of the unknowns.

    Returns
    -------
    DiophantineSolution

    Raises
    ------
    TypeError
        If a coefficient is not a real number, or a degree not an integer.
    ValueError
        If a polynomial is not valid (:func:`as_poly`) or zero, a degree is negative
        or above :data:`MAX_DEGREE`, the degrees do not give a square system, ``c`` is
        of too high a degree, or the coefficients are too large for float64.
    CommonFactorError
        If ``a`` and ``b`` share a root (the Sylvester matrix is singular, or so close
        to singular that the answer would be meaningless).
    """
    a = as_poly(a, "a")
    b = as_poly(b, "b")
    c = as_poly(c, "c")
    if not np.any(a) or not np.any(b):
        raise ValueError("a and b must both be non-zero polynomials")
    M = sylvester_matrix(a, b, deg_x, deg_y)
    rows, cols = M.shape
    if rows != cols:
        raise ValueError(
            f"a·x + b·y = c with deg x = {deg_x}, deg y = {deg_y} gives {rows} equations "
            f"for {cols} unknowns; the system is square when deg y = deg a - 1 "
            f"(= {len(a) - 2}) if deg a + deg x >= deg b + deg y, else when deg x = deg b - 1 "
            f"(= {len(b) - 2})"
        )
    if len(c) > rows:
        raise ValueError(
            f"c has degree {len(c) - 1} but a·x + b·y has degree at most {rows - 1} "
            "for these degrees of x and y; raise the degrees or lower deg c"
        )
    rhs = np.zeros(rows)
    rhs[rows - len(c):] = c
    # column scaling makes the rank test independent of how a and b are normalised
    with np.errstate(all="ignore"):
        norms = np.linalg.norm(M, axis=0)
    if not np.all(norms > 0):
        raise ValueError("the coefficients of a or b are too small for float64 (their squares underflow): "
                         "scale the polynomials")
    Ms = M / _finite("the Sylvester matrix's column norms", norms)
    try:
        s = np.linalg.svd(Ms, compute_uv=False)
    except np.linalg.LinAlgError:
        raise ValueError("the Sylvester matrix's singular values did not converge: the coefficients "
                         "span too many orders of magnitude") from None
    condition = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    if s[-1] <= COPRIME_RTOL * s[0]:
        common = _near_common_roots(a, b)
        where = (
            ", ".join(f"{z:.6g}" for z in common) if common.size else "no single root pair found"
        )
        raise CommonFactorError(
            "a and b share a factor (the Sylvester matrix is singular to working precision, "
            f"condition {condition:.3g}); near-common roots: {where}. A pole or zero that "
            "cancels cannot be moved by feedback: remove the common factor from the plant "
            "first (e.g. control.minreal(plant, tol)) and place its root among the "
            "requested poles if it is stable",
            common,
        )
    with np.errstate(all="ignore"):
        sol = np.linalg.solve(Ms, rhs) / norms
        resid = M @ sol - rhs
    _finite("the solution", sol)
    x, y = sol[: deg_x + 1], sol[deg_x + 1:]
    residual = float(np.max(np.abs(resid)) / max(np.max(np.abs(rhs)), np.finfo(float).tiny))
    return DiophantineSolution(x=x, y=y, residual=residual, condition=condition)
