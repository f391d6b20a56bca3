"""Single-harmonic balance (describing-function) model of a gear pair with backlash.

Test-support module for the classic SDOF backlash model (Comparin & Singh 1989,
Kahraman & Singh 1990) with transmission-error excitation and no mean load::

    m_e x'' + c x' + k f(x) = m_e e w^2 sin(w t)
    f(x) = max(x - b, 0) + min(x + b, 0)        (dead zone of half-width b)

Units (SI throughout): ``m_e`` [kg], ``c`` [N s/m], ``k`` [N/m], ``b`` [m]
(half backlash), ``e`` [m] (transmission-error amplitude), ``omega`` [rad/s],
amplitudes ``a`` [m].

With the single-harmonic ansatz x = a sin(w t + phi) the dead zone is replaced
by the equivalent stiffness k N(a) (describing function), and the amplitude
obeys the balance equation

    H(a, w) = a^2 [(k N(a) - m_e w^2)^2 + (c w)^2] - (m_e e w^2)^2 = 0.

Stability rule (documented here, used by :func:`hb_stability`): averaging the
equation of motion with x = a sin(w t + phi) gives a 2-D slow flow in (a, phi)
whose Jacobian has trace -c/m_e < 0 at every fixed point, and whose determinant
has the sign of dH/da.  A harmonic-balance solution is therefore
*asymptotically stable iff dH/da > 0* and a saddle (unstable) iff dH/da < 0;
dH/da = 0 marks a fold (jump) point, where the amplitude-frequency curve has a
vertical tangent.  In a three-solution region the roots of H alternate in the
sign of dH/da, so the middle root is the unstable one.  The non-contact
solution (a <= b, N = 0) has dH/da > 0 and is reported stable; note however
that in the gap the mean position of the mass is only neutrally stable (rigid
body mode), and this single-harmonic model ignores it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq, minimize_scalar

__all__ = [
    "describing_function",
    "describing_function_slope",
    "hb_residual",
    "hb_residual_slope",
    "hb_amplitudes",
    "hb_stability",
    "hb_solutions",
    "solution_count",
    "jump_frequencies",
]

_GRID_POINTS = 4000


def describing_function(a: ArrayLike, b: float) -> NDArray[np.float64] | float:
    """Describing-function gain N(a) [-] of the dead zone of half-width ``b`` [m].

    For x = a sin(theta): N = 0 for a <= b, else
    N = 1 - (2/pi) [asin(b/a) + (b/a) sqrt(1 - (b/a)^2)].
    Vectorised over ``a`` [m]; returns a float for scalar input.
    """
    a_arr = np.asarray(a, dtype=float)
    contact = a_arr > b
    r = np.where(contact, b / np.where(contact, a_arr, 1.0), 1.0)
    n = np.where(contact, 1.0 - (2.0 / np.pi) * (np.arcsin(r) + r * np.sqrt(1.0 - r * r)), 0.0)
    return float(n) if n.ndim == 0 else n


def describing_function_slope(a: ArrayLike, b: float) -> NDArray[np.float64] | float:
    """dN/da [1/m] of the dead-zone describing function.

    dN/da = (4 b / (pi a^2)) sqrt(1 - (b/a)^2) for a > b, else 0.
    """
    a_arr = np.asarray(a, dtype=float)
    contact = a_arr > b
    a_safe = np.where(contact, a_arr, 1.0)
    r = np.where(contact, b / a_safe, 1.0)
    dn = np.where(contact, 4.0 * b / (np.pi * a_safe**2) * np.sqrt(1.0 - r * r), 0.0)
    return float(dn) if dn.ndim == 0 else dn


def hb_residual(
    a: ArrayLike, *, omega: float, m_e: float, c: float, k: float, b: float, e: float
) -> NDArray[np.float64] | float:
    """Balance residual H(a) = a^2 [(k N - m_e w^2)^2 + (c w)^2] - (m_e e w^2)^2 [N^2]."""
    a_arr = np.asarray(a, dtype=float)
    stiff = k * np.asarray(describing_function(a_arr, b)) - m_e * omega**2
    h = a_arr**2 * (stiff**2 + (c * omega) ** 2) - (m_e * e * omega**2) ** 2
    return float(h) if h.ndim == 0 else h


def hb_residual_slope(
    a: ArrayLike, *, omega: float, m_e: float, c: float, k: float, b: float, e: float
) -> NDArray[np.float64] | float:
    """Analytic dH/da [N^2/m] of :func:`hb_residual` (its sign decides stability)."""
    a_arr = np.asarray(a, dtype=float)
    stiff = k * np.asarray(describing_function(a_arr, b)) - m_e * omega**2
    dn = np.asarray(describing_function_slope(a_arr, b))
    dh = 2.0 * a_arr * (stiff**2 + (c * omega) ** 2) + 2.0 * a_arr**2 * stiff * k * dn
    return float(dh) if dh.ndim == 0 else dh


def _non_contact_amplitude(*, omega: float, m_e: float, c: float, e: float) -> float:
    """Steady amplitude [m] of m_e x'' + c x' = m_e e w^2 sin(w t) (motion inside the gap)."""
    return m_e * e * omega**2 / np.hypot(m_e * omega**2, c * omega)


def hb_amplitudes(
    *,
    omega: float,
    m_e: float,
    c: float,
    k: float,
    b: float,
    e: float,
    n_grid: int = _GRID_POINTS,
) -> NDArray[np.float64]:
    """All real positive HB amplitudes a [m] at forcing frequency ``omega`` [rad/s], ascending.

    Contact roots (a > b) of H(a) = 0 are bracketed on a dense log grid of a from
    b up to the a-priori bound F/(c w) (every root satisfies a (c w) <= F with
    F = m_e e w^2; 1e3 max(b, e) is used if c = 0) and polished with brentq.
    Sampled local extrema of H that do not change sign on the grid are checked
    with a bounded minimisation, so near-tangent root pairs (close to a fold)
    are not missed.  The non-contact solution a0 = m_e e w^2 / sqrt((m_e w^2)^2
    + (c w)^2) is included when a0 <= b.
    """
    if omega <= 0.0:
        raise ValueError("omega must be positive")
    if b <= 0.0:
        raise ValueError("b must be positive")
    kw = dict(omega=omega, m_e=m_e, c=c, k=k, b=b, e=e)
    force = m_e * e * omega**2
    roots: list[float] = []

    a0 = _non_contact_amplitude(omega=omega, m_e=m_e, c=c, e=e)
    if 0.0 < a0 <= b:
        roots.append(a0)

    a_top = force / (c * omega) * (1.0 + 1e-9) if c > 0.0 else 1e3 * max(b, e)
    if a_top > b:

        def h(x: float) -> float:
            return float(hb_residual(x, **kw))

        grid = np.geomspace(b, a_top, n_grid)
        grid[0] = b * (1.0 + 1e-12)  # just inside contact
        hv = np.asarray(hb_residual(grid, **kw))
        sign = np.sign(hv)

        def add_root(lo: float, hi: float) -> None:
            roots.append(brentq(h, lo, hi, xtol=1e-15 * hi, rtol=1e-13, maxiter=200))

        for i in np.flatnonzero(hv == 0.0):
            roots.append(float(grid[i]))
        for i in np.flatnonzero(sign[:-1] * sign[1:] < 0.0):
            add_root(grid[i], grid[i + 1])

        # Sampled interior extrema of H towards zero without a sign change: a
        # hidden (near-tangent) root pair may sit between the neighbours.
        lo, mid, hi = hv[:-2], hv[1:-1], hv[2:]
        s_mid = sign[1:-1]
        same = (sign[:-2] == s_mid) & (sign[2:] == s_mid) & (mid != 0.0)
        towards_zero = (s_mid * mid <= s_mid * lo) & (s_mid * mid <= s_mid * hi)
        for j in np.flatnonzero(same & towards_zero):
            i = j + 1
            s = float(sign[i])
            res = minimize_scalar(
                lambda x, s=s: s * h(x),
                bounds=(grid[i - 1], grid[i + 1]),
                method="bounded",
                options={"xatol": 1e-14 * grid[i + 1]},
            )
            if res.fun < 0.0:  # s*H changes sign: two roots
                add_root(grid[i - 1], res.x)
                add_root(res.x, grid[i + 1])

    out = np.unique(np.asarray(roots, dtype=float))
    # merge duplicates produced by roots sitting on grid points
    if out.size > 1:
        keep = np.concatenate(([True], np.diff(out) > 1e-10 * out[1:]))
        out = out[keep]
    return out


def hb_stability(
    amplitudes: ArrayLike, *, omega: float, m_e: float, c: float, k: float, b: float, e: float
) -> NDArray[np.bool_]:
    """Stability flags of HB solutions ``amplitudes`` [m] at ``omega`` [rad/s].

    Rule (see module docstring): stable iff dH/da > 0 (slow-flow determinant
    positive, trace -c/m_e negative).  The middle root of a three-root region
    has dH/da < 0 and is flagged unstable.
    """
    a_arr = np.atleast_1d(np.asarray(amplitudes, dtype=float))
    slope = np.asarray(hb_residual_slope(a_arr, omega=omega, m_e=m_e, c=c, k=k, b=b, e=e))
    return np.atleast_1d(slope > 0.0)


def hb_solutions(
    *, omega: float, m_e: float, c: float, k: float, b: float, e: float
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """(amplitudes [m] ascending, stable flags) at ``omega`` [rad/s]."""
    kw = dict(omega=omega, m_e=m_e, c=c, k=k, b=b, e=e)
    amps = hb_amplitudes(**kw)
    return amps, hb_stability(amps, **kw)


def solution_count(*, omega: float, m_e: float, c: float, k: float, b: float, e: float) -> int:
    """Number of HB amplitudes at ``omega`` [rad/s]."""
    return int(hb_amplitudes(omega=omega, m_e=m_e, c=c, k=k, b=b, e=e).size)


def jump_frequencies(
    *,
    m_e: float,
    c: float,
    k: float,
    b: float,
    e: float,
    omega_grid: ArrayLike,
    rtol: float = 1e-9,
) -> NDArray[np.float64]:
    """Frequencies [rad/s] where the number of HB solutions changes (fold / jump points), ascending.

    The solution count is evaluated on ``omega_grid`` [rad/s] (should be fine
    enough to resolve every multi-solution window); each change of count
    between neighbouring grid points is refined by bisection on the count to
    relative tolerance ``rtol``.  Only changes inside the grid range are found
    (e.g. a scan over [0.3, 1.5] w_n returns the two folds bounding the
    resonance hysteresis region; for e/b slightly above 1 there is a second,
    low-frequency multi-solution window where the non-contact solution coexists
    with contact solutions).
    """
    kw = dict(m_e=m_e, c=c, k=k, b=b, e=e)
    grid = np.sort(np.asarray(omega_grid, dtype=float))
    counts = [solution_count(omega=w, **kw) for w in grid]
    jumps: list[float] = []
    for i in range(grid.size - 1):
        if counts[i] == counts[i + 1]:
            continue
        lo, hi, n_lo = grid[i], grid[i + 1], counts[i]
        while hi - lo > rtol * hi:
            mid = 0.5 * (lo + hi)
            if solution_count(omega=mid, **kw) == n_lo:
                lo = mid
            else:
                hi = mid
        jumps.append(0.5 * (lo + hi))
    return np.asarray(jumps, dtype=float)
