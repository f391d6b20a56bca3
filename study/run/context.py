"""What a run carries: its options, context and progress line (stderr), and the signal
handling that stops it between parts."""

from __future__ import annotations

import errno
import math
import signal
import threading
import time
from dataclasses import dataclass
from typing import TextIO

from gearsweep.study import console
from gearsweep.study.dataset import layout as dataset_layout
from gearsweep.study.dataset import locks
from gearsweep.study.run.parts import PartTask, part_task
from gearsweep.study.run.plan import Plan, Shard, env_seconds

#: Seconds between plain progress lines when stderr is not a terminal (None: from
#: ``GEARSWEEP_LOG_INTERVAL``, default 10; a bad value is refused when a run starts).
LOG_INTERVAL: float | None = None


#: Errors of a file system that may not be written (read-only, permissions).
READ_ONLY = (errno.EROFS, errno.EACCES, errno.EPERM)


def log_interval() -> float:
    """Seconds between plain progress lines [s]."""
    if LOG_INTERVAL is not None:
        return LOG_INTERVAL
    return env_seconds("GEARSWEEP_LOG_INTERVAL", 10.0)


#: A local CPU batch holds at least this many instances per thread (small parts are merged).
MIN_PER_THREAD = 4


#: A CUDA batch holds at least this many instances.
MIN_CUDA_BATCH = 16384


def hms(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


class Progress:
    """A tqdm bar on a terminal, else a plain line every ``LOG_INTERVAL`` seconds; neither
    with ``-q``."""

    def __init__(self, total_instances: int, total_steps: int, stream):
        self.total = total_instances
        self.steps = max(total_steps, 1)
        self.stream = stream
        self.start = time.perf_counter()
        self.last_log = self.start
        self.bar = None
        self.done = 0.0
        self.interval = log_interval()
        self.quiet = console.VERBOSITY < 0
        if self.quiet:
            return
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
            if not self.quiet and now - self.last_log >= self.interval:
                self.last_log = now
                self._line(done, now)
        self.done = done

    def _line(self, done: float, now: float) -> None:
        rate = done / max(now - self.start, 1e-9)
        eta = (self.total - done) / rate if rate > 0 else math.inf
        pct = 100.0 * done / self.total if self.total else 100.0
        print(
            f"gearsweep: {done:.0f}/{self.total} instances ({pct:.1f} %), "
            f"{rate:.3g} instances/s, ETA {hms(eta)}",
            file=self.stream,
            flush=True,
        )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class Stop:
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


@dataclass
class RunOptions:
    output: str | None = None
    device: str = "cpu"
    overwrite: bool = False
    shard: str | None = None
    dask: str | None = None
    threads: int | None = None


@dataclass
class RunContext:
    """One ``gearsweep run``: what its steps share."""

    plan: Plan
    layout: dataset_layout.Layout
    shard: Shard
    options: RunOptions
    client: object | None  # a distributed.Client with --dask
    out: TextIO
    err: TextIO
    t0: float  # time.perf_counter() at the start of the command
    lock: locks.RunLock | None = None  # held while the run writes

    @property
    def mine(self) -> list[int]:
        """The parts of this run's shard."""
        return self.shard.parts(self.plan.n_parts)

    def task(self, parts: list[int]) -> PartTask:
        token = self.lock.token if self.lock is not None else ""
        return part_task(
            self.plan, self.layout.root, self.shard.name, parts, self.options.device, token
        )
