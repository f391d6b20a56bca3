"""Refine rounds: add replicates where the stability map is still uncertain."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from gearsweep.errors import DatasetError, InputError
from gearsweep.study.analysis import maps
from gearsweep.study.analysis.refine import (
    DEFAULT_BUDGET_FACTOR,
    next_counts,
    stuck,
    too_wide,
    wilson_width,
)
from gearsweep.study.config.sampling import growth_refusal
from gearsweep.study.config.studyfile import MAX_INSTANCES, from_record
from gearsweep.study.dataset import layout as dataset_layout
from gearsweep.study.dataset import locks, record, verify
from gearsweep.study.run import context as run_context
from gearsweep.study.run import engine
from gearsweep.study.run import local as run_local
from gearsweep.study.run.plan import Plan, Shard, make_plan

#: Exit code of a refinement that stopped with cells still wider than the target (the budget
#: spent, or cells without a counted instance): the dataset is complete, the target missed.
EXIT_TARGET_MISSED = 4


@dataclass
class RefineOptions:
    """``gearsweep refine`` settings."""

    target_width: float = 0.1
    max_instances: int | None = None  # the dataset's total after refinement
    device: str = "cpu"
    threads: int | None = None


def _plan(root: Path, content: dict) -> Plan:
    """The dataset's plan (its study and rounds), refusing what cannot grow."""
    record.refuse_old_keying(root, content, "refined")
    study = from_record(content["study"], str(root / dataset_layout.STUDY_FILE))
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


def _tally(root: Path, content: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(instances, irregular instances, counted instances: settled and not diverged) per
    cell of the dataset's verified parts; P(irregular) is k / counted (``maps.irregular``)."""
    got = verify.readable(root, content)
    full = got.table()
    names = [c for c in ("cell", "regime", "impact_class", "settled") if c in full.column_names]
    table = full.select(names).to_pandas()
    n_cells = int(content["n_cells"])
    cell = table["cell"].to_numpy()
    n = np.bincount(cell, minlength=n_cells)
    k = np.bincount(cell, weights=maps.irregular(table).astype(float), minlength=n_cells)
    m = np.bincount(cell, weights=maps.counted(table).astype(float), minlength=n_cells)
    return n.astype(np.int64), k.round().astype(np.int64), m.round().astype(np.int64)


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


def _open(root: Path, options: RefineOptions) -> tuple[Plan, int]:
    """The dataset's plan and the refinement's budget (instances it may hold)."""
    content = record.read_study_file(root) if root.is_dir() else None
    if content is None:
        raise DatasetError(f"'{root}' is not a gearsweep dataset (no {dataset_layout.STUDY_FILE})")
    plan = _plan(root, content)
    return plan, _check(options, plan)


def preview(path: str | Path, options: RefineOptions) -> dict:
    """What the next refinement round of the dataset in ``path`` would add under ``options``
    (:func:`next_round`, nothing written), with the ``target`` width and the ``budget``."""
    root = Path(path)
    plan, budget = _open(root, options)
    return next_round(root, plan, options.target_width, budget)


def refine(path: str, options: RefineOptions, out: TextIO | None = None, err=None) -> int:
    """Refine a dataset in rounds (see the module docstring); returns the exit code: 0 every
    cell meets the target, :data:`EXIT_TARGET_MISSED` some cells do not (budget spent)."""

    out, err = out or sys.stdout, err or sys.stderr
    t0 = time.perf_counter()
    root = Path(path)
    run_local.check_environment()
    plan, budget = _open(root, options)
    engine.check_device(options.device)
    run_options = run_context.RunOptions(str(root), options.device, threads=options.threads)
    layout = dataset_layout.Layout(root, plan.n_parts)
    ctx = run_context.RunContext(plan, layout, Shard(), run_options, None, out, err, t0)
    ctx.lock = locks.acquire(root, "all", lambda other: True)
    try:
        tmp = layout.tmp_dir("all")
        for stale in tmp.iterdir() if tmp.is_dir() else ():
            stale.unlink()
        return _rounds(ctx, options, budget)
    finally:
        ctx.lock.release()


def next_round(root: Path, plan: Plan, target: float, budget: int) -> dict:
    """What the next refinement round of the dataset in ``root`` would add (nothing is
    written): per cell ``n`` (instances now), ``k`` (irregular), ``counted`` (settled and not
    diverged), ``width`` of the Wilson 95 % interval of P(irregular) (NaN: no counted
    instance) and ``add`` (instances the round gives it); ``pending`` counts the instances of
    recorded rounds still to compute (then the round is not known yet: ``add`` is 0); with
    the ``target`` width and the ``budget`` it was computed for and the study's ``grid``
    (axis -> values; cell ids count its product, the last axis fastest)."""
    content = plan.content
    counts = dataset_layout.cell_counts(content)
    n, k, m = _tally(root, content)
    pending = int(counts.sum() - n.sum())
    new = n
    if not pending and too_wide(n, k, m, target).any():
        pow2 = plan.study.sampling["method"] == "sobol" and bool(plan.study.random)
        new = next_counts(n, k, target, budget - int(n.sum()), pow2=pow2, counted=m)
    width = np.where(stuck(n, m), np.nan, wilson_width(k, m))
    cells = [
        {"cell": c, "n": int(n[c]), "k": int(k[c]), "counted": int(m[c]), "add": int(new[c] - n[c])}
        | {"width": float(width[c]) if np.isfinite(width[c]) else None}
        for c in range(len(n))
    ]
    return {
        "pending": pending,
        "add": int((new - n).sum()),
        "cells": cells,
        "target": target,
        "budget": budget,
        "grid": plan.study.grid,
    }


def say_round(root: Path, got: dict, out: TextIO) -> int:
    """Print the next round's per-cell counts ``got`` (:func:`next_round`; ``gearsweep refine
    --dry-run``); returns 0."""
    target, budget = got["target"], got["budget"]
    if got["pending"]:
        print(
            f"refine {root}: {got['pending']} instances of the recorded rounds are still to "
            "compute (`gearsweep refine` computes them first); the next round is known after "
            "them; dry run: nothing written",
            file=out,
        )
        return 0
    grow = [c for c in got["cells"] if c["add"]]
    print(
        f"refine {root}: the next round adds {got['add']} instances to {len(grow)} of "
        f"{len(got['cells'])} cells (target width {target:g}, budget {budget} instances); "
        "dry run: nothing written",
        file=out,
    )
    for c in grow:
        print(
            f"  cell {c['cell']}: n = {c['n']} -> {c['n'] + c['add']} (+{c['add']}), "
            f"k = {c['k']} of {c['counted']} counted, width {c['width']:.3g}",
            file=out,
        )
    return 0


def _rounds(ctx, options: RefineOptions, budget: int) -> int:
    """Complete the recorded rounds, then add rounds until the target or the budget."""

    root, target = ctx.layout.root, options.target_width
    while True:
        ctx.layout = dataset_layout.Layout(root, ctx.plan.n_parts)
        run_local.move_aside_strays(ctx)
        content = ctx.plan.content
        counts = dataset_layout.cell_counts(content)
        n, k, m = _tally(root, content)
        if not np.array_equal(n, counts):  # parts to compute: no empty run summary otherwise
            code = run_local.run_locked(ctx)
            if code:
                return code
            n, k, m = _tally(root, content)
        if not np.array_equal(n, counts):
            raise DatasetError(
                f"dataset '{root}': {int(n.sum())} of {int(counts.sum())} instances verified "
                "after the round: run `gearsweep refine` again to redo the missing parts"
            )
        wide = too_wide(n, k, m, target)
        pow2 = ctx.plan.study.sampling["method"] == "sobol" and bool(ctx.plan.study.random)
        new = next_counts(n, k, target, budget - int(n.sum()), pow2=pow2, counted=m)
        if not wide.any() or np.array_equal(new, n):
            _say_done(ctx, n, k, m, target, wide, budget)
            return EXIT_TARGET_MISSED if wide.any() else 0
        rounds = [*content.get("rounds", []), {"counts": [int(v) for v in new]}]
        print(
            f"gearsweep: refine round {len(rounds)}: {int(wide.sum())} of {len(n)} cells wider "
            f"than {target:g}; adding {int((new - n).sum())} instances to "
            f"{int((new > n).sum())} cells",
            file=ctx.err,
            flush=True,
        )
        ctx.plan = make_plan(ctx.plan.study, rounds=rounds)
        record.update_study_file(root, ctx.plan.content)


def _say_done(ctx, n: np.ndarray, k: np.ndarray, m, target: float, wide, budget: int) -> None:
    width = np.where(stuck(n, m), np.nan, wilson_width(k, m))
    why = (
        f"every cell's Wilson 95 % interval of P(irregular) is at most {target:g} wide"
        if not wide.any()
        else f"target width missed (exit {EXIT_TARGET_MISSED}): {int(wide.sum())} cells are "
        f"still wider than {target:g}, the budget of {budget} instances (--max-instances) is spent"
    )
    n_stuck = int(stuck(n, m).sum())
    if n_stuck:
        why += (
            f" ({n_stuck} cells have no settled, non-diverged instance, so no P(irregular): "
            "nothing added there)"
        )
    widest = float(np.nanmax(width)) if np.isfinite(width).any() else float("nan")
    print(
        f"refine {ctx.layout.root}: {why}; {int(n.sum())} instances, per cell n = "
        f"{int(n.min())} .. {int(n.max())}, widest interval {widest:.3g}",
        file=ctx.out,
        flush=True,
    )
