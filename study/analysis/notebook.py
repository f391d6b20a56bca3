"""Stability maps for a notebook: :func:`maps` reads a dataset and returns, per map cell, the
count k, the denominator n, p = k / n and its Wilson 95 % interval of P(irregular) or of a
regime, or the median of a statistic with its bootstrap interval, as a pandas DataFrame (the
tables ``gearsweep report`` draws, :mod:`gearsweep.study.analysis.maps`)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from gearsweep.errors import InputError
from gearsweep.study.analysis import maps as map_tables
from gearsweep.study.dataset.labelled import CATEGORIES
from gearsweep.study.dataset.read import load


def maps(
    dataset: str | Path,
    *,
    axes: Sequence[str] | None = None,
    of: str = "irregular",
    n_boot: int = map_tables.N_BOOT,
    seed: int = 0,
) -> pd.DataFrame:
    """The map of ``dataset`` over ``axes`` (one or two swept columns; default the first two
    grid axes): one row per (facet, x level[, y level]), the grid axes not on the map as
    ``facet``, drawn parameters not on it pooled, a drawn axis cut into equal-count bins.

    ``of = "irregular"`` (default) or a regime label (``periodic``, ``chaotic``, ...): columns
    ``k``, ``n``, ``p``, ``lo``, ``hi`` (Wilson 95 %), ``wide`` and the cell's ``n_all``,
    ``n_unsettled``, ``n_diverged``; for ``irregular`` n counts the settled, non-diverged
    instances (``maps.IRREGULAR_DEFINITION``), for a regime every instance. ``of`` a numeric
    statistic (``dte_rms`` [m], ...): ``median``, ``lo``, ``hi`` (percentile bootstrap 95 %,
    ``n_boot`` resamples, ``seed``) and ``n`` (finite values)."""
    data = load(dataset, columns={*map_tables.CLASS_COLUMNS, of})  # only what the map reads
    frame = data.frame
    swept = [*data.grid_axes, *data.drawn_axes]
    axes = list(axes) if axes is not None else data.grid_axes[:2]
    if not axes or len(axes) > 2 or not set(axes) <= set(swept):
        raise InputError(
            f"axes = {axes!r}: allowed one or two of the swept columns "
            f"{', '.join(swept) or '(none: the study has no [grid] or [random] parameter)'}"
        )
    spec = map_tables.map_spec(
        frame, axes, grid_axes=data.grid_axes, drawn_axes=data.drawn_axes, units=data.units
    )
    labels = [*CATEGORIES["regime"], *map_tables.regime_labels(frame)]
    if of == "irregular" or of in labels:
        table = map_tables.probability_map(frame, spec, [] if of == "irregular" else [of])
        return table[table["label"] == of].drop(columns="label").reset_index(drop=True)
    if of in frame and pd.api.types.is_numeric_dtype(frame[of]) and frame[of].dtype != bool:
        return map_tables.median_map(frame, spec, of, n_boot=n_boot, seed=seed)
    raise InputError(
        f"of = {of!r}: allowed 'irregular', a regime label ({', '.join(CATEGORIES['regime'])}) "
        "or a numeric statistic column of the dataset (e.g. dte_rms)"
    )
