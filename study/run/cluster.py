"""``gearsweep run --dask ADDRESS``: the parts of a run as tasks on a Dask cluster. Each worker
computes whole parts with :func:`gearsweep.study.run.parts.compute` and writes them into the
dataset (a path on a shared file system), with as many engine threads as its share of its
host's cores.

The client never blocks for long: it polls its futures and the scheduler's workers every
``POLL`` seconds, so a signal stops it within seconds, a cluster without workers is reported
("waiting for workers") and refused after ``GEARSWEEP_DASK_WORKER_TIMEOUT`` seconds, and on a
stop it marks its lock as stopping, cancels its futures and waits ``STOP_GRACE`` seconds before
the lock is released. A task asks the lock before each segment and before each file it writes
(:func:`gearsweep.study.dataset.locks.lock_live`), so no part is written after its client
stopped."""

from __future__ import annotations

import contextlib
import logging
import os
import threading
import time

from gearsweep.errors import InputError
from gearsweep.study.dataset import locks
from gearsweep.study.run import context
from gearsweep.study.run.context import Progress, RunContext
from gearsweep.study.run.parts import PartResult, PartTask, compute, cores
from gearsweep.study.run.plan import env_seconds

#: Seconds between two looks at the futures and the workers.
POLL = 0.5
#: Seconds to fetch a finished task's result before looking again (its worker may be gone).
RESULT_TIMEOUT = 2.0
#: Seconds between a stop (lock marked stopping, futures cancelled) and the lock's release.
STOP_GRACE = 1.0


def connect_dask(address: str):
    """A ``distributed.Client`` on ``address`` (refused in one line where none answers)."""
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover
        raise InputError(
            "--dask needs the 'distributed' package: pip install 'dask[distributed]'"
        ) from None
    timeout = env_seconds("GEARSWEEP_DASK_TIMEOUT", 20.0, positive=True)
    try:
        client = Client(address, timeout=timeout)
    except Exception as exc:  # OSError, TimeoutError, ValueError for a bad address, ...
        raise InputError(
            f"--dask {address}: no Dask scheduler answers there within {timeout:g} s "
            f"({type(exc).__name__}: {exc}); start one or check the address "
            "(GEARSWEEP_DASK_TIMEOUT sets the wait)"
        ) from None
    # a lost scheduler is one line of ours (run_dask), not distributed's logged tracebacks; nor
    # is a stop: futures cancelled on SIGTERM leave distributed's wait task with an AllExit
    # that asyncio logs ("Task exception was never retrieved") as the process shuts down
    for name in ["asyncio", *logging.root.manager.loggerDict]:
        if name in ("asyncio", "distributed") or name.startswith("distributed."):
            logging.getLogger(name).setLevel(logging.CRITICAL)
    return client


#: Held by a worker process's task while it computes: Warp's kernel building is not
#: thread-safe (a worker with ``--nthreads 2`` failed tasks with mismatched Warp struct types, as
#: two threads built the same kernel variant at once), so the tasks of one process run one at a
#: time; ``--nthreads 1`` workers (one per core group) lose nothing.
_TASK_LOCK = threading.Lock()


def one_at_a_time(call):
    """``call()`` while no other task of this worker process computes."""
    with _TASK_LOCK:
        return call()


def dask_compute(task: PartTask, threads_by_worker: dict[str, int]) -> list[dict]:
    """Entry point on a Dask worker: engine threads as the client planned for this worker;
    stops (and writes nothing) once the client's lock is no longer live."""
    from distributed import get_worker

    try:
        worker = get_worker()
        threads = threads_by_worker.get(worker.address) or max(
            1, (os.cpu_count() or 1) // max(1, worker.state.nthreads)
        )
    except ValueError:  # not on a worker (e.g. a synchronous scheduler)
        threads = 1

    def live() -> bool:
        return not task.lock_token or locks.lock_live(task.root, task.run, task.lock_token)

    if not live():
        return []
    done = one_at_a_time(
        lambda: compute(task, threads=threads, should_stop=lambda: not live(), may_write=live)
    )
    return [r.__dict__ for r in done]


def _n_workers(client) -> int:
    try:
        return len(client.scheduler_info().get("workers", {}))
    except Exception:  # the scheduler does not answer: no worker we can use now
        return 0


def _wait_for_workers(ctx: RunContext, stopper, since: float, pending: int) -> bool:
    """Wait until the cluster has a worker; False on a signal; refused after the timeout."""
    limit = env_seconds("GEARSWEEP_DASK_WORKER_TIMEOUT", 300.0, positive=True)

    last = -float("inf")
    while _n_workers(ctx.client) == 0:
        now = time.monotonic()
        if stopper():
            return False
        if ctx.client.status != "running":  # the scheduler itself is gone
            raise OSError("the client lost its Dask scheduler")
        if now - since > limit:
            raise InputError(
                f"--dask {ctx.options.dask}: no Dask worker for {limit:g} s, {pending} parts "
                "not run (parts written stay): start workers and run the same command again "
                "(GEARSWEEP_DASK_WORKER_TIMEOUT sets the wait)"
            )
        if now - last >= max(context.log_interval(), 5.0):
            last = now
            print(
                f"gearsweep: waiting for Dask workers at {ctx.options.dask} "
                f"({now - since:.0f} s, {pending} parts pending; Ctrl-C stops)",
                file=ctx.err,
                flush=True,
            )
        time.sleep(POLL)
    return True


def _threads_by_worker(client) -> dict[str, int]:
    """Engine threads per worker: its host's cores shared among the host's worker threads."""
    workers = client.scheduler_info()["workers"]
    cpus = client.run(cores, on_error="return")
    per_host: dict[str, int] = {}
    for info in workers.values():
        per_host[info["host"]] = per_host.get(info["host"], 0) + info["nthreads"]
    out = {}
    for addr, info in workers.items():
        n = cpus.get(addr, 1)
        out[addr] = max(1, (n if isinstance(n, int) else 1) // per_host[info["host"]])
    return out


def _stop(ctx: RunContext, futures) -> None:
    """Mark the lock stopping, cancel the futures, give running tasks time to see it."""
    if ctx.lock is not None:
        ctx.lock.mark_stopping()
    with contextlib.suppress(Exception):  # a scheduler gone has nothing left to cancel
        ctx.client.cancel(list(futures))
    time.sleep(STOP_GRACE)


def _collect(fut, part: int, results: list[PartResult], failed: list[str], lost: list) -> bool:
    """Take a finished future's parts into ``results``; False where its result cannot be
    fetched now (its worker died after finishing: Dask reschedules it, so it stays pending).
    A task cancelled because the client lost its scheduler goes to ``lost``."""
    try:
        done = [PartResult(**r) for r in fut.result(timeout=RESULT_TIMEOUT)]
    except TimeoutError:
        return False
    except Exception as exc:  # a task's error, reported after the others finish
        if "scheduler-connection-lost" in str(exc):  # not the task's fault: it never ran
            lost.append(part)
        else:
            failed.append(f"part {part}: {type(exc).__name__}: {exc}")
        return True
    results.extend(done)
    return True


def run_dask(ctx: RunContext, todo: list[int], progress: Progress, stopper) -> list[PartResult]:
    """Submit one task per missing part and collect the results as they come."""
    results: list[PartResult] = []
    if not todo:
        return results
    client, plan = ctx.client, ctx.plan
    try:
        if not _wait_for_workers(ctx, stopper, time.monotonic(), len(todo)):
            return results
        threads = _threads_by_worker(client)
    except OSError:  # the scheduler went away before any task was submitted
        if client.status == "running":
            raise
        _lost(ctx, results, todo)
    futures = {
        client.submit(
            dask_compute,
            ctx.task([k]),
            threads,
            pure=False,
            key=f"gearsweep-{plan.hash}-part-{k}-{os.getpid()}",
        ): k
        for k in todo
    }
    pending, failed, lost = dict(futures), [], []
    try:
        _poll(ctx, pending, results, (failed, lost), progress, stopper)
    except OSError:  # the scheduler's connection closed under a call of the client
        if ctx.client.status == "running":
            raise
        lost.extend(pending.values())
    finally:
        if pending:
            _stop(ctx, pending)
    if lost:
        _lost(ctx, results, lost)
    if failed:
        raise InputError(f"{len(failed)} parts failed on the Dask cluster; first: {failed[0]}")
    return results


def _lost(ctx: RunContext, results: list, lost: list) -> None:
    raise InputError(
        f"--dask {ctx.options.dask}: the connection to the Dask scheduler was lost with "
        f"{len(lost)} parts not reported back ({len(results)} were; parts written stay, "
        "`gearsweep status` counts them): restart the scheduler and its workers and run the "
        "same command again"
    )


def _poll(ctx: RunContext, pending: dict, results: list, failed: tuple, progress, stopper) -> None:
    """Collect finished futures until none is pending or a signal came (``failed``: the
    lists of failed and lost tasks)."""
    while pending and not stopper():
        finished = [f for f in pending if f.done() and _collect(f, pending[f], results, *failed)]
        for fut in finished:
            pending.pop(fut)
        progress.update(sum(ctx.plan.part_steps(r.index) for r in results))
        if pending and not finished and _n_workers(ctx.client) == 0:
            if not _wait_for_workers(ctx, stopper, time.monotonic(), len(pending)):
                return
        elif not finished:
            time.sleep(POLL)
