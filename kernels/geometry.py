"""Involute helical gear geometry, mean mesh stiffness and contact constants.

Pure numpy, SI units throughout (m, kg, N, rad) unless a name says otherwise. Every public
function accepts floats or numpy arrays and broadcasts, so N gear instances can be evaluated
in one call. Equations follow the project's model specification (MODEL.md sections 1, 2, 4, 5):

- standard involute helical gear geometry with profile shift (ISO 21771 notation);
- mean mesh stiffness by ISO 6336-1:2006 method B (``c_gamma_alpha * b``);
- harmonics of the time-varying mesh stiffness from the contact-line length of a helical pair
  (Maatar & Velex 1996 style);
- the Hertz constant of the Adams impact contact;
- the backlash <-> centre distance relation, with a comparison against the seed paper's table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "SEED_TABLE",
    "SEED_TABLE_READINGS",
    "HelicalGeometry",
    "backlash_from_centre_distance",
    "centre_distance_seed_formula",
    "centre_distance_standard",
    "helical_geometry",
    "hertz_constant",
    "inv",
    "inv_inverse",
    "iso6336_mesh_stiffness",
    "mesh_equivalent_mass",
    "seed_table_backlash_um",
    "seed_table_comparison",
    "stiffness_harmonics",
]


def _f64(x: ArrayLike) -> np.ndarray:
    """Return ``x`` as a float64 array (0-d for scalars)."""
    return np.asarray(x, dtype=np.float64)


# ---------------------------------------------------------------------------------------------
# Involute function
# ---------------------------------------------------------------------------------------------


#: Taylor coefficients of tan(a) - a = sum_k c_k a^(2k+3), k = 0.., used for |a| < 0.05 rad.
_INV_SERIES: tuple[float, ...] = (
    1.0 / 3.0,
    2.0 / 15.0,
    17.0 / 315.0,
    62.0 / 2835.0,
    1382.0 / 155925.0,
    21844.0 / 6081075.0,
)
_INV_SERIES_LIMIT = 0.05


def inv(alpha: ArrayLike) -> np.ndarray:
    """Involute function ``inv(alpha) = tan(alpha) - alpha`` [rad -> rad].

    For ``|alpha| < 0.05`` rad a Taylor series avoids the cancellation in ``tan(a) - a``
    (relative accuracy ~1e-16 everywhere).
    """
    a = _f64(alpha)
    a2 = a * a
    series = np.zeros_like(a)
    for c in reversed(_INV_SERIES):
        series = series * a2 + c
    series = series * a2 * a
    return np.where(np.abs(a) < _INV_SERIES_LIMIT, series, np.tan(a) - a)


def inv_inverse(value: ArrayLike) -> np.ndarray:
    """Inverse of the involute function [rad], accurate to about 1e-14 rad.

    Vectorised Newton iteration on ``tan(a) - a = |value|``. The start value
    ``min((3 v)^(1/3), atan(v + pi/2))`` is an upper bound of the root (``inv(a) >= a^3/3`` and
    ``tan(a) = v + a < v + pi/2``); since ``inv`` is increasing and convex on ``[0, pi/2)``
    Newton then converges monotonically from above. ``inv`` is odd, so negative values give
    negative angles (used only by the seed's letter-for-letter backlash formula).
    """
    v = _f64(value)
    s = np.sign(v)
    va = np.abs(v)
    a = np.minimum(np.cbrt(3.0 * va), np.arctan(va + 0.5 * np.pi))
    active = np.ones(a.shape, dtype=bool)
    for _ in range(100):
        t = np.tan(a)
        d2 = t * t
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(active & (d2 > 0.0), (inv(a) - va) / d2, 0.0)
        a = a - step
        # freeze converged entries so a result does not depend on the rest of the batch
        active = active & (np.abs(step) > 1e-16 * np.maximum(1.0, np.abs(a)))
        if not np.any(active):
            break
    return s * np.where(va == 0.0, 0.0, a)


# ---------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class HelicalGeometry:
    """Derived geometry of an external involute helical gear pair (all float64 arrays).

    Attributes:
        alpha_t: transverse pressure angle [rad].
        alpha_wt: operating transverse pressure angle (zero backlash) [rad].
        beta_b: base helix angle [rad].
        r1, r2: reference (pitch) radii [m].
        rb1, rb2: base radii [m].
        ra1, ra2: tip radii [m].
        a: reference centre distance ``r1 + r2`` [m].
        a_w: operating centre distance from the profile shift, zero backlash [m].
        p_bt: transverse base pitch [m].
        eps_alpha: transverse contact ratio [-].
        eps_beta: overlap ratio [-].
        line_of_action: length T1T2 = ``a_w sin(alpha_wt)`` [m].
        rho_start: distance T1 -> start of contact A along the line of action [m].
        rho_end: distance T1 -> end of contact E along the line of action [m].
        rho_pitch: distance T1 -> pitch point C, ``rb1 tan(alpha_wt)`` [m].
    """

    alpha_t: np.ndarray
    alpha_wt: np.ndarray
    beta_b: np.ndarray
    r1: np.ndarray
    r2: np.ndarray
    rb1: np.ndarray
    rb2: np.ndarray
    ra1: np.ndarray
    ra2: np.ndarray
    a: np.ndarray
    a_w: np.ndarray
    p_bt: np.ndarray
    eps_alpha: np.ndarray
    eps_beta: np.ndarray
    line_of_action: np.ndarray
    rho_start: np.ndarray
    rho_end: np.ndarray
    rho_pitch: np.ndarray


def helical_geometry(
    *,
    teeth_pinion: ArrayLike,
    teeth_gear: ArrayLike,
    normal_module: ArrayLike,
    pressure_angle_deg: ArrayLike,
    helix_angle_deg: ArrayLike,
    face_width: ArrayLike,
    shift_pinion: ArrayLike = 0.0,
    shift_gear: ArrayLike = 0.0,
) -> HelicalGeometry:
    """Geometry of a helical pair (MODEL.md section 2).

    Args:
        teeth_pinion, teeth_gear: tooth numbers z1, z2 [-].
        normal_module: m_n [m].
        pressure_angle_deg: normal pressure angle alpha_n [deg].
        helix_angle_deg: reference helix angle beta [deg].
        face_width: b [m].
        shift_pinion, shift_gear: profile shift coefficients x1, x2 [-].

    ``inv(alpha_wt) = inv(alpha_t) + 2 (x1 + x2) tan(alpha_n) / (z1 + z2)``,
    ``a_w = a cos(alpha_t) / cos(alpha_wt)``, tip radius ``r + m_n (1 + x)`` (no tip shortening),
    ``eps_alpha = (sqrt(ra1^2 - rb1^2) + sqrt(ra2^2 - rb2^2) - a_w sin(alpha_wt)) / p_bt``,
    ``eps_beta = b sin(beta) / (pi m_n)``.
    """
    z1 = _f64(teeth_pinion)
    z2 = _f64(teeth_gear)
    mn = _f64(normal_module)
    an = np.deg2rad(_f64(pressure_angle_deg))
    beta = np.deg2rad(_f64(helix_angle_deg))
    b = _f64(face_width)
    x1 = _f64(shift_pinion)
    x2 = _f64(shift_gear)

    alpha_t = np.arctan(np.tan(an) / np.cos(beta))
    beta_b = np.arctan(np.tan(beta) * np.cos(alpha_t))
    r1 = mn * z1 / (2.0 * np.cos(beta))
    r2 = mn * z2 / (2.0 * np.cos(beta))
    rb1 = r1 * np.cos(alpha_t)
    rb2 = r2 * np.cos(alpha_t)
    ra1 = r1 + mn * (1.0 + x1)
    ra2 = r2 + mn * (1.0 + x2)
    a = r1 + r2
    alpha_wt = inv_inverse(inv(alpha_t) + 2.0 * (x1 + x2) * np.tan(an) / (z1 + z2))
    a_w = a * np.cos(alpha_t) / np.cos(alpha_wt)
    p_bt = np.pi * mn * np.cos(alpha_t) / np.cos(beta)
    t1t2 = a_w * np.sin(alpha_wt)
    rho_end = np.sqrt(ra1**2 - rb1**2)
    rho_tip2 = np.sqrt(ra2**2 - rb2**2)
    eps_alpha = (rho_end + rho_tip2 - t1t2) / p_bt
    eps_beta = b * np.sin(beta) / (np.pi * mn)
    shape = np.broadcast(z1, z2, mn, an, beta, b, x1, x2).shape

    def bc(v: np.ndarray) -> np.ndarray:
        return np.array(np.broadcast_to(v, shape), dtype=np.float64)

    return HelicalGeometry(
        alpha_t=bc(alpha_t),
        alpha_wt=bc(alpha_wt),
        beta_b=bc(beta_b),
        r1=bc(r1),
        r2=bc(r2),
        rb1=bc(rb1),
        rb2=bc(rb2),
        ra1=bc(ra1),
        ra2=bc(ra2),
        a=bc(a),
        a_w=bc(a_w),
        p_bt=bc(p_bt),
        eps_alpha=bc(eps_alpha),
        eps_beta=bc(eps_beta),
        line_of_action=bc(t1t2),
        rho_start=bc(t1t2 - rho_tip2),
        rho_end=bc(rho_end),
        rho_pitch=bc(rb1 * np.tan(alpha_wt)),
    )


# ---------------------------------------------------------------------------------------------
# Mean mesh stiffness, ISO 6336-1 method B
# ---------------------------------------------------------------------------------------------

#: ISO 6336-1:2006 eq. (9)/Table 8 coefficients C1..C9 of the flexibility q' [mm um / N].
ISO_Q_COEFFS: tuple[float, ...] = (
    0.04723,
    0.15551,
    0.25791,
    -0.00635,
    -0.11654,
    -0.00193,
    -0.24188,
    0.00529,
    0.00182,
)
#: Correction factor C_M for solid disc gears (ISO 6336-1 method B) [-].
ISO_C_M = 0.8
#: Gear blank factor C_R for solid gears [-].
ISO_C_R = 1.0
#: Dedendum of the basic rack relative to the module, h_fP / m_n (standard 1.25) [-].
ISO_HFP_OVER_MN = 1.25


def iso6336_mesh_stiffness(
    *,
    teeth_pinion: ArrayLike,
    teeth_gear: ArrayLike,
    normal_module: ArrayLike,
    pressure_angle_deg: ArrayLike,
    helix_angle_deg: ArrayLike,
    face_width: ArrayLike,
    eps_alpha: ArrayLike,
    shift_pinion: ArrayLike = 0.0,
    shift_gear: ArrayLike = 0.0,
) -> np.ndarray:
    """Mean mesh stiffness ``k = c_gamma_alpha * b`` [N/m], ISO 6336-1:2006 method B.

    - virtual tooth numbers ``z_n = z / (cos^2(beta_b) cos(beta))``;
    - flexibility ``q' = C1 + C2/zn1 + C3/zn2 + C4 x1 + C5 x1/zn1 + C6 x2 + C7 x2/zn2
      + C8 x1^2 + C9 x2^2`` [mm um/N] (coefficients ``ISO_Q_COEFFS``), ``c'_th = 1/q'``;
    - single stiffness ``c' = c'_th C_M C_R C_B cos(beta)`` [N/(mm um)] with ``C_M = 0.8``
      (solid discs), ``C_R = 1`` (solid blanks) and the basic-rack factor
      ``C_B = [1 + 0.5 (1.2 - h_fP/m_n)] [1 - 0.02 (20 - alpha_n[deg])]``, ``h_fP/m_n = 1.25``;
    - mesh stiffness ``c_gamma_alpha = c' (0.75 eps_alpha + 0.25)`` [N/(mm um)] (ISO validity:
      eps_alpha >= 1.2, beta <= 30 deg); ``k = c_gamma_alpha * b[mm]`` [N/um] -> ``* 1e6`` N/m.

    The nominal-load factor is taken as 1 (no reduction for low specific load).
    For the seed gears this gives about 1.17e9 N/m.
    """
    z1 = _f64(teeth_pinion)
    z2 = _f64(teeth_gear)
    an_deg = _f64(pressure_angle_deg)
    an = np.deg2rad(an_deg)
    beta = np.deg2rad(_f64(helix_angle_deg))
    b_mm = _f64(face_width) * 1e3
    x1 = _f64(shift_pinion)
    x2 = _f64(shift_gear)
    mn = _f64(normal_module)  # q' of method B does not depend on the module (shape only)

    alpha_t = np.arctan(np.tan(an) / np.cos(beta))
    beta_b = np.arctan(np.tan(beta) * np.cos(alpha_t))
    denom = np.cos(beta_b) ** 2 * np.cos(beta)
    zn1 = z1 / denom
    zn2 = z2 / denom
    c1, c2, c3, c4, c5, c6, c7, c8, c9 = ISO_Q_COEFFS
    q = (
        c1
        + c2 / zn1
        + c3 / zn2
        + c4 * x1
        + c5 * x1 / zn1
        + c6 * x2
        + c7 * x2 / zn2
        + c8 * x1**2
        + c9 * x2**2
    )
    c_th = 1.0 / q
    c_b = (1.0 + 0.5 * (1.2 - ISO_HFP_OVER_MN)) * (1.0 - 0.02 * (20.0 - an_deg))
    c_single = c_th * ISO_C_M * ISO_C_R * c_b * np.cos(beta)
    c_gamma_alpha = c_single * (0.75 * _f64(eps_alpha) + 0.25)
    k = c_gamma_alpha * b_mm * 1e6
    return np.array(np.broadcast_to(k, np.broadcast_shapes(k.shape, mn.shape)), dtype=np.float64)


# ---------------------------------------------------------------------------------------------
# Time-varying mesh stiffness harmonics
# ---------------------------------------------------------------------------------------------


def stiffness_harmonics(
    *, eps_alpha: ArrayLike, eps_beta: ArrayLike, n_harmonics: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Relative harmonics of the mesh stiffness from the contact-line length [-, rad].

    Contact-length model in the style of Maatar & Velex (1996): the mesh stiffness is taken
    proportional to the total length of the contact lines. In base-pitch units one tooth pair's
    contact length versus the rolling position u of its mid-face contact point is the
    convolution of a box of width eps_alpha (the path of contact A..E) with a box of width
    eps_beta (the face width projected on the base plane): a trapezoid centred at
    ``u = eps_alpha / 2``. The pair sum is periodised with period one base pitch, with
    ``phi_m = 2 pi u`` (phi_m = 0: a pair's mid-face point is at the start of contact A).
    Its Fourier series is

    ``k/k_mean = 1 + sum_h 2 sinc(h eps_alpha) sinc(h eps_beta) cos(h phi_m - pi h eps_alpha)``,
    ``sinc(x) = sin(pi x) / (pi x)``.

    Returns:
        ``(kappa, phase)``, each with a trailing axis of length ``n_harmonics``, such that
        ``k/k_mean = 1 + sum_h kappa_h cos(h phi_m + phase_h)``; ``kappa_h >= 0`` (a negative
        coefficient is folded into the phase as +pi), ``phase_h`` wrapped to (-pi, pi].
        eps_beta = 0 gives the spur (rectangular-wave) limit.
    """
    ea = _f64(eps_alpha)[..., None]
    eb = _f64(eps_beta)[..., None]
    h = np.arange(1, int(n_harmonics) + 1, dtype=np.float64)
    coef = 2.0 * np.sinc(h * ea) * np.sinc(h * eb)
    raw_phase = -np.pi * h * ea + np.where(coef < 0.0, np.pi, 0.0)
    phase = np.pi - np.mod(np.pi - raw_phase, 2.0 * np.pi)
    kappa = np.abs(coef)
    shape = np.broadcast_shapes(kappa.shape, phase.shape)
    return (
        np.array(np.broadcast_to(kappa, shape), dtype=np.float64),
        np.array(np.broadcast_to(phase, shape), dtype=np.float64),
    )


# ---------------------------------------------------------------------------------------------
# Hertz constant
# ---------------------------------------------------------------------------------------------


def hertz_constant(
    *,
    r1: ArrayLike,
    r2: ArrayLike,
    alpha_wt: ArrayLike,
    beta_b: ArrayLike,
    youngs_pinion: ArrayLike,
    youngs_gear: ArrayLike,
    poisson_pinion: ArrayLike,
    poisson_gear: ArrayLike,
) -> np.ndarray:
    """Hertz contact constant ``K = (4/3) E* sqrt(R*)`` [N/m^1.5] (MODEL.md section 5).

    ``1/E* = (1 - nu1^2)/E1 + (1 - nu2^2)/E2`` [Pa], ``1/R* = 1/rho1 + 1/rho2`` with the normal
    radii of curvature at the pitch point ``rho_i = r_i sin(alpha_wt) / cos(beta_b)`` [m];
    r_i [m] pitch radii, alpha_wt, beta_b [rad], E [Pa], nu [-].
    """
    aw = _f64(alpha_wt)
    bb = _f64(beta_b)
    rho1 = _f64(r1) * np.sin(aw) / np.cos(bb)
    rho2 = _f64(r2) * np.sin(aw) / np.cos(bb)
    e_star = 1.0 / (
        (1.0 - _f64(poisson_pinion) ** 2) / _f64(youngs_pinion)
        + (1.0 - _f64(poisson_gear) ** 2) / _f64(youngs_gear)
    )
    r_star = 1.0 / (1.0 / rho1 + 1.0 / rho2)
    return np.asarray(4.0 / 3.0 * e_star * np.sqrt(r_star), dtype=np.float64)


# ---------------------------------------------------------------------------------------------
# Backlash <-> centre distance
# ---------------------------------------------------------------------------------------------


def centre_distance_standard(
    *,
    backlash: ArrayLike,
    teeth_pinion: ArrayLike,
    teeth_gear: ArrayLike,
    normal_module: ArrayLike,
    pressure_angle_deg: ArrayLike,
    helix_angle_deg: ArrayLike,
    shift_pinion: ArrayLike = 0.0,
    shift_gear: ArrayLike = 0.0,
) -> np.ndarray:
    """Centre distance [m] for a backlash ``j_bt`` [m] along the line of action (transverse).

    ``inv(alpha_wt) = inv(alpha_t) + 2 (x1 + x2) tan(alpha_n) / (z1 + z2)
    + j_bt / (m_t (z1 + z2) cos(alpha_t))``, ``m_t = m_n / cos(beta)``,
    ``a_w = a cos(alpha_t) / cos(alpha_wt)``. For small j_bt, ``a_w - a ~ j_bt / (2 sin alpha_wt)``.
    """
    j = _f64(backlash)
    zs, alpha_t, mt, a, shift = _standard_mesh(
        teeth_pinion,
        teeth_gear,
        normal_module,
        pressure_angle_deg,
        helix_angle_deg,
        shift_pinion,
        shift_gear,
    )
    inv_wt = inv(alpha_t) + shift + j / (mt * zs * np.cos(alpha_t))
    return np.asarray(a * np.cos(alpha_t) / np.cos(inv_inverse(inv_wt)), dtype=np.float64)


def _standard_mesh(
    teeth_pinion: ArrayLike,
    teeth_gear: ArrayLike,
    normal_module: ArrayLike,
    pressure_angle_deg: ArrayLike,
    helix_angle_deg: ArrayLike,
    shift_pinion: ArrayLike,
    shift_gear: ArrayLike,
) -> tuple[np.ndarray, ...]:
    """What the standard centre-distance relation needs: ``(z1 + z2, alpha_t [rad], m_t [m],
    reference centre distance a [m], 2 (x1 + x2) tan(alpha_n) / (z1 + z2))``."""
    zs = _f64(teeth_pinion) + _f64(teeth_gear)
    an = np.deg2rad(_f64(pressure_angle_deg))
    beta = np.deg2rad(_f64(helix_angle_deg))
    alpha_t = np.arctan(np.tan(an) / np.cos(beta))
    mt = _f64(normal_module) / np.cos(beta)
    shift = 2.0 * (_f64(shift_pinion) + _f64(shift_gear)) * np.tan(an) / zs
    return zs, alpha_t, mt, mt * zs / 2.0, shift


def centre_distance_seed_formula(
    *,
    backlash: ArrayLike,
    teeth_pinion: ArrayLike,
    teeth_gear: ArrayLike,
    normal_module: ArrayLike,
    pressure_angle_deg: ArrayLike,
    helix_angle_deg: ArrayLike,
    shift_pinion: ArrayLike = 0.0,
    shift_gear: ArrayLike = 0.0,
) -> np.ndarray:
    """Centre distance [m] from the seed paper's equation, letter for letter.

    ``2 (x1 + x2)/(z1 + z2) tan(alpha_t) + inv(alpha_t) = inv(alpha_w') + b_tb / (m_n (z1 + z2)
    cos(alpha_t))`` solved for alpha_w' (a negative involute gives a negative angle, inv being
    odd), then ``a_w = m_n (z1 + z2) cos(alpha_t) / (2 cos(alpha_w'))``; b_tb = ``backlash`` [m].
    Note the backlash term's sign (a_w decreases with backlash) and the missing ``1/cos(beta)``
    (a_w -> m_n (z1 + z2) / 2 = 308.0 mm, not 323.85 mm, for the seed gears at zero backlash).
    """
    b_tb = _f64(backlash)
    z1 = _f64(teeth_pinion)
    z2 = _f64(teeth_gear)
    mn = _f64(normal_module)
    an = np.deg2rad(_f64(pressure_angle_deg))
    beta = np.deg2rad(_f64(helix_angle_deg))
    x1 = _f64(shift_pinion)
    x2 = _f64(shift_gear)
    alpha_t = np.arctan(np.tan(an) / np.cos(beta))
    zs = z1 + z2
    inv_w = (
        2.0 * (x1 + x2) / zs * np.tan(alpha_t) + inv(alpha_t) - b_tb / (mn * zs * np.cos(alpha_t))
    )
    alpha_w = inv_inverse(inv_w)
    return np.asarray(mn * zs * np.cos(alpha_t) / (2.0 * np.cos(alpha_w)), dtype=np.float64)


#: Seed paper's table: (fractal dimension D, "calculated backlash" [printed as mm],
#: "required centre distance" [mm]).
SEED_TABLE: tuple[tuple[float, float, float], ...] = (
    (1.1, 5.5094, 323.860),
    (1.3, 5.7967, 323.886),
    (1.5, 6.2937, 323.938),
    (1.7, 7.1635, 324.088),
    (1.9, 8.6869, 324.264),
)


def backlash_from_centre_distance(
    *,
    centre_distance: ArrayLike,
    teeth_pinion: ArrayLike,
    teeth_gear: ArrayLike,
    normal_module: ArrayLike,
    pressure_angle_deg: ArrayLike,
    helix_angle_deg: ArrayLike,
    shift_pinion: ArrayLike = 0.0,
    shift_gear: ArrayLike = 0.0,
) -> np.ndarray:
    """Total transverse backlash ``j_bt`` [m] that the standard relation of
    :func:`centre_distance_standard` gives at the operating centre distance ``a_w`` [m] (its
    inverse): ``cos(alpha_wt) = a cos(alpha_t) / a_w``, ``j_bt = (inv(alpha_wt) - inv(alpha_t)
    - 2 (x1 + x2) tan(alpha_n) / (z1 + z2)) m_t (z1 + z2) cos(alpha_t)``."""
    a_w = _f64(centre_distance)
    zs, alpha_t, mt, a, shift = _standard_mesh(
        teeth_pinion,
        teeth_gear,
        normal_module,
        pressure_angle_deg,
        helix_angle_deg,
        shift_pinion,
        shift_gear,
    )
    alpha_wt = np.arccos(a * np.cos(alpha_t) / a_w)
    j = (inv(alpha_wt) - inv(alpha_t) - shift) * mt * zs * np.cos(alpha_t)
    return np.asarray(j, dtype=np.float64)


#: The readings of the seed table's backlash (``backlash_model``): b_0 (the model's half-width
#: of the dead zone) from a row's printed backlash b_tb or centre distance a_w.
SEED_TABLE_READINGS = {
    "seed_table": "b_0 = b_tb in um (b_tb read as the half-width)",
    "seed_table_total": "b_0 = b_tb / 2 in um (b_tb read as the total backlash j_bt)",
    "seed_table_centre": "b_0 = j_bt / 2, j_bt from the printed a_w by the standard relation",
}


def seed_table_backlash_um(reading: str) -> np.ndarray:
    """b_0 [um] at the rows of :data:`SEED_TABLE` under ``reading`` (one of
    :data:`SEED_TABLE_READINGS`); for ``seed_table_centre`` j_bt = 5.23, 19.34, 47.61, 129.48,
    226.13 um (:func:`backlash_from_centre_distance` of the printed centre distances)."""
    rows = np.array(SEED_TABLE)
    if reading == "seed_table":
        return rows[:, 1]
    if reading == "seed_table_total":
        return rows[:, 1] / 2.0
    if reading == "seed_table_centre":
        j = backlash_from_centre_distance(centre_distance=rows[:, 2] * 1e-3, **_SEED_GEARS)
        return j * 1e6 / 2.0
    raise ValueError(f"seed table reading {reading!r}: allowed {sorted(SEED_TABLE_READINGS)}")


#: Seed gear pair used by ``seed_table_comparison`` (MODEL.md section 1).
_SEED_GEARS: dict[str, float] = {
    "teeth_pinion": 88.0,
    "teeth_gear": 88.0,
    "normal_module": 3.5e-3,
    "pressure_angle_deg": 15.0,
    "helix_angle_deg": 18.0,
}


def seed_table_comparison() -> list[dict[str, float]]:
    """Compare the seed's backlash / centre-distance table with both formulas [mm].

    One dict per seed row: ``D``, ``seed_backlash_mm``, ``seed_centre_distance_mm`` and the centre
    distance [mm] from ``centre_distance_standard`` / ``centre_distance_seed_formula`` with the
    printed backlash read in mm (``*_mm_reading_mm``) and in um (``*_um_reading_mm``), each with
    its difference from the printed value (``*_diff_mm`` = computed - printed).

    Measured result (seed gears, zero shift, a = 323.85037 mm):

    - only the *standard* formula with the backlash read in *um* reproduces row 1:
      323.86052 mm vs 323.860 printed (+0.52 um). The same reading gives 323.8611, 323.8620,
      323.8636 and 323.8664 mm for rows 2..5, i.e. 24.9, 76.0, 224.4 and 397.6 um below the
      printed values. Over the table the printed centre distance rises 0.404 mm for a printed
      backlash change of 3.18 units, about 70x the um reading's slope
      (``da/dj = 1/(2 sin alpha_t) = 1.84``) and about 10x less than the mm reading's, so no
      single unit fits all rows.
    - the standard formula with mm gives 332.67 to 337.02 mm (+8.81 to +12.76 mm);
    - the seed's formula taken literally (minus sign, m_n without 1/cos(beta)) gives
      307.984 to 307.990 mm with um (-15.87 to -16.28 mm: mainly the missing 1/cos(beta)) and
      301.66 to 308.45 mm with mm (-22.20 to -15.82 mm); it reproduces no row.
    """
    rows: list[dict[str, float]] = []
    for d, b_print, a_print in SEED_TABLE:
        row: dict[str, float] = {
            "D": d,
            "seed_backlash_mm": b_print,
            "seed_centre_distance_mm": a_print,
        }
        for name, func in (
            ("standard", centre_distance_standard),
            ("seed_formula", centre_distance_seed_formula),
        ):
            for unit, scale in (("mm", 1e-3), ("um", 1e-6)):
                a_mm = float(func(backlash=b_print * scale, **_SEED_GEARS)) * 1e3
                row[f"{name}_{unit}_reading_mm"] = a_mm
                row[f"{name}_{unit}_reading_diff_mm"] = a_mm - a_print
        rows.append(row)
    return rows


# ---------------------------------------------------------------------------------------------
# Equivalent mass
# ---------------------------------------------------------------------------------------------


def mesh_equivalent_mass(
    *, rb1: ArrayLike, rb2: ArrayLike, inertia_pinion: ArrayLike, inertia_gear: ArrayLike
) -> np.ndarray:
    """Equivalent mass along the line of action ``1/(rb1^2/I1 + rb2^2/I2)`` [kg].

    rb_i base radii [m], I_i polar moments of inertia [kg m^2].
    """
    return np.asarray(
        1.0 / (_f64(rb1) ** 2 / _f64(inertia_pinion) + _f64(rb2) ** 2 / _f64(inertia_gear)),
        dtype=np.float64,
    )
