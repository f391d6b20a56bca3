"""The design of a study: grid cells, replicates, random draws, and the per-instance columns.

Instances are numbered cell-major, ``instance = cell * replicates + replicate``, with the grid
cells in C order over the axes as written (the last axis varies fastest). The random draws come
from :mod:`study.sampling`, one unit-cube design per grid cell. The whole design is a pure
function of the study, so any part of it (a range of instance ids) can be built alone and equals
the same rows of the full design: sharding and chunking cannot change a draw.

Imports go one way: ``keys`` <- ``sampling`` <- ``studyfile`` <- ``design``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gearsweep.errors import InputError, StudyError
from gearsweep.study import keys
from gearsweep.study.sampling import unit_draws
from gearsweep.study.studyfile import Study


@dataclass
class Design:
    """Per-cell resolved settings and per-instance draws; rows are built on demand."""

    study: Study
    cell_cols: dict[str, np.ndarray]  # canonical columns, one row per grid cell
    draws: dict[str, np.ndarray]  # user name of a [random] key -> values per instance
    history_ids: np.ndarray

    @property
    def n(self) -> int:
        return self.study.n_instances

    def ids(self, start: int, stop: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(instance, cell, replicate) for instances ``start <= i < stop``."""
        inst = np.arange(start, stop, dtype=np.int64)
        return inst, inst // self.study.replicates, inst % self.study.replicates

    def columns(self, start: int, stop: int) -> dict[str, np.ndarray]:
        """Canonical model columns (as :func:`study.keys.resolve` gives) of a range."""
        _, cell, _ = self.ids(start, stop)
        cols = {name: values[cell] for name, values in self.cell_cols.items()}
        for name, values in self.draws.items():
            for col in keys.lookup(name)[1]:
                cols[col] = values[start:stop].copy()
        return cols

    def parameters(self, start: int, stop: int) -> dict[str, np.ndarray]:
        """Grid and random parameter values of a range, under the names the study uses."""
        _, cell, _ = self.ids(start, stop)
        out = {}
        for name in self.study.grid:
            out[name] = self.cell_cols[keys.lookup(name)[1][0]][cell]
        for name, values in self.draws.items():
            out[name] = values[start:stop].copy()
        return out


def build_design(study: Study) -> Design:
    """Resolve every grid cell and draw every random parameter (raises InputError)."""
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
    n = study.n_instances
    dists = list(study.random.items())
    draws: dict[str, np.ndarray] = {}
    if dists:
        u = np.empty((n, len(dists)))
        r = study.replicates
        for c in range(n_cells):
            u[c * r : (c + 1) * r] = unit_draws(
                study.sampling, len(dists), r, seed=study.seed, cell=c
            )
        for j, (name, dist) in enumerate(dists):
            values = dist.ppf(u[:, j])
            bad = ~np.isfinite(values)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise StudyError(
                    f"{study.source}: [random.{name}]: instance {i} drew "
                    f"{values[i]!r} from {dist.describe()}"
                )
            for v in (values.min(), values.max()):
                try:
                    keys.resolve({name: float(v)}, 1)
                except InputError as err:
                    raise StudyError(f"{study.source}: [random.{name}]: {err}") from None
            draws[name] = values
    history = np.asarray(study.histories.select(n_cells, study.replicates), dtype=np.int64)
    return Design(study, cell_cols, draws, history)
