"""gearsweep: Monte Carlo dynamics of a helical gear pair with fractal (W-M) backlash.

The public API (imported lazily, so ``import gearsweep`` is cheap and loads no Warp):

* :func:`resolve` -- validate settings into per-instance columns
  (:func:`gearsweep.study.config.keys.resolve`);
* :func:`run_ensemble` -- integrate them with the Warp kernel
  (:func:`gearsweep.study.run.engine.run_ensemble`);
* :func:`open_dataset` -- a study as a labelled ``xarray.Dataset`` (grid axes and replicate
  as dimensions, or ``layout="stacked"``: one ``instance`` dimension; units as attributes;
  :func:`gearsweep.study.dataset.labelled.open_dataset`);
* :func:`open_table` -- its instance table as a pandas DataFrame with units and ordered
  categorical labels (:func:`gearsweep.study.dataset.labelled.open_table`);
* :class:`Study` -- a study file (``Study.from_file(path)``) or a dict of its tables, with
  ``.plan()`` (its cost and estimated time, nothing written), ``.run(output=...)`` and
  ``.status()``
  (:class:`gearsweep.study.run.notebook.Study`);
* :func:`maps` -- per map cell k, n, p and the Wilson interval of P(irregular) or a regime, or
  the median of a statistic, as a pandas DataFrame
  (:func:`gearsweep.study.analysis.notebook.maps`);
* :func:`sensitivity` -- sensitivity indices of P(irregular) or statistics to every varied
  parameter with bootstrap intervals and p-values, a DataFrame
  (:func:`gearsweep.study.run.notebook.sensitivity`);
* :func:`compare` -- dataset B minus A per shared grid cell, a :class:`Comparison` of
  DataFrames (:func:`gearsweep.study.run.notebook.compare`);
* :func:`basins` -- coexisting attractors and basin stability per cell, a :class:`Basins` of
  DataFrames (:func:`gearsweep.study.run.notebook.basins`);
* :func:`refine` -- add replicates where the map's interval is too wide (or, ``dry_run``,
  what the next round would add), a :class:`Refinement` with per-cell counts
  (:func:`gearsweep.study.run.notebook.refine`);
* :class:`InputError`, :class:`StudyError`, :class:`DatasetError` -- the error types.

Subpackages: :mod:`gearsweep.kernels` (Warp kernels and pure numerics, no I/O),
:mod:`gearsweep.study` (study files, runs, datasets, reports, CLI), :mod:`gearsweep.bench`.
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version

from gearsweep.errors import DatasetError, InputError, StudyError

try:
    __version__ = version("gearsweep")
except PackageNotFoundError:  # pragma: no cover - running from a checkout without install
    __version__ = "0+unknown"

_LAZY = {
    "resolve": "gearsweep.study.config.keys",
    "run_ensemble": "gearsweep.study.run.engine",
    "open_dataset": "gearsweep.study.dataset.labelled",
    "open_table": "gearsweep.study.dataset.labelled",
    "Study": "gearsweep.study.run.notebook",
    "maps": "gearsweep.study.analysis.notebook",
    "sensitivity": "gearsweep.study.run.notebook",
    "compare": "gearsweep.study.run.notebook",
    "basins": "gearsweep.study.run.notebook",
    "refine": "gearsweep.study.run.notebook",
    "Comparison": "gearsweep.study.run.notebook",
    "Basins": "gearsweep.study.run.notebook",
    "Refinement": "gearsweep.study.run.notebook",
}

__all__ = ["DatasetError", "InputError", "StudyError", "__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'gearsweep' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
