"""Throughput of the baselines against the Warp kernel on this machine (CPU).

Usage: ``python bench/measure_baselines.py [--target SECONDS] [--repeat R] [--quick]``

Default model settings (``keys.resolve({}, n)``: linear contact, no load, zero W-M phases,
n_max = 10, about 462 steps per mesh period) with ``warmup_periods = 0`` and a run length chosen
per configuration so that one measurement takes about ``--target`` seconds (calibrated by a
short first run). Every configuration is warmed up first, so compilation (Warp module load,
Numba JIT or cache load) is excluded. Instance-steps per second are ``sum(steps) / wall time of
the time loop`` (the engine's / the baselines' own ``wall_time``: no input building).

The configurations are measured in ``--repeat`` interleaved rounds and the best and the median
rate are reported (the machine may be shared: the load average is printed). The ratio column
is best rate / best rate of the Warp kernel at the same precision and thread count (NumPy, which
runs on one thread, against Warp on one thread).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import numpy_rk4  # noqa: E402
from kernels.inputs import build  # noqa: E402
from study import engine, keys  # noqa: E402

try:
    import numba

    from bench import numba_rk4
except ImportError:  # pragma: no cover
    numba = numba_rk4 = None

N_KERNEL = 2000  # instances for Warp and Numba


def _cols(n: int, periods: int, precision: str) -> dict:
    return keys.resolve(
        {"warmup_periods": 0, "record_periods": max(1, int(periods)), "precision": precision}, n
    )


def _dtype(precision: str):
    return np.float32 if precision == "float32" else np.float64


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


class Config:
    """One measured configuration; ``amount`` is mesh periods (steps for NumPy)."""

    def __init__(self, method, precision, threads, n, fn, unit_steps):
        self.method, self.precision, self.threads, self.n = method, precision, threads, n
        self.fn = fn  # fn(amount) -> (instance_steps, wall)
        self.unit_steps = unit_steps  # time steps per unit of ``amount``
        self.amount = 1
        self.rates: list[float] = []

    @property
    def label(self) -> str:
        return f"{self.method} {self.precision} threads={self.threads} N={self.n}"

    def calibrate(self, target: float, max_amount: int) -> None:
        steps, wall = self.fn(1)
        rate = steps / wall
        self.amount = int(np.clip(round(target * rate / (self.n * self.unit_steps)), 1,
                                  max_amount))

    def run(self) -> float:
        steps, wall = self.fn(self.amount)
        self.rates.append(steps / wall)
        return self.rates[-1]


def warp_config(precision, threads, spp):
    def fn(periods):
        r = engine.run_ensemble(_cols(N_KERNEL, periods, precision), np.arange(N_KERNEL),
                                threads=threads)
        return r.instance_steps, r.wall_time

    return Config("Warp kernel", precision, threads, N_KERNEL, fn, spp)


def numpy_config(precision, n, spp):
    cols = _cols(n, 1, precision)

    def fn(steps):
        out = numpy_rk4.run_numpy(cols, np.arange(n), dtype=_dtype(precision),
                                  max_steps=int(steps))
        return out["instance_steps"], out["wall_time"]

    return Config(f"NumPy direct (N={n})", precision, 1, n, fn, 1)


def numba_config(name, run, precision, threads, spp):
    def fn(periods):
        numba.set_num_threads(threads)
        out = run(_cols(N_KERNEL, periods, precision), np.arange(N_KERNEL),
                  dtype=_dtype(precision), parallel=True)
        return out["instance_steps"], out["wall_time"]

    return Config(name, precision, threads, N_KERNEL, fn, spp)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", type=float, default=2.0, help="seconds per measurement")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved rounds")
    ap.add_argument("--quick", action="store_true", help="target 0.5 s, 1 round")
    args = ap.parse_args()
    target, repeat = (0.5, 1) if args.quick else (args.target, max(1, args.repeat))
    ncpu = os.cpu_count() or 1
    spp = int(build(_cols(1, 1, "float64"), np.arange(1), precision="float64")
              .derived["steps_per_period"][0])
    print(f"machine: {_cpu_name()}, {ncpu} logical CPUs; numpy {np.__version__}, "
          f"numba {numba.__version__ if numba else 'n/a'}")
    print(f"default settings: {spp} steps per mesh period, n_min..n_max = 0..10 (11 W-M terms "
          f"per gear), linear contact, no load; target {target:g} s per measurement, "
          f"{repeat} round(s); load average at start {os.getloadavg()[0]:.2f}\n")

    threads_list = [1, 2] if ncpu >= 2 else [1]
    configs: list[Config] = []
    for precision in ("float32", "float64"):
        for th in threads_list:
            configs.append(warp_config(precision, th, spp))
    for precision in ("float64", "float32"):
        for n in (1000, 10000):
            configs.append(numpy_config(precision, n, spp))
    if numba_rk4 is not None:
        for name, run in (("Numba direct (prange)", numba_rk4.run_numba),
                          ("Numba merged (kernel port)", numba_rk4.run_numba_merged)):
            for precision in ("float64", "float32"):
                for th in threads_list:
                    configs.append(numba_config(name, run, precision, th, spp))
    else:
        print("numba is not installed: Numba rows skipped\n")

    # warm-up (compilation / cache load excluded from the measurements) and calibration
    for c in configs:
        t0 = time.perf_counter()
        if c.unit_steps == 1:  # NumPy: a few steps, then calibrate on 10
            c.fn(2)
            steps, wall = c.fn(10)
            c.amount = int(np.clip(round(target * steps / wall / c.n), 10, spp))
        else:
            c.fn(1)
            c.calibrate(target, 1000)
        print(f"  warm-up + calibration {c.label:<56s} {time.perf_counter() - t0:6.1f} s "
              f"-> {c.amount} {'steps' if c.unit_steps == 1 else 'periods'}", flush=True)
    for r in range(repeat):
        print(f"\nround {r + 1}/{repeat} (load average {os.getloadavg()[0]:.2f})")
        for c in configs:
            rate = c.run()
            print(f"  {c.label:<56s} {rate:12.4g} inst-steps/s", flush=True)
    if numba is not None:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)

    best = {(c.method, c.precision, c.threads): max(c.rates) for c in configs}
    print(f"\nload average at end {os.getloadavg()[0]:.2f}")
    print("\nThroughput, instance-steps per second (best and median of the rounds); "
          "x Warp = best / best of the Warp kernel at the same precision and thread count\n")
    print(f"| {'method':<26s} | {'precision':<9s} | {'threads':>7s} | {'N':>6s} | "
          f"{'best':>10s} | {'median':>10s} | {'x Warp':>7s} |")
    print(f"|{'-' * 28}|{'-' * 11}|{'-' * 9}|{'-' * 8}|{'-' * 12}|{'-' * 12}|{'-' * 9}|")
    for c in configs:
        b = max(c.rates)
        ratio = b / best[("Warp kernel", c.precision, c.threads)]
        print(f"| {c.method:<26s} | {c.precision:<9s} | {c.threads:>7d} | {c.n:>6d} | "
              f"{b:>10.4g} | {statistics.median(c.rates):>10.4g} | {ratio:>7.3f} |")


if __name__ == "__main__":
    main()
