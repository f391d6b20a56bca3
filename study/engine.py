"""Run an ensemble through the Warp kernel: chunks over CPU threads (or one CUDA launch),
segment by segment, with progress reports, optional early stop and time histories.

``wp.launch`` on the CPU runs a kernel serially on the calling thread and releases the GIL, so
launches of disjoint chunks from a thread pool use every core. Every instance is independent
of the others, so results are bit-identical whatever the chunking or thread count.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import warp as wp

from gearsweep.errors import InputError
from gearsweep.kernels import integrator, outputs, regime
from gearsweep.kernels.inputs import ModelInputs, build

wp.config.log_level = wp.LOG_WARNING

#: Default number of time-history samples per mesh period.
HISTORY_SAMPLES_PER_PERIOD = 64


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


def check_device(device: str) -> str:
    """Return ``device`` if Warp has it, else raise :class:`InputError` listing the devices."""
    wp.init()
    names = [d.alias for d in wp.get_devices()]
    if device not in names:
        raise InputError(f"device '{device}' is not available here: allowed {', '.join(names)}")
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
    segment_periods: int | None = None,
    initial_state: tuple[np.ndarray, np.ndarray] | None = None,
    progress: Callable[[int, int], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> EnsembleResult:
    """Integrate every instance (columns from :func:`study.keys.resolve`) and return results.

    Args:
        cols: validated per-instance settings (arrays of length N).
        instance: instance ids (they key the random W-M phases).
        device: Warp device, ``cpu`` or ``cuda:0``.
        threads: CPU worker threads (default: all cores).
        chunks: number of chunks (default: one per thread on the CPU, one on CUDA).
        history_ids: instance ids whose decimated time histories are kept.
        history_samples_per_period: history samples per mesh period.
        segment_periods: mesh periods per launch (default: about 20 segments per run).
        initial_state: optional ``(q, v)`` arrays [N, 6] replacing the static equilibrium.
        progress: called after each segment with (instance-steps done, total).
        should_stop: polled between segments; True stops the run (``completed`` False).
    """
    instance = np.asarray(instance, dtype=np.int64)
    precision = str(cols["precision"][0])
    inputs: ModelInputs = build(cols, instance, precision=precision)
    device = check_device(device)
    n = len(instance)
    if initial_state is not None:
        inputs.state["q"] = initial_state[0]
        inputs.state["v"] = initial_state[1]
    p = inputs.params
    # time histories: one slot per requested instance
    position = {int(i): k for k, i in enumerate(instance)}
    missing = [i for i in history_ids if int(i) not in position]
    if missing:
        raise InputError(f"history instance ids {missing} are not in this run")
    stride = np.maximum(1, np.round(p["spp"] / history_samples_per_period)).astype(np.int64)
    p["hist_stride"] = stride
    rows = [position[int(i)] for i in history_ids]
    for slot, row in enumerate(rows):
        p["hist_slot"][row] = slot
    rec = p["total"] - p["warmup"]
    width = int(max((math.ceil(rec[r] / stride[r]) for r in rows), default=1))

    Params, State, kernel = integrator.build(precision)
    real = wp.float32 if precision == "float32" else wp.float64
    cpu = wp.get_device(device).is_cpu
    if not cpu:
        threads = 1
    threads = threads or os.cpu_count() or 1
    parts = _chunks(n, chunks or (threads if cpu else 1))
    wp.load_module(kernel.module, device=device)
    n_strobe = int(cols["poincare_points"][0])
    vec8 = wp.types.vector(length=8, dtype=real)
    # per-term table of the phasor path: w_n, half-step and full-step rotations (cos, sin)
    table = np.zeros(inputs.wm_w.shape + (8,))
    table[..., 0] = inputs.wm_w
    table[..., 1:5] = inputs.wm_rot
    arrays = []
    for part in parts:
        slots = p["hist_slot"][part]
        local = np.where(slots >= 0, np.cumsum(slots >= 0) - 1, -1)
        pp = p[part].copy()
        pp["hist_slot"] = local
        arrays.append(
            {
                "params": wp.array(pp, dtype=Params, device=device),
                "state": wp.array(inputs.state[part], dtype=State, device=device),
                "w": wp.array(inputs.wm_w[part], dtype=real, device=device),
                "c": wp.array(inputs.wm_c[part], dtype=real, device=device),
                "s": wp.array(inputs.wm_s[part], dtype=real, device=device),
                "z": wp.zeros(
                    (part.stop - part.start,) + inputs.wm_w.shape[1:] + (2,),
                    dtype=real,
                    device=device,
                ),
                "table": wp.array(table[part], dtype=vec8, device=device),
                "hist": wp.zeros(
                    (max(int((local >= 0).sum()), 1), width, len(integrator.HISTORY_CHANNELS)),
                    dtype=real,
                    device=device,
                ),
                "strobe": wp.zeros(
                    (part.stop - part.start, n_strobe, 2), dtype=wp.float64, device=device
                ),
                "rows": np.flatnonzero(slots >= 0) + part.start,
            }
        )
    periods = int((p["total"] // p["spp"]).max())
    seg = segment_periods or max(1, math.ceil(periods / 20))
    total_steps = int(p["total"].sum())

    def launch(a: dict, n_periods: int) -> None:
        wp.launch(
            kernel,
            dim=a["params"].shape[0],
            inputs=[
                a["params"],
                a["state"],
                a["w"],
                a["c"],
                a["s"],
                a["z"],
                a["table"],
                a["hist"],
                a["strobe"],
                n_periods,
            ],
            device=device,
        )
        wp.synchronize_device(device)

    start = time.perf_counter()
    done_periods = 0
    completed = True
    with ThreadPoolExecutor(max_workers=len(arrays)) as pool:
        while done_periods < periods:
            step = min(seg, periods - done_periods)
            list(pool.map(lambda a, k=step: launch(a, k), arrays))
            done_periods += step
            if progress is not None:
                done = int(np.minimum(p["spp"] * done_periods, p["total"]).sum())
                progress(done, total_steps)
            if should_stop is not None and done_periods < periods and should_stop():
                completed = False
                break
    wall = time.perf_counter() - start
    state = np.concatenate([a["state"].numpy() for a in arrays])
    stats = outputs.finalize(
        state["acc"],
        state["diverged"],
        steps_per_period=p["spp"].astype(float),
        omega_pinion=inputs.derived["omega_pinion"],
        omega_gear=inputs.derived["omega_gear"],
    )
    strobe = np.concatenate([a["strobe"].numpy() for a in arrays])
    stats.update(
        regime.indicators(
            stats,
            strobe,
            state["strobes"],
            outputs.lle_per_period(state["acc"], cols["lyapunov"] == "on"),
            mesh_frequency=inputs.derived["mesh_frequency"],
            tol=cols["poincare_tol"],
        )
    )
    histories: dict[int, dict[str, np.ndarray]] = {}
    for a in arrays:
        h = a["hist"].numpy()
        for slot, row in enumerate(a["rows"]):
            m = int(math.ceil(rec[row] / stride[row]))
            histories[int(instance[row])] = {
                name: h[slot, :m, k].astype(np.float64)
                for k, name in enumerate(integrator.HISTORY_CHANNELS)
            }
    return EnsembleResult(
        instance=instance,
        stats=stats,
        derived=inputs.derived,
        state=state,
        histories=histories,
        strobes=regime.ordered_strobes(strobe, state["strobes"]),
        wall_time=wall,
        instance_steps=int(state["step"].sum()),
        completed=completed,
    )
