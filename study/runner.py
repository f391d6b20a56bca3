"""``gearsweep run``: plan a study, run its missing parts (locally or on Dask), report.

A study of N instances is split into parts of ``part_size`` consecutive instance ids (fixed by
the study, recorded in ``_study.json``), and each part is written as one Parquet file. A part is
a pure function of the study and its id range, so chunking, thread or worker counts, shards and
interruptions cannot change a result. See ``docs/study.md``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gearsweep.errors import InputError
from gearsweep.kernels import inputs
from gearsweep.study import dataset, keys
from gearsweep.study.sampling import Design, build_design
from gearsweep.study.studyfile import Study, StudyError, key_of, load

#: Automatic part size: about this many instance-steps per part (~5 s on 2 cores).
TARGET_PART_STEPS = 2**22
#: Validation builds the kernel inputs in blocks of this many instances.
VALIDATE_BLOCK = 65536
#: Seconds between plain progress lines when stderr is not a terminal.
LOG_INTERVAL = float(os.environ.get("GEARSWEEP_LOG_INTERVAL", "10"))
#: A local CPU batch holds at least this many instances per thread (small parts are merged).
MIN_PER_THREAD = 4
#: A CUDA batch holds at least this many instances.
MIN_CUDA_BATCH = 16384


# --- shards ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Shard:
    """The ``index``-th (1-based) of ``count`` disjoint shares of the parts (round robin)."""

    index: int = 1
    count: int = 1

    @property
    def name(self) -> str:
        return "all" if self.count == 1 else f"shard-{self.index}-of-{self.count}"

    def parts(self, n_parts: int) -> list[int]:
        return list(range(self.index - 1, n_parts, self.count))

    @staticmethod
    def from_name(name: str) -> Shard:
        if name == "all":
            return Shard()
        _, i, _, n = name.split("-")
        return Shard(int(i), int(n))


def parse_shard(text: str | None, env: dict | None = None) -> Shard:
    """``I/N`` (1 <= I <= N), or the SLURM array variables, or the whole study."""
    env = os.environ if env is None else env
    if text is None:
        if "SLURM_ARRAY_TASK_ID" not in env or "SLURM_ARRAY_TASK_COUNT" not in env:
            return Shard()
        try:
            task = int(env["SLURM_ARRAY_TASK_ID"])
            count = int(env["SLURM_ARRAY_TASK_COUNT"])
            low = int(env.get("SLURM_ARRAY_TASK_MIN", "0"))
            step = int(env.get("SLURM_ARRAY_TASK_STEP", "1"))
        except ValueError:
            raise InputError(
                "SLURM_ARRAY_TASK_* variables are not integers: pass --shard I/N"
            ) from None
        index = (task - low) // step + 1
        if (task - low) % step or not 1 <= index <= count:
            raise InputError(
                f"cannot infer the shard from SLURM_ARRAY_TASK_ID={task} (min {low}, step "
                f"{step}, count {count}): use a plain range --array=0-{count - 1} or pass "
                "--shard I/N"
            )
        return Shard(index, count)
    i, sep, n = text.partition("/")
    try:
        index, count = int(i), int(n)
    except ValueError:
        index = count = 0
    if not sep or not 1 <= index <= count:
        raise InputError(f"--shard {text!r} is not I/N with 1 <= I <= N (e.g. --shard 2/8)")
    return Shard(index, count)


# --- plan ------------------------------------------------------------------------------------


def _jsonable(value: object) -> object:
    if isinstance(value, (np.floating, float)):
        return "auto" if math.isnan(float(value)) else float(value)
    if isinstance(value, (np.integer, int)) and not isinstance(value, bool):
        return int(value)
    return str(value) if not isinstance(value, bool) else value


@dataclass
class Plan:
    """A validated study with its design, partition and resolved description."""

    study: Study
    design: Design
    part_size: int
    steps: np.ndarray  # instance-steps per instance
    content: dict  # contents of _study.json
    param_units: dict[str, tuple[str, str]] = field(default_factory=dict)

    @property
    def hash(self) -> str:
        return self.content["hash"]

    @property
    def n(self) -> int:
        return self.study.n_instances

    @property
    def n_parts(self) -> int:
        return max(1, math.ceil(self.n / self.part_size))

    def part_range(self, k: int) -> tuple[int, int]:
        return k * self.part_size, min(self.n, (k + 1) * self.part_size)


def _validate_block(design: Design, start: int, stop: int, precision: str) -> np.ndarray:
    cols = design.columns(start, stop)
    inst = np.arange(start, stop, dtype=np.int64)
    try:
        built = inputs.build(cols, inst, precision=precision)
    except InputError as err:
        if stop - start == 1:
            r = design.study.replicates
            raise StudyError(
                f"{design.study.source}: instance {start} (cell {start // r}, "
                f"replicate {start % r}): {err}"
            ) from None
        mid = (start + stop) // 2
        _validate_block(design, start, mid, precision)
        _validate_block(design, mid, stop, precision)
        raise StudyError(f"{design.study.source}: {err}") from None  # pragma: no cover
    return built.params["total"].astype(np.int64)


def make_plan(study: Study) -> Plan:
    """Build the design and check every instance's kernel inputs; nothing is written."""
    design = build_design(study)
    precision = str(design.cell_cols["precision"][0])
    steps = np.concatenate(
        [
            _validate_block(design, a, min(a + VALIDATE_BLOCK, study.n_instances), precision)
            for a in range(0, study.n_instances, VALIDATE_BLOCK)
        ]
    )
    if study.part_size:
        part_size = min(study.part_size, study.n_instances)
    else:
        n_parts = max(1, math.ceil(int(steps.sum()) / TARGET_PART_STEPS))
        part_size = math.ceil(study.n_instances / n_parts)
    resolved = study.to_dict()
    resolved["integration"]["part_size"] = part_size
    varied = {}
    from gearsweep.study.studyfile import targets

    for name in study.grid:
        for col in targets(name):
            varied[col] = f"grid {name}"
    for name in study.random:
        for col in targets(name):
            varied[col] = f"random {name}"
    resolved["resolved_model"] = {
        col: _jsonable(values[0]) for col, values in design.cell_cols.items() if col not in varied
    }
    resolved["varied"] = varied
    # canonical values (150 and 150.0 are the same load): grid values as the keys resolve them
    resolved["grid"] = {
        name: [_jsonable(keys.resolve({name: v}, 1)[targets(name)[0]][0]) for v in values]
        for name, values in study.grid.items()
    }
    # the hash covers what determines the results: [model] and [integration] enter through
    # their resolved values, the description not at all
    hashed = {k: v for k, v in resolved.items() if k not in ("description", "model", "integration")}
    hashed["part_size"] = part_size
    digest = hashlib.sha256(json.dumps(hashed, sort_keys=True).encode()).hexdigest()[:16]
    n_parts = max(1, math.ceil(study.n_instances / part_size))
    content = {
        "format": dataset.FORMAT,
        "hash": digest,
        "study": resolved,
        "n_instances": study.n_instances,
        "n_cells": study.n_cells,
        "replicates": study.replicates,
        "part_size": part_size,
        "n_parts": n_parts,
        "history_instances": [int(i) for i in design.history_ids],
        "instance_steps": int(steps.sum()),
    }
    units = {}
    for name in study.varied:
        key = key_of(name)
        units[name] = (key.unit, key.doc)
    return Plan(study, design, part_size, steps, content, units)


# --- computing parts (locally or on a Dask worker) ---------------------------------------------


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


def compute(
    task: PartTask,
    *,
    threads: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> list[PartResult]:
    """Run the task's instances in one ensemble and write each part; [] if stopped early."""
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
    tmp = layout.tmp_dir(task.run)
    device = task.device
    with contextlib.suppress(Exception):
        device = f"{task.device} ({wp.get_device(task.device).name})"
    vers = versions()
    host = socket.gethostname()
    out = []
    steps = result.state["step"].astype(np.int64)
    for k, a, b in task.parts:
        rows = slice(a - task.start, b - task.start)
        ids = (inst[rows], inst[rows] // task.replicates, inst[rows] % task.replicates)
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
            "gearsweep.study": task.study_json,
            "gearsweep.study_hash": task.study_hash,
            "gearsweep.versions": vers,
            "gearsweep.device": device,
            "gearsweep.dt": {"unit": "s", "min": float(dt.min()), "max": float(dt.max())},
            "gearsweep.run": {
                "host": host,
                "started": started,
                "wall_time": result.wall_time,
                "instance_steps": int(steps[rows].sum()),
                "run": task.run,
            },
        }
        if hist:
            htable = dataset.history_table(hist, task.replicates)
            part["history_checksum"] = dataset.digest(htable)
            part["history_rows"] = htable.num_rows
            dataset.write_atomic(
                dataset.with_metadata(htable, dict(meta, **{"gearsweep.part": part})),
                layout.history_part(k),
                tmp,
            )
        dataset.write_atomic(
            dataset.with_metadata(table, dict(meta, **{"gearsweep.part": part})),
            layout.instance_part(k),
            tmp,
        )
        share = (b - a) / len(inst)
        out.append(
            PartResult(
                k, b - a, part["diverged"], int(steps[rows].sum()), result.wall_time * share, host
            )
        )
    return out


def dask_compute(task: PartTask, threads_by_worker: dict[str, int]) -> list[dict]:
    """Entry point on a Dask worker: engine threads as the client planned for this worker."""
    from distributed import get_worker

    try:
        worker = get_worker()
        threads = threads_by_worker.get(worker.address) or max(
            1, (os.cpu_count() or 1) // max(1, worker.state.nthreads)
        )
    except ValueError:  # not on a worker (e.g. a synchronous scheduler)
        threads = 1
    return [r.__dict__ for r in compute(task, threads=threads)]


# --- progress --------------------------------------------------------------------------------


def _hms(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


class Progress:
    """A tqdm bar on a terminal, else a plain line every ``LOG_INTERVAL`` seconds."""

    def __init__(self, total_instances: int, total_steps: int, stream):
        self.total = total_instances
        self.steps = max(total_steps, 1)
        self.stream = stream
        self.start = time.perf_counter()
        self.last_log = self.start
        self.bar = None
        self.done = 0.0
        if total_instances and hasattr(stream, "isatty") and stream.isatty():
            from tqdm import tqdm

            self.bar = tqdm(
                total=total_instances,
                file=stream,
                unit=" inst",
                dynamic_ncols=True,
                bar_format="{l_bar}{bar}| {n:.0f}/{total_fmt} instances "
                "[{elapsed}<{remaining}, {rate_fmt}]",
            )

    def update(self, done_steps: int) -> None:
        done = self.total * min(done_steps, self.steps) / self.steps
        if self.bar is not None:
            self.bar.update(done - self.done)
        else:
            now = time.perf_counter()
            if now - self.last_log >= LOG_INTERVAL:
                self.last_log = now
                self._line(done, now)
        self.done = done

    def _line(self, done: float, now: float) -> None:
        rate = done / max(now - self.start, 1e-9)
        eta = (self.total - done) / rate if rate > 0 else math.inf
        pct = 100.0 * done / self.total if self.total else 100.0
        print(
            f"gearsweep: {done:.0f}/{self.total} instances ({pct:.1f} %), "
            f"{rate:.3g} instances/s, ETA {_hms(eta)}",
            file=self.stream,
            flush=True,
        )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# --- the run ---------------------------------------------------------------------------------


@dataclass
class RunOptions:
    output: str | None = None
    device: str = "cpu"
    overwrite: bool = False
    shard: str | None = None
    dask: str | None = None
    threads: int | None = None


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover
        return os.cpu_count() or 1


def _batches(plan: Plan, todo: list[int], min_size: int) -> list[list[int]]:
    """Group consecutive parts until a group holds ``min_size`` instances."""
    out: list[list[int]] = []
    for k in todo:
        if out and out[-1][-1] == k - 1:
            a = plan.part_range(out[-1][0])[0]
            b = plan.part_range(out[-1][-1])[1]
            if b - a < min_size:
                out[-1].append(k)
                continue
        out.append([k])
    return out


def _task(plan: Plan, root: Path, run: str, parts: list[int], device: str) -> PartTask:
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
    )


class _Stop:
    """Sets a flag on SIGINT / SIGTERM (main thread only) and restores the handlers."""

    def __init__(self):
        self.signal: int | None = None
        self.old = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self.old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        self.signal = signum

    def __call__(self) -> bool:
        return self.signal is not None

    def __exit__(self, *exc):
        for sig, handler in self.old.items():
            signal.signal(sig, handler)


def run(study_path: str, options: RunOptions, out=None, err=None) -> int:
    """Run (or resume) a study; returns the exit code."""
    out = out or sys.stdout
    err = err or sys.stderr
    t0 = time.perf_counter()
    study = load(study_path)
    shard = parse_shard(options.shard)
    if options.threads is not None and options.threads < 1:
        raise InputError(f"--threads {options.threads}: allowed --threads >= 1")
    plan = make_plan(study)
    if options.dask is None:
        from gearsweep.study import engine

        engine.check_device(options.device)
    root = Path(options.output or Path("data") / study.name)
    if options.dask:
        root = root.absolute()  # the workers write there: a path on a shared file system
    mode = dataset.check_output(root, plan.content, options.overwrite)
    client = connect_dask(options.dask) if options.dask else None
    try:
        return _run_prepared(plan, root, mode, shard, options, client, out, err, t0)
    finally:
        if client is not None:
            client.close()


def _run_prepared(plan, root, mode, shard, options, client, out, err, t0) -> int:
    layout = dataset.Layout(root, plan.n_parts)
    mine = shard.parts(plan.n_parts)

    def conflicts(other: str) -> bool:
        try:
            theirs = Shard.from_name(other)
        except ValueError:
            return True
        return bool(set(theirs.parts(plan.n_parts)) & set(mine)) or mode == "replace"

    root.mkdir(parents=True, exist_ok=True)
    lock = dataset.acquire(root, shard.name, conflicts)
    try:
        if mode == "replace":
            dataset.clear(root)
        dataset.write_study_file(root, plan.content)
        tmp = layout.tmp_dir(shard.name)
        if tmp.exists():
            for path in tmp.iterdir():
                path.unlink()
        return _run_locked(plan, layout, shard, mine, options, client, out, err, t0)
    finally:
        lock.release()


def _run_locked(plan, layout, shard, mine, options, client, out, err, t0) -> int:
    hist = plan.design.history_ids
    todo, done_rows, done_div, devices = [], 0, 0, set()
    for k in mine:
        a, b = plan.part_range(k)
        check = dataset.check_part(layout, k, a, b, plan.hash, hist)
        if check.state == "complete":
            done_rows += check.rows
            done_div += check.diverged
            devices.add(check.device.split(" ")[0])
            continue
        if check.state == "broken":
            print(f"gearsweep: part {k} is broken ({check.reason}); redoing it", file=err)
            dataset.remove_part(layout, k)
        todo.append(k)
    where = f"shard {shard.index}/{shard.count}, " if shard.count > 1 else ""
    n_todo = sum(plan.part_range(k)[1] - plan.part_range(k)[0] for k in todo)
    steps_todo = int(sum(plan.steps[slice(*plan.part_range(k))].sum() for k in todo))
    engine_where = f"Dask {options.dask}" if options.dask else options.device
    print(
        f"gearsweep: study '{plan.study.name}' (hash {plan.hash}), {plan.n} instances in "
        f"{plan.n_parts} parts of {plan.part_size} -> {layout.root}",
        file=err,
    )
    print(
        f"gearsweep: {where}{len(mine) - len(todo)} of {len(mine)} parts done, "
        f"{len(todo)} to run ({n_todo} instances) on {engine_where}",
        file=err,
        flush=True,
    )
    if devices and options.dask is None and options.device not in devices:
        print(
            f"gearsweep: note: completed parts were computed on {', '.join(sorted(devices))},"
            f" this run uses {options.device}",
            file=err,
        )
    start = time.perf_counter()
    results: list[PartResult] = []
    progress = Progress(n_todo, steps_todo, err)
    stopper = _Stop()
    try:
        with stopper:
            if options.dask:
                results = _run_dask(plan, layout, shard, todo, options, progress, stopper, client)
            else:
                results = _run_local(plan, layout, shard, todo, options, progress, stopper)
    finally:
        progress.close()
    wall = time.perf_counter() - start
    n_run = sum(r.rows for r in results)
    steps = sum(r.instance_steps for r in results)
    diverged = sum(r.diverged for r in results)
    complete = sum(
        dataset.check_part(layout, k, *plan.part_range(k), plan.hash, hist, full=False).state
        == "complete"
        for k in range(plan.n_parts)
    )
    _summary(
        out,
        plan,
        layout,
        shard,
        n_run,
        done_rows,
        diverged + done_div,
        wall,
        steps,
        complete,
        time.perf_counter() - t0,
    )
    if stopper.signal is not None:
        print(
            f"gearsweep: interrupted by signal {stopper.signal}; {len(results)} parts written"
            f" by this run, run the same command again to resume",
            file=err,
        )
        return 128 + stopper.signal
    return 0


def _summary(
    out, plan, layout, shard, n_run, n_before, diverged, wall, steps, complete, total_wall
) -> None:
    rate = n_run / wall if wall > 0 else 0.0
    srate = steps / wall if wall > 0 else 0.0
    which = f" (shard {shard.index}/{shard.count})" if shard.count > 1 else ""
    state = "complete" if complete == plan.n_parts else "incomplete"
    print(
        f"study {plan.study.name}{which}: {n_run} instances run now, {n_before} already done,"
        f" {diverged} diverged",
        file=out,
    )
    print(
        f"wall time {wall:.1f} s computing ({total_wall:.1f} s in all), {rate:.4g} instances/s,"
        f" {srate:.4g} instance-steps/s",
        file=out,
    )
    print(
        f"dataset {layout.root}: {state}, {complete} of {plan.n_parts} parts", file=out, flush=True
    )


def _run_local(plan, layout, shard, todo, options, progress, stopper) -> list[PartResult]:
    import warp as wp

    from gearsweep.study import engine

    threads = options.threads or _cores()
    cpu = wp.get_device(engine.check_device(options.device)).is_cpu
    min_size = MIN_PER_THREAD * threads if cpu else MIN_CUDA_BATCH
    results: list[PartResult] = []
    base = 0
    for group in _batches(plan, todo, min_size):
        task = _task(plan, layout.root, shard.name, group, options.device)
        done = compute(
            task,
            threads=threads,
            progress=lambda d, t, b=base: progress.update(b + d),
            should_stop=stopper,
        )
        if not done:
            break
        results.extend(done)
        base += int(sum(plan.steps[slice(*plan.part_range(k))].sum() for k in group))
        progress.update(base)
        if stopper():
            break
    return results


def connect_dask(address: str):
    """A ``distributed.Client`` on ``address`` (refused in one line where none answers)."""
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover
        raise InputError(
            "--dask needs the 'distributed' package: pip install 'dask[distributed]'"
        ) from None
    timeout = float(os.environ.get("GEARSWEEP_DASK_TIMEOUT", "20"))
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(
            f"--dask {address}: no Dask scheduler answers there ({type(exc).__name__}: {exc})"
        ) from None


def _run_dask(plan, layout, shard, todo, options, progress, stopper, client) -> list[PartResult]:
    from distributed import as_completed

    results: list[PartResult] = []
    if not todo:
        return results
    workers = client.scheduler_info()["workers"]
    if not workers:
        client.wait_for_workers(1, timeout=300)
        workers = client.scheduler_info()["workers"]
    cpus = client.run(_cores)
    per_host: dict[str, int] = {}
    for info in workers.values():
        per_host[info["host"]] = per_host.get(info["host"], 0) + info["nthreads"]
    threads = {
        addr: max(1, cpus.get(addr, 1) // per_host[info["host"]]) for addr, info in workers.items()
    }
    futures = {
        client.submit(
            dask_compute,
            _task(plan, layout.root, shard.name, [k], options.device),
            threads,
            pure=False,
            key=f"gearsweep-{plan.hash}-part-{k}-{os.getpid()}",
        ): k
        for k in todo
    }
    base = 0
    failed = []
    for fut in as_completed(list(futures)):
        if stopper():
            break
        try:
            for r in fut.result():
                results.append(PartResult(**r))
                base += int(plan.steps[slice(*plan.part_range(r["index"]))].sum())
        except Exception as exc:  # a task's error, reported after the others finish
            failed.append(f"part {futures[fut]}: {type(exc).__name__}: {exc}")
        progress.update(base)
    if stopper():
        client.cancel(list(futures))
    if failed:
        raise InputError(f"{len(failed)} parts failed on the Dask cluster; first: {failed[0]}")
    return results


# --- status ----------------------------------------------------------------------------------


def status(path: str, *, verify: bool = False, as_json: bool = False, out=None) -> int:
    """Print how far a dataset is; exit code 0."""
    out = out or sys.stdout
    root = Path(path)
    content = dataset.read_study_file(root)
    if content is None:
        raise dataset.DatasetError(f"'{root}' is not a gearsweep dataset (no {dataset.STUDY_FILE})")
    n_parts, size, n = content["n_parts"], content["part_size"], content["n_instances"]
    layout = dataset.Layout(root, n_parts)
    hist = np.asarray(content["history_instances"], dtype=np.int64)
    checks = [
        dataset.check_part(
            layout, k, k * size, min(n, (k + 1) * size), content["hash"], hist, full=verify
        )
        for k in range(n_parts)
    ]
    by = {s: [c for c in checks if c.state == s] for s in ("complete", "missing", "broken")}
    rows = sum(c.rows for c in by["complete"])
    report = {
        "dataset": str(root),
        "study": content["study"]["name"],
        "hash": content["hash"],
        "instances": n,
        "instances_done": rows,
        "parts": n_parts,
        "parts_complete": len(by["complete"]),
        "parts_missing": len(by["missing"]),
        "parts_broken": len(by["broken"]),
        "diverged": sum(c.diverged for c in by["complete"]),
        "running": dataset.running(root),
        "complete": len(by["complete"]) == n_parts,
    }
    if as_json:
        print(json.dumps(report, indent=2), file=out)
        return 0
    pct = 100.0 * rows / n if n else 100.0
    print(f"dataset {root}: study '{report['study']}' (hash {report['hash']})", file=out)
    print(f"  {rows} of {n} instances done ({pct:.1f} %), {report['diverged']} diverged", file=out)
    print(
        f"  parts: {len(by['complete'])} complete, {len(by['missing'])} missing, "
        f"{len(by['broken'])} broken, of {n_parts} (part size {size})",
        file=out,
    )
    for c in by["broken"]:
        print(f"  broken part {c.index}: {c.reason}", file=out)
    for run_name, who in report["running"].items():
        print(f"  running: {run_name} ({who})", file=out)
    state = (
        "complete"
        if report["complete"]
        else ("incomplete: run `gearsweep run STUDY.toml` again to finish it")
    )
    print(f"  {state}", file=out)
    return 0
