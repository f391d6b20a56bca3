"""The design of a study: grid cells, replicates, random draws, and the per-instance columns.

Instances are numbered replicate-major, ``instance = replicate * n_cells + cell``, with the grid
cells in C order over the axes as written (the last axis varies fastest): raising the replicate
count (or refining some cells, ``gearsweep refine``) appends ids and keeps every existing one,
with its (cell, replicate), its W-M phases and initial state (keyed in the kernels by (seed,
replicate) under the study's ``pairing = "replicate"``, common random numbers across the cells,
or by (seed, instance) under ``"instance"``) and its draws. The random draws come from
:mod:`gearsweep.study.config.sampling`, one unit-cube design per grid cell of which a cell with
n instances takes the first n points.
The whole design is a pure function of the study (and the per-cell counts), so any set of instance
ids can be built alone and equals the same rows of the full design: sharding and chunking cannot
change a draw.

Imports go one way: ``keys`` <- ``sampling`` <- ``studyfile`` <- ``design``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gearsweep.errors import InputError, StudyError
from gearsweep.study.config import keys
from gearsweep.study.config.sampling import unit_draws
from gearsweep.study.config.studyfile import Study


@dataclass
class Design:
    """Per-cell resolved settings and per-(cell, replicate) draws; rows are built on demand."""

    study: Study
    cell_cols: dict[str, np.ndarray]  # canonical columns, one row per grid cell
    draws: dict[str, np.ndarray]  # user name of a [random] key -> values [n_cells, max count]
    history_ids: np.ndarray
    counts: np.ndarray  # instances per grid cell (replicates, or more after refinement)

    @property
    def n(self) -> int:
        return int(self.counts.sum())

    @property
    def n_cells(self) -> int:
        return self.study.n_cells

    def ids(
        self, start: int | np.ndarray, stop: int | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(instance, cell, replicate) of the ids ``start <= i < stop``, or of an id array."""
        if stop is None:
            inst = np.asarray(start, dtype=np.int64)
        else:
            inst = np.arange(start, stop, dtype=np.int64)
        return inst, inst % self.n_cells, inst // self.n_cells

    def columns(self, start: int | np.ndarray, stop: int | None = None) -> dict[str, np.ndarray]:
        """Canonical model columns (as :func:`gearsweep.study.config.keys.resolve` gives) of a
        range or ids."""
        _, cell, rep = self.ids(start, stop)
        cols = {name: values[cell] for name, values in self.cell_cols.items()}
        if self.study.pairing == "replicate":  # common random numbers across the cells
            cols["rng_key"] = rep
        for name, values in self.draws.items():
            for col in keys.lookup(name)[1]:
                cols[col] = values[cell, rep]
        return cols

    def parameters(self, start: int | np.ndarray, stop: int | None = None) -> dict[str, np.ndarray]:
        """Grid and random parameter values of a range or ids, under the study's names."""
        _, cell, rep = self.ids(start, stop)
        out = {}
        for name in self.study.grid:
            out[name] = self.cell_cols[keys.lookup(name)[1][0]][cell]
        for name, values in self.draws.items():
            out[name] = values[cell, rep]
        return out


def _draws(study: Study, counts: np.ndarray) -> dict[str, np.ndarray]:
    """Values [n_cells, max count] of every ``[random]`` key: cell c's first counts[c] points
    of its unit-cube design mapped through the quantile functions (padding: the median)."""
    dists = list(study.random.items())
    if not dists:
        return {}
    width = int(counts.max())
    u = np.full((len(counts), width, len(dists)), 0.5)
    for c, n in enumerate(counts):
        u[c, :n] = unit_draws(study.sampling, len(dists), int(n), seed=study.seed, cell=c)
    valid = np.arange(width)[None, :] < counts[:, None]
    draws = {}
    for j, (name, dist) in enumerate(dists):
        values = dist.ppf(u[:, :, j])
        bad = valid & ~np.isfinite(values)
        if bad.any():
            c, r = (int(v[0]) for v in np.nonzero(bad))
            raise StudyError(
                f"{study.source}: [random.{name}]: instance {r * len(counts) + c} drew "
                f"{values[c, r]!r} from {dist.describe()}"
            )
        for v in (values[valid].min(), values[valid].max()):
            try:
                keys.resolve({name: float(v)}, 1)
            except InputError as err:
                raise StudyError(f"{study.source}: [random.{name}]: {err}") from None
        draws[name] = values
    return draws


def build_design(study: Study, counts: np.ndarray | None = None) -> Design:
    """Resolve every grid cell and draw every random parameter (raises InputError).

    ``counts``: instances per cell (default ``replicates`` each; more after refinement)."""
    const = study.constant_settings()
    axes = list(study.grid.items())
    shape = tuple(len(v) for _, v in axes)
    n_cells = study.n_cells
    index = np.indices(shape).reshape(len(shape), -1) if axes else np.zeros((0, 1), int)
    settings = dict(const)
    for a, (name, values) in enumerate(axes):
        settings[name] = [values[i] for i in index[a]]
    try:
        cell_cols = keys.resolve(settings, n_cells)
    except InputError as err:
        raise StudyError(f"{study.source}: [grid]: {err}") from None
    if counts is None:
        counts = np.full(n_cells, study.replicates, dtype=np.int64)
    counts = np.asarray(counts, dtype=np.int64)
    draws = _draws(study, counts)
    history = np.asarray(study.histories.select(n_cells, study.replicates), dtype=np.int64)
    return Design(study, cell_cols, draws, history, counts)
