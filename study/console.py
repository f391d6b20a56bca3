"""Terminal manners shared by the subcommands: the global verbosity (``-q`` / ``-v``), notices
and step progress on stderr (tqdm on a terminal, plain lines otherwise), strict JSON (NaN and
infinities become ``null``) and numbers in engineering units with 4 significant digits."""

from __future__ import annotations

import json
import math
import sys
import time
from typing import Any

import numpy as np

#: -1 quiet (``-q``: results and errors only), 0 normal, 1+ verbose (``-v``).
VERBOSITY = 0

#: SI prefixes for engineering notation (exponent -> prefix).
_PREFIXES = {-15: "f", -12: "p", -9: "n", -6: "µ", -3: "m", 0: "", 3: "k", 6: "M", 9: "G"}
#: Units that take an SI prefix in the human tables; others are printed as plain numbers.
PREFIXED_UNITS = {"m", "s", "N", "Hz", "Pa", "N m", "J", "W", "m/s"}


def set_verbosity(quiet: bool, verbose: int) -> None:
    """Set the global verbosity from the ``-q`` / ``-v`` flags."""
    global VERBOSITY
    VERBOSITY = -1 if quiet else int(verbose or 0)


def note(message: str, *, level: int = 0) -> None:
    """A notice on stderr, shown when the verbosity is at least ``level``."""
    if level <= VERBOSITY:
        print(message, file=sys.stderr, flush=True)


def warn(message: str) -> None:
    """A warning on stderr, shown even with ``-q`` (it changes what the result means)."""
    print(f"gearsweep: warning: {message}", file=sys.stderr, flush=True)


def strict(value: Any) -> Any:
    """``value`` with NaN / ±inf replaced by None and NumPy scalars made plain (for JSON)."""
    if isinstance(value, dict):
        return {str(k): strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict(v) for v in value]
    if isinstance(value, np.ndarray):
        return [strict(v) for v in value.tolist()]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def dumps(value: Any, *, indent: int | None = 2) -> str:
    """Strict JSON (RFC 8259: no NaN / Infinity; those become ``null``)."""
    return json.dumps(strict(value), indent=indent, allow_nan=False, default=str)


def eng(value: Any, unit: str = "", digits: int = 4) -> str:
    """``value`` with ``digits`` significant digits, in engineering units where ``unit`` takes
    an SI prefix (2.8696e-06 m -> ``2.870 µm``); non-finite values as ``n/a``."""
    if isinstance(value, (bool, np.bool_, str)) or value is None:
        return str(value)
    v = float(value)
    shown = "" if unit in ("", "-") else unit
    if not math.isfinite(v):
        return "n/a"
    if isinstance(value, (int, np.integer)) and not shown:
        return f"{int(value)}"
    v = float(f"{v:.{digits}g}")  # rounded first, so 999.96 N becomes 1.000 kN
    if v == 0.0:
        return f"0 {shown}".strip()
    exp10 = int(math.floor(math.log10(abs(v))))
    if shown in PREFIXED_UNITS and -15 <= exp10 < 12:
        exp = exp10 // 3 * 3
        mant = v / 10.0**exp
        text = f"{mant:.{max(digits - 1 - (exp10 - exp), 0)}f}"
        return f"{text} {_PREFIXES[exp]}{shown}"
    text = f"{v:.{max(digits - 1 - exp10, 0)}f}" if -3 <= exp10 < 6 else f"{v:.{digits - 1}e}"
    return f"{text} {shown}" if shown else text


class Steps:
    """Progress over named steps on stderr: a tqdm bar on a terminal, otherwise one quiet line
    per step (``gearsweep report: 2/5 stability maps``); nothing with ``-q``."""

    def __init__(self, total: int, what: str, *, stream=None):
        self.total = total
        self.what = what
        self.done = 0
        self.stream = stream or sys.stderr
        self.start = time.perf_counter()
        self.bar = None
        if VERBOSITY >= 0 and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=what, file=self.stream, leave=False)

    def step(self, name: str) -> None:
        """Start step ``name`` (the previous one is done)."""
        self.done += 1
        if VERBOSITY < 0:
            return
        if self.bar is not None:
            self.bar.set_postfix_str(name, refresh=False)
            self.bar.update(1)
        else:
            elapsed = time.perf_counter() - self.start
            print(
                f"{self.what}: {self.done}/{self.total} {name} ({elapsed:.0f} s)",
                file=self.stream,
                flush=True,
            )

    def close(self) -> None:
        """End the progress display."""
        if self.bar is not None:
            self.bar.close()
