"""``gearsweep run``: plan a study, run its missing parts (locally or on Dask), report."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from gearsweep.errors import DatasetError, InputError
from gearsweep.study.config.studyfile import Study
from gearsweep.study.dataset import layout as dataset_layout
from gearsweep.study.dataset import locks as dataset_locks
from gearsweep.study.dataset import record, verify
from gearsweep.study.dataset.status import status
from gearsweep.study.run import continuation, engine
from gearsweep.study.run.cluster import connect_dask, run_dask
from gearsweep.study.run.context import (
    MIN_CUDA_BATCH,
    MIN_PER_THREAD,
    READ_ONLY,
    Progress,
    RunContext,
    RunOptions,
    Stop,
    log_interval,
)
from gearsweep.study.run.parts import PartResult, compute, cores
from gearsweep.study.run.plan import (
    Plan,
    Shard,
    env_seconds,
    estimate,
    grown,
    load_study,
    make_plan,
    parse_shard,
    summary,
)

__all__ = ["Progress", "RunOptions", "Shard", "make_plan", "parse_shard", "run", "status"]


@dataclass
class _Survey:
    """The shard's parts before the run: those to run, and what the complete ones hold."""

    todo: list[int] = field(default_factory=list)
    done_rows: int = 0
    done_diverged: int = 0
    devices: set[str] = field(default_factory=set)


def check_environment() -> None:
    """Refuse bad values of the environment variables a run reads, before any work."""
    log_interval()
    env_seconds("GEARSWEEP_DASK_TIMEOUT", 20.0, positive=True)
    env_seconds("GEARSWEEP_DASK_WORKER_TIMEOUT", 300.0, positive=True)


def _validation_progress(err: TextIO):
    """A callback of :func:`make_plan`: a line every ``log_interval()`` s on big studies."""
    last = [time.perf_counter()]
    interval = log_interval()

    def report(done: int, total: int) -> None:
        now = time.perf_counter()
        if done < total and now - last[0] >= interval:
            last[0] = now
            print(f"gearsweep: validating: {done} of {total} instances checked", file=err)

    return report


def run(
    study_path: str,
    options: RunOptions,
    out=None,
    err=None,
    *,
    sets: dict[str, str] | None = None,
    dry_run: bool = False,
) -> int:
    """Run (or resume, or grow) a study file; returns the exit code. ``sets``: ``--set``
    overrides of the study file (:func:`gearsweep.study.run.plan.with_sets`); ``dry_run``:
    print the plan and its cost (:func:`gearsweep.study.run.plan.summary`), write nothing."""
    t0 = time.perf_counter()
    check_environment()
    for option, value in (("--output", options.output), ("--dask", options.dask)):
        if value is not None and not str(value).strip():
            raise InputError(f"{option} {value!r} is empty: give a value or leave the option out")
    study = load_study(study_path, sets)
    return run_study(study, options, out, err, dry_run=dry_run, started=t0)


def run_study(
    study: Study,
    options: RunOptions,
    out=None,
    err=None,
    *,
    dry_run: bool = False,
    started: float | None = None,
) -> int:
    """Run (or resume, or grow) a validated study (see :func:`run`); ``started``: the
    :func:`time.perf_counter` time the command started (default now)."""
    out = out or sys.stdout
    err = err or sys.stderr
    t0 = time.perf_counter() if started is None else started
    check_environment()
    shard = parse_shard(options.shard)
    if options.threads is not None and options.threads < 1:
        raise InputError(f"--threads {options.threads}: allowed --threads >= 1")
    root = Path(options.output or Path("data") / study.name)
    if study.continuation and (options.dask or shard.count > 1):
        raise InputError(
            f"study '{study.name}' has a [continuation] table: its steps run one after another "
            "on this machine; run it without --dask and --shard"
        )
    if options.dask:
        root = root.absolute()  # the workers write there: a path on a shared file system
    plan, mode = prepare(
        study, root, overwrite=options.overwrite, progress=_validation_progress(err)
    )
    if options.dask is None and not dry_run:
        engine.check_device(options.device)
    if mode == "grow" and shard.count > 1:
        raise InputError(
            f"dataset '{root}' grows to replicates = {study.replicates}: run it once "
            f"without --shard (it records the new replicates), then the shards"
        )
    if dry_run:
        return _dry_run(plan, root, shard, mode, options, out)
    client = connect_dask(options.dask) if options.dask else None
    layout = dataset_layout.Layout(root, plan.n_parts)
    ctx = RunContext(plan, layout, shard, options, client, out, err, t0)
    try:
        return _run_prepared(ctx, mode)
    finally:
        if client is not None:
            client.close()


def prepare(
    study: Study,
    root: Path,
    *,
    overwrite: bool = False,
    progress=None,
) -> tuple[Plan, str]:
    """The plan of running ``study`` into ``root`` and what the run does there: 'new',
    'resume' (with the dataset's refinement rounds), 'replace' (``overwrite``) or 'grow' (a
    higher replicate count, :func:`gearsweep.study.run.plan.grown`); nothing is written.
    ``progress``: the validation callback of :func:`make_plan`."""
    if study.continuation:  # one part per step (study/run/continuation.py)
        plan = continuation.make_chain_plan(study, progress=progress)
    else:
        plan = make_plan(study, progress=progress)
    bigger = None if overwrite or study.continuation else _grown(study, plan, root)
    if bigger is not None:
        plan = bigger
    mode = record.check_output(root, plan.content, overwrite)
    if mode == "resume" and bigger is None:  # a refined dataset: its rounds are part of it
        rounds = (record.read_study_file(root) or {}).get("rounds")
        if rounds:
            plan = make_plan(study, rounds=rounds)
    return plan, "grow" if bigger is not None else mode


def _grown(study: Study, plan: Plan, root: Path) -> Plan | None:
    """The plan growing the dataset in ``root`` to the study's higher replicate count, or
    None (no dataset there, the same study, or another one: :func:`record.check_output`
    decides)."""
    try:
        old = record.read_study_file(root) if root.is_dir() else None
    except DatasetError:
        return None  # check_output says what is wrong with it
    if old is None or old.get("hash") == plan.hash:
        return None
    return grown(study, plan, old, root)


def _dry_run(
    plan: Plan, root: Path, shard: Shard, mode: str, options: RunOptions, out: TextIO
) -> int:
    """Print what the run would compute and its estimated kernel time (nothing is written)."""
    s = summary(plan, root if mode in ("resume", "grow") else None, shard.parts(plan.n_parts))
    device = "cpu" if options.dask else options.device
    cost = estimate(plan, s["todo_instance_steps"], device=device, threads=options.threads)
    cal = cost["calibration"]
    took = (
        f"  estimated time: {_seconds(cost['estimated_seconds'])} of kernel on this "
        f"machine (calibration: {cal['instances']} instances, {cal['rate']:.3g} "
        "instance-steps/s; writing the parts adds ~20 %)\n"
        if cal
        else ""
    )
    what = {
        "new": "a new dataset",
        "resume": "resume",
        "replace": "replace (--overwrite)",
        "grow": f"grow to {s['replicates_max']} replicates per cell",
    }
    print(
        f"study {s['study']} (hash {s['hash']}) into {root}: {what.get(mode, mode)}\n"
        f"  plan: {s['instances']} instances ({s['cells']} cells x {s['replicates_min']}"
        + (f" .. {s['replicates_max']}" if s["replicates_max"] != s["replicates_min"] else "")
        + f" replicates), {s['instance_steps']} instance-steps, {s['parts']} parts of up to "
        f"{s['part_size']}\n"
        f"  to compute{'' if shard.count == 1 else f' ({shard.name})'}: {s['todo_instances']} "
        f"instances, {s['todo_instance_steps']} instance-steps, {s['todo_parts']} parts\n"
        f"{took}  dry run: nothing written",
        file=out,
    )
    return 0


def _seconds(t: float) -> str:
    """A duration [s] as ``12.3 s``, ``4.5 min`` or ``2.1 h``."""
    if t < 120:
        return f"{t:.3g} s"
    return f"{t / 60:.3g} min" if t < 7200 else f"{t / 3600:.3g} h"


def _lock(ctx: RunContext, mode: str) -> dataset_locks.RunLock:
    """Create the dataset directory and take the shard's lock."""
    mine = set(ctx.mine)

    def conflicts(other: str) -> bool:
        try:
            theirs = Shard.from_name(other)
        except ValueError:
            return True
        return bool(set(theirs.parts(ctx.plan.n_parts)) & mine) or mode == "replace"

    ctx.layout.root.mkdir(parents=True, exist_ok=True)
    locks = ctx.layout.root / dataset_layout.LOCKS
    if mode == "replace" and (locks.is_file() or locks.is_symlink()):
        locks.unlink()  # a file there holds no lock: --overwrite starts the layout over
    return dataset_locks.acquire(ctx.layout.root, ctx.shard.name, conflicts)


def _run_prepared(ctx: RunContext, mode: str) -> int:
    """Take the shard's lock, prepare the directory, run."""
    root = ctx.layout.root
    try:
        ctx.lock = _lock(ctx, mode)
    except OSError as err:
        if err.errno in READ_ONLY:
            return _read_only(ctx, mode, err)
        raise
    try:
        if mode == "replace":
            _clear(ctx)
        if mode == "grow":  # the new replicates, as a round, before their parts are computed
            record.update_study_file(root, ctx.plan.content)
        else:
            record.write_study_file(root, ctx.plan.content)
        move_aside_strays(ctx)
        tmp = ctx.layout.tmp_dir(ctx.shard.name)
        if tmp.is_dir():
            for path in tmp.iterdir():  # a run's own temporary files, nothing else
                if path.is_file() and record.OWN_NAMES[dataset_layout.TMP].fullmatch(path.name):
                    path.unlink()
        return run_locked(ctx)
    finally:
        ctx.lock.release()


def _clear(ctx: RunContext) -> None:
    """``--overwrite``: delete the old dataset's own files, and say what was left."""
    removed, left = record.clear(ctx.layout.root)
    if not left:
        return
    print(
        f"gearsweep: --overwrite deleted {removed} files of the old dataset and left "
        f"{len(left)} entries that are not its own: {_some(left, ctx.layout.root)}",
        file=ctx.err,
    )


def _some(paths: list[Path], root: Path) -> str:
    """The first three of ``paths`` relative to ``root``, and how many more."""
    names = [str(p.relative_to(root)) for p in paths]
    more = f" and {len(names) - 3} more" if len(names) > 3 else ""
    return ", ".join(names[:3]) + more


def move_aside_strays(ctx: RunContext) -> None:
    """Move files that are not parts of the study aside (readers would count them)."""
    found = verify.strays(ctx.layout.root, ctx.plan.content)
    if not found:
        return
    dest = verify.move_strays(ctx.layout.root, found)
    print(
        f"gearsweep: moved {len(found)} entries that are not parts of this study aside to "
        f"{dest} (readers of the directory would count them): {_some(found, ctx.layout.root)}",
        file=ctx.err,
    )


def _read_only(ctx: RunContext, mode: str, err: OSError) -> int:
    """A dataset this process may not write: fine where it is complete, else one line."""
    if mode == "resume":
        got = _survey(ctx, repair=False)
        if not got.todo and not verify.strays(ctx.layout.root, ctx.plan.content):
            _announce(ctx, got)
            _summary(ctx, got, [], 0.0)
            return 0
    raise OSError(err.errno, err.strerror, err.filename) from None


def _survey(ctx: RunContext, repair: bool = True) -> _Survey:
    """Check the shard's parts; broken ones are removed and redone (``repair``)."""
    plan, hist = ctx.plan, ctx.plan.design.history_ids
    got = _Survey()
    for k in ctx.mine:
        check = verify.check_part(ctx.layout, k, plan.part_ids(k), plan.hash, hist)
        if check.state == "complete":
            got.done_rows += check.rows
            got.done_diverged += check.diverged
            got.devices.add(check.device.split(" ")[0])
            continue
        if check.state == "broken" and repair:
            print(f"gearsweep: part {k} is broken ({check.reason}); redoing it", file=ctx.err)
            verify.remove_part(ctx.layout, k)
        got.todo.append(k)
    return got


def _announce(ctx: RunContext, got: _Survey) -> None:
    plan, shard, options, err = ctx.plan, ctx.shard, ctx.options, ctx.err
    where = f"shard {shard.index}/{shard.count}, " if shard.count > 1 else ""
    n_todo = sum(plan.part_rows(k) for k in got.todo)
    engine_where = f"Dask {options.dask}" if options.dask else options.device
    print(
        f"gearsweep: study '{plan.study.name}' (hash {plan.hash}), {plan.n} instances in "
        f"{plan.n_parts} parts of {plan.part_size} -> {ctx.layout.root}",
        file=err,
    )
    print(
        f"gearsweep: {where}{len(ctx.mine) - len(got.todo)} of {len(ctx.mine)} parts done, "
        f"{len(got.todo)} to run ({n_todo} instances) on {engine_where}",
        file=err,
        flush=True,
    )
    if got.devices and options.dask is None and options.device not in got.devices:
        print(
            f"gearsweep: note: completed parts were computed on {', '.join(sorted(got.devices))},"
            f" this run uses {options.device}",
            file=err,
        )


def run_locked(ctx: RunContext) -> int:
    got = _survey(ctx)
    _announce(ctx, got)
    plan = ctx.plan
    start = time.perf_counter()
    results: list[PartResult] = []
    progress = Progress(
        sum(plan.part_rows(k) for k in got.todo), sum(plan.part_steps(k) for k in got.todo), ctx.err
    )
    stopper = Stop()
    try:
        with stopper:
            if ctx.plan.content.get("chain"):
                results = continuation.run_steps(ctx, got.todo, progress, stopper)
            elif ctx.options.dask:
                results = run_dask(ctx, got.todo, progress, stopper)
            else:
                results = _run_local(ctx, got.todo, progress, stopper)
    finally:
        progress.close()
    _summary(ctx, got, results, time.perf_counter() - start)
    if stopper.signal is not None:
        print(
            f"gearsweep: interrupted by signal {stopper.signal}; {len(results)} parts written"
            f" by this run, run the same command again to resume",
            file=ctx.err,
        )
        return 128 + stopper.signal
    return 0


def _summary(ctx: RunContext, got: _Survey, results: list[PartResult], wall: float) -> None:
    plan, shard, out = ctx.plan, ctx.shard, ctx.out
    n_run = sum(r.rows for r in results)
    steps = sum(r.instance_steps for r in results)
    diverged = sum(r.diverged for r in results) + got.done_diverged
    hist = plan.design.history_ids
    complete = sum(
        verify.check_part(ctx.layout, k, plan.part_ids(k), plan.hash, hist, full=False).state
        == "complete"
        for k in range(plan.n_parts)
    )
    total_wall = time.perf_counter() - ctx.t0
    rate = n_run / wall if wall > 0 else 0.0
    srate = steps / wall if wall > 0 else 0.0
    which = f" (shard {shard.index}/{shard.count})" if shard.count > 1 else ""
    stray = verify.strays(ctx.layout.root, plan.content)
    state = "complete" if complete == plan.n_parts and not stray else "incomplete"
    if stray:
        state += f" ({len(stray)} entries that are not parts of the study: see gearsweep status)"
    print(
        f"study {plan.study.name}{which}: {n_run} instances run now, {got.done_rows} already "
        f"done, {diverged} diverged",
        file=out,
    )
    print(
        f"wall time {wall:.1f} s computing ({total_wall:.1f} s in all), {rate:.4g} instances/s,"
        f" {srate:.4g} instance-steps/s",
        file=out,
    )
    print(
        f"dataset {ctx.layout.root}: {state}, {complete} of {plan.n_parts} parts",
        file=out,
        flush=True,
    )


def _batches(plan: Plan, todo: list[int], min_size: int) -> list[list[int]]:
    """Group consecutive parts until a group holds ``min_size`` instances."""
    out: list[list[int]] = []
    for k in todo:
        if out and out[-1][-1] == k - 1 and sum(plan.part_rows(j) for j in out[-1]) < min_size:
            out[-1].append(k)
            continue
        out.append([k])
    return out


def _run_local(ctx: RunContext, todo: list[int], progress: Progress, stopper) -> list[PartResult]:
    import warp as wp

    options = ctx.options
    threads = options.threads or cores()
    cpu = wp.get_device(engine.check_device(options.device)).is_cpu
    min_size = MIN_PER_THREAD * threads if cpu else MIN_CUDA_BATCH
    results: list[PartResult] = []
    base = 0
    for group in _batches(ctx.plan, todo, min_size):
        done = compute(
            ctx.task(group),
            threads=threads,
            progress=lambda d, t, b=base: progress.update(b + d),
            should_stop=stopper,
        )
        if not done:
            break
        results.extend(done)
        base += sum(ctx.plan.part_steps(k) for k in group)
        progress.update(base)
        if stopper():
            break
    return results
