"""Computing parts: a :class:`PartTask` holds everything needed to compute consecutive parts of
a plan and write them as Parquet files; :func:`compute` runs it, locally or on a Dask worker
(the task is picklable)."""

from __future__ import annotations

import contextlib
import os
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from gearsweep.study.analysis import maps
from gearsweep.study.dataset import layout as dataset_layout
from gearsweep.study.dataset import schema
from gearsweep.study.run import engine
from gearsweep.study.run.plan import Plan


@dataclass
class PartTask:
    """Everything needed to compute and write consecutive parts; picklable for Dask."""

    root: str
    run: str
    parts: list[tuple[int, int, int]]  # (index, lo, hi): rows lo:hi of ``instances``
    instances: np.ndarray  # ids of the parts' rows, part after part, each in stored order
    n_parts: int
    cols: dict[str, np.ndarray]
    params: dict[str, np.ndarray]
    param_units: dict[str, tuple[str, str]]
    n_cells: int
    history_ids: list[int]
    samples_per_period: int
    history_from_start: bool
    study_hash: str
    device: str
    lock_token: str = ""  # the run's lock holding (Dask: checked before computing and writing)
    settings: dict[str, tuple[object, str, str]] = field(default_factory=dict)  # fixed columns
    # a continuation step (study/run/continuation.py): the chain ids keying the W-M phases,
    # the start state (q, v) [N, 6] (None: the model's own), and the final state kept as
    # columns end_q0..5, end_v0..5
    engine_ids: np.ndarray | None = None
    initial_state: tuple[np.ndarray, np.ndarray] | None = None
    keep_state: bool = False


@dataclass
class PartResult:
    index: int
    rows: int
    diverged: int
    instance_steps: int
    wall_time: float
    host: str


def part_task(
    plan: Plan, root: Path, run: str, parts: list[int], device: str, lock_token: str = ""
) -> PartTask:
    """The task of computing the consecutive ``parts`` of ``plan`` into ``root``."""
    inst = np.concatenate([plan.part_ids(k) for k in parts])
    sizes = np.cumsum([0] + [plan.part_rows(k) for k in parts])
    ranges = [(k, int(sizes[i]), int(sizes[i + 1])) for i, k in enumerate(parts)]
    hist = plan.design.history_ids
    return PartTask(
        root=str(root),
        run=run,
        parts=ranges,
        instances=inst,
        n_parts=plan.n_parts,
        cols=plan.design.columns(inst),
        params=plan.design.parameters(inst),
        param_units=plan.param_units,
        n_cells=plan.study.n_cells,
        history_ids=[int(i) for i in hist[np.isin(hist, inst)]],
        samples_per_period=plan.study.histories.samples_per_period,
        history_from_start=plan.study.histories.from_start,
        study_hash=plan.hash,
        device=device,
        lock_token=lock_token,
        settings=plan.settings(),
    )


def cores() -> int:
    """CPU cores this process may use (its affinity, so a SLURM allocation is respected)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover
        return os.cpu_count() or 1


def versions() -> dict[str, str]:
    """Versions of the package and the libraries that compute and write results."""
    import importlib.metadata

    import pyarrow
    import scipy
    import warp

    try:
        own = importlib.metadata.version("gearsweep")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover
        own = "unknown"
    return {
        "gearsweep": own,
        "warp": warp.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "pyarrow": pyarrow.__version__,
        "python": sys.version.split()[0],
    }


@dataclass
class _Written:
    """What every part of one computed task shares when it is written."""

    task: PartTask
    result: object  # engine.EnsembleResult
    inst: np.ndarray
    steps: np.ndarray
    layout: dataset_layout.Layout
    tmp: Path
    meta: dict  # the metadata every file of the task shares
    run_info: dict  # host, start and wall time of the ensemble
    host: str
    may_write: Callable[[], bool] | None = None


def _write(w: _Written, table, path: Path) -> bool:
    keep = schema.with_statistics(table)  # none on the constant fixed-setting columns
    return dataset_layout.write_atomic(table, path, w.tmp, w.may_write, statistics=keep)


def map_classes(stats: dict[str, np.ndarray]) -> dict[str, tuple[np.ndarray, str, str]]:
    """The map's classification of every instance as the parts store it: ``irregular``
    (:func:`gearsweep.study.analysis.maps.irregular`), with unit and meaning."""
    frame = pd.DataFrame({k: stats[k] for k in ("regime", "impact_class", "settled") if k in stats})
    return {"irregular": (maps.irregular(frame), "-", maps.IRREGULAR_DEFINITION)}


def _write_part(w: _Written, k: int, lo: int, hi: int) -> PartResult | None:
    """Write part ``k``, rows ``lo:hi`` of the task (history file first); None where
    ``w.may_write`` stopped it."""
    task, result = w.task, w.result
    rows = slice(lo, hi)
    inst = w.inst[rows]
    ids = (inst, *dataset_layout.cell_replicate(inst, task.n_cells))
    params = {n: v[rows] for n, v in task.params.items()}
    stats = {n: v[rows] for n, v in result.stats.items()}
    derived = {n: v[rows] for n, v in result.derived.items()}
    table = schema.instance_table(
        ids,
        params,
        stats,
        derived,
        task.param_units,
        result.strobes[rows, :, 0],
        settings=task.settings,
        classes=map_classes(stats),
    )
    mine = set(int(i) for i in inst)
    hist = {i: h for i, h in result.histories.items() if int(i) in mine}
    part = {
        "index": k,
        "start": int(inst.min()),
        "stop": int(inst.max()) + 1,
        "rows": hi - lo,
        "checksum": schema.digest(table),
        "diverged": int(np.count_nonzero(stats["diverged"])),
    }
    dt = derived["dt"]
    meta = {
        **w.meta,
        "gearsweep.dt": {"unit": "s", "min": float(dt.min()), "max": float(dt.max())},
        "gearsweep.run": {
            **w.run_info,
            "instance_steps": int(w.steps[rows].sum()),
            "run": task.run,
        },
    }
    if hist:
        htable = schema.history_table(hist, task.n_cells)
        part["history_checksum"] = schema.digest(htable)
        part["history_rows"] = htable.num_rows
        htable = dataset_layout.with_metadata(htable, dict(meta, **{"gearsweep.part": part}))
        if not _write(w, htable, w.layout.history_part(k)):
            return None
    table = dataset_layout.with_metadata(table, dict(meta, **{"gearsweep.part": part}))
    if not _write(w, table, w.layout.instance_part(k)):
        return None
    share = (hi - lo) / len(w.inst)
    return PartResult(
        k, hi - lo, part["diverged"], int(w.steps[rows].sum()), result.wall_time * share, w.host
    )


def compute(
    task: PartTask,
    *,
    threads: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    may_write: Callable[[], bool] | None = None,
) -> list[PartResult]:
    """Run the task's instances in one ensemble and write each part; [] if stopped early.

    ``may_write`` is asked before each part is written; False writes nothing more (a Dask task
    whose client stopped or lost its lock)."""
    import warp as wp

    inst = np.asarray(task.instances, dtype=np.int64)
    started = time.time()
    result = engine.run_ensemble(
        task.cols,
        inst if task.engine_ids is None else task.engine_ids,
        initial_state=task.initial_state,
        device=task.device,
        threads=threads,
        history_ids=task.history_ids,
        history_samples_per_period=task.samples_per_period,
        history_from_start=task.history_from_start,
        progress=progress,
        should_stop=should_stop,
    )
    if not result.completed:
        return []
    if task.keep_state:
        for name in ("q", "v"):
            values = np.asarray(result.state[name], dtype=np.float64)
            result.derived.update({f"end_{name}{i}": values[:, i] for i in range(6)})
    layout = dataset_layout.Layout(Path(task.root), task.n_parts)
    device = task.device
    with contextlib.suppress(Exception):
        device = f"{task.device} ({wp.get_device(task.device).name})"
    host = socket.gethostname()
    meta = {  # the study itself is in _study.json only: a part carries its hash
        "gearsweep.study_hash": task.study_hash,
        "gearsweep.versions": versions(),
        "gearsweep.device": device,
    }
    run_info = {"host": host, "started": started, "wall_time": result.wall_time}
    steps = result.state["step"].astype(np.int64)
    tmp = layout.tmp_dir(task.run)
    w = _Written(task, result, inst, steps, layout, tmp, meta, run_info, host, may_write)
    written = []
    for k, lo, hi in task.parts:
        done = _write_part(w, k, lo, hi)
        if done is None:
            break
        written.append(done)
    return written
