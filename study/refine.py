"""``gearsweep refine DATASET``: add replicates where the stability map is still uncertain.

In rounds: read the dataset's verified parts, compute per grid cell the Wilson 95 % interval of
P(unstable) (:func:`gearsweep.study.maps.wilson` of :func:`gearsweep.study.maps.unstable`),
and give every cell whose interval is wider than ``--target-width`` more replicates; stop when
every cell meets the target or the dataset would exceed ``--max-instances``.

Every added instance is the same (cell, replicate) instance a plain run with that many
replicates computes, bit for bit: ids are replicate-major (``replicate * n_cells + cell``), the
W-M phases and initial states are keyed by (seed, instance) and each cell's draws are the first
points of its unit-cube design (:func:`gearsweep.study.sampling.growth_refusal` says which
designs can grow). A round is recorded in ``_study.json`` (its per-cell counts) before its
parts are computed, under the dataset's lock, with the same atomic parts and verification as
``gearsweep run``; stopping and running the command again resumes. See ``docs/study.md``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from gearsweep.errors import DatasetError, InputError
from gearsweep.study import dataset, maps
from gearsweep.study.plan import Plan, Shard, make_plan
from gearsweep.study.sampling import growth_refusal
from gearsweep.study.studyfile import MAX_INSTANCES, from_record

#: A cell grows by at most this factor per round (its P(unstable) is estimated again after).
MAX_GROWTH = 4
#: Default budget: the dataset may grow to this many times the study's instances.
DEFAULT_BUDGET_FACTOR = 10


def wilson_width(k: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Width of the Wilson 95 % interval of k unstable out of n (1.0 where n = 0)."""
    _, lo, hi = maps.wilson(k, n)
    return np.where(np.asarray(n) > 0, hi - lo, 1.0)


def required_n(k: int, n: int, target: float) -> int:
    """Smallest m >= n whose Wilson interval at the same proportion (round(m k / n) unstable)
    is at most ``target`` wide (the count a cell needs if its proportion stays)."""
    p = k / n if n else 0.5

    def ok(m: int) -> bool:
        return float(wilson_width(round(p * m), m)) <= target

    hi = max(n, 1)
    while not ok(hi):
        hi *= 2
    lo = max(n, 1)
    while lo < hi:
        mid = (lo + hi) // 2
        if ok(mid):
            hi = mid
        else:
            lo = mid + 1
    return hi


def next_counts(
    counts: np.ndarray, k: np.ndarray, target: float, room: int, *, pow2: bool
) -> np.ndarray:
    """Per-cell counts after the next round: every cell wider than ``target`` grows towards
    :func:`required_n` (at least one more, at most ``MAX_GROWTH`` times; a power of two with
    ``pow2``), widest cells first while the ``room`` (instances the budget allows) lasts."""
    counts = np.asarray(counts, dtype=np.int64)
    width = wilson_width(k, counts)
    new = counts.copy()
    for c in np.argsort(-width, kind="stable"):
        if width[c] <= target:
            break
        n = int(counts[c])
        want = min(max(required_n(int(k[c]), n, target), n + 1), MAX_GROWTH * n)
        if pow2:
            want = 1 << (want - 1).bit_length()
        if want - n > room:
            if pow2 or room <= 0:
                continue
            want = n + room
        new[c] = want
        room -= want - n
    return new


@dataclass
class RefineOptions:
    """``gearsweep refine`` settings."""

    target_width: float = 0.1
    max_instances: int | None = None  # the dataset's total after refinement
    device: str = "cpu"
    threads: int | None = None


def _plan(root: Path, content: dict) -> Plan:
    """The dataset's plan (its study and rounds), refusing what cannot grow."""
    dataset.refuse_old_keying(root, content, "refined")
    study = from_record(content["study"], str(root / dataset.STUDY_FILE))
    why = growth_refusal(study.sampling, len(study.random))
    if why:
        raise DatasetError(f"dataset '{root}': {why}")
    plan = make_plan(study, rounds=content.get("rounds"))
    if plan.hash != content["hash"]:
        raise DatasetError(
            f"dataset '{root}': its study resolves to hash {plan.hash} with this gearsweep, "
            f"not {content['hash']} (another version made it): refine it with that version"
        )
    return plan


def _tally(root: Path, content: dict) -> tuple[np.ndarray, np.ndarray]:
    """(instances, unstable instances) per cell of the dataset's verified parts."""
    got = dataset.readable(root, content)
    table = got.table().select(["cell", "regime", "impact_class"]).to_pandas()
    n_cells = int(content["n_cells"])
    cell = table["cell"].to_numpy()
    n = np.bincount(cell, minlength=n_cells)
    k = np.bincount(cell, weights=maps.unstable(table).astype(float), minlength=n_cells)
    return n.astype(np.int64), k.round().astype(np.int64)


def _check(options: RefineOptions, plan: Plan) -> int:
    """The budget (most instances the dataset may hold), after checking the options."""
    w = options.target_width
    if not (isinstance(w, float) and math.isfinite(w) and 0.0 < w < 1.0):
        raise InputError(f"--target-width {w}: allowed 0 < width < 1 (e.g. 0.1)")
    if options.threads is not None and options.threads < 1:
        raise InputError(f"--threads {options.threads}: allowed --threads >= 1")
    budget = options.max_instances
    if budget is None:
        budget = DEFAULT_BUDGET_FACTOR * plan.study.n_instances
    if not 1 <= budget <= MAX_INSTANCES:
        raise InputError(f"--max-instances {budget}: allowed 1 <= N <= {MAX_INSTANCES}")
    return min(budget, MAX_INSTANCES)


def refine(path: str, options: RefineOptions, out: TextIO | None = None, err=None) -> int:
    """Refine a dataset in rounds (see the module docstring); returns the exit code."""
    from gearsweep.study import engine, runner

    out, err = out or sys.stdout, err or sys.stderr
    t0 = time.perf_counter()
    root = Path(path)
    content = dataset.read_study_file(root) if root.is_dir() else None
    if content is None:
        raise DatasetError(f"'{root}' is not a gearsweep dataset (no {dataset.STUDY_FILE})")
    runner._check_environment()
    plan = _plan(root, content)
    budget = _check(options, plan)
    engine.check_device(options.device)
    run_options = runner.RunOptions(str(root), options.device, threads=options.threads)
    layout = dataset.Layout(root, plan.n_parts)
    ctx = runner.RunContext(plan, layout, Shard(), run_options, None, out, err, t0)
    ctx.lock = dataset.acquire(root, "all", lambda other: True)
    try:
        tmp = layout.tmp_dir("all")
        for stale in tmp.iterdir() if tmp.is_dir() else ():
            stale.unlink()
        return _rounds(ctx, options, budget)
    finally:
        ctx.lock.release()


def _rounds(ctx, options: RefineOptions, budget: int) -> int:
    """Complete the recorded rounds, then add rounds until the target or the budget."""
    from gearsweep.study import runner

    root, target = ctx.layout.root, options.target_width
    while True:
        ctx.layout = dataset.Layout(root, ctx.plan.n_parts)
        runner._move_strays(ctx)
        code = runner._run_locked(ctx)
        if code:
            return code
        content = ctx.plan.content
        n, k = _tally(root, content)
        counts = dataset.cell_counts(content)
        if not np.array_equal(n, counts):
            raise DatasetError(
                f"dataset '{root}': {int(n.sum())} of {int(counts.sum())} instances verified "
                "after the round: run `gearsweep refine` again to redo the missing parts"
            )
        wide = wilson_width(k, n) > target
        pow2 = ctx.plan.study.sampling["method"] == "sobol" and bool(ctx.plan.study.random)
        new = next_counts(n, k, target, budget - int(n.sum()), pow2=pow2)
        if not wide.any() or np.array_equal(new, n):
            _say_done(ctx, n, k, target, wide, budget)
            return 0
        rounds = [*content.get("rounds", []), {"counts": [int(v) for v in new]}]
        print(
            f"gearsweep: refine round {len(rounds)}: {int(wide.sum())} of {len(n)} cells wider "
            f"than {target:g}; adding {int((new - n).sum())} instances to "
            f"{int((new > n).sum())} cells",
            file=ctx.err,
            flush=True,
        )
        ctx.plan = make_plan(ctx.plan.study, rounds=rounds)
        dataset.update_study_file(root, ctx.plan.content)


def _say_done(ctx, n: np.ndarray, k: np.ndarray, target: float, wide, budget: int) -> None:
    width = wilson_width(k, n)
    why = (
        f"every cell's Wilson 95 % interval is at most {target:g} wide"
        if not wide.any()
        else f"{int(wide.sum())} cells are still wider than {target:g}: the budget of "
        f"{budget} instances (--max-instances) is spent"
    )
    print(
        f"refine {ctx.layout.root}: {why}; {int(n.sum())} instances, per cell n = "
        f"{int(n.min())} .. {int(n.max())}, widest interval {float(width.max()):.3g}",
        file=ctx.out,
        flush=True,
    )


def _main(args: argparse.Namespace) -> int:
    options = RefineOptions(args.target_width, args.max_instances, args.device, args.threads)
    return refine(args.dataset, options)


def add_parsers(sub) -> None:
    """The ``refine`` subcommand."""
    p = sub.add_parser(
        "refine",
        help="add replicates to the cells whose P(unstable) interval is too wide",
        description="In rounds, add replicates to every grid cell whose Wilson 95 % interval "
        "of P(unstable) is wider than --target-width, until every cell meets it or the dataset "
        "would hold more than --max-instances; resumable like `gearsweep run` (docs/study.md).",
    )
    p.add_argument("dataset", metavar="DATASET", help="dataset directory, e.g. data/default")
    p.add_argument(
        "--target-width",
        type=float,
        default=0.1,
        metavar="W",
        help="widest Wilson 95 %% interval of P(unstable) a cell may keep (default 0.1)",
    )
    p.add_argument(
        "--max-instances",
        type=int,
        metavar="N",
        help=f"the most instances the dataset may hold (default {DEFAULT_BUDGET_FACTOR} x "
        "the study's)",
    )
    p.add_argument("--device", default="cpu", help="Warp device: cpu or cuda:0 (default cpu)")
    p.add_argument("--threads", type=int, metavar="N", help="CPU threads (default: all cores)")
    p.set_defaults(func=_main)
