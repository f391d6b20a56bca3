"""Basin boundaries measured (``gearsweep basins DATASET --uncertainty``): every initial state
of one grid cell is rerun side by side with its twins, the same instance started from
delta_0 + eps b_0 (one twin per eps) and, optionally, integrated with half its time step; the
share of initial states whose attractor changes is the uncertainty fraction f(eps)
(:func:`gearsweep.study.analysis.attractors.uncertainty`).

The base runs are the dataset's own instances rebuilt from its study record (as in
:mod:`gearsweep.study.run.converge`, with their instance ids, which key the W-M phases); a twin
keeps its instance's id and every key but the initial state (``initial = "set"`` with the
base's delta_0 / b_0 + eps and delta_dot_0 / (b_0 w_m)) or the step (``dt`` halved)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from gearsweep.errors import DatasetError, InputError
from gearsweep.study.analysis import attractors
from gearsweep.study.run import converge, engine

#: Default perturbations of delta_0 [b_0] (f(eps) over four decades).
DEFAULT_EPS = (1e-5, 1e-4, 1e-3, 1e-2)
#: Name of the half-time-step twin.
DT_HALF = "dt/2"


@dataclass(frozen=True)
class Boundary:
    """One cell's twins: the f(eps) table (:func:`attractors.uncertainty`) and, per base
    instance (``instance``, in the cell's order), whether any twin changed attractor."""

    table: pd.DataFrame
    instance: np.ndarray
    uncertain: np.ndarray  # bool per instance: some twin reached another attractor


def check_eps(eps: tuple[float, ...]) -> tuple[float, ...]:
    """The perturbations, refused in one line unless each is finite with 0 < eps <= 1 [b_0]."""
    if not eps:
        raise InputError("--eps: give at least one perturbation (allowed 0 < eps <= 1, in b_0)")
    for e in eps:
        if not np.isfinite(e) or not 0.0 < e <= 1.0:
            raise InputError(f"--eps {e!r}: allowed 0 < eps <= 1 (in units of b_0)")
    return tuple(sorted(set(float(e) for e in eps)))


def measure(
    path: str,
    cell: int,
    *,
    eps: tuple[float, ...] = DEFAULT_EPS,
    dt_half: bool = False,
    tol: float = attractors.TOL,
    threads: int | None = None,
) -> Boundary:
    """Rerun the instances of ``cell`` of the dataset at ``path`` with their twins (one
    ensemble) and tabulate f per perturbation with the uncertainty exponent."""
    eps = check_eps(tuple(eps))
    prep = converge.prepare(path, converge.ConvergeOptions(sample=2**62, threads=threads))
    rows = prep.original
    sel = (rows["cell"] == cell).to_numpy()
    if not sel.any():
        raise InputError(f"--cell {cell}: the dataset has no instance in that cell")
    ids = prep.ids[sel]
    base_cols = {k: np.asarray(v)[sel] for k, v in prep.cols.items()}
    part = rows[sel].reset_index(drop=True)
    b0 = part["backlash_used"].to_numpy(dtype=float)  # b_0 as used (seed table's included)
    unit = np.where(b0 > 0.0, b0, 1e-6)  # the initial-state units (docs/analysis.md)
    d0 = part["dte_initial"].to_numpy(dtype=float) / unit
    rate_unit = unit * 2.0 * np.pi * part["mesh_frequency"].to_numpy(dtype=float)
    r0 = part["dte_rate_initial"].to_numpy(dtype=float) / rate_unit
    variants: list[tuple[str, float, dict[str, np.ndarray]]] = [("none", 0.0, base_cols)]
    for e in eps:
        cols = dict(base_cols, initial=np.full(len(ids), "set", dtype=object))
        cols.update(initial_dte=d0 + e, initial_dte_rate=r0)
        variants.append((f"eps={e:g}", e, cols))
    if dt_half:
        variants.append((DT_HALF, np.nan, dict(base_cols, dt=prep.dt[sel] / 2.0)))
    cols = {k: np.concatenate([np.asarray(v[k]) for _, _, v in variants]) for k in base_cols}
    result = engine.run_ensemble(cols, np.tile(ids, len(variants)), threads=threads)
    frame = attractors.result_frame(result, np.full(len(result.instance), cell))
    n = len(ids)
    started = np.asarray(result.derived["dte_initial"], dtype=float).reshape(len(variants), n)
    shift = np.array([e if np.isfinite(e) else 0.0 for _, e, _ in variants])[:, None] * unit
    rate = np.asarray(result.derived["dte_rate_initial"], dtype=float).reshape(len(variants), n)
    if not (
        np.allclose(started, started[0] + shift, rtol=1e-9, atol=1e-12 * unit.max())
        and np.allclose(rate, rate[0], rtol=1e-9, atol=1e-12 * rate_unit.max())
    ):
        raise RuntimeError("twins did not start eps b_0 from their base instance (a bug)")
    base = frame.iloc[:n].reset_index(drop=True)
    changed = {}
    for k, (name, e, _) in enumerate(variants[1:], 1):
        twin = frame.iloc[k * n : (k + 1) * n].reset_index(drop=True)
        changed[name] = (e, attractors.twin_changed(base, twin, tol=tol))
    if not np.array_equal(base["regime"].to_numpy(), part["regime"].to_numpy()):
        raise DatasetError(
            f"dataset '{path}': the rebuilt instances of cell {cell} do not reproduce its "
            "regime labels (another gearsweep version made it?): rerun it with --overwrite"
        )
    uncertain = np.any([np.nan_to_num(f) > 0 for _, f in changed.values()], axis=0)
    return Boundary(attractors.uncertainty(changed, cell), ids, uncertain)
