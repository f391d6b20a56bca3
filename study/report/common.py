"""Small helpers the report's sections share: value labels, file-name parts, combinations
of axis values."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

from gearsweep.study import figures, maps

#: At most this many figures of one kind (histories, spectra, bifurcation panels).
MAX_FIGURES = 4


def value_text(name: str, value, units: dict[str, str]) -> str:
    """``name = value unit`` in display units (µm for metres)."""
    if isinstance(value, str):
        return f"{figures.PRETTY.get(name, name)} = {value}"
    scale, shown = maps.display_scale(units.get(name, ""))
    unit = f" {shown}" if shown and shown != "-" else ""
    return f"{name} = {maps._fmt(value * scale)}{unit}"


def file_value(value) -> str:
    """A value as a part of a file name."""
    text = value if isinstance(value, str) else f"{value:g}"
    return re.sub(r"[^A-Za-z0-9.+-]", "_", text)


def combos(frame: pd.DataFrame, names: list[str]) -> list[tuple]:
    """The sorted combinations of the values of ``names`` present in ``frame``."""
    if not names:
        return [()]
    return sorted(frame[names].drop_duplicates().itertuples(index=False, name=None))


def select(frame: pd.DataFrame, names: list[str], combo: tuple) -> np.ndarray:
    """Rows of ``frame`` where ``names`` take the values ``combo``."""
    rows = np.ones(len(frame), dtype=bool)
    for n, v in zip(names, combo, strict=True):
        rows &= (frame[n] == v).to_numpy()
    return rows


def spread(values: list, k: int) -> list:
    """At most ``k`` of ``values``, evenly spread (first and last kept)."""
    if len(values) <= k:
        return list(values)
    idx = np.unique(np.round(np.linspace(0, len(values) - 1, k)).astype(int))
    return [values[i] for i in idx]
