"""Run an ensemble through the Warp kernel: chunks over CPU threads (or one CUDA launch),
segment by segment, with progress reports, optional early stop and time histories.

``wp.launch`` on the CPU runs a kernel serially on the calling thread and releases the GIL, so
launches of disjoint chunks from a thread pool use every core. Every instance is independent
of the others, so results are bit-identical whatever the chunking or thread count.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import warp as wp

from gearsweep.errors import InputError
from gearsweep.kernels import integrator, lanes, outputs, regime
from gearsweep.kernels.inputs import (
    HISTORY_SAMPLES_PER_PERIOD,
    STEPS_PER_WM,
    ModelInputs,
    build,
)
from gearsweep.study.config import keys
from gearsweep.study.run.settling import Settler, make_settler

wp.config.log_level = wp.LOG_WARNING


@dataclass
class EnsembleResult:
    """Statistics, derived quantities, final state and time histories of one ensemble run."""

    instance: np.ndarray
    stats: dict[str, np.ndarray]
    derived: dict[str, np.ndarray]
    state: np.ndarray
    histories: dict[int, dict[str, np.ndarray]]
    strobes: np.ndarray  # [N, K, 2] chronological Poincare points (delta [m], delta_dot [m/s])
    wall_time: float  # [s]
    instance_steps: int
    completed: bool


#: What Warp's native library prints on stderr at ``wp.init()`` where no CUDA driver exists.
_NO_DRIVER = "Could not find or load the NVIDIA CUDA driver"
_DRIVER_MISSING: list[bool] = []


def init_warp() -> bool:
    """``wp.init()`` with Warp's native "no CUDA driver" warning kept off stderr (CPU-only
    machines need no such notice); other native output passes through. True if the CUDA driver
    is missing."""
    if _DRIVER_MISSING:
        return _DRIVER_MISSING[0]
    import tempfile

    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        text = tmp.read().decode(errors="replace")
    rest = [ln for ln in text.splitlines(keepends=True) if _NO_DRIVER not in ln]
    if rest:
        sys.stderr.write("".join(rest))
    _DRIVER_MISSING.append(_NO_DRIVER in text)
    return _DRIVER_MISSING[0]


def check_device(device: str) -> str:
    """Return ``device`` if Warp has it, else raise :class:`InputError` listing the devices
    (one line; where CUDA is asked for and there is no driver, it says so)."""
    no_driver = init_warp()
    names = [d.alias for d in wp.get_devices()]
    if device == "cuda" and "cuda:0" in names:
        return "cuda:0"
    if not isinstance(device, str):
        raise InputError(f"device = {device!r} is not a device name: allowed {', '.join(names)}")
    if device not in names:
        why = " (no NVIDIA CUDA driver found)" if device.startswith("cuda") and no_driver else ""
        raise InputError(
            f"device '{device}' is not available here{why}: allowed {', '.join(names)}"
        )
    return device


def _chunks(n: int, n_chunks: int) -> list[slice]:
    bounds = np.linspace(0, n, n_chunks + 1).round().astype(int)
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]


def run_ensemble(
    cols: dict[str, np.ndarray],
    instance: Sequence[int] | np.ndarray,
    *,
    device: str = "cpu",
    threads: int | None = None,
    chunks: int | None = None,
    history_ids: Sequence[int] = (),
    history_samples_per_period: int = HISTORY_SAMPLES_PER_PERIOD,
    history_from_start: bool = False,
    segment_periods: int | None = None,
    initial_state: tuple[np.ndarray, np.ndarray] | None = None,
    progress: Callable[[int, int], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> EnsembleResult:
    """Integrate every instance (columns from :func:`gearsweep.study.config.keys.resolve`).

    Args:
        cols: validated per-instance settings (arrays of length N).
        instance: instance ids (they key the random W-M phases).
        device: Warp device, ``cpu`` or ``cuda:0``.
        threads: CPU worker threads (default: all cores).
        chunks: number of chunks (default: one per thread on the CPU, one on CUDA).
        history_ids: instance ids whose decimated time histories are kept.
        history_samples_per_period: history samples per mesh period.
        history_from_start: histories from t = 0 (warm-up included) instead of from the end
            of the warm-up (the recorded window only).
        segment_periods: mesh periods per launch (default: about 20 segments per run).
        initial_state: optional ``(q, v)`` arrays [N, 6] replacing the static equilibrium.
        progress: called after each segment with (instance-steps done, total).
        should_stop: polled between segments; True stops the run (``completed`` False).
    """
    instance = keys.check_instances(instance)
    cols = keys.check_columns(cols, len(instance))
    _check_run_options(threads, chunks, segment_periods, history_ids, history_samples_per_period)
    adaptive = np.asarray(cols["settling"] == "adaptive")
    # adaptive settling: built with the maximum warm-up, so that the step budget, the buffers
    # and the totals bound the run (study/run/settling.py moves each instance's window)
    warmup = np.where(adaptive, cols["max_warmup_periods"], cols["warmup_periods"])
    inputs = build_checked(
        dict(cols, warmup_periods=warmup) if adaptive.any() else cols,
        instance,
        precision=str(cols["precision"][0]),
        history_samples_per_period=history_samples_per_period,
        history_from_start=history_from_start,
        initial_state=initial_state,
    )
    settler = make_settler(
        cols, inputs.params, inputs.derived["mesh_frequency"], from_start=history_from_start
    )
    settler.start(inputs.params)
    device = check_device(device)
    position = {int(i): k for k, i in enumerate(instance)}
    missing = [i for i in history_ids if int(i) not in position]
    if missing:
        raise InputError(f"history instance ids {missing} are not in this run")
    kept = [position[int(i)] for i in history_ids]
    cpu = wp.get_device(device).is_cpu
    threads = (threads or os.cpu_count() or 1) if cpu else 1
    parts = _chunks(len(instance), chunks or (threads if cpu else 1))
    n_strobe = int(cols["poincare_points"][0])
    arrays = [_device_chunk(inputs, part, kept, n_strobe, device) for part in parts]
    if kernel_variant(cols, inputs, cpu) == "lanes":
        for a, part in zip(arrays, parts, strict=True):
            _lane_arrays(inputs, a, part, device)
    start = time.perf_counter()
    run = _Run(inputs, arrays, parts, device, settler if adaptive.any() else None)
    completed = _advance(run, segment_periods, progress, should_stop)
    wall = time.perf_counter() - start
    return _collect(cols, instance, inputs, arrays, wall, completed, settler)


def _check_run_options(threads, chunks, segment_periods, history_ids, samples) -> None:
    """The integer options of :func:`run_ensemble`, in one line each."""
    for name, value, low in (
        ("threads", threads, 1),
        ("chunks", chunks, 1),
        ("segment_periods", segment_periods, 1),
        ("history_samples_per_period", samples, 1),
    ):
        if value is None and name != "history_samples_per_period":
            continue
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise InputError(f"{name} = {value!r}: allowed an integer >= {low}")
    if samples > 1_000_000:
        raise InputError(f"history_samples_per_period = {samples}: allowed <= 1000000")
    for i in history_ids:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            raise InputError(f"history instance id {i!r} is not an integer")


#: Most instance-steps one instance may take (the kernel counts steps in 32-bit integers).
MAX_STEPS = 2**31
_STEP_LIMIT = "warmup_periods + record_periods give more than 2**31 steps"


def build_checked(cols: dict[str, np.ndarray], instance: np.ndarray, **kw) -> ModelInputs:
    """:func:`gearsweep.kernels.inputs.build`, with the real cause of a refusal (the
    automatic dt behind a step-count limit, a W-M span too wide for any dt) in one line."""
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # extreme values: refused below
            return build(cols, instance, **kw)
    except InputError as err:
        if str(err).startswith(_STEP_LIMIT):
            raise InputError(_step_budget(cols, instance, kw)) from None
        raise
    except (ArithmeticError, ValueError) as err:  # a set-up step broke on extreme values
        raise InputError(_unbuildable(cols, err)) from None


def _step_budget(cols: dict[str, np.ndarray], instance: np.ndarray, kw: dict) -> str:
    """Which instance needs too many steps, and why (one period built to see its dt)."""
    one = dict(cols, warmup_periods=np.zeros(len(instance), np.int64))
    one["record_periods"] = np.ones(len(instance), np.int64)
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            d = build(one, instance, **kw).derived
    except (ArithmeticError, ValueError):  # even one mesh period is too long
        t_mesh = 3600.0 / (cols["speed_rph"] * cols["teeth_pinion"])
        i = int(np.argmax(t_mesh))
        dt = "dt = 'auto'" if np.isnan(cols["dt"][i]) else f"dt = {cols['dt'][i]:g} s"
        return (
            f"instance {instance[i]}: one mesh period of {t_mesh[i]:.4g} s (speed_rph = "
            f"{cols['speed_rph'][i]:g}, teeth_pinion = {cols['teeth_pinion'][i]}) at {dt} "
            "already needs more than the 2**31 steps a run may take: raise speed_rph"
            + (" or dt" if not np.isnan(cols["dt"][i]) else "")
        )
    periods = cols["warmup_periods"].astype(float) + cols["record_periods"]
    steps = d["steps_per_period"] * periods
    i = int(np.argmax(steps))
    auto = bool(np.isnan(cols["dt"][i]))
    head = (
        f"instance {instance[i]}: {periods[i]:.0f} mesh periods (warmup_periods + "
        f"record_periods) of {1.0 / d['mesh_frequency'][i]:.4g} s (speed_rph = "
        f"{cols['speed_rph'][i]:g}) at {d['steps_per_period'][i]:.0f} steps each "
        f"(dt = {d['dt'][i]:.4g} s) need {steps[i]:.4g} steps, more than the 2**31 allowed"
    )
    if not auto:
        return f"{head}: raise dt, raise speed_rph or lower the periods"
    return (
        f"{head}; dt = 'auto' resolves the highest natural frequency "
        f"({d['natural_frequency_max'][i]:.4g} Hz) and the top W-M term "
        f"({d['wm_top_frequency'][i]:.4g} Hz): raise speed_rph, lower n_max or gamma, or "
        "lower warmup_periods + record_periods"
    )


def _unbuildable(cols: dict[str, np.ndarray], err: Exception) -> str:
    """One line for a set-up step that broke (overflow, an impossible filter)."""
    with np.errstate(over="ignore"):
        span = STEPS_PER_WM * cols["gamma"] ** cols["n_max"].astype(float)
    wide = ~(span < MAX_STEPS)
    if wide.any():
        i = int(np.flatnonzero(wide)[0])
        return (
            f"keys gamma = {cols['gamma'][i]:g}, n_max = {cols['n_max'][i]} (instance "
            f"position {i}): the top W-M term is gamma^n_max = "
            f"{cols['gamma'][i] ** float(cols['n_max'][i]):.3g} times the lowest, so dt = 'auto' "
            f"would need more than 2**31 steps per mesh period: allowed {STEPS_PER_WM} x "
            "gamma^n_max < 2**31 (lower n_max or gamma)"
        )
    return (
        f"these settings cannot be integrated ({type(err).__name__}: {err}): check extreme "
        "values against `gearsweep keys`"
    )


def _history_length(p: np.ndarray, rows: Sequence[int]) -> np.ndarray:
    """History samples of each of ``rows`` (steps from the history's first / stride, rounded
    up)."""
    rec = (p["total"] - p["hist_from"])[list(rows)]
    return -(-rec // p["hist_stride"][list(rows)])


def _device_chunk(
    inputs: ModelInputs, part: slice, kept: Sequence[int], n_strobe: int, device: str
) -> dict:
    """Device arrays of the instances ``part``; ``kept`` are the rows that keep histories."""
    Params, State, _ = integrator.build(inputs.precision)
    real = wp.float32 if inputs.precision == "float32" else wp.float64
    vec8 = wp.types.vector(length=8, dtype=real)
    n = part.stop - part.start
    rows = np.array([r for r in kept if part.start <= r < part.stop], dtype=np.int64)
    hist_row = np.full(n, -1, dtype=np.int32)
    hist_row[rows - part.start] = np.arange(len(rows))
    width = int(_history_length(inputs.params, rows).max()) if len(rows) else 1
    channels = len(integrator.HISTORY_CHANNELS)

    def put(values, dtype):
        return wp.array(values, dtype=dtype, device=device)

    return {
        "inputs": [
            put(inputs.params[part], Params),
            put(inputs.state[part], State),
            put(inputs.wm_w[part], real),
            put(inputs.wm_c[part], real),
            put(inputs.wm_s[part], real),
            wp.zeros((n,) + inputs.wm_w.shape[1:] + (2,), dtype=real, device=device),
            put(inputs.wm_table[part], vec8),
            wp.zeros((max(len(rows), 1), width, channels), dtype=real, device=device),
            put(hist_row, wp.int32),
            wp.zeros((n, n_strobe, 2), dtype=wp.float64, device=device),
            _envelope(inputs.params, part, device),
        ],
        "rows": rows,
    }


def _envelope(p: np.ndarray, part: slice, device: str):
    """Per-mesh-period envelopes of the settling time [n, periods] of the chunk ``part`` (NaN
    until written), or [n, 1] placeholders where no instance has a start-up window."""
    width = int((p["total"] // p["spp"]).max()) if (p["startup_end"] > 0).any() else 1
    n = part.stop - part.start
    return wp.array(np.full((n, width), np.nan), dtype=wp.float64, device=device)


def kernel_variant(cols: dict[str, np.ndarray], inputs: ModelInputs, cpu: bool) -> str:
    """``scalar`` or ``lanes`` for this run, from the ``kernel_variant`` key: ``auto`` takes the
    lane kernel on the CPU wherever it covers the model (:func:`lanes.unsupported`), the
    scalar kernel on CUDA (SIMT already runs instances side by side) and elsewhere."""
    asked = str(cols["kernel_variant"][0]) if "kernel_variant" in cols else "auto"
    why = lanes.unsupported(inputs.params)
    if asked == "lanes":
        if not cpu:
            raise InputError("kernel_variant = lanes runs on the CPU only: allowed auto, scalar")
        if why is not None:
            raise InputError(f"kernel_variant = lanes does not cover {why}: allowed auto, scalar")
        return "lanes"
    return "lanes" if asked == "auto" and cpu and why is None else "scalar"


def _lane_arrays(inputs: ModelInputs, a: dict, part: slice, device: str) -> None:
    """Lane groups of the chunk ``a`` and their lane-major inputs (kernels/lanes.py)."""
    L = lanes.build(inputs.precision, lanes.DEFAULT_LANES[inputs.precision])
    params = inputs.params[part]
    idx = lanes.plan(params, inputs.state[part], L.lanes)
    lp, lt = lanes.pack(np.dtype(L.LaneParams.numpy_dtype()), params, inputs.wm_table[part], idx)
    a["lanes"] = [
        wp.array(idx, dtype=L.vI, device=device),
        wp.array(lp, dtype=L.LaneParams, device=device),
        wp.array(lt, dtype=L.vK, device=device),
        wp.zeros((len(idx), lt.shape[1], 2), dtype=L.vK, device=device),
        wp.zeros((len(idx), len(outputs.ACCUMULATORS)), dtype=L.vD, device=device),
    ]
    a["lane_kernel"] = L.advance


@dataclass
class _Run:
    """What :func:`_advance` launches: the inputs, the chunks' device arrays with their slices
    of the ensemble, the device, and the adaptive settling state (None: fixed warm-up only)."""

    inputs: ModelInputs
    arrays: list[dict]
    parts: list[slice]
    device: str
    settler: Settler | None


def _advance(run: _Run, segment_periods, progress, should_stop) -> bool:
    """Launch every chunk segment by segment until done; False if ``should_stop`` said so.
    With adaptive settling the segments are settling blocks while any instance settles, and
    the settling rows are tested and moved after each (:mod:`gearsweep.study.run.settling`)."""
    inputs, arrays, device, settler = run.inputs, run.arrays, run.device, run.settler
    _, _, kernel = integrator.build(inputs.precision)
    if arrays and "lanes" in arrays[0]:
        kernel = arrays[0]["lane_kernel"]
    wp.load_module(kernel.module, device=device)
    p = inputs.params
    periods = int((p["total"] // p["spp"]).max())
    seg = segment_periods or max(1, math.ceil(periods / 20))
    total_steps = int(p["total"].sum())

    def launch(a: dict, n_periods: int) -> None:
        dim = a["inputs"][0].shape[0]
        args = [*a["inputs"], n_periods]
        if "lanes" in a:  # (lane groups, LaneParams, Params, State, W-M, table, phasors, ...)
            idx, lp, lt, lz, lacc = a["lanes"]
            dim = idx.shape[0]
            args = [idx, lp, *a["inputs"][0:5], lt, lz, lacc, *a["inputs"][7:10], n_periods]
        wp.launch(kernel, dim=dim, inputs=args, device=device)
        wp.synchronize_device(device)

    done_periods = 0
    with ThreadPoolExecutor(max_workers=len(arrays)) as pool:
        while done_periods < periods:
            settling_now = settler is not None and settler.active
            step = min(settler.block if settling_now else seg, periods - done_periods)
            list(pool.map(lambda a, k=step: launch(a, k), arrays))
            done_periods += step
            if settler is not None:
                left, done = _settle(run, settling_now)
                if progress is not None:
                    progress(done, done + left)
                if left == 0:
                    break
            elif progress is not None:
                done = int(np.minimum(p["spp"] * done_periods, p["total"]).sum())
                progress(done, total_steps)
            if should_stop is not None and done_periods < periods and should_stop():
                return False
    if settler is not None:  # the moved windows, for the collection of the results
        for a, part in zip(arrays, run.parts, strict=True):
            inputs.params[part] = a["inputs"][0].numpy()
    return True


def _settle(run: _Run, test: bool) -> tuple[int, int]:
    """Test and move the settling rows of every chunk (when ``test``); returns the
    instance-steps left and done so far."""
    left = done = 0
    for a, part in zip(run.arrays, run.parts, strict=True):
        params_d, state_d, strobe_d = a["inputs"][0], a["inputs"][1], a["inputs"][9]
        state = state_d.numpy()
        if test:
            params, strobe = params_d.numpy(), strobe_d.numpy()
            rows = np.arange(part.start, part.stop)
            run.settler.after_block(rows, params, state, strobe)
            if not params_d.device.is_cpu:  # a CPU array's numpy() is a view: written through
                params_d.assign(params)
                state_d.assign(state)
        else:
            params = params_d.numpy()
        live = state["diverged"] == 0
        left += int(np.maximum(params["total"] - state["step"], 0)[live].sum())
        done += int(state["step"].sum())
    return left, done


def _collect(
    cols, instance, inputs, arrays, wall: float, completed: bool, settler: Settler
) -> EnsembleResult:
    """Statistics, regime columns and histories from the chunks' device arrays."""
    state = np.concatenate([a["inputs"][1].numpy() for a in arrays])
    strobe = np.concatenate([a["inputs"][9].numpy() for a in arrays])
    d = inputs.derived
    windows = inputs.params["startup_end"] > 0
    envelope = None
    if windows.any():
        envelope = np.concatenate([a["inputs"][10].numpy() for a in arrays])
        envelope[~windows] = np.nan
    stats = outputs.finalize(
        state["acc"],
        state["diverged"],
        steps_per_period=inputs.params["spp"].astype(float),
        omega_pinion=d["omega_pinion"],
        omega_gear=d["omega_gear"],
        envelope=envelope,
        mesh_period=1.0 / d["mesh_frequency"],
        ramp_time=inputs.params["ramp_time"],
        settling_band=cols["settling_band"],
        record_end=inputs.params["total"] // inputs.params["spp"],
    )
    if envelope is not None:
        stats["settling_time"][~windows] = np.nan
        stats["startup_settling_time"][~windows] = np.nan
    stats.update(
        regime.indicators(
            stats,
            strobe,
            state["strobes"],
            outputs.lle_per_period(state["acc"], cols["lyapunov"] == "on"),
            mesh_frequency=d["mesh_frequency"],
            tol=cols["poincare_tol"],
        )
    )
    # invalid readings (kernels/inputs.reading_validity): flagged with the reason, run and
    # reported like any other instance; a runaway of such an instance is labelled
    # "invalid-reading", not "diverged" (the diverged flag keeps the kernel's fact)
    stats["settled"] = settler.settled.copy()
    stats["settle_periods"] = settler.settle_periods.copy()
    stats["slow_tau"] = settler.tau.copy()
    unsettled = ~settler.settled & ~np.asarray(stats["diverged"], bool)
    stats["regime"] = np.where(unsettled, "unsettled", stats["regime"]).astype(object)
    stats.update(inputs.readings)
    closes = np.nan_to_num(np.asarray(stats["frac_interference"], dtype=float)) > 0.0
    issue = np.asarray(stats["reading_issue"], dtype=object)
    note = np.where(issue == "", "roughness_closes_backlash", "roughness_closes_backlash;" + issue)
    stats["reading_issue"] = np.where(closes, note, issue).astype(str)
    if "reading_valid" in stats:
        invalid = ~np.asarray(stats["reading_valid"], bool) & np.asarray(stats["diverged"], bool)
        for name in ("regime", "impact_class"):
            if name in stats:
                stats[name] = np.where(invalid, "invalid-reading", stats[name])
    histories: dict[int, dict[str, np.ndarray]] = {}
    for a in arrays:
        h = a["inputs"][7].numpy()
        for slot, (row, m) in enumerate(
            zip(a["rows"], _history_length(inputs.params, a["rows"]), strict=True)
        ):
            histories[int(instance[row])] = {
                name: h[slot, :m, k].astype(np.float64)
                for k, name in enumerate(integrator.HISTORY_CHANNELS)
            }
    return EnsembleResult(
        instance=instance,
        stats=stats,
        derived=d,
        state=state,
        histories=histories,
        strobes=regime.ordered_strobes(strobe, state["strobes"]),
        wall_time=wall,
        instance_steps=int(state["step"].sum()),
        completed=completed,
    )
