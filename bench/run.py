"""``gearsweep bench``: the Warp kernel against NumPy and Numba RK4 baselines on this machine.

Every implementation integrates the same instances (the same resolved columns of
``gearsweep.study.config.keys.resolve`` and the same instance ids) of the default model -- linear
contact, n_min..n_max = 0..10 W-M terms, about 462 steps per mesh period at 12,000 r/h, no load --
with
``warmup_periods = 0`` (every step recorded, statistics on). A run lasts a few mesh periods,
sized per configuration so that one measurement takes about ``--target`` seconds.

Timing: instance-steps per second = sum of the steps taken / wall time of the time loop only
(``EnsembleResult.wall_time`` of the engine, the baselines' own ``wall_time``): input building,
compilation and statistics are outside it. Every configuration is warmed up first (Warp module
load, Numba JIT or cache load), then all configurations are measured in ``--repeat``
interleaved rounds; the best and the median rate are reported (the machine may be shared).

Implementations and cores: Warp -- ``engine.run_ensemble(threads=k)``; NumPy -- the vectorised
baseline of :mod:`bench.numpy_rk4`, one process per core (``k`` spawned processes, each with
N/k of the instances, started together by a barrier; rate = all steps / the slowest process's
loop time); Numba -- :mod:`bench.numba_rk4`, ``prange`` over instances on
``numba.set_num_threads(k)`` threads, ``direct`` (a cosine per W-M term and gear at every RK4
stage, as a user would write it) and ``merged`` (a port of the kernel's own algorithm,
bit-identical to it). NumPy and Numba runs can stop after any step (fewer steps than a period
at large N); Warp runs whole mesh periods.

Also: statistics agreement (a non-chaotic setting, load = 5000 N), ``lyapunov = on`` against
off, direct against phasor W-M evaluation in the kernel, a rattling regime (150 N), peak memory
(a fresh subprocess per measurement, ``ru_maxrss``), Warp compile time cold (empty
``WARP_CACHE_PATH`` in a subprocess) and warm (same cache, new process), and the flop count per
step (:mod:`bench.flops`) against the CPU's peak. :mod:`bench.record` writes it all as
Markdown (``--output``) and JSON (``--json-file``); this module runs the measurements.

Run ``gearsweep bench`` (about 6 minutes on 2 cores), ``gearsweep bench --quick`` (tiny sizes,
for CI; the record goes to ``reports/benchmarks-quick.md``). Files are written under the current
directory.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gearsweep.bench import flops, jax_peer, numpy_rk4, record
from gearsweep.bench import lanes as lane_bench
from gearsweep.bench.common import (
    AGREE_SETTINGS,
    NB_DIRECT,
    NB_MERGED,
    NUMPY,
    PRECISIONS,
    TOLERANCE,
    WARP,
    WARP_VARIANTS,
    Config,
    cols,
    machine,
    reldiff,
    steps_per_period,
    warp_steps,
)
from gearsweep.errors import InputError
from gearsweep.study.run import engine

try:  # Numba is optional (the `bench` / `test` extras)
    import numba

    from gearsweep.bench import numba_rk4
except ImportError:  # pragma: no cover - depends on the environment
    numba = numba_rk4 = None

DTYPES = {"float32": np.float32, "float64": np.float64}


# ---------------------------------------------------------------------------------------------
# measured configurations
# ---------------------------------------------------------------------------------------------


def warp_config(
    precision: str,
    threads: int | str,
    n: int,
    spp: int,
    device: str,
    variant: str = "",
    extra: dict | None = None,
) -> Config:
    """The scalar Warp kernel on ``threads`` worker threads (``"gpu"``: on ``device``), timed in
    whole mesh periods of ``spp`` steps; the lane rows are :mod:`bench.lanes`."""
    extra = {"kernel_variant": "scalar", **(extra or {})}
    workers = None if threads == "gpu" else threads

    def fn(periods: int) -> tuple[int, float]:
        return warp_steps(n, periods, precision, extra, device, workers)

    return Config(WARP, precision, threads, n, fn, spp, variant)


_POOL: dict = {}


def _pool_init(barrier) -> None:  # pragma: no cover - runs in the worker processes
    _POOL["barrier"] = barrier


def _numpy_worker(args) -> tuple[int, float]:  # pragma: no cover - runs in the workers
    """One NumPy process: prepare its share, wait for the others, run the time loop; (steps,
    wall time [s])."""
    share, ids, precision, steps = args
    barrier = _POOL["barrier"]
    prepare = numpy_rk4.prepare

    def prepare_then_wait(*a, **kw):
        out = prepare(*a, **kw)
        barrier.wait(timeout=600)
        return out

    numpy_rk4.prepare = prepare_then_wait
    try:
        out = numpy_rk4.run_numpy(share, ids, dtype=DTYPES[precision], max_steps=steps)
    finally:
        numpy_rk4.prepare = prepare
    return out["instance_steps"], out["wall_time"]


class NumpyProcesses:
    """``k`` spawned worker processes running the NumPy baseline on disjoint shares."""

    def __init__(self, k: int):
        ctx = mp.get_context("spawn")
        self.k = k
        self.pool = ctx.Pool(k, initializer=_pool_init, initargs=(ctx.Barrier(k),))

    def run(self, columns: dict, ids: np.ndarray, precision: str, steps: int) -> tuple[int, float]:
        """``steps`` steps of every instance split over the processes: (all steps, the slowest
        process's loop time [s])."""
        parts = np.array_split(np.arange(len(ids)), self.k)
        tasks = [({c: v[p] for c, v in columns.items()}, ids[p], precision, steps) for p in parts]
        out = self.pool.map(_numpy_worker, tasks, chunksize=1)
        return sum(s for s, _ in out), max(w for _, w in out)

    def close(self) -> None:
        """Stop the worker processes."""
        self.pool.terminate()
        self.pool.join()


def numpy_config(
    precision: str, threads: int, n: int, spp: int, pools: dict[int, NumpyProcesses]
) -> Config:
    """The NumPy baseline in this process (1 core) or in ``pools[threads]``, timed in steps."""
    ids = np.arange(n)
    columns = cols(n, 1, precision)
    periods = [1]

    def fn(steps: int) -> tuple[int, float]:
        if steps > spp * periods[0]:
            periods[0] = math.ceil(steps / spp)
            columns.update(cols(n, periods[0], precision))
        if threads == 1:
            out = numpy_rk4.run_numpy(columns, ids, dtype=DTYPES[precision], max_steps=steps)
            return out["instance_steps"], out["wall_time"]
        return pools[threads].run(columns, ids, precision, steps)

    return Config(NUMPY, precision, threads, n, fn, 1, max_amount=50 * spp)


def numba_config(impl: str, precision: str, threads: int, n: int, spp: int) -> Config:
    """Numba ``prange`` kernels of :mod:`bench.numba_rk4`, stopped after ``steps`` steps (the
    run_numba / run_numba_merged drivers with the step count truncated)."""
    ids = np.arange(n)
    state: dict = {}

    def fn(steps: int) -> tuple[int, float]:
        if state.get("periods", 0) * spp < steps:
            state["periods"] = math.ceil(steps / spp)
            state["prep"] = numpy_rk4.prepare(
                cols(n, state["periods"], precision), ids, DTYPES[precision]
            )
        prep = state["prep"]
        a = numba_rk4.plain_arrays(prep)
        a["pi"][:, numba_rk4.I_TOTAL] = steps
        numba.set_num_threads(threads)
        merged = impl != NB_DIRECT
        kern = numba_rk4.kernel_merged if merged else numba_rk4.kernel_direct
        args = numba_rk4.kernel_args(prep, a, merged)
        t0 = time.perf_counter()
        kern(*args)
        wall = time.perf_counter() - t0
        return int(a["ist"][:, numba_rk4.S_STEP].sum()), wall

    return Config(impl, precision, threads, n, fn, 1, max_amount=50 * spp)


# ---------------------------------------------------------------------------------------------
# subprocess measurements: peak memory, compile time
# ---------------------------------------------------------------------------------------------


def _status_kib(key: str) -> int | None:
    """Field ``key`` of /proc/self/status [KiB] (None where it cannot be read)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1])
    except (OSError, ValueError):
        pass
    return None


def _reset_peak() -> str:
    """Reset the peak resident set (Linux: VmHWM via /proc/self/clear_refs); the method used."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return "VmHWM"
    except OSError:
        return "ru_maxrss"


def _peak_bytes(method: str) -> int:
    """Peak resident set [bytes] by ``method`` (VmHWM, or the lifetime ``ru_maxrss``)."""
    if method == "VmHWM":
        kib = _status_kib("VmHWM")
        if kib is not None:
            return kib * 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def memory_child(spec: dict) -> None:  # pragma: no cover - runs in a subprocess
    """Run one measurement and print JSON: the resident set before it and the peak during it
    [bytes] (the kernel-level high-water mark VmHWM, reset after the warm-up; ``ru_maxrss``, the
    lifetime peak, where that is not possible)."""
    impl, precision, n, device = spec["impl"], spec["precision"], spec["n"], spec["device"]
    hist = spec.get("history", 0)
    spp = 462
    ids = np.arange(n)
    # warm up on 2 instances (module load / JIT or cache load), then the baseline RSS
    if impl == WARP:
        engine.run_ensemble(cols(2, 1, precision), np.arange(2), device=device)
    elif impl == NUMPY:
        numpy_rk4.run_numpy(
            cols(2, 1, precision), np.arange(2), dtype=DTYPES[precision], max_steps=2
        )
    else:
        numba_config(impl, precision, 1, 2, spp).fn(2)
    columns = cols(n, 1, precision)
    method = _reset_peak()
    before = (_status_kib("VmRSS") or 0) * 1024
    if impl == WARP:
        engine.run_ensemble(columns, ids, device=device, history_ids=list(range(hist)))
    elif impl == NUMPY:
        numpy_rk4.run_numpy(columns, ids, dtype=DTYPES[precision], max_steps=spec["steps"])
    else:
        numba_config(impl, precision, os.cpu_count() or 1, n, spp).fn(spec["steps"])
    print(json.dumps({"before": before, "peak": _peak_bytes(method), "method": method}))


def compile_child(spec: dict) -> None:  # pragma: no cover - runs in a subprocess
    """Time building and loading the kernel module (print JSON, ``seconds``)."""
    import warp as wp

    wp.config.quiet = True
    wp.init()
    from gearsweep.kernels import integrator

    t0 = time.perf_counter()
    _, _, kernel = integrator.build(spec["precision"])
    wp.load_module(kernel.module, device=spec["device"])
    print(json.dumps({"seconds": time.perf_counter() - t0}))


def _child(func: str, spec: dict, env: dict | None = None, timeout: float = 900) -> dict:
    """Run ``func(spec)`` of this module in a fresh Python (``env`` on top of this one's, at
    most ``timeout`` seconds); the last JSON line it printed."""
    code = (
        f"import sys, json; from gearsweep.bench.run import {func}; {func}(json.loads(sys.argv[1]))"
    )
    full_env = dict(os.environ, **(env or {}))
    out = subprocess.run(
        [sys.executable, "-c", code, json.dumps(spec)],
        capture_output=True,
        text=True,
        env=full_env,
        timeout=timeout,
    )
    for line in reversed(out.stdout.splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    raise RuntimeError(f"{func} failed: {out.stderr.strip()[-2000:]}")


# ---------------------------------------------------------------------------------------------
# statistics agreement
# ---------------------------------------------------------------------------------------------


def agreement(n: int, warmup: int, periods: int, device: str, with_numba: bool) -> list[dict]:
    """Largest relative differences of the agreement statistics against Warp (phasor path)."""
    rows = []
    ids = np.arange(n)
    for precision in PRECISIONS:
        settings = dict(AGREE_SETTINGS, warmup_periods=warmup)
        columns = cols(n, periods, precision, settings)
        ref = engine.run_ensemble(columns, ids, device=device)
        assert np.all(ref.stats["frac_drive"] == 1.0), "load = 5000 N must keep the flank closed"
        others = {
            "Warp, direct W-M (a cosine per term)": engine.run_ensemble(
                cols(n, periods, precision, dict(settings, wm_evaluation="direct")),
                ids,
                device=device,
            ).stats,
            NUMPY: numpy_rk4.run_numpy(columns, ids, dtype=DTYPES[precision])["stats"],
        }
        if with_numba:
            others[NB_DIRECT] = numba_rk4.run_numba(columns, ids, dtype=DTYPES[precision])["stats"]
            others[NB_MERGED] = numba_rk4.run_numba_merged(columns, ids, dtype=DTYPES[precision])[
                "stats"
            ]
        for name, st in others.items():
            d, worst = reldiff(st, ref.stats)
            rows.append(
                {
                    "impl": name,
                    "precision": precision,
                    "reldiff": d,
                    "worst": worst,
                    "tol": TOLERANCE[precision],
                    "ok": d <= TOLERANCE[precision],
                }
            )
    return rows


# ---------------------------------------------------------------------------------------------
# driver
# ---------------------------------------------------------------------------------------------


@dataclass
class Plan:
    """What one ``gearsweep bench`` measures (sizes in instances, ``target`` in seconds)."""

    quick: bool
    device: str
    sizes: list[int]
    main_n: int
    threads: list[int]
    repeat: int
    target: float
    with_numba: bool
    agree_n: int
    agree_warmup: int
    agree_periods: int
    memory: list[dict]
    compile_precisions: tuple[str, ...]
    #: the JAX peer's rows beside the lane rows (bench/jax_peer.py; not with ``--quick``)
    with_jax: bool = False


def _memory_specs(sizes: list[int], main_n: int, with_numba: bool) -> list[dict]:
    """The peak-memory rows of the full benchmark: Warp at the smallest, main and largest N,
    with 4 histories at the largest, the baselines at the main and largest N."""
    big = max(sizes)
    memory = []
    for n in sorted({min(sizes), main_n, big}):
        for precision in PRECISIONS:
            memory.append({"impl": WARP, "precision": precision, "n": n, "steps": 0})
    memory.append({"impl": WARP, "precision": "float64", "n": big, "steps": 0, "history": 4})
    for impl, steps in ((NUMPY, 20), (NB_DIRECT, 20), (NB_MERGED, 20)):
        if impl == NUMPY or with_numba:
            for n in sorted({main_n, big}):
                memory.append({"impl": impl, "precision": "float64", "n": n, "steps": steps})
    return memory


def _positive_ints(option: str, text: str) -> list[int]:
    """``N,N,...`` as integers >= 1 (one line naming the option on bad input)."""
    try:
        values = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        values = []
    if not values or min(values) < 1:
        raise InputError(f"{option} {text!r}: allowed a comma-separated list of integers >= 1")
    return values


def _check_rounds(args: argparse.Namespace) -> None:
    """Refuse a ``--repeat`` below 1 and a ``--target`` that is not a positive time."""
    if args.repeat is not None and args.repeat < 1:
        raise InputError(f"--repeat {args.repeat}: allowed --repeat >= 1")
    if args.target is not None and not (math.isfinite(args.target) and args.target > 0):
        raise InputError(f"--target {args.target}: allowed a number of seconds > 0")


def make_plan(args: argparse.Namespace) -> Plan:
    """The plan of the parsed ``gearsweep bench`` arguments (``--quick``: tiny sizes)."""
    ncpu = os.cpu_count() or 1
    _check_rounds(args)
    if args.threads:
        threads = sorted(set(_positive_ints("--threads", args.threads)))
    else:
        threads = sorted({1, ncpu})
    with_numba = numba is not None and not args.no_numba
    if args.quick:
        sizes = _positive_ints("--sizes", args.sizes) if args.sizes else [64]
        main_n = sizes[-1]
        memory = [{"impl": WARP, "precision": "float32", "n": main_n, "steps": 10}]
        return Plan(
            True,
            args.device,
            sizes,
            main_n,
            threads,
            args.repeat or 1,
            args.target or 0.1,
            with_numba,
            4,
            1,
            1,
            memory,
            ("float32",),
        )
    sizes = _positive_ints("--sizes", args.sizes or "100,1000,10000,100000")
    main_n = 10000 if 10000 in sizes else sizes[len(sizes) // 2]
    return Plan(
        False,
        args.device,
        sizes,
        main_n,
        threads,
        args.repeat or 3,
        args.target or 1.5,
        with_numba,
        64,
        3,
        5,
        _memory_specs(sizes, main_n, with_numba),
        PRECISIONS,
        # the JAX rows stand beside the lane rows: CPU only
        args.device.startswith("cpu") and not args.no_jax and jax_peer.available(),
    )


def _say(*parts: object, flush: bool = True) -> None:
    """Progress of the measurements on stderr (plain lines; nothing with ``-q``)."""
    from gearsweep.study import console

    if console.VERBOSITY >= 0:
        print(*parts, file=sys.stderr, flush=flush)


def measured_configs(
    plan: Plan, spp: int, device: str, pools: dict[int, NumpyProcesses]
) -> tuple[list[Config], list[Config]]:
    """Every configuration to measure, and among them the lane-kernel rows (CPU only): every
    implementation at the main N on each core count and at the other sizes on the most, then
    the Warp variants."""
    cuda = not device.startswith("cpu")
    top = max(plan.threads)
    configs: list[Config] = []
    for n, threads_list in [(plan.main_n, plan.threads)] + [
        (n, [top]) for n in plan.sizes if n != plan.main_n
    ]:
        for precision in PRECISIONS:
            if cuda:
                configs.append(warp_config(precision, "gpu", n, spp, device))
            for th in threads_list:
                if not cuda:
                    configs.append(warp_config(precision, th, n, spp, device))
                configs.append(numpy_config(precision, th, n, spp, pools))
                if plan.with_numba:
                    configs.append(numba_config(NB_DIRECT, precision, th, n, spp))
                    configs.append(numba_config(NB_MERGED, precision, th, n, spp))
    wt = "gpu" if cuda else top
    for precision in PRECISIONS:
        for variant, extra in WARP_VARIANTS:
            configs.append(warp_config(precision, wt, plan.main_n, spp, device, variant, extra))
    lane_cfgs = []
    if not cuda:  # lane kernel (CPU only) against the scalar kernel, the same rounds
        big = [n for n in plan.sizes if n >= 10000] or [plan.main_n]
        # --quick: one lane row per precision and case at the most threads (a smoke run)
        threads = [max(plan.threads)] if plan.quick else plan.threads
        lane_cfgs = lane_bench.configs(big, threads, spp, widths=not plan.quick, jax=plan.with_jax)
    return configs + lane_cfgs, lane_cfgs


def _measure(configs: list[Config], plan: Plan) -> None:
    """Warm up and size every configuration, then ``plan.repeat`` interleaved rounds."""
    _say(
        f"\nwarm-up and sizing ({len(configs)} configurations, target {plan.target:g} s "
        "per measurement)",
        flush=True,
    )
    for c in configs:
        c.prepare(plan.target)
        _say(
            f"  {c.label:<58s} {c.warmup_s:6.1f} s -> {c.amount} "
            f"{'periods' if c.unit_steps > 1 else 'steps'}",
            flush=True,
        )
    for r in range(plan.repeat):
        _say(f"\nround {r + 1}/{plan.repeat} (load average {os.getloadavg()[0]:.2f})", flush=True)
        for c in configs:
            rate = c.run()
            _say(f"  {c.label:<58s} {rate:11.4g} instance-steps/s", flush=True)


def _config_row(c: Config) -> dict:
    """The record of one measured configuration (rates in instance-steps/s)."""
    return {
        "impl": c.impl,
        "variant": c.variant,
        "precision": c.precision,
        "threads": c.threads,
        "n": c.n,
        "best": c.best,
        "median": c.median,
        "rates": c.rates,
        "amount": c.amount,
        "unit_steps": c.unit_steps,
        "warmup_s": c.warmup_s,
    }


def _throughput(plan: Plan, spp: int, device: str) -> tuple[list[dict], list[dict]]:
    """Measure every configuration: the rows of the scalar kernels and baselines, and the rows
    of the lane-kernel comparison."""
    pools = {k: NumpyProcesses(k) for k in plan.threads if k > 1}
    try:
        configs, lane_cfgs = measured_configs(plan, spp, device, pools)
        _measure(configs, plan)
    finally:
        for p in pools.values():
            p.close()
        if numba is not None:
            numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    rows = [_config_row(c) for c in configs if all(c is not x for x in lane_cfgs)]
    return rows, lane_bench.rows(lane_cfgs) if lane_cfgs else []


def _agreement_rows(plan: Plan, device: str) -> list[dict]:
    """The statistics agreement of :func:`agreement`, printed as it goes."""
    _say("\nstatistics agreement (load = 5000 N)", flush=True)
    rows = agreement(plan.agree_n, plan.agree_warmup, plan.agree_periods, device, plan.with_numba)
    for row in rows:
        _say(
            f"  {row['impl']:<40s} {row['precision']}  max rel. diff {row['reldiff']:.2e} "
            f"({row['worst']}), tolerance {row['tol']:g}: {'ok' if row['ok'] else 'FAIL'}"
        )
    return rows


def _memory_rows(plan: Plan, device: str) -> list[dict]:
    """Peak memory [bytes] of every row of ``plan.memory``, one subprocess each."""
    _say("\npeak memory (one subprocess each)", flush=True)
    rows = []
    for spec in plan.memory:
        m = _child("memory_child", dict(spec, device=device if spec["impl"] == WARP else "cpu"))
        rows.append(dict(spec, **m))
        _say(
            f"  {spec['impl']:<13s} {spec['precision']} N={spec['n']:<7d}"
            f"{' histories=' + str(spec['history']) if spec.get('history') else ''}"
            f" peak {m['peak'] / 2**20:7.1f} MiB, +{(m['peak'] - m['before']) / 2**20:6.1f} "
            "MiB over the process before the run",
            flush=True,
        )
    return rows


def _compile_rows(plan: Plan, device: str) -> list[dict]:
    """Kernel compile time [s], cold (empty cache) and warm (the same cache), per precision."""
    _say("\nWarp kernel compile time (subprocess, empty then reused WARP_CACHE_PATH)", flush=True)
    rows = []
    for precision in plan.compile_precisions:
        with tempfile.TemporaryDirectory(prefix="gearsweep-warp-cache-") as tmp:
            env = {"WARP_CACHE_PATH": tmp}
            cold = _child("compile_child", {"precision": precision, "device": device}, env)
            warm = _child("compile_child", {"precision": precision, "device": device}, env)
        rows.append({"precision": precision, "cold": cold["seconds"], "warm": warm["seconds"]})
        _say(f"  {precision}: cold {cold['seconds']:.2f} s, warm {warm['seconds']:.3f} s")
    return rows


def run(args: argparse.Namespace) -> dict:
    """Measure everything in ``args`` and return the results (progress on stderr)."""
    device = engine.check_device(args.device)  # InputError (exit 2) when it does not exist
    plan = make_plan(args)
    info = machine()
    spp = steps_per_period()
    res: dict = {
        "machine": info,
        "plan": plan.__dict__,
        "spp": spp,
        "load_start": os.getloadavg()[0],
        "started": time.strftime("%Y-%m-%d %H:%M"),
    }
    _say(
        f"gearsweep bench: {info['model']}, {info['cores']} cores; Warp {info['warp']}, "
        f"NumPy {info['numpy']}, Numba {info['numba']}; device {device}; "
        f"{spp} steps per mesh period; load average {res['load_start']:.2f}",
        flush=True,
    )
    if not plan.with_numba:
        why = "--no-numba" if numba is not None else "numba is not installed"
        _say(f"  Numba rows skipped ({why})")
    res["jax_validation"] = []
    if plan.with_jax:  # the peer must integrate the same model before its rows count
        res["jax_validation"] = [jax_peer.validate(p) for p in PRECISIONS]
        _say(f"  JAX peer against the Warp scalar kernel: {res['jax_validation']}")
        if max(c["state"] for c in res["jax_validation"] if c["precision"] == "float64") > 1e-9:
            _say("  the JAX peer does not reproduce the kernel: no JAX rows")
            plan.with_jax = False
    configs, lane_rows = _throughput(plan, spp, device)
    res["load_end"] = os.getloadavg()[0]
    res["configs"], res["lanes"] = configs, lane_rows
    res["agreement"] = _agreement_rows(plan, device)
    res["memory"] = _memory_rows(plan, device)
    res["compile"] = _compile_rows(plan, device)
    res["flops"] = flops.per_step(11, spp)
    res["flops_lle"] = flops.per_step(11, spp, lyapunov=True)
    return res


def main(args: argparse.Namespace) -> int:
    """Run the benchmark for the parsed ``gearsweep bench`` arguments; exit code. A short table
    goes to stdout (or the raw results with ``--json``), the long record to ``--output``
    (default ``reports/benchmarks.md``, ``--quick``: ``reports/benchmarks-quick.md``) under the
    current directory."""
    from gearsweep.study import console

    json_file = getattr(args, "json_file", None)
    if isinstance(args.json, str):  # the deprecated ``--json FILE``
        console.warn("`bench --json FILE` is deprecated: use --json-file FILE")
        json_file, args.json = json_file or args.json, False
    res = run(args)
    out = record.write(res, getattr(args, "output", None), json_file)
    if args.json:
        print(console.dumps(res, indent=1))
    else:
        print(record.short_table(res))
        print(f"record: {out}" + (f", raw results: {json_file}" if json_file else ""))
    return 0
