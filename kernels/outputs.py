"""The one table of per-instance outputs: signals the kernel observes, the streaming
accumulators over them, the statistics finalised from those, and the time-history channels.
Pure Python / NumPy, no I/O.

Everything else derives from these tables: the kernel's ``State`` (one float64 vector
``acc`` of :data:`ACCUMULATORS`, updated by code generated from the table in
:mod:`gearsweep.kernels.observers`), :func:`finalize`, the Parquet field metadata (units and
descriptions, :data:`STATISTICS`), ``docs/schema.md`` (checked by a test) and the NumPy and
Numba baselines of ``bench/``.

Adding a statistic is one :class:`Statistic` entry; where it needs a new running quantity,
one :class:`Accumulator` entry too; and, for a new observed quantity, one :class:`Signal` in
:data:`STEP_SIGNALS` with its ``formula`` -- the one edit: the signal code of both kernels, the
scalar one and the lane one, is generated from the formulas (``observers.signals_source``).
Only the NumPy and Numba baselines of ``bench/`` keep their own signal lines (they check the
table and say so when it changed).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Signal:
    """A quantity the kernel observes once per recorded step (or once per mesh period).

    ``formula`` (the step signals) is the quantity as a Warp expression in the step's values,
    compiled for both kernels (per instance, or per lane in K-vectors): ``q``, ``v``, ``a1``
    the displacements, velocities and stage-1 accelerations (index 0-5: x1, y1, theta1, x2, y2,
    theta2), ``d`` delta, ``force`` F_m, ``torque2`` the gear's mesh torque, ``bm`` b_m,
    ``drive`` / ``back`` 1 while that flank is in contact else 0 (``drive_prev`` /
    ``back_prev`` at the step before), ``hf`` / ``lf`` the high- and low-passed signals
    (float64), ``one``, ``zero``; ``+``, ``-``, ``times(a, b)`` the product, ``gt(a, b)`` 1
    where a > b else 0. Its value is taken to float64 as it is."""

    name: str
    unit: str
    doc: str
    formula: str = ""


@dataclass(frozen=True)
class Accumulator:
    """A running float64 quantity: ``op`` applied to ``signal`` at every observation.

    Ops: ``sum`` (a + x), ``sq`` (a + x x), ``min``, ``max``, ``peak`` (max(a, |x|)),
    ``quad`` (a + (x x)(x x)). ``when`` is ``step`` (every recorded step of the steady window),
    ``startup`` (every step of the start-up window, scalar kernel only; generated from the
    ``step`` rows by :data:`STARTUP_PREFIX`) or ``period`` (every recorded mesh period, at the
    tangent-vector renormalisation)."""

    name: str
    signal: str
    op: str
    when: str = "step"


@dataclass(frozen=True)
class Statistic:
    """A per-instance output column: ``rule`` finalises it from the accumulators (None: the
    column is computed elsewhere, by :mod:`gearsweep.kernels.regime`)."""

    name: str
    unit: str
    doc: str
    rule: Callable[[Finals], np.ndarray] | None = None
    #: a start-up copy ``startup_<name>`` exists (rule-based statistics of the step signals)
    windowed: bool = True


#: Initial value of an accumulator per op.
OP_INIT = {"sum": 0.0, "sq": 0.0, "min": np.inf, "max": -np.inf, "peak": 0.0, "quad": 0.0}

#: Prefix of the start-up window's accumulators (``su_n_rec``, ...) and of its statistic
#: columns (``startup_omega_gear_std``, ...); the unprefixed ones are the steady window.
STARTUP_PREFIX = "su_"
STARTUP_COLUMN = "startup_"

#: Observed once per recorded step, in the order of the kernel's signal vector.
STEP_SIGNALS: tuple[Signal, ...] = (
    Signal("one", "-", "1 (counts recorded steps)", "one"),
    Signal("dte", "m", "dynamic transmission error delta", "d"),
    Signal("force", "N", "mesh force F_m", "force"),
    Signal("in_drive", "-", "1 while the drive flank is in contact (delta > b_m)", "drive"),
    Signal("in_back", "-", "1 while the back flank is in contact (-delta > b_m)", "back"),
    Signal("in_gap", "-", "1 while neither flank is in contact", "times(one - drive, one - back)"),
    Signal("interference", "-", "1 while b_m < 0", "gt(zero, bm)"),
    Signal(
        "enter_drive",
        "-",
        "1 at a step where drive-flank contact begins",
        "times(drive, one - drive_prev)",
    ),
    Signal(
        "enter_back",
        "-",
        "1 at a step where back-flank contact begins",
        "times(back, one - back_prev)",
    ),
    Signal("omega_pinion", "rad/s", "vibratory angular velocity of the pinion", "v[2]"),
    Signal("omega_gear", "rad/s", "vibratory angular velocity of the gear", "v[5]"),
    Signal("alpha_pinion", "rad/s^2", "vibratory angular acceleration of the pinion", "a1[2]"),
    Signal("alpha_gear", "rad/s^2", "vibratory angular acceleration of the gear", "a1[5]"),
    Signal("torque_gear", "N m", "mesh torque on the driven gear", "torque2"),
    Signal(
        "radial2_pinion",
        "m^2",
        "squared radial bearing displacement of the pinion",
        "times(q[0], q[0]) + times(q[1], q[1])",
    ),
    Signal(
        "radial2_gear",
        "m^2",
        "squared radial bearing displacement of the gear",
        "times(q[3], q[3]) + times(q[4], q[4])",
    ),
    Signal("force_hf", "N", "mesh force after the 4th-order Butterworth high-pass", "hf"),
    Signal(
        "omega_gear_lf",
        "rad/s",
        "gear's vibratory angular velocity after the 4th-order Butterworth low-pass",
        "lf",
    ),
)


#: Observed once per recorded mesh period (Benettin renormalisation, ``lyapunov = on``).
PERIOD_SIGNALS: tuple[Signal, ...] = (
    Signal("one", "-", "1 (counts renormalisations)"),
    Signal("log_growth", "-", "log of the tangent-vector growth over one mesh period"),
)


def _acc(signal: str, **ops: str) -> tuple[Accumulator, ...]:
    return tuple(Accumulator(name, signal, op) for name, op in ops.items())


_STEADY: tuple[Accumulator, ...] = (
    Accumulator("n_rec", "one", "sum"),
    *_acc("dte", d_sum="sum", d_sq="sq", d_min="min", d_max="max"),
    *_acc("force", f_sum="sum", f_sq="sq", f_min="min", f_max="max", f_pk="peak"),
    Accumulator("n_drive", "in_drive", "sum"),
    Accumulator("n_back", "in_back", "sum"),
    Accumulator("n_gap", "in_gap", "sum"),
    Accumulator("n_interf", "interference", "sum"),
    Accumulator("imp_drive", "enter_drive", "sum"),
    Accumulator("imp_back", "enter_back", "sum"),
    *_acc("omega_pinion", w1_sum="sum", w1_sq="sq", w1_min="min", w1_max="max"),
    *_acc("omega_gear", w2_sum="sum", w2_sq="sq", w2_min="min", w2_max="max"),
    *_acc("alpha_pinion", a1_sq="sq", a1_pk="peak"),
    *_acc("alpha_gear", a2_sq="sq", a2_pk="peak"),
    *_acc("torque_gear", t2_sum="sum", t2_sq="sq"),
    Accumulator("x1_sq", "radial2_pinion", "sum"),
    Accumulator("x2_sq", "radial2_gear", "sum"),
    *_acc("force_hf", hf_sq="sq", hf_pk="peak", hf_q4="quad"),
    Accumulator("lf_sq", "omega_gear_lf", "sq"),
)

ACCUMULATORS: tuple[Accumulator, ...] = (
    *_STEADY,
    Accumulator("lle_sum", "log_growth", "sum", when="period"),
    Accumulator("lle_periods", "one", "sum", when="period"),
    # the start-up window: a copy of every per-step accumulator, updated at the steps
    # 0 <= k < Params.startup_end (none where startup_periods = 0)
    *(Accumulator(STARTUP_PREFIX + a.name, a.signal, a.op, "startup") for a in _STEADY),
)

ACC_INDEX = {a.name: k for k, a in enumerate(ACCUMULATORS)}


class Finals:
    """Read access to the final accumulators of N instances for the statistic rules:
    ``f.d_sum`` is an accumulator array; ``f.n`` the recorded steps; ``f.periods`` the
    recorded mesh periods; ``f.omega_pinion`` / ``f.omega_gear`` the nominal speeds [rad/s];
    ``f.mean(x)`` / ``f.std(x)`` from the ``<x>_sum`` / ``<x>_sq`` pair. ``prefix``
    selects the window (``""`` steady, :data:`STARTUP_PREFIX` start-up)."""

    def __init__(
        self, acc: np.ndarray, *, steps_per_period, omega_pinion, omega_gear, prefix: str = ""
    ):
        self._acc = acc
        self._prefix = prefix
        self.n = acc[:, ACC_INDEX[prefix + "n_rec"]]
        self.periods = self.n / steps_per_period
        self.omega_pinion = omega_pinion
        self.omega_gear = omega_gear

    def __getattr__(self, name: str) -> np.ndarray:
        if name.startswith("_") or self._prefix + name not in ACC_INDEX:
            raise AttributeError(name)
        return self._acc[:, ACC_INDEX[self._prefix + name]]

    def mean(self, x: str) -> np.ndarray:
        return getattr(self, f"{x}_sum") / self.n

    def rms(self, acc: str) -> np.ndarray:
        return np.sqrt(getattr(self, acc) / self.n)

    def std(self, x: str) -> np.ndarray:
        mean = self.mean(x)
        return np.sqrt(np.maximum(getattr(self, f"{x}_sq") / self.n - mean * mean, 0.0))


def _ratio(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a / b, 0 where b = 0."""
    return np.where(b > 0, a / np.where(b > 0, b, 1.0), 0.0)


def _crest(f: Finals) -> np.ndarray:
    peak = np.maximum(f.f_max - f.mean("f"), f.mean("f") - f.f_min)
    return _ratio(peak, f.std("f"))


def _hf_crest(f: Finals) -> np.ndarray:
    return _ratio(f.hf_pk, f.rms("hf_sq"))


def _hf_kurtosis(f: Finals) -> np.ndarray:
    ms = f.hf_sq / f.n
    return _ratio(f.hf_q4 / f.n, ms * ms)


def _mb_rms(f: Finals) -> np.ndarray:
    return np.sqrt(np.maximum(f.w2_sq / f.n - f.lf_sq / f.n, 0.0))


S = Statistic
_BASE_TABLE: tuple[Statistic, ...] = (
    S("dte_mean", "m", "mean dynamic transmission error delta", lambda f: f.mean("d")),
    S("dte_rms", "m", "RMS of delta, sqrt(mean(delta^2))", lambda f: f.rms("d_sq")),
    S("dte_min", "m", "minimum of delta", lambda f: f.d_min),
    S("dte_max", "m", "maximum of delta", lambda f: f.d_max),
    S("force_mean", "N", "mean mesh force F_m", lambda f: f.mean("f")),
    S("force_std", "N", "standard deviation of F_m", lambda f: f.std("f")),
    S("force_min", "N", "minimum of F_m", lambda f: f.f_min),
    S("force_max", "N", "maximum of F_m", lambda f: f.f_max),
    S(
        "force_peak",
        "N",
        "peak |F_m| (the largest force magnitude on either flank; force_max is the signed maximum)",
        lambda f: f.f_pk,
    ),
    S("force_crest", "-", "crest factor of F_m, max |F_m - mean| / std (0 where std = 0)", _crest),
    S(
        "frac_drive",
        "-",
        "fraction of time in drive-flank contact (delta > b_m)",
        lambda f: f.n_drive / f.n,
    ),
    S(
        "frac_back",
        "-",
        "fraction of time in back-flank contact (-delta > b_m)",
        lambda f: f.n_back / f.n,
    ),
    S("frac_gap", "-", "fraction of time with neither flank in contact", lambda f: f.n_gap / f.n),
    S(
        "frac_interference",
        "-",
        "fraction of time with b_m < 0 (both flanks can touch)",
        lambda f: f.n_interf / f.n,
    ),
    S(
        "impacts_drive",
        "1/period",
        "drive-flank contact entries per mesh period",
        lambda f: f.imp_drive / f.periods,
    ),
    S(
        "impacts_back",
        "1/period",
        "back-flank contact entries per mesh period",
        lambda f: f.imp_back / f.periods,
    ),
    S(
        "omega_pinion_std",
        "rad/s",
        "std of the pinion's vibratory angular velocity",
        lambda f: f.std("w1"),
    ),
    S(
        "omega_pinion_p2p",
        "rad/s",
        "peak-to-peak of the pinion's vibratory angular velocity",
        lambda f: f.w1_max - f.w1_min,
    ),
    S(
        "omega_pinion_rel",
        "-",
        "omega_pinion_std / nominal pinion speed",
        lambda f: f.std("w1") / f.omega_pinion,
    ),
    S(
        "omega_gear_std",
        "rad/s",
        "std of the gear's vibratory angular velocity",
        lambda f: f.std("w2"),
    ),
    S(
        "omega_gear_p2p",
        "rad/s",
        "peak-to-peak of the gear's vibratory angular velocity",
        lambda f: f.w2_max - f.w2_min,
    ),
    S(
        "omega_gear_rel",
        "-",
        "omega_gear_std / nominal gear speed",
        lambda f: f.std("w2") / f.omega_gear,
    ),
    S(
        "accel_pinion_rms",
        "rad/s^2",
        "RMS of the pinion's vibratory angular acceleration",
        lambda f: f.rms("a1_sq"),
    ),
    S(
        "accel_pinion_peak",
        "rad/s^2",
        "peak |vibratory angular acceleration| of the pinion",
        lambda f: f.a1_pk,
    ),
    S(
        "accel_gear_rms",
        "rad/s^2",
        "RMS of the gear's vibratory angular acceleration",
        lambda f: f.rms("a2_sq"),
    ),
    S(
        "accel_gear_peak",
        "rad/s^2",
        "peak |vibratory angular acceleration| of the gear",
        lambda f: f.a2_pk,
    ),
    S("torque_gear_std", "N m", "std of the mesh torque on the driven gear", lambda f: f.std("t2")),
    S(
        "bearing_pinion_rms",
        "m",
        "RMS radial bearing displacement of the pinion",
        lambda f: f.rms("x1_sq"),
    ),
    S(
        "bearing_gear_rms",
        "m",
        "RMS radial bearing displacement of the gear",
        lambda f: f.rms("x2_sq"),
    ),
    S(
        "force_hf_rms",
        "N",
        "RMS of F_m above hf_cutoff_orders x mesh frequency (4th-order Butterworth high-pass)",
        lambda f: f.rms("hf_sq"),
    ),
    S(
        "force_hf_ratio",
        "-",
        "force_hf_rms / force_std (0 where force_std = 0)",
        lambda f: _ratio(f.rms("hf_sq"), f.std("f")),
    ),
    S(
        "force_hf_crest",
        "-",
        "burst measure: crest factor max |y| / sqrt(mean y^2) of the high-passed F_m y "
        "(0 where y = 0)",
        _hf_crest,
    ),
    S(
        "force_hf_kurtosis",
        "-",
        "burst measure: kurtosis mean(y^4) / mean(y^2)^2 of the high-passed F_m y "
        "(sine 1.5, Gaussian 3; 0 where y = 0)",
        _hf_kurtosis,
    ),
    S(
        "omega_gear_lf_rms",
        "rad/s",
        "low-frequency swing: RMS of the gear's vibratory angular velocity below "
        "lf_cutoff_orders x mesh frequency (4th-order Butterworth low-pass)",
        lambda f: f.rms("lf_sq"),
    ),
    S(
        "omega_gear_mb_rms",
        "rad/s",
        "mesh-band swing: RMS of the gear's vibratory angular velocity above lf_cutoff_orders x "
        "mesh frequency, sqrt(max(mean(w^2) - mean(w_lf^2), 0)) of w = omega_gear and its "
        "low-passed w_lf: the power-complementary Butterworth high-pass (|H_hp|^2 = 1 - "
        "|H_lp|^2), exact for a stationary signal over a long window",
        _mb_rms,
    ),
    S(
        "settling_time",
        "s",
        "time after the ramp (t = ramp_time) until the per-mesh-period envelope "
        "sqrt(2) x std of the gear's vibratory speed stays within settling_band x its steady "
        "level sqrt(2) omega_gear_std, through the end of the record (NaN: never settles, or "
        "startup_periods = 0)",
        windowed=False,
    ),
    S(
        "diverged",
        "bool",
        "state became non-finite or exceeded divergence_limit; stats are NaN",
        windowed=False,
    ),
    S(
        "poincare_period",
        "periods",
        "period of the mesh-period Poincare section (0: none found)",
        windowed=False,
    ),
    S(
        "poincare_distinct",
        "-",
        "distinct points among the last poincare_points strobe points",
        windowed=False,
    ),
    S("lle", "1/s", "largest Lyapunov exponent (NaN unless lyapunov = on)", windowed=False),
    S(
        "lle_per_period",
        "1/period",
        "largest Lyapunov exponent times the mesh period",
        windowed=False,
    ),
    S(
        "impact_class",
        "label",
        "NC, NI, SSI or DSI (Kahraman & Singh; NC: never in contact)",
        windowed=False,
    ),
    S(
        "regime",
        "label",
        "periodic-NC/NI/SSI/DSI, subharmonic, chaotic, aperiodic or diverged",
        windowed=False,
    ),
    S(
        "settled",
        "bool",
        "the motion had settled when recording began (settling = adaptive: a settling test "
        "passed, else regime = unsettled; settling = fixed: assumed, not tested)",
        windowed=False,
    ),
    S(
        "settle_periods",
        "periods",
        "mesh periods before the recorded window began (the warm-up this instance took)",
        windowed=False,
    ),
    S(
        "slow_tau",
        "s",
        "slowest decay time constant of the linearised in-contact model (the drive line; "
        "settling = adaptive records no earlier than settle_tau_multiple x it; NaN: fixed)",
        windowed=False,
    ),
    S(
        "reading_valid",
        "bool",
        "the inputs are a physically meaningful reading: the RMS of the roughness sum "
        "Z_1 + Z_2 is below the backlash b_0 (see reading_issue)",
        windowed=False,
    ),
    S(
        "reading_issue",
        "label",
        "reading notes ('' when none): wm_rms_exceeds_backlash (RMS of Z_1 + Z_2 over the "
        "flank >= b_0: invalid) and roughness_closes_backlash (b_m < 0 at a recorded step, "
        "frac_interference > 0: the backlash closes locally; kept, counted)",
        windowed=False,
    ),
)

#: The start-up window's columns: a copy of every windowed statistic, over the steps from
#: t = 0 through the ramp and startup_periods mesh periods after it (NaN where
#: startup_periods = 0).
STARTUP_TABLE: tuple[Statistic, ...] = tuple(
    S(STARTUP_COLUMN + s.name, s.unit, f"start-up window: {s.doc}", s.rule, windowed=False)
    for s in _BASE_TABLE
    if s.windowed and s.rule is not None
) + (
    S(
        "startup_settling_time",
        "s",
        "the same value as settling_time (it measures the passage from the start-up window to "
        "the steady level; listed under both prefixes)",
        windowed=False,
    ),
)
STATISTIC_TABLE: tuple[Statistic, ...] = _BASE_TABLE + STARTUP_TABLE
del S

#: Statistic name -> "[unit] meaning", in output order (the Parquet field metadata).
STATISTICS: dict[str, str] = {s.name: f"[{s.unit}] {s.doc}" for s in STATISTIC_TABLE}

#: Time-history channels (name, unit, meaning), in the order of the history array's last axis.
HISTORY: tuple[Signal, ...] = (
    Signal("t", "s", "time since the start of the run"),
    Signal("omega_pinion", "rad/s", "total angular velocity of the pinion"),
    Signal("omega_gear", "rad/s", "total angular velocity of the gear"),
    Signal("alpha_pinion", "rad/s^2", "total angular acceleration of the pinion"),
    Signal("alpha_gear", "rad/s^2", "total angular acceleration of the gear"),
    Signal("mesh_force", "N", "mesh force F_m"),
    Signal("torque_gear", "N m", "mesh torque on the driven gear"),
    Signal("dte", "m", "dynamic transmission error delta"),
    Signal("backlash", "m", "fractal backlash b_m"),
)
HISTORY_CHANNELS = tuple(c.name for c in HISTORY)


def initial_accumulators(n: int) -> np.ndarray:
    """Accumulator vectors [n, A] at the start of a run."""
    init = np.array([OP_INIT[a.op] for a in ACCUMULATORS])
    return np.tile(init, (n, 1))


def finalize(
    acc: np.ndarray,
    diverged: np.ndarray,
    *,
    steps_per_period: np.ndarray,
    omega_pinion: np.ndarray,
    omega_gear: np.ndarray,
    envelope: np.ndarray | None = None,
    mesh_period: np.ndarray | None = None,
    ramp_time: np.ndarray | None = None,
    settling_band: np.ndarray | None = None,
    record_end: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Statistics with a rule (see :data:`STATISTIC_TABLE`) from the final accumulators
    [N, A]; NaN for diverged instances, plus the ``diverged`` flag. The start-up columns are
    NaN where the start-up window is empty (``startup_periods = 0``); ``settling_time`` is
    computed from the per-period ``envelope`` [N, P] (:func:`settling_time`; ``record_end``:
    each instance's number of periods through the end of its record, where they differ) where
    given, else NaN."""
    kw = dict(steps_per_period=steps_per_period, omega_pinion=omega_pinion, omega_gear=omega_gear)
    windows = ((Finals(acc, **kw), _BASE_TABLE), (Finals(acc, **kw, prefix=STARTUP_PREFIX), ()))
    diverged = np.asarray(diverged) != 0
    out = {}
    with np.errstate(invalid="ignore", divide="ignore"):
        for f, table in windows:
            for stat in table or STARTUP_TABLE:
                if stat.rule is not None:
                    value = np.array(stat.rule(f), dtype=float)
                    value[diverged | (f.n == 0)] = np.nan
                    out[stat.name] = value
            if table:
                level = np.sqrt(2.0) * out["omega_gear_std"]
                if envelope is None:
                    out["settling_time"] = np.full(len(diverged), np.nan)
                else:
                    out["settling_time"] = settling_time(
                        envelope, level, settling_band, mesh_period, ramp_time, record_end
                    )
                out["settling_time"][diverged] = np.nan
                out["startup_settling_time"] = out["settling_time"].copy()
    out["diverged"] = diverged
    return {s.name: out[s.name] for s in STATISTIC_TABLE if s.name in out}


def settling_time(
    envelope: np.ndarray,
    level: np.ndarray,
    band: np.ndarray,
    mesh_period: np.ndarray,
    ramp_time: np.ndarray,
    record_end: np.ndarray | None = None,
) -> np.ndarray:
    """Settling time [s] of N instances from the per-mesh-period envelopes ``envelope`` [N, P]
    (period j spans [j T, (j + 1) T), T = ``mesh_period``; NaN where not written).

    A period *violates* the band where |E_j - S| > band S (S = ``level``, the steady
    window's sqrt(2) omega_gear_std) or E_j is NaN; only periods that end after the ramp
    (t > ``ramp_time``) and before the end of the instance's record (``record_end`` periods;
    default P) count. The settling time is the end of the last violating period minus
    ``ramp_time`` (at least 0; 0 when none violates), NaN when the last period of the record
    violates (never settled) or S is not finite."""
    env = np.asarray(envelope, dtype=float)
    n, p = env.shape
    end = np.full(n, p) if record_end is None else np.minimum(np.asarray(record_end), p)
    level = np.asarray(level, dtype=float)[:, None]
    band = np.asarray(band, dtype=float)[:, None]
    t_mesh = np.asarray(mesh_period, dtype=float)[:, None]
    t_r = np.asarray(ramp_time, dtype=float)[:, None]
    t_end = (np.arange(p)[None, :] + 1.0) * t_mesh
    with np.errstate(invalid="ignore"):
        inside = np.abs(env - level) <= band * level
    bad = (t_end > t_r * (1.0 + 1e-12)) & ~inside & (np.arange(p)[None, :] < end[:, None])
    last = np.where(bad.any(axis=1), p - 1 - np.argmax(bad[:, ::-1], axis=1), -1)
    t_last = (last + 1.0) * t_mesh[:, 0]
    out = np.where(last < 0, 0.0, np.maximum(t_last - t_r[:, 0], 0.0))
    out[(last == end - 1) | ~np.isfinite(level[:, 0])] = np.nan
    return out


def lle_per_period(acc: np.ndarray, lyapunov: np.ndarray) -> np.ndarray:
    """Largest Lyapunov exponent per mesh period (NaN where ``lyapunov`` is off)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = acc[:, ACC_INDEX["lle_sum"]] / acc[:, ACC_INDEX["lle_periods"]]
    return np.where(lyapunov, ratio, np.nan)
