"""The one table of per-instance outputs: signals the kernel observes, the streaming
accumulators over them, the statistics finalised from those, and the time-history channels.
Pure Python / NumPy, no I/O.

Everything else derives from these tables: the kernel's ``State`` (one float64 vector
``acc`` of :data:`ACCUMULATORS`, updated by code generated from the table in
:mod:`gearsweep.kernels.observers`), :func:`finalize`, the Parquet field metadata (units and
descriptions, :data:`STATISTICS`), ``docs/schema.md`` (checked by a test) and the NumPy and
Numba baselines of ``bench/``.

Adding a statistic is one :class:`Statistic` entry; where it needs a new running quantity,
one :class:`Accumulator` entry too (and, for a new observed quantity, one :class:`Signal`
with its line in ``observers.step_signals``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Signal:
    """A quantity the kernel observes once per recorded step (or once per mesh period)."""

    name: str
    unit: str
    doc: str


@dataclass(frozen=True)
class Accumulator:
    """A running float64 quantity: ``op`` applied to ``signal`` at every observation.

    Ops: ``sum`` (a + x), ``sq`` (a + x x), ``min``, ``max``, ``peak`` (max(a, |x|)).
    ``when`` is ``step`` (every recorded step) or ``period`` (every recorded mesh period,
    at the tangent-vector renormalisation)."""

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


#: Initial value of an accumulator per op.
OP_INIT = {"sum": 0.0, "sq": 0.0, "min": np.inf, "max": -np.inf, "peak": 0.0}

#: Observed once per recorded step, in the order of the kernel's signal vector.
STEP_SIGNALS: tuple[Signal, ...] = (
    Signal("one", "-", "1 (counts recorded steps)"),
    Signal("dte", "m", "dynamic transmission error delta"),
    Signal("force", "N", "mesh force F_m"),
    Signal("in_drive", "-", "1 while the drive flank is in contact (delta > b_m)"),
    Signal("in_back", "-", "1 while the back flank is in contact (-delta > b_m)"),
    Signal("in_gap", "-", "1 while neither flank is in contact"),
    Signal("interference", "-", "1 while b_m < 0"),
    Signal("enter_drive", "-", "1 at a step where drive-flank contact begins"),
    Signal("enter_back", "-", "1 at a step where back-flank contact begins"),
    Signal("omega_pinion", "rad/s", "vibratory angular velocity of the pinion"),
    Signal("omega_gear", "rad/s", "vibratory angular velocity of the gear"),
    Signal("alpha_pinion", "rad/s^2", "vibratory angular acceleration of the pinion"),
    Signal("alpha_gear", "rad/s^2", "vibratory angular acceleration of the gear"),
    Signal("torque_gear", "N m", "mesh torque on the driven gear"),
    Signal("radial2_pinion", "m^2", "squared radial bearing displacement of the pinion"),
    Signal("radial2_gear", "m^2", "squared radial bearing displacement of the gear"),
    Signal("force_hf", "N", "mesh force after the 4th-order Butterworth high-pass"),
)

#: Observed once per recorded mesh period (Benettin renormalisation, ``lyapunov = on``).
PERIOD_SIGNALS: tuple[Signal, ...] = (
    Signal("one", "-", "1 (counts renormalisations)"),
    Signal("log_growth", "-", "log of the tangent-vector growth over one mesh period"),
)


def _acc(signal: str, **ops: str) -> tuple[Accumulator, ...]:
    return tuple(Accumulator(name, signal, op) for name, op in ops.items())


ACCUMULATORS: tuple[Accumulator, ...] = (
    Accumulator("n_rec", "one", "sum"),
    *_acc("dte", d_sum="sum", d_sq="sq", d_min="min", d_max="max"),
    *_acc("force", f_sum="sum", f_sq="sq", f_min="min", f_max="max"),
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
    Accumulator("hf_sq", "force_hf", "sq"),
    Accumulator("lle_sum", "log_growth", "sum", when="period"),
    Accumulator("lle_periods", "one", "sum", when="period"),
)

ACC_INDEX = {a.name: k for k, a in enumerate(ACCUMULATORS)}


class Finals:
    """Read access to the final accumulators of N instances for the statistic rules:
    ``f.d_sum`` is an accumulator array; ``f.n`` the recorded steps; ``f.periods`` the
    recorded mesh periods; ``f.omega_pinion`` / ``f.omega_gear`` the nominal speeds [rad/s];
    ``f.mean(x)`` / ``f.std(x)`` from the ``<x>_sum`` / ``<x>_sq`` pair."""

    def __init__(self, acc: np.ndarray, *, steps_per_period, omega_pinion, omega_gear):
        self._acc = acc
        self.n = acc[:, ACC_INDEX["n_rec"]]
        self.periods = self.n / steps_per_period
        self.omega_pinion = omega_pinion
        self.omega_gear = omega_gear

    def __getattr__(self, name: str) -> np.ndarray:
        if name.startswith("_") or name not in ACC_INDEX:
            raise AttributeError(name)
        return self._acc[:, ACC_INDEX[name]]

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


S = Statistic
STATISTIC_TABLE: tuple[Statistic, ...] = (
    S("dte_mean", "m", "mean dynamic transmission error delta", lambda f: f.mean("d")),
    S("dte_rms", "m", "RMS of delta, sqrt(mean(delta^2))", lambda f: f.rms("d_sq")),
    S("dte_min", "m", "minimum of delta", lambda f: f.d_min),
    S("dte_max", "m", "maximum of delta", lambda f: f.d_max),
    S("force_mean", "N", "mean mesh force F_m", lambda f: f.mean("f")),
    S("force_std", "N", "standard deviation of F_m", lambda f: f.std("f")),
    S("force_min", "N", "minimum of F_m", lambda f: f.f_min),
    S("force_max", "N", "maximum of F_m", lambda f: f.f_max),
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
    S("diverged", "bool", "state became non-finite or exceeded divergence_limit; stats are NaN"),
    S("poincare_period", "periods", "period of the mesh-period Poincare section (0: none found)"),
    S("poincare_distinct", "-", "distinct points among the last poincare_points strobe points"),
    S("lle", "1/s", "largest Lyapunov exponent (NaN unless lyapunov = on)"),
    S("lle_per_period", "1/period", "largest Lyapunov exponent times the mesh period"),
    S("impact_class", "label", "NC, NI, SSI or DSI (Kahraman & Singh; NC: never in contact)"),
    S("regime", "label", "periodic-NC/NI/SSI/DSI, subharmonic, chaotic, aperiodic or diverged"),
)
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
) -> dict[str, np.ndarray]:
    """Statistics with a rule (see :data:`STATISTIC_TABLE`) from the final accumulators
    [N, A]; NaN for diverged instances, plus the ``diverged`` flag."""
    f = Finals(
        acc, steps_per_period=steps_per_period, omega_pinion=omega_pinion, omega_gear=omega_gear
    )
    diverged = np.asarray(diverged) != 0
    out = {}
    with np.errstate(invalid="ignore", divide="ignore"):
        for stat in STATISTIC_TABLE:
            if stat.rule is not None:
                value = np.array(stat.rule(f), dtype=float)
                value[diverged] = np.nan
                out[stat.name] = value
    out["diverged"] = diverged
    return out


def lle_per_period(acc: np.ndarray, lyapunov: np.ndarray) -> np.ndarray:
    """Largest Lyapunov exponent per mesh period (NaN where ``lyapunov`` is off)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = acc[:, ACC_INDEX["lle_sum"]] / acc[:, ACC_INDEX["lle_periods"]]
    return np.where(lyapunov, ratio, np.nan)
