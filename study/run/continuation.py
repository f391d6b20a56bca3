"""Continuation chains: one parameter stepped up and down, each step starting from the
final state of the step before it.

A study file with a ``[continuation]`` table (:mod:`gearsweep.study.config.continuation`) is run
by ``gearsweep run`` as a dataset of one part per step: step k of every chain (grid cell x
replicate) is part k, written and verified like any other part, with the final state of each
chain kept in the columns ``end_q0..5`` and ``end_v0..5``. The next step starts from the state
read back from that part, so a run interrupted after k steps and run again continues from
part k - 1 exactly as an uninterrupted run does (the state round-trips as float64). Ids are
replicate-major over the dataset's cells ``cell = step * G + grid cell`` (G grid cells); the
W-M phases and the first step's initial state are keyed by the chain id ``replicate * G +
grid cell``, the same at every step."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from gearsweep.errors import InputError, StudyError
from gearsweep.study.config import continuation as chain_file
from gearsweep.study.config import keys
from gearsweep.study.config.design import Design, build_design
from gearsweep.study.config.studyfile import Study
from gearsweep.study.dataset import layout
from gearsweep.study.run import engine
from gearsweep.study.run.context import RunContext
from gearsweep.study.run.parts import PartResult, compute, cores
from gearsweep.study.run.plan import Plan

#: Branch column of a continuation dataset: (unit, meaning).
BRANCH_UNIT = ("-", "continuation branch: up (axis increasing) or down (axis decreasing)")
#: How a continuation dataset's ids are assigned; in the hash.
KEYING = "continuation-replicate-major"
STATE_COLUMNS = [f"end_{n}{i}" for n in ("q", "v") for i in range(6)]


@dataclass
class ChainStudy(Study):
    """A continuation study as the run sees it: its cells are (step, grid cell)."""

    steps: int = 1

    @property
    def n_cells(self) -> int:
        return math.prod(len(v) for v in self.grid.values()) * self.steps


@dataclass
class ChainDesign:
    """The per-instance columns of a continuation dataset (the interface of
    :class:`gearsweep.study.config.design.Design` that a run uses)."""

    study: ChainStudy
    designs: list[Design]  # one per axis value, over the grid cells x replicates
    path: list[tuple[str, int]]  # (branch, value index) of each step
    history_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    @property
    def grid_cells(self) -> int:
        return self.designs[0].n_cells

    @property
    def n(self) -> int:
        return self.study.n_instances

    @property
    def cell_cols(self) -> dict[str, np.ndarray]:
        return self.designs[0].cell_cols

    def step_chains(self, inst: np.ndarray) -> tuple[int, np.ndarray]:
        """(step, chain ids) of the ids of one step."""
        inst = np.asarray(inst, dtype=np.int64)
        cell, rep = layout.cell_replicate(inst, self.study.n_cells)
        steps = np.unique(cell // self.grid_cells)
        if len(steps) != 1:
            raise InputError(f"continuation ids of {len(steps)} steps: allowed one step")
        return int(steps[0]), rep * self.grid_cells + cell % self.grid_cells

    def columns(self, inst: np.ndarray) -> dict[str, np.ndarray]:
        """Model columns of the ids of one step."""
        step, chains = self.step_chains(inst)
        return self.designs[self.path[step][1]].columns(chains)

    def parameters(self, inst: np.ndarray) -> dict[str, np.ndarray]:
        """Grid parameters, the axis value and the branch of the ids of one step."""
        step, chains = self.step_chains(inst)
        branch, j = self.path[step]
        cont = self.study.continuation
        out = self.designs[j].parameters(chains)
        out[cont["axis"]] = np.full(len(chains), cont["values"][j])
        out["branch"] = np.full(len(chains), branch)
        return out


def _json_value(value: object) -> object:
    if isinstance(value, np.floating | float):
        return "auto" if math.isnan(float(value)) else float(value)
    if isinstance(value, np.integer | int) and not isinstance(value, bool):
        return int(value)
    return str(value) if not isinstance(value, bool) else value


def make_chain_plan(study: Study, progress=None) -> Plan:
    """The plan of a continuation study: one part
    per step; every step's kernel inputs are checked, nothing is written. ``progress(done,
    total)`` is called after each step is checked."""
    cont = study.continuation
    steps = chain_file.path(cont)
    chain = ChainStudy(**{f: getattr(study, f) for f in study.__dataclass_fields__})
    chain.steps = len(steps)
    axis = cont["axis"]
    designs = []
    for value in cont["values"]:
        one = Study(**{f: getattr(study, f) for f in study.__dataclass_fields__})
        one.model = {**study.model, axis: value}
        designs.append(build_design(one))
    design = ChainDesign(chain, designs, steps)
    g, reps = design.grid_cells, study.replicates
    content = {
        "format": layout.FORMAT,
        "keying": KEYING,
        "hash": "",
        "study": _resolved(study, design),
        "n_instances": chain.n_instances,
        "n_cells": chain.n_cells,
        "replicates": reps,
        "part_size": g * reps,
        "n_parts": len(steps),
        "history_instances": [],
        "instance_steps": 0,
        "chain": {"steps": len(steps), "grid_cells": g},
    }
    skip = ("description", "model", "integration")  # these enter by their resolved values
    hashed = {k: v for k, v in content["study"].items() if k not in skip}
    hashed = {**hashed, "keying": KEYING, "part_size": g * reps}
    content["hash"] = hashlib.sha256(json.dumps(hashed, sort_keys=True).encode()).hexdigest()
    content["hash"] = content["hash"][:16]
    parts = layout.partition(content)
    counts = []
    precision = str(design.cell_cols["precision"][0])
    for k, ids in enumerate(parts):
        _, chains = design.step_chains(ids)
        try:
            built = engine.build_checked(design.columns(ids), chains, precision=precision)
        except InputError as err:
            branch, j = steps[k]
            raise StudyError(
                f"{study.source}: [continuation] {axis} = {cont['values'][j]:g} ({branch}): {err}"
            ) from None
        counts.append(built.params["total"].astype(np.int64))
        if progress is not None:
            progress((k + 1) * len(ids), chain.n_instances)
    per_step = np.concatenate(counts)
    content["instance_steps"] = int(per_step.sum())
    units = {name: (keys.lookup(name)[0].unit, keys.lookup(name)[0].doc) for name in study.grid}
    units[axis] = (keys.lookup(axis)[0].unit, keys.lookup(axis)[0].doc)
    units["branch"] = BRANCH_UNIT
    offsets = np.concatenate([[0], np.cumsum([len(p) for p in parts])]).astype(np.int64)
    return Plan(chain, design, g * reps, per_step, content, units, parts, offsets)


def _resolved(study: Study, design: ChainDesign) -> dict:
    """The study as ``_study.json`` records it: fixed settings resolved (the axis's columns
    are varied), grid values canonical."""
    resolved = study.to_dict()
    resolved["integration"]["part_size"] = design.grid_cells * study.replicates
    axis = study.continuation["axis"]
    varied = {col: f"grid {name}" for name in study.grid for col in keys.lookup(name)[1]}
    varied |= {col: f"continuation {axis}" for col in keys.lookup(axis)[1]}
    resolved["resolved_model"] = {
        col: _json_value(values[0])
        for col, values in design.cell_cols.items()
        if col not in varied
        and not (col in keys.OMITTED_AT_DEFAULT and values[0] == keys.KEYS[col].default)
    }
    resolved["varied"] = varied
    resolved["grid"] = {
        name: [_json_value(keys.resolve({name: v}, 1)[keys.lookup(name)[1][0]][0]) for v in vals]
        for name, vals in study.grid.items()
    }
    return resolved


def end_state(root: Path, k: int, n_parts: int, design: ChainDesign) -> tuple:
    """The final state (q, v) [chains, 6] of step ``k`` read back from its part, row c the
    state of chain c."""
    path = layout.Layout(Path(root), n_parts).instance_part(k)
    table = pq.read_table(path, columns=["instance", *STATE_COLUMNS])
    _, chains = design.step_chains(table.column("instance").to_numpy())
    values = np.empty((len(chains), len(STATE_COLUMNS)))
    values[chains] = np.column_stack([table.column(c).to_numpy() for c in STATE_COLUMNS])
    return values[:, :6].copy(), values[:, 6:].copy()


def run_steps(ctx: RunContext, todo: list[int], progress, stopper) -> list[PartResult]:
    """Compute the continuation parts ``todo`` in step order; each step starts from the state
    the part before it stored (the first step of a branch: the model's own initial state)."""
    design: ChainDesign = ctx.plan.design
    threads = ctx.options.threads or cores()
    results: list[PartResult] = []
    base = 0
    for k in sorted(todo):
        task = ctx.task([k])
        _, chains = design.step_chains(task.instances)
        task.engine_ids = chains
        task.keep_state = True
        if k > 0 and design.path[k][0] == design.path[k - 1][0]:
            q, v = end_state(ctx.layout.root, k - 1, ctx.plan.n_parts, design)
            task.initial_state = (q[chains], v[chains])
        done = compute(
            task,
            threads=threads,
            progress=lambda d, t, b=base: progress.update(b + d),
            should_stop=stopper,
        )
        if not done:
            break
        results.extend(done)
        base += ctx.plan.part_steps(k)
        progress.update(base)
        if stopper():
            break
    return results


def run_chain(
    settings: dict,
    axis: str,
    values: list[float],
    *,
    grid: dict[str, list] | None = None,
    direction: str = "both",
    replicates: int = 1,
    threads: int | None = None,
) -> pd.DataFrame:
    """Long table of a continuation sweep held in memory (no dataset): one row per (branch,
    grid cell, axis value, replicate) with every statistic and the Poincaré points
    ``poincare_dte`` of the recorded window. The ``grid`` settings (each a list; their
    cartesian product, last fastest) and the replicates are chained side by side: one
    ensemble per step holds all of them. The same chains as ``gearsweep run`` of the study
    with this ``[continuation]`` table computes (same ids, same start states)."""

    if direction not in ("up", "down", "both"):
        raise InputError(f"direction = {direction!r}: allowed 'up', 'down' or 'both'")
    key, _ = keys.lookup(axis)
    if key.kind != "float" or len(values) < 2:
        raise InputError(
            f"continuation axis {axis!r} with {len(values)} value(s): allowed a float key "
            "with at least 2 values"
        )
    ordered = [float(v) for v in values]
    if sorted(ordered) != ordered or len(set(ordered)) != len(ordered):
        raise InputError(f"continuation values of {axis!r}: allowed increasing values")
    cells = chain_cells(grid or {}, replicates)
    n = len(cells)
    # chain ids as a continuation dataset keys them (replicate * grid cells + grid cell)
    ids = cells["replicate"].to_numpy() * (n // replicates) + np.arange(n) // replicates
    frames = []
    for branch in ("up", "down") if direction == "both" else (direction,):
        state = None
        for value in ordered if branch == "up" else ordered[::-1]:
            fixed = cells.drop(columns="replicate").to_dict("list")
            cols = keys.resolve({**settings, **fixed, axis: value}, n)
            res = engine.run_ensemble(cols, ids, initial_state=state, threads=threads)
            state = (res.state["q"].astype(float), res.state["v"].astype(float))
            frame = pd.DataFrame({k: np.asarray(v) for k, v in res.stats.items()})
            frame = pd.concat(
                [cells.drop(columns="replicate").reset_index(drop=True), frame], axis=1
            )
            frame.insert(0, "branch", branch)
            frame.insert(1, axis, value)
            frame.insert(2, "replicate", cells["replicate"].to_numpy())
            frame["poincare_dte"] = list(res.strobes[:, :, 0])
            frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def chain_cells(grid: dict[str, list], replicates: int) -> pd.DataFrame:
    """Grid cells (C order) x replicates, one row per chain, with a ``replicate`` column."""
    names = list(grid)
    index = np.indices([len(grid[k]) for k in names]).reshape(len(names), -1) if names else None
    n_cells = index.shape[1] if names else 1
    data = {k: np.repeat([grid[k][i] for i in index[a]], replicates) for a, k in enumerate(names)}
    data["replicate"] = np.tile(np.arange(replicates), n_cells)
    return pd.DataFrame(data)
