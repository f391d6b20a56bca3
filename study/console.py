"""Terminal manners shared by the subcommands: the global verbosity (``-q`` / ``-v``), notices
and step progress on stderr (tqdm on a terminal, plain lines otherwise), strict JSON (NaN and
infinities become ``null``) and numbers in engineering units with 4 significant digits."""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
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


def edit_distance(a: str, b: str) -> int:
    """Levenshtein distance of two names (insertions, deletions, substitutions); hand-written
    because the standard library's ``difflib`` ranks by matching blocks, not edits."""
    row = list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        prev, row[0] = row[0], i
        for j, cb in enumerate(b, 1):
            prev, row[j] = row[j], min(row[j] + 1, row[j - 1] + 1, prev + (ca != cb))
    return row[-1]


def did_you_mean(word: str, choices: Iterable[str], *, n: int = 3) -> str:
    """`` (did you mean 'x'?)`` for a mistyped ``word``: the choices it begins (``speed`` ->
    ``speed_rph``) first, then those a few edits away (``force_sd`` -> ``force_std``, at most a
    third of the word's length, at least 1); '' where none is close."""
    names = list(dict.fromkeys(str(c) for c in choices))
    low = word.lower()
    prefixed = [c for c in names if len(low) >= 2 and c.lower().startswith(low) and c != word]
    limit = max(1, len(word) // 3)
    near = sorted(
        (d, c) for c in names if c not in prefixed and (d := edit_distance(low, c.lower())) <= limit
    )
    found = (prefixed + [c for _, c in near])[:n]
    return f" (did you mean {' or '.join(repr(c) for c in found)}?)" if found else ""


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
    an SI prefix (2.8696e-06 m -> ``2.870 µm``); non-finite values as ``n/a``. Not
    ``matplotlib.ticker.EngFormatter``: that counts decimal places, not significant digits,
    prefixes any unit (``12 kr/h``), and importing matplotlib would cost every command's
    start; for the prefixed units the two print the same (tests/test_report.py)."""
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


def flatten(mapping: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested settings as one level (``{"grid": {"D": [1.1]}}`` -> ``{"grid.D": [1.1]}``)."""
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, f"{name}."))
        else:
            out[name] = value
    return out


def differences(a: Mapping[str, Any], b: Mapping[str, Any]) -> list[tuple[str, Any, Any]]:
    """(setting, value in ``a``, value in ``b``) of every flattened setting that differs
    (None where one side lacks it), in ``a``'s order then ``b``'s."""
    fa, fb = flatten(a), flatten(b)
    names = list(dict.fromkeys([*fa, *fb]))
    return [(n, fa.get(n), fb.get(n)) for n in names if fa.get(n) != fb.get(n)]


#: Endings of derived table columns (``dte_rms_median_a``, ``force_std_shift_low``): the unit is
#: that of the column before them.
DERIVED_ENDINGS = ("a", "b", "low", "high", "lo", "hi", "median", "mean", "shift", "up", "down")


def column_unit(name: str, units: Mapping[str, str]) -> str:
    """The unit of a table column: its own in ``units``, else that of the column it derives
    from (``dte_rms_median_a`` -> ``dte_rms``'s m); '' where none is known."""
    parts = name.split("_")
    while parts:
        unit = units.get("_".join(parts))
        if unit is not None:
            return "" if unit in ("-", "bool", "label") else unit
        if parts[-1] not in DERIVED_ENDINGS:
            return ""
        parts = parts[:-1]
    return ""


def cell_text(value: Any, unit: str) -> str:
    """One table cell: :func:`eng` with the unit for numbers, yes/no for flags, n/a for
    missing values."""
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if value is None or (isinstance(value, (float, np.floating)) and not math.isfinite(value)):
        return "n/a"
    if isinstance(value, (int, np.integer)):
        return f"{int(value)}"
    if isinstance(value, (float, np.floating)):
        return eng(value, unit)
    return str(value)


def table_text(
    columns: Sequence[str], rows: Iterable[Sequence[Any]], units: Mapping[str, str]
) -> str:
    """A text table: the column names over right-aligned cells (:func:`cell_text`, units
    from :func:`column_unit`), two spaces between columns."""
    col_units = [column_unit(c, units) for c in columns]
    body = [[cell_text(v, u) for v, u in zip(row, col_units, strict=True)] for row in rows]
    widths = [max([len(c), *(len(r[i]) for r in body)]) for i, c in enumerate(columns)]
    lines = [[c.rjust(w) for c, w in zip(columns, widths, strict=True)]]
    lines += [[t.rjust(w) for t, w in zip(r, widths, strict=True)] for r in body]
    return "\n".join("  ".join(line).rstrip() for line in lines)


class Steps:
    """Progress over named steps on stderr: a tqdm bar on a terminal, otherwise one line per
    finished step with its duration (``gearsweep report: 2/5 stability maps (3.2 s)``);
    nothing with ``-q``."""

    def __init__(self, total: int, what: str, *, stream=None):
        self.total = total
        self.what = what
        self.done = 0
        self.stream = stream or sys.stderr
        self.start = time.perf_counter()
        self.name: str | None = None
        self.bar = None
        if VERBOSITY >= 0 and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=what, file=self.stream, leave=False)

    def step(self, name: str) -> None:
        """Start step ``name`` (the previous one is done: its line gives its duration)."""
        self._finish()
        self.done += 1
        self.name = name
        if self.bar is not None:
            self.bar.set_postfix_str(name, refresh=False)
            self.bar.update(1)

    def _finish(self) -> None:
        """The line of the step running now, with how long it took [s]."""
        now = time.perf_counter()
        if self.name is not None and self.bar is None and VERBOSITY >= 0:
            print(
                f"{self.what}: {self.done}/{self.total} {self.name} ({now - self.start:.1f} s)",
                file=self.stream,
                flush=True,
            )
        self.start = now

    def close(self, *, done: bool = True) -> None:
        """End the progress display (the last step's line, where it ``done``)."""
        if done:
            self._finish()
        self.name = None
        if self.bar is not None:
            self.bar.close()
