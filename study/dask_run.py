"""``gearsweep run --dask ADDRESS``: the parts of a run as tasks on a Dask cluster. Each worker
computes whole parts with :func:`study.parts.compute` and writes them into the dataset (a path
on a shared file system), with as many engine threads as its share of its host's cores."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from gearsweep.errors import InputError
from gearsweep.study.parts import PartResult, PartTask, compute, cores

if TYPE_CHECKING:
    from gearsweep.study.runner import Progress, RunContext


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


def _threads_by_worker(client) -> dict[str, int]:
    """Engine threads per worker: its host's cores shared among the host's worker threads."""
    workers = client.scheduler_info()["workers"]
    if not workers:
        client.wait_for_workers(1, timeout=300)
        workers = client.scheduler_info()["workers"]
    cpus = client.run(cores)
    per_host: dict[str, int] = {}
    for info in workers.values():
        per_host[info["host"]] = per_host.get(info["host"], 0) + info["nthreads"]
    return {
        addr: max(1, cpus.get(addr, 1) // per_host[info["host"]]) for addr, info in workers.items()
    }


def run_dask(ctx: RunContext, todo: list[int], progress: Progress, stopper) -> list[PartResult]:
    """Submit one task per missing part and collect the results as they come."""
    from distributed import as_completed

    results: list[PartResult] = []
    if not todo:
        return results
    client, plan = ctx.client, ctx.plan
    threads = _threads_by_worker(client)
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
    base = 0
    failed = []
    for fut in as_completed(list(futures)):
        if stopper():
            break
        try:
            for r in fut.result():
                results.append(PartResult(**r))
                base += plan.part_steps(r["index"])
        except Exception as exc:  # a task's error, reported after the others finish
            failed.append(f"part {futures[fut]}: {type(exc).__name__}: {exc}")
        progress.update(base)
    if stopper():
        client.cancel(list(futures))
    if failed:
        raise InputError(f"{len(failed)} parts failed on the Dask cluster; first: {failed[0]}")
    return results
