"""The config vocabulary: every model key with its default, unit, allowed range and meaning,
and the validation that turns user settings into per-instance columns.

Per-gear keys (``per_gear=True``) may be set as ``KEY`` (both gears) or ``KEY_pinion`` /
``KEY_gear`` (one gear; it wins over ``KEY``). Float keys that accept ``auto`` store it as NaN.
"""

from __future__ import annotations

import decimal
import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from gearsweep.errors import InputError

GEARS = ("pinion", "gear")


@dataclass(frozen=True)
class Key:
    """One config key: ``kind`` is ``float``, ``int`` or ``choice``."""

    name: str
    default: object
    unit: str
    doc: str
    kind: str = "float"
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    per_gear: bool = False
    auto: bool = False
    section: str = ""

    def range_text(self) -> str:
        """Human-readable allowed range, e.g. ``1 < D < 2``."""
        if self.kind == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)

        def num(v: float) -> str:  # integer bounds exactly (2**62, not 4.61169e+18)
            return str(int(v)) if self.kind == "int" else f"{v:g}"

        parts = []
        if self.lo > -math.inf:
            parts.append(f"{num(self.lo)} {'<' if self.lo_open else '<='} ")
        parts.append(self.name)
        if self.hi < math.inf:
            parts.append(f" {'<' if self.hi_open else '<='} {num(self.hi)}")
        text = "".join(parts)
        if self.kind == "int":
            text += " (integer)"
        return text + (" or 'auto'" if self.auto else "")


def _k(name, default, unit, doc, **kw) -> Key:
    return Key(name, default, unit, doc, **kw)


_TWO_PI = 2.0 * math.pi
KEYS: dict[str, Key] = {
    k.name: k
    for k in (
        # operating point
        _k("speed_rph", 12000.0, "r/h", "input (pinion) speed", lo=0, lo_open=True, hi=1e6),
        _k("load", 0.0, "N", "transmitted tangential force at the base circle", lo=0, hi=1e6),
        _k("ramp_time", 0.0, "s", "start-up ramp length t_r (0: steady speed)", lo=0, hi=100),
        # geometry
        _k("teeth", 88, "-", "number of teeth", kind="int", lo=8, hi=500, per_gear=True),
        _k("normal_module", 3.5e-3, "m", "normal module", lo=0, lo_open=True, hi=0.1),
        _k("pressure_angle_deg", 15.0, "deg", "normal pressure angle", lo=5, hi=35),
        _k("helix_angle_deg", 18.0, "deg", "helix angle at the pitch circle", lo=0, hi=45),
        _k("face_width", 50e-3, "m", "face width", lo=0, lo_open=True, hi=2),
        _k("profile_shift", 0.0, "-", "profile shift coefficient", lo=-1, hi=1, per_gear=True),
        # inertia and bearings
        _k("mass", 25.0, "kg", "mass", lo=0, lo_open=True, hi=1e15, per_gear=True),
        _k(
            "inertia",
            0.4,
            "kg m^2",
            "polar moment of inertia",
            lo=0,
            lo_open=True,
            hi=1e6,
            per_gear=True,
        ),
        _k(
            "bearing_stiffness",
            6e8,
            "N/m",
            "bearing stiffness k_x = k_y",
            lo=0,
            lo_open=True,
            hi=1e13,
            per_gear=True,
        ),
        _k(
            "bearing_damping",
            2.8e4,
            "N s/m",
            "bearing damping c_x = c_y",
            lo=0,
            hi=1e9,
            per_gear=True,
        ),
        # mesh
        _k(
            "mesh_stiffness",
            "auto",
            "N/m",
            "mean mesh stiffness k (auto: ISO 6336-1 method B)",
            lo=0,
            lo_open=True,
            hi=1e13,
            auto=True,
        ),
        _k(
            "stiffness_variation",
            "auto",
            "-",
            "first-harmonic relative mesh-stiffness variation kappa_1 (auto: contact length)",
            lo=0,
            hi=1,
            hi_open=True,
            auto=True,
        ),
        _k(
            "stiffness_phase",
            "auto",
            "rad",
            "phase of the stiffness harmonic (auto: contact length)",
            lo=-_TWO_PI,
            hi=_TWO_PI,
            auto=True,
        ),
        _k("mesh_damping", 2.5e3, "N s/m", "mesh damping c_m", lo=0, hi=1e9),
        _k(
            "mesh_damping_mode",
            "always",
            "-",
            "c_m acts always (seed) or only in contact",
            kind="choice",
            choices=("always", "contact"),
        ),
        _k("te_amplitude", 2e-6, "m", "static transmission error amplitude e_1", lo=0, hi=1e-3),
        _k(
            "te_phase",
            0.0,
            "rad",
            "phase of the static transmission error",
            lo=-_TWO_PI,
            hi=_TWO_PI,
        ),
        # fractal backlash
        _k(
            "backlash",
            5e-6,
            "m",
            "nominal backlash b_0 (half-width of the dead zone)",
            lo=0,
            hi=1e-3,
        ),
        _k(
            "D",
            1.5,
            "-",
            "W-M fractal dimension",
            lo=1,
            hi=2,
            lo_open=True,
            hi_open=True,
            per_gear=True,
        ),
        _k(
            "G",
            1e-9,
            "m",
            "W-M roughness parameter (seed and mb conventions)",
            lo=0,
            lo_open=True,
            hi=1,
            per_gear=True,
        ),
        _k("gamma", 1.5, "-", "W-M scaling constant", lo=1, lo_open=True, hi=10),
        _k("n_min", 0, "-", "lowest W-M frequency index", kind="int", lo=-50, hi=100),
        _k("n_max", 10, "-", "highest W-M frequency index", kind="int", lo=-50, hi=100),
        _k(
            "sample_length",
            "auto",
            "m",
            "W-M sample length L (auto: transverse base pitch)",
            lo=0,
            lo_open=True,
            hi=1,
            auto=True,
        ),
        _k(
            "roughness_rms",
            0.5e-6,
            "m",
            "RMS roughness R_q per flank (rms convention)",
            lo=0,
            hi=1e-4,
            per_gear=True,
        ),
        _k(
            "wm_amplitude",
            "rms",
            "-",
            "W-M amplitude convention",
            kind="choice",
            choices=("seed", "mb", "rms"),
        ),
        _k(
            "backlash_model",
            "wm",
            "-",
            "backlash reading: b_0 minus the W-M roughness sum (wm) or a constant b_0 per D "
            "from the seed paper's table, no W-M term (D = 1.1 ... 1.9): its backlash in um as "
            "b_0 (seed_table), half of it, the table's value read as the total backlash "
            "(seed_table_total), or half the total backlash its centre distances imply "
            "(seed_table_centre)",
            kind="choice",
            choices=("wm", "seed_table", "seed_table_total", "seed_table_centre"),
        ),
        _k(
            "wm_coordinate",
            "wrapped",
            "-",
            "W-M flank coordinate: f = (R1 Phi1 / L) mod 1, wraps once per sample length "
            "(wrapped), or f = R1 Phi1 / (L n_wrap) without a wrap within the run (continuous)",
            kind="choice",
            choices=("wrapped", "continuous"),
        ),
        _k(
            "wm_phases",
            "zero",
            "-",
            "W-M phases all zero or random per instance, gear and n",
            kind="choice",
            choices=("zero", "random"),
        ),
        _k("seed", 0, "-", "random seed of the W-M phases", kind="int", lo=0, hi=2**62),
        _k(
            "rng_key",
            -1,
            "-",
            "id that keys the random W-M phases and initial state with the seed: -1 the "
            "instance id; a study's pairing = 'replicate' sets the replicate number, so "
            "replicate r has the same draws in every grid cell (common random numbers)",
            kind="int",
            lo=-1,
            hi=2**62,
        ),
        # contact law
        _k("contact", "linear", "-", "contact law", kind="choice", choices=("linear", "hertz")),
        _k(
            "hertz_stiffness",
            "auto",
            "N/m^e",
            "Hertz constant K (auto: (4/3) E* sqrt(R*))",
            lo=0,
            lo_open=True,
            hi=1e15,
            auto=True,
        ),
        _k("hertz_exponent", 1.5, "-", "Hertz force exponent e", lo=1, hi=3),
        _k("hertz_cmax", 2.5e3, "N s/m", "impact damping C_max at full penetration", lo=0, hi=1e9),
        _k(
            "hertz_dmax",
            1e-6,
            "m",
            "penetration d_max for full impact damping",
            lo=0,
            lo_open=True,
            hi=1e-3,
        ),
        _k(
            "youngs_modulus",
            206e9,
            "Pa",
            "Young's modulus",
            lo=0,
            lo_open=True,
            hi=1e13,
            per_gear=True,
        ),
        _k("poisson_ratio", 0.3, "-", "Poisson's ratio", lo=0, hi=0.5, hi_open=True, per_gear=True),
        # friction and drive line
        _k("mu", 0.0, "-", "tooth friction coefficient", lo=0, hi=1),
        _k(
            "drive_stiffness",
            0.0,
            "N m/rad",
            "motor coupling stiffness k_in on the pinion",
            lo=0,
            hi=1e12,
        ),
        _k(
            "drive_damping",
            0.0,
            "N m s/rad",
            "motor coupling damping c_in on the pinion",
            lo=0,
            hi=1e9,
        ),
        # integration and outputs
        _k(
            "dt",
            "auto",
            "s",
            "time step (rounded to a whole number of steps per mesh period)",
            lo=0,
            lo_open=True,
            hi=1e-2,
            auto=True,
        ),
        _k(
            "warmup_periods",
            100,
            "-",
            "mesh periods discarded before recording",
            kind="int",
            lo=0,
            hi=10_000_000,
        ),
        _k("record_periods", 50, "-", "mesh periods recorded", kind="int", lo=1, hi=10_000_000),
        _k(
            "settling",
            "fixed",
            "-",
            "warm-up rule: fixed (warmup_periods, then record) or adaptive (warmup_periods is "
            "the minimum; recording starts once the instance has settled, docs/model.md)",
            kind="choice",
            choices=("fixed", "adaptive"),
        ),
        _k(
            "max_warmup_periods",
            1000,
            "-",
            "adaptive settling: most mesh periods before recording; an instance not settled by "
            "then is recorded and labelled unsettled",
            kind="int",
            lo=1,
            hi=10_000_000,
        ),
        _k(
            "settle_block_periods",
            40,
            "-",
            "adaptive settling: mesh periods per settling test block (>= poincare_points)",
            kind="int",
            lo=4,
            hi=100_000,
        ),
        _k(
            "settle_tau_multiple",
            5.0,
            "-",
            "adaptive settling: recording never starts before this many slowest-mode time "
            "constants of the linearised model (the drive line)",
            lo=0,
            hi=1000,
        ),
        _k(
            "wm_evaluation",
            "phasor",
            "-",
            "harmonics by phasor rotation (steady speed, L = "
            "p_bt; exact re-anchoring every mesh period) or direct cosines",
            kind="choice",
            choices=("phasor", "direct"),
        ),
        _k(
            "impact_substeps",
            8,
            "-",
            "RK4 substeps for a step in which a flank opens or closes (1: plain RK4)",
            kind="int",
            lo=1,
            hi=64,
        ),
        _k(
            "lyapunov",
            "off",
            "-",
            "largest Lyapunov exponent (tangent equations, Benettin)",
            kind="choice",
            choices=("off", "on"),
        ),
        _k(
            "poincare_points",
            32,
            "-",
            "Poincare strobe points kept per instance (last K mesh periods)",
            kind="int",
            lo=4,
            hi=256,
        ),
        _k(
            "poincare_tol",
            1e-3,
            "-",
            "relative tolerance of the period detection",
            lo=0,
            lo_open=True,
            hi=0.5,
        ),
        _k(
            "precision",
            "float64",
            "-",
            "floating-point precision of the state",
            kind="choice",
            choices=("float32", "float64"),
        ),
        _k(
            "kernel_variant",
            "auto",
            "-",
            "CPU kernel: K instances per thread in SIMD lanes or one per thread (same results; "
            "auto: lanes on the CPU where they cover the model, scalar on CUDA)",
            kind="choice",
            choices=("auto", "scalar", "lanes"),
        ),
        _k(
            "hf_cutoff_orders",
            5.0,
            "mesh orders",
            "high-pass cutoff of the force_hf measure",
            lo=0,
            lo_open=True,
            hi=30,
        ),
        _k(
            "lf_cutoff_orders",
            0.5,
            "mesh orders",
            "low-pass cutoff of the omega_gear_lf_rms measure",
            lo=0,
            lo_open=True,
            hi=30,
        ),
        _k(
            "startup_periods",
            0,
            "-",
            "mesh periods after the ramp in the start-up window (the startup_* columns and "
            "settling_time; 0: no start-up window)",
            kind="int",
            lo=0,
            hi=10_000_000,
        ),
        _k(
            "settling_band",
            0.1,
            "-",
            "relative band about the steady level of the settling_time envelope",
            lo=0,
            lo_open=True,
            hi=10,
        ),
        _k(
            "divergence_limit",
            1e-3,
            "m",
            "|delta| or bearing displacement that counts as divergence",
            lo=0,
            lo_open=True,
            hi=1,
        ),
        # initial state (multistability)
        _k(
            "initial",
            "equilibrium",
            "-",
            "initial state: the static equilibrium, a uniform random (delta_0, delta_dot_0) per "
            "instance within the initial_*_range keys, or the initial_dte / initial_dte_rate keys",
            kind="choice",
            choices=("equilibrium", "random", "set"),
        ),
        _k(
            "initial_dte",
            0.0,
            "b_0",
            "initial delta_0 / b_0 with initial = 'set' (b_0 = 1 um where backlash = 0)",
            lo=-1e3,
            hi=1e3,
        ),
        _k(
            "initial_dte_rate",
            0.0,
            "b_0 w_m",
            "initial delta_dot_0 / (b_0 w_m) with initial = 'set' (w_m: mesh angular frequency)",
            lo=-1e3,
            hi=1e3,
        ),
        _k(
            "initial_dte_range",
            3.0,
            "b_0",
            "initial = 'random': delta_0 / b_0 uniform in [-range, range]",
            lo=0,
            hi=1e3,
        ),
        _k(
            "initial_rate_range",
            1.0,
            "b_0 w_m",
            "initial = 'random': delta_dot_0 / (b_0 w_m) uniform in [-range, range]",
            lo=0,
            hi=1e3,
        ),
        _k(
            "loa_angle_deg",
            "auto",
            "deg",
            "line-of-action angle psi in delta and the force "
            "projections (auto: operating transverse pressure angle)",
            lo=0,
            hi=60,
            auto=True,
        ),
        _k(
            "force_helix_angle_deg",
            "auto",
            "deg",
            "helix angle beta of the force projections (auto: base helix angle)",
            lo=0,
            hi=60,
            auto=True,
        ),
    )
}

#: The sections of ``gearsweep keys``, in order, and the keys of each (every key is in one).
#: The keys of adaptive settling (docs/model.md section 8), in the order they are documented.
SETTLING_KEYS = ("settling", "max_warmup_periods", "settle_block_periods", "settle_tau_multiple")
SECTIONS: dict[str, tuple[str, ...]] = {
    "gear geometry": (
        "teeth",
        "normal_module",
        "pressure_angle_deg",
        "helix_angle_deg",
        "face_width",
        "profile_shift",
        "mass",
        "inertia",
        "bearing_stiffness",
        "bearing_damping",
        "loa_angle_deg",
        "force_helix_angle_deg",
    ),
    "mesh": (
        "mesh_stiffness",
        "stiffness_variation",
        "stiffness_phase",
        "mesh_damping",
        "mesh_damping_mode",
        "te_amplitude",
        "te_phase",
    ),
    "backlash/W-M": (
        "backlash",
        "D",
        "G",
        "gamma",
        "n_min",
        "n_max",
        "sample_length",
        "roughness_rms",
        "wm_amplitude",
        "backlash_model",
        "wm_coordinate",
        "wm_phases",
        "seed",
        "rng_key",
    ),
    "contact": (
        "contact",
        "hertz_stiffness",
        "hertz_exponent",
        "hertz_cmax",
        "hertz_dmax",
        "youngs_modulus",
        "poisson_ratio",
        "mu",
    ),
    "drive": ("speed_rph", "load", "ramp_time", "drive_stiffness", "drive_damping"),
    "integration": (
        "dt",
        "warmup_periods",
        "record_periods",
        *SETTLING_KEYS,
        "wm_evaluation",
        "impact_substeps",
        "precision",
        "kernel_variant",
        "divergence_limit",
        "startup_periods",
    ),
    "outputs": (
        "lyapunov",
        "poincare_points",
        "poincare_tol",
        "hf_cutoff_orders",
        "lf_cutoff_orders",
        "settling_band",
    ),
    "initial state": (
        "initial",
        "initial_dte",
        "initial_dte_rate",
        "initial_dte_range",
        "initial_rate_range",
    ),
}
KEYS = {
    name: replace(key, section=next((s for s, ks in SECTIONS.items() if name in ks), "other"))
    for name, key in KEYS.items()
}

#: Keys that must take one value for a whole ensemble (they select the compiled kernel).
ENSEMBLE_KEYS = ("precision", "poincare_points", "kernel_variant", "settle_block_periods")
#: Keys a study record leaves out while they hold their default (so a study written before
#: they existed keeps its hash, and means what it meant).
OMITTED_AT_DEFAULT = (*SETTLING_KEYS, "rng_key")


def column_names() -> list[str]:
    """Canonical per-instance column names (per-gear keys split)."""
    out = []
    for key in KEYS.values():
        out.extend([f"{key.name}_{g}" for g in GEARS] if key.per_gear else [key.name])
    return out


def lookup(name: str) -> tuple[Key, tuple[str, ...]]:
    """Key for a user-typed name and the canonical columns it sets (``D_gear`` -> ``D``,
    ``("D_gear",)``); raises :class:`InputError` for an unknown name, with a did-you-mean."""
    if name in KEYS:
        key = KEYS[name]
        return key, tuple(column_names_of(key))
    base, _, gear = name.rpartition("_")
    if gear in GEARS and base in KEYS and KEYS[base].per_gear:
        return KEYS[base], (name,)
    hint = difflib.get_close_matches(name, list(KEYS) + column_names(), n=1, cutoff=0.5)
    extra = f" (did you mean '{hint[0]}'?)" if hint else ""
    raise InputError(f"unknown key '{name}'{extra}; `gearsweep keys` lists the keys")


def column_names_of(key: Key) -> list[str]:
    """Canonical columns that a key sets."""
    return [f"{key.name}_{g}" for g in GEARS] if key.per_gear else [key.name]


#: Largest value an integer key's column (int64) holds.
INT64_MAX = 2**63 - 1


def _shown(value: object) -> str:
    """``repr(value)``, a long literal cut (a 400-digit number stays one readable line)."""
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:24]}... ({len(text)} characters)"


def _out_of_range(key: Key, name: str, value: object) -> InputError:
    return InputError(f"key '{name}' = {_shown(value)} is out of range: allowed {key.range_text()}")


def _exact_number(key: Key, name: str, text: str) -> decimal.Decimal | float:
    """A number typed as text, exactly (``Decimal`` for an integer key: no float round trip,
    so ``9007199254740993`` stays itself)."""
    what = "an integer" if key.kind == "int" else "a number"
    try:
        if key.kind == "float":
            return float(text)
        return decimal.Decimal(text)
    except (ValueError, decimal.InvalidOperation):
        raise InputError(
            f"key '{name}' = {_shown(text)} is not {what}: allowed {key.range_text()}"
        ) from None


def _parse_int(key: Key, name: str, value: object, shown: object) -> int:
    """An integer key's value, exactly: an int, an integral float or a Decimal; infinite,
    NaN, fractional and too large values are refused with the key and its range."""
    if isinstance(value, float | np.floating | decimal.Decimal):
        exact = isinstance(value, decimal.Decimal)
        if not (value.is_finite() if exact else math.isfinite(value)):
            raise _out_of_range(key, name, shown)
        # compare before converting: a 400-digit or 1e999999999 literal never becomes an int
        if not -INT64_MAX - 1 <= value <= INT64_MAX:
            raise _out_of_range(key, name, shown)
        if value != int(value):
            raise InputError(
                f"key '{name}' = {_shown(shown)} is not an integer: {key.range_text()}"
            )
    value = int(value)
    low_bad = value < key.lo or (key.lo_open and value == key.lo)
    high_bad = value > key.hi or (key.hi_open and value == key.hi)
    if low_bad or high_bad or not -INT64_MAX - 1 <= value <= INT64_MAX:
        raise _out_of_range(key, name, value)
    return value


def _parse_scalar(key: Key, name: str, value: object) -> object:
    if isinstance(value, np.ndarray) and value.ndim == 0:  # np.array(1.5) is the number 1.5
        value = value.item()
    if key.kind == "choice":
        if not isinstance(value, str) or value not in key.choices:
            raise InputError(f"key '{name}' = {value!r} is not allowed: {key.range_text()}")
        return value
    shown = value
    if isinstance(value, str):
        text = value.strip()
        if key.auto and text.lower() == "auto":
            return math.nan
        shown = text
        value = _exact_number(key, name, text)
    number = (int, float, np.integer, np.floating, decimal.Decimal)
    if isinstance(value, bool | np.bool_) or not isinstance(value, number):
        raise InputError(
            f"key '{name}' = {_shown(value)} is not a number: allowed {key.range_text()}"
        )
    if key.kind == "int":
        return _parse_int(key, name, value, shown)
    try:
        v = float(value)
    except OverflowError:  # an int beyond any float
        raise _out_of_range(key, name, shown) from None
    low_bad = v < key.lo or (key.lo_open and v == key.lo)
    high_bad = v > key.hi or (key.hi_open and v == key.hi)
    if not math.isfinite(v) or low_bad or high_bad:
        raise _out_of_range(key, name, v if isinstance(shown, str) else shown)
    return v


def _column(key: Key, name: str, value: object, n: int) -> np.ndarray:
    dtype = {"choice": object, "int": np.int64, "float": np.float64}[key.kind]
    if isinstance(value, (str, bytes)) or np.ndim(value) == 0:  # one value for all: parse once
        return np.full(n, _parse_scalar(key, name, value), dtype=dtype)
    try:
        values = np.asarray(value, dtype=object)
    except ValueError:  # ragged nesting
        raise InputError(f"key '{name}' is not a flat list of values for {n} instances") from None
    if values.shape != (n,):
        raise InputError(f"key '{name}' has {values.size} values for {n} instances")
    parsed = []
    for i, v in enumerate(values):
        try:
            parsed.append(_parse_scalar(key, name, v))
        except InputError as err:
            raise InputError(f"{err} (instance {i})" if n > 1 else str(err)) from None
    return np.asarray(parsed, dtype=dtype)


def resolve(settings: Mapping[str, object], n: int = 1) -> dict[str, np.ndarray]:
    """Validate ``settings`` (scalars or length-``n`` sequences) into canonical columns.

    Unset keys take their defaults; whole-key settings are applied before per-gear ones.
    Raises :class:`InputError` with the key, the value and the allowed range.
    """
    if not isinstance(settings, Mapping):
        raise InputError(
            f"settings must be a mapping of key -> value (e.g. {{'D': 1.3}}), not "
            f"{type(settings).__name__}"
        )
    _check_n(n)
    for name in settings:
        if not isinstance(name, str):
            raise InputError(f"key {name!r} is not a string: `gearsweep keys` lists the keys")
    cols: dict[str, np.ndarray] = {}
    for key in KEYS.values():
        for col in column_names_of(key):
            cols[col] = _column(key, col, key.default, n)
    ordered = sorted(settings.items(), key=lambda kv: kv[0] not in KEYS)
    for name, value in ordered:
        key, targets = lookup(name)
        col = _column(key, name, value, n)
        for target in targets:
            cols[target] = col
    _check_together(cols)
    return cols


#: Most instances one :func:`resolve` or ``run_ensemble`` call takes: memory grows with it
#: (``resolve`` holds 80 columns, 640 B per instance, and peaks near 1.4 kB per instance, so
#: about 3 GB here; 2**24 would need about 23 GB). 16 parts of ``plan.MAX_PART_ROWS``; a study of
#: any size runs in parts.
MAX_INSTANCES = 2**21


def _check_n(n: object) -> None:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise InputError(f"n = {n!r} is not an integer: allowed 1 <= n <= {MAX_INSTANCES}")
    if not 1 <= n <= MAX_INSTANCES:
        raise InputError(
            f"n = {n} instances: allowed 1 <= n <= {MAX_INSTANCES} per call (about 1.4 kB of "
            "memory each; run a bigger ensemble as a study, which works in parts)"
        )


def _check_together(cols: dict[str, np.ndarray]) -> None:
    """Checks across keys: one value per run for the ensemble keys, the W-M index span."""
    for name in ENSEMBLE_KEYS:
        if len(set(cols[name])) > 1:
            raise InputError(f"key '{name}' must take one value for all instances of a run")
    adaptive = cols["settling"] == "adaptive"
    for name, floor, why in (
        ("max_warmup_periods", "warmup_periods", "the minimum warm-up"),
        (
            "settle_block_periods",
            "poincare_points",
            "a block holds the strobe points its periodic test reads",
        ),
    ):
        bad = adaptive & (cols[name] < cols[floor])
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(
                f"key '{name}' = {cols[name][i]} with settling = 'adaptive': allowed >= "
                f"{floor} = {cols[floor][i]} ({why})"
            )
    span = cols["n_max"] - cols["n_min"]
    if (span < 0).any() or (span > 63).any():
        i = int(np.flatnonzero((span < 0) | (span > 63))[0])
        raise InputError(
            f"keys n_min = {cols['n_min'][i]}, n_max = {cols['n_max'][i]}: allowed "
            f"n_min <= n_max <= n_min + 63"
        )


def _first_bad_value(key: Key, name: str, values: np.ndarray, bad: np.ndarray) -> None:
    """Raise the one-line message of :func:`resolve` for the first flagged value."""
    i = int(np.flatnonzero(bad)[0])
    value = values[i].item() if isinstance(values[i], np.generic) else values[i]
    try:
        _parse_scalar(key, name, value)
    except InputError as err:
        raise InputError(f"{err} (instance {i})") from None
    raise InputError(f"key '{name}' = {value!r} is not allowed: {key.range_text()} (instance {i})")


def _checked_column(key: Key, name: str, values: object, n: int) -> np.ndarray:
    """A hand-made or edited column checked like :func:`resolve` checks a setting."""
    arr = np.asarray(values)
    if arr.shape != (n,):
        raise InputError(f"column '{name}' has shape {arr.shape}: allowed ({n},), one per instance")
    if key.kind == "choice":
        uniq = set(arr.tolist())
        if not uniq <= set(key.choices):
            _first_bad_value(key, name, arr, ~np.isin(arr.astype(str), key.choices))
        return arr.astype(object)
    if arr.dtype.kind not in "iuf":
        try:
            num = arr.astype(np.float64)
        except (TypeError, ValueError):
            num = None
        if num is None or arr.dtype.kind == "b":
            kinds = [isinstance(v, (bool, np.bool_, str)) or not np.isscalar(v) for v in arr]
            _first_bad_value(key, name, arr, np.asarray(kinds) | (arr.dtype.kind == "b"))
        arr = num
    f = arr.astype(np.float64)
    ok = np.isfinite(f) & (f >= key.lo) & (f <= key.hi)
    ok &= ~((f == key.lo) & key.lo_open) & ~((f == key.hi) & key.hi_open)
    if key.kind == "int":
        ok &= f == np.round(f)
    if key.auto:
        ok |= np.isnan(f)
    if not ok.all():
        _first_bad_value(key, name, np.asarray(values), ~ok)
    return arr.astype(np.int64) if key.kind == "int" else f


def check_columns(cols: object, n: int) -> dict[str, np.ndarray]:
    """Check per-instance columns (as :func:`resolve` gives, possibly edited by hand) for
    ``n`` instances: exactly the canonical columns, each of length ``n`` with allowed values.
    Returns them as :func:`resolve` types them; raises :class:`InputError` in one line."""
    if not isinstance(cols, Mapping):
        raise InputError(
            f"cols must be the mapping that gearsweep.resolve returns, not {type(cols).__name__}"
        )
    names = column_names()
    for name in cols:
        if name not in names:
            hint = difflib.get_close_matches(str(name), names, n=1, cutoff=0.5)
            extra = f" (did you mean '{hint[0]}'?)" if hint else ""
            raise InputError(
                f"unknown column {name!r}{extra}: the columns are those of gearsweep.resolve"
            )
    missing = [name for name in names if name not in cols]
    if missing:
        raise InputError(
            f"column '{missing[0]}' is missing ({len(missing)} missing): build the columns "
            "with gearsweep.resolve(settings, n)"
        )
    out = {}
    for key in KEYS.values():
        for col in column_names_of(key):
            out[col] = _checked_column(key, col, cols[col], n)
    _check_together(out)
    return out


def check_instances(instance: object) -> np.ndarray:
    """Instance ids as int64: a flat sequence of integers 0 <= id < 2**63 (they key the
    random W-M phases); raises :class:`InputError` in one line."""
    try:
        arr = np.asarray(instance)
    except ValueError:
        arr = np.asarray(instance, dtype=object)
    if arr.ndim != 1 or arr.size == 0:
        raise InputError(
            f"instance ids have shape {arr.shape}: allowed a flat, non-empty sequence of "
            "integers, one per instance"
        )
    _check_n(arr.size)
    if arr.dtype.kind in "iu":
        bad = (arr < 0) if arr.dtype.kind == "i" else (arr >= 2**63)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"instance id {arr[i]} (position {i}): allowed 0 <= id < 2**63")
        return arr.astype(np.int64)
    if arr.dtype.kind == "f":  # whole numbers as floats are fine, like an int key's 3.0
        bad = ~(np.isfinite(arr) & (arr == np.round(arr)) & (arr >= 0) & (arr < 2.0**63))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(
                f"instance id {float(arr[i])!r} (position {i}) is not an integer 0 <= id < 2**63"
            )
        return arr.astype(np.int64)
    for i, v in enumerate(arr.tolist()):
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < 2**63:
            raise InputError(f"instance id {v!r} (position {i}) is not an integer 0 <= id < 2**63")
    return arr.astype(np.int64)
