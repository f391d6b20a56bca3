"""The config vocabulary: every model key with its default, unit, allowed range and meaning,
and the validation that turns user settings into per-instance columns.

Per-gear keys (``per_gear=True``) may be set as ``KEY`` (both gears) or ``KEY_pinion`` /
``KEY_gear`` (one gear; it wins over ``KEY``). Float keys that accept ``auto`` store it as NaN.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass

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

    def range_text(self) -> str:
        """Human-readable allowed range, e.g. ``1 < D < 2``."""
        if self.kind == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        parts = []
        if self.lo > -math.inf:
            parts.append(f"{self.lo:g} {'<' if self.lo_open else '<='} ")
        parts.append(self.name)
        if self.hi < math.inf:
            parts.append(f" {'<' if self.hi_open else '<='} {self.hi:g}")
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
            "wm_phases",
            "zero",
            "-",
            "W-M phases all zero or random per instance, gear and n",
            kind="choice",
            choices=("zero", "random"),
        ),
        _k("seed", 0, "-", "random seed of the W-M phases", kind="int", lo=0, hi=2**62),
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
            "hf_cutoff_orders",
            5.0,
            "mesh orders",
            "high-pass cutoff of the force_hf measure",
            lo=0,
            lo_open=True,
            hi=30,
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

#: Keys that must take one value for a whole ensemble (they select the compiled kernel).
ENSEMBLE_KEYS = ("precision", "poincare_points")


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


def _parse_scalar(key: Key, name: str, value: object) -> object:
    if key.kind == "choice":
        if not isinstance(value, str) or value not in key.choices:
            raise InputError(f"key '{name}' = {value!r} is not allowed: {key.range_text()}")
        return value
    if isinstance(value, str):
        text = value.strip()
        if key.auto and text.lower() == "auto":
            return math.nan
        try:
            value = float(text) if key.kind == "float" else int(float(text))
            if key.kind == "int" and float(text) != int(float(text)):
                raise ValueError
        except ValueError:
            what = "an integer" if key.kind == "int" else "a number"
            raise InputError(
                f"key '{name}' = {text!r} is not {what}: allowed {key.range_text()}"
            ) from None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"key '{name}' = {value!r} is not a number: allowed {key.range_text()}")
    if key.kind == "int" and float(value) != int(value):
        raise InputError(f"key '{name}' = {value!r} is not an integer: {key.range_text()}")
    v = float(value)
    low_bad = v < key.lo or (key.lo_open and v == key.lo)
    high_bad = v > key.hi or (key.hi_open and v == key.hi)
    if not math.isfinite(v) or low_bad or high_bad:
        raise InputError(f"key '{name}' = {value!r} is out of range: allowed {key.range_text()}")
    return int(value) if key.kind == "int" else v


def _column(key: Key, name: str, value: object, n: int) -> np.ndarray:
    values = np.asarray(value, dtype=object)
    if values.ndim == 0:
        values = np.full(n, values.item(), dtype=object)
    elif values.shape != (n,):
        raise InputError(f"key '{name}' has {values.size} values for {n} instances")
    parsed = []
    for i, v in enumerate(values):
        try:
            parsed.append(_parse_scalar(key, name, v))
        except InputError as err:
            raise InputError(f"{err} (instance {i})" if n > 1 else str(err)) from None
    dtype = {"choice": object, "int": np.int64, "float": np.float64}[key.kind]
    return np.asarray(parsed, dtype=dtype)


def resolve(settings: Mapping[str, object], n: int = 1) -> dict[str, np.ndarray]:
    """Validate ``settings`` (scalars or length-``n`` sequences) into canonical columns.

    Unset keys take their defaults; whole-key settings are applied before per-gear ones.
    Raises :class:`InputError` with the key, the value and the allowed range.
    """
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
    for name in ENSEMBLE_KEYS:
        if len(set(cols[name])) > 1:
            raise InputError(f"key '{name}' must take one value for all instances of a run")
    span = cols["n_max"] - cols["n_min"]
    if (span < 0).any() or (span > 63).any():
        i = int(np.flatnonzero((span < 0) | (span > 63))[0])
        raise InputError(
            f"keys n_min = {cols['n_min'][i]}, n_max = {cols['n_max'][i]}: allowed "
            f"n_min <= n_max <= n_min + 63"
        )
    return cols
