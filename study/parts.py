"""Computing parts: a :class:`PartTask` holds everything needed to compute consecutive parts of
a plan and write them as Parquet files; :func:`compute` runs it, locally or on a Dask worker
(the task is picklable)."""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gearsweep.study import dataset
from gearsweep.study.plan import Plan


@dataclass
class PartTask:
    """Everything needed to compute and write consecutive parts; picklable for Dask."""

    root: str
    run: str
    parts: list[tuple[int, int, int]]  # (index, start, stop), consecutive
    n_parts: int
    cols: dict[str, np.ndarray]
    params: dict[str, np.ndarray]
    param_units: dict[str, tuple[str, str]]
    replicates: int
    history_ids: list[int]
    samples_per_period: int
    study_json: str
    study_hash: str
    device: str
    lock_token: str = ""  # the run's lock holding (Dask: checked before computing and writing)

    @property
    def start(self) -> int:
        return self.parts[0][1]

    @property
    def stop(self) -> int:
        return self.parts[-1][2]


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
    ranges = [(k, *plan.part_range(k)) for k in parts]
    a, b = ranges[0][1], ranges[-1][2]
    hist = plan.design.history_ids
    return PartTask(
        root=str(root),
        run=run,
        parts=ranges,
        n_parts=plan.n_parts,
        cols=plan.design.columns(a, b),
        params=plan.design.parameters(a, b),
        param_units=plan.param_units,
        replicates=plan.study.replicates,
        history_ids=[int(i) for i in hist[(hist >= a) & (hist < b)]],
        samples_per_period=plan.study.histories.samples_per_period,
        study_json=json.dumps(plan.content["study"], sort_keys=True),
        study_hash=plan.hash,
        device=device,
        lock_token=lock_token,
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
    layout: dataset.Layout
    tmp: Path
    meta: dict  # the metadata every file of the task shares
    run_info: dict  # host, start and wall time of the ensemble
    host: str
    may_write: Callable[[], bool] | None = None


def _write(w: _Written, table, path: Path) -> bool:
    return dataset.write_atomic(table, path, w.tmp, w.may_write)


def _write_part(w: _Written, k: int, a: int, b: int) -> PartResult | None:
    """Write part ``k`` (history file first); None where ``w.may_write`` stopped it."""
    task, result = w.task, w.result
    rows = slice(a - task.start, b - task.start)
    inst = w.inst[rows]
    ids = (inst, inst // task.replicates, inst % task.replicates)
    params = {n: v[rows] for n, v in task.params.items()}
    stats = {n: v[rows] for n, v in result.stats.items()}
    derived = {n: v[rows] for n, v in result.derived.items()}
    table = dataset.instance_table(
        ids, params, stats, derived, task.param_units, result.strobes[rows, :, 0]
    )
    hist = {i: h for i, h in result.histories.items() if a <= i < b}
    part = {
        "index": k,
        "start": a,
        "stop": b,
        "rows": b - a,
        "checksum": dataset.digest(table),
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
        htable = dataset.history_table(hist, task.replicates)
        part["history_checksum"] = dataset.digest(htable)
        part["history_rows"] = htable.num_rows
        htable = dataset.with_metadata(htable, dict(meta, **{"gearsweep.part": part}))
        if not _write(w, htable, w.layout.history_part(k)):
            return None
    table = dataset.with_metadata(table, dict(meta, **{"gearsweep.part": part}))
    if not _write(w, table, w.layout.instance_part(k)):
        return None
    share = (b - a) / len(w.inst)
    return PartResult(
        k, b - a, part["diverged"], int(w.steps[rows].sum()), result.wall_time * share, w.host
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

    from gearsweep.study import engine

    inst = np.arange(task.start, task.stop, dtype=np.int64)
    started = time.time()
    result = engine.run_ensemble(
        task.cols,
        inst,
        device=task.device,
        threads=threads,
        history_ids=task.history_ids,
        history_samples_per_period=task.samples_per_period,
        progress=progress,
        should_stop=should_stop,
    )
    if not result.completed:
        return []
    layout = dataset.Layout(Path(task.root), task.n_parts)
    device = task.device
    with contextlib.suppress(Exception):
        device = f"{task.device} ({wp.get_device(task.device).name})"
    host = socket.gethostname()
    meta = {
        "gearsweep.study": task.study_json,
        "gearsweep.study_hash": task.study_hash,
        "gearsweep.versions": versions(),
        "gearsweep.device": device,
    }
    run_info = {"host": host, "started": started, "wall_time": result.wall_time}
    steps = result.state["step"].astype(np.int64)
    tmp = layout.tmp_dir(task.run)
    w = _Written(task, result, inst, steps, layout, tmp, meta, run_info, host, may_write)
    written = []
    for k, a, b in task.parts:
        done = _write_part(w, k, a, b)
        if done is None:
            break
        written.append(done)
    return written
