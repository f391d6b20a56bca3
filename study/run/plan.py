"""The plan of a study run: the validated design, its partition into parts, the resolved
``_study.json`` content with the study hash, and the shards of the parts.

A study of N instances is split into parts of ``part_size`` consecutive instance ids (fixed by
the study, recorded in ``_study.json``), and each part is written as one Parquet file. A part is
a pure function of the study and its id range, so chunking, thread or worker counts, shards and
interruptions cannot change a result. See ``docs/study.md``.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gearsweep.errors import DatasetError, InputError, StudyError
from gearsweep.study.config import keys, studyfile
from gearsweep.study.config.design import Design, build_design
from gearsweep.study.config.sampling import growth_refusal
from gearsweep.study.config.studyfile import Study
from gearsweep.study.dataset import layout, verify
from gearsweep.study.run import engine

#: Automatic part size: about this many instance-steps per part (~5 s on 2 cores).
TARGET_PART_STEPS = 2**22
#: An automatic partition has at most this many parts (so at most ~1000 files) ...
MAX_PARTS = 1024
#: ... unless a part would hold more rows than this (~1 KB per row: ~128 MB).
MAX_PART_ROWS = 131072
#: How instance ids (and so the W-M phases and initial states) are assigned; in the hash.
KEYING = "replicate-major"
#: Validation builds the kernel inputs in blocks of this many instances.
VALIDATE_BLOCK = 65536


# --- shards ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Shard:
    """The ``index``-th (1-based) of ``count`` disjoint shares of the parts (round robin)."""

    index: int = 1
    count: int = 1

    @property
    def name(self) -> str:
        return "all" if self.count == 1 else f"shard-{self.index}-of-{self.count}"

    def parts(self, n_parts: int) -> list[int]:
        return list(range(self.index - 1, n_parts, self.count))

    @staticmethod
    def from_name(name: str) -> Shard:
        if name == "all":
            return Shard()
        _, i, _, n = name.split("-")
        return Shard(int(i), int(n))


def env_seconds(name: str, default: float, *, positive: bool = False, env=None) -> float:
    """A number of seconds from the environment variable ``name`` (``default`` where unset);
    a bad value is refused in one line naming the variable."""
    env = os.environ if env is None else env
    text = env.get(name, "").strip()
    if not text:
        return default
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        allowed = "> 0" if positive else ">= 0"
        raise InputError(
            f"environment variable {name}={text!r} is not a number of seconds: allowed "
            f"{name} {allowed} (unset it for the default {default:g})"
        )
    return value


def _slurm_shard(env) -> Shard:
    if "SLURM_ARRAY_TASK_ID" not in env or "SLURM_ARRAY_TASK_COUNT" not in env:
        return Shard()
    try:
        task = int(env["SLURM_ARRAY_TASK_ID"])
        count = int(env["SLURM_ARRAY_TASK_COUNT"])
        low = int(env.get("SLURM_ARRAY_TASK_MIN", "0"))
        step = int(env.get("SLURM_ARRAY_TASK_STEP", "1"))
    except ValueError:
        raise InputError(
            "SLURM_ARRAY_TASK_* variables are not integers: pass --shard I/N"
        ) from None
    if step < 1:
        raise InputError(f"SLURM_ARRAY_TASK_STEP={step}: allowed a step >= 1 (or pass --shard I/N)")
    index = (task - low) // step + 1
    if (task - low) % step or not 1 <= index <= count:
        raise InputError(
            f"cannot infer the shard from SLURM_ARRAY_TASK_ID={task} (min {low}, step "
            f"{step}, count {count}): use a plain range --array=0-{count - 1} or pass "
            "--shard I/N"
        )
    return Shard(index, count)


def parse_shard(text: str | None, env: dict | None = None) -> Shard:
    """``I/N`` (1 <= I <= N), or the SLURM array variables, or the whole study."""
    env = os.environ if env is None else env
    if text is None:
        return _slurm_shard(env)
    i, sep, n = text.partition("/")
    try:
        index, count = int(i), int(n)
    except ValueError:
        index = count = 0
    if not sep or not 1 <= index <= count:
        raise InputError(f"--shard {text!r} is not I/N with 1 <= I <= N (e.g. --shard 2/8)")
    return Shard(index, count)


# --- plan ------------------------------------------------------------------------------------


def _jsonable(value: object) -> object:
    if isinstance(value, (np.floating, float)):
        return "auto" if math.isnan(float(value)) else float(value)
    if isinstance(value, (np.integer, int)) and not isinstance(value, bool):
        return int(value)
    return str(value) if not isinstance(value, bool) else value


@dataclass
class Plan:
    """A validated study with its design, partition and resolved description."""

    study: Study
    design: Design
    part_size: int
    steps: np.ndarray  # instance-steps per instance, in the order of ``np.concatenate(parts)``
    content: dict  # contents of _study.json
    param_units: dict[str, tuple[str, str]] = field(default_factory=dict)
    parts: list[np.ndarray] = field(default_factory=list)  # ids of each part, stored order
    offsets: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int64))

    @property
    def hash(self) -> str:
        return self.content["hash"]

    @property
    def n(self) -> int:
        return self.design.n

    @property
    def n_parts(self) -> int:
        return len(self.parts)

    def part_ids(self, k: int) -> np.ndarray:
        """Instance ids of part ``k`` in the order its file stores them."""
        return self.parts[k]

    def part_rows(self, k: int) -> int:
        """Instances in part ``k``."""
        return len(self.parts[k])

    def part_steps(self, k: int) -> int:
        """Instance-steps of part ``k``."""
        return int(self.steps[self.offsets[k] : self.offsets[k + 1]].sum())

    def settings(self) -> dict[str, tuple[object, str, str]]:
        """The study's fixed settings as every part stores them (constant columns): column ->
        (value, unit, meaning), the columns of ``resolved_model`` with their resolved values
        (NaN for ``auto``)."""
        out = {}
        for col in self.content["study"]["resolved_model"]:
            key, _ = keys.lookup(col)
            out[col] = (self.design.cell_cols[col][0], key.unit, key.doc)
        return out


def _validate_block(design: Design, inst: np.ndarray, precision: str) -> np.ndarray:

    cols = design.columns(inst)
    try:
        built = engine.build_checked(cols, inst, precision=precision)
    except InputError as err:
        if len(inst) == 1:
            _, cell, rep = design.ids(inst)
            raise StudyError(
                f"{design.study.source}: instance {int(inst[0])} (cell {int(cell[0])}, "
                f"replicate {int(rep[0])}): {err}"
            ) from None
        mid = len(inst) // 2
        _validate_block(design, inst[:mid], precision)
        _validate_block(design, inst[mid:], precision)
        raise StudyError(f"{design.study.source}: {err}") from None  # pragma: no cover
    return built.params["total"].astype(np.int64)


def _part_size(study: Study, steps: np.ndarray) -> int:
    """Instances per part: the study's ``part_size``, or about ``TARGET_PART_STEPS`` steps
    per part, with at most ``MAX_PARTS`` parts and ``MAX_PART_ROWS`` rows (bounds the file
    count and size of a big study)."""
    n = study.n_instances
    if study.part_size:
        return min(study.part_size, n)
    n_parts = min(max(1, math.ceil(int(steps.sum()) / TARGET_PART_STEPS)), MAX_PARTS)
    n_parts = max(n_parts, math.ceil(n / MAX_PART_ROWS))
    return math.ceil(n / n_parts)


def _resolved(study: Study, design: Design, part_size: int) -> dict:
    """The study as ``_study.json`` records it: resolved fixed settings, canonical grid."""
    resolved = study.to_dict()
    resolved["integration"]["part_size"] = part_size
    varied = {}
    for name in study.grid:
        for col in keys.lookup(name)[1]:
            varied[col] = f"grid {name}"
    for name in study.random:
        for col in keys.lookup(name)[1]:
            varied[col] = f"random {name}"
    resolved["resolved_model"] = {
        col: _jsonable(values[0])
        for col, values in design.cell_cols.items()
        if col not in varied
        and not (col in keys.OMITTED_AT_DEFAULT and values[0] == keys.KEYS[col].default)
    }
    resolved["varied"] = varied
    # canonical values (150 and 150.0 are the same load): grid values as the keys resolve them
    resolved["grid"] = {
        name: [_jsonable(keys.resolve({name: v}, 1)[keys.lookup(name)[1][0]][0]) for v in values]
        for name, values in study.grid.items()
    }
    return resolved


def _study_hash(resolved: dict, part_size: int) -> str:
    # the hash covers what determines the results: [model] and [integration] enter through
    # their resolved values, the description not at all
    hashed = {k: v for k, v in resolved.items() if k not in ("description", "model", "integration")}
    hashed["part_size"] = part_size
    hashed["keying"] = KEYING
    return hashlib.sha256(json.dumps(hashed, sort_keys=True).encode()).hexdigest()[:16]


def _validate(design: Design, ids: np.ndarray, progress) -> np.ndarray:
    """Steps of every instance of ``ids`` (validated in blocks of ``VALIDATE_BLOCK``)."""
    precision = str(design.cell_cols["precision"][0])
    blocks = []
    for a in range(0, len(ids), VALIDATE_BLOCK):
        b = min(a + VALIDATE_BLOCK, len(ids))
        blocks.append(_validate_block(design, ids[a:b], precision))
        if progress is not None:
            progress(b, len(ids))
    return np.concatenate(blocks)


def make_plan(
    study: Study,
    progress: Callable[[int, int], None] | None = None,
    rounds: list[dict] | None = None,
) -> Plan:
    """Build the design and check every instance's kernel inputs; nothing is written.

    ``rounds``: the refinement rounds of an existing dataset (``_study.json``), whose
    instances the plan then covers too. ``progress(done, total)`` is called after each block
    of ``VALIDATE_BLOCK`` instances."""
    if study.continuation:  # its plan is one part per step (study/run/continuation.py)
        raise StudyError(
            f"{study.source}: study '{study.name}' has a [continuation] table: allowed "
            "`gearsweep run` (and status, verify, report) on it, not refinement or growth"
        )
    rounds = [dict(r) for r in rounds or []]
    counts = rounds[-1]["counts"] if rounds else None
    design = build_design(study, counts)
    base = np.arange(study.n_instances, dtype=np.int64)
    first = _validate(design, base, progress)
    part_size = _part_size(study, first)
    resolved = _resolved(study, design, part_size)
    content = {
        "format": layout.FORMAT,
        "keying": KEYING,
        "hash": _study_hash(resolved, part_size),
        "study": resolved,
        "n_instances": design.n,
        "n_cells": study.n_cells,
        "replicates": study.replicates,
        "part_size": part_size,
        "n_parts": 0,
        "history_instances": [int(i) for i in design.history_ids],
        "instance_steps": 0,
    }
    if rounds:
        content["rounds"] = rounds
    parts = layout.partition(content)
    content["n_parts"] = len(parts)
    ids = np.concatenate(parts)
    n_base = len(base)  # the base parts come first and hold ids 0 .. n_base - 1
    steps = first[ids[:n_base]]
    if rounds:
        steps = np.concatenate([steps, _validate(design, ids[n_base:], None)])
    content["instance_steps"] = int(steps.sum())
    units = {}
    for name in study.varied:
        key, _ = keys.lookup(name)
        units[name] = (key.unit, key.doc)
    offsets = np.concatenate([[0], np.cumsum([len(p) for p in parts])]).astype(np.int64)
    return Plan(study, design, part_size, steps, content, units, parts, offsets)


# --- a study file with --set, growth of a dataset, the dry run --------------------------------

#: Top-level names of a study file that ``--set NAME=VALUE`` sets (a name with a dot,
#: ``section.name``, sets that table's entry; any other name is a [model] or [integration] key).
SET_TOP_LEVEL = ("name", "description", "seed", "replicates", "pairing")
#: Tables ``--set section.name=VALUE`` may write into.
SET_TABLES = ("model", "integration", "sampling", "histories")


def _set_value(text: str) -> object:
    """A ``--set`` value as TOML reads it (``200`` an integer, ``1e-6`` a float, ``true`` a
    boolean, ``[1, 2]`` a list), else the text itself (``contact=hertz``)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def with_sets(data: dict, sets: dict[str, str]) -> dict:
    """The parsed tables of a study file with ``--set NAME=VALUE`` applied (a copy): top-level
    names (``SET_TOP_LEVEL``), ``section.name`` entries, else a key of ``[integration]`` or
    ``[model]``; a key set so that was on the grid or drawn is fixed instead."""
    data = copy.deepcopy(data)
    for name, text in sets.items():
        value = _set_value(text)
        section, dot, entry = name.partition(".")
        if dot:
            if section not in SET_TABLES or not entry:
                raise InputError(
                    f"--set {name}={text}: '{section}' is not a table --set writes: allowed "
                    f"{', '.join(SET_TABLES)} (e.g. --set sampling.method=sobol)"
                )
            data.setdefault(section, {})[entry] = value
        elif name in SET_TOP_LEVEL:
            data[name] = value
        else:
            integration = name in studyfile.INTEGRATION_KEYS or name == "part_size"
            for swept in ("grid", "random"):
                data.get(swept, {}).pop(name, None)
            data.setdefault("integration" if integration else "model", {})[name] = value
    return data


def load_study(path: str | Path, sets: dict[str, str] | None = None) -> Study:
    """A study file, validated, with ``--set`` overrides (:func:`with_sets`) applied."""
    study = studyfile.load(path)
    if not sets:
        return study
    data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    return studyfile.from_data(with_sets(data, sets), f"{path} (with --set)")


def _comparable(resolved: dict) -> dict:
    """What must be equal for a dataset to grow into a study: the hashed content of the
    resolved study without its replicate count (and part size, compared apart)."""
    skip = ("description", "model", "integration", "replicates")
    return {k: v for k, v in resolved.items() if k not in skip}


def grown(study: Study, plan: Plan, old: dict, root: Path) -> Plan | None:
    """The plan that grows the dataset of ``_study.json`` content ``old`` to ``study`` (whose
    plan is ``plan``) where the two differ only by a higher ``replicates``: a refinement round
    bringing every cell to ``study.replicates`` (so the ids are appended, docs/study.md), on
    the dataset's own study and hash; None where the studies differ otherwise. Refused in one
    line where the design cannot grow."""
    if old.get("format") != layout.FORMAT or not isinstance(old.get("replicates"), int):
        return None
    if study.replicates <= old["replicates"]:
        return None
    if _comparable(plan.content["study"]) != _comparable(old["study"]):
        return None
    if study.part_size is not None and study.part_size != old["part_size"]:
        return None
    before = studyfile.from_record(old["study"], str(root / layout.STUDY_FILE))
    why = growth_refusal(before.sampling, len(before.random))
    if why:
        raise DatasetError(
            f"dataset '{root}': replicates {before.replicates} -> {study.replicates}: {why}: "
            "use --overwrite to recompute it, or another --output"
        )
    rounds = [dict(r) for r in old.get("rounds", [])]
    last = rounds[-1]["counts"] if rounds else [before.replicates] * before.n_cells
    counts = [max(int(c), study.replicates) for c in last]
    if counts != last:
        rounds.append({"counts": counts})
    bigger = make_plan(before, rounds=rounds)
    if bigger.hash != old["hash"]:
        raise DatasetError(
            f"dataset '{root}': its study resolves to hash {bigger.hash} with this gearsweep, "
            f"not {old['hash']} (another version made it): grow it with that version"
        )
    return bigger


def summary(plan: Plan, root: Path | None = None, parts: list[int] | None = None) -> dict:
    """The cost of a plan (strict JSON): instances, grid cells, replicates, instance-steps and
    parts in all, and of those the ``parts`` to run (default all) still to compute in
    ``root`` (parts whose files read back complete from their footers are not counted);
    nothing is written."""
    parts = list(range(plan.n_parts)) if parts is None else parts
    counts = layout.cell_counts(plan.content)
    todo = parts
    if root is not None and (Path(root) / layout.INSTANCES).is_dir():
        lay = layout.Layout(Path(root), plan.n_parts)
        hist = np.asarray(plan.content["history_instances"], dtype=np.int64)
        todo = [
            k
            for k in parts
            if verify.check_part(lay, k, plan.part_ids(k), plan.hash, hist, full=False).state
            != "complete"
        ]
    return {
        "study": plan.study.name,
        "hash": plan.hash,
        "instances": plan.n,
        "cells": plan.study.n_cells,
        "replicates_min": int(counts.min()),
        "replicates_max": int(counts.max()),
        "rounds": len(plan.content.get("rounds", [])),
        "instance_steps": int(plan.steps.sum()),
        "parts": plan.n_parts,
        "part_size": plan.part_size,
        "todo_instances": sum(plan.part_rows(k) for k in todo),
        "todo_instance_steps": sum(plan.part_steps(k) for k in todo),
        "todo_parts": len(todo),
    }


#: A calibration launch integrates at least this many instances of the plan ...
CALIBRATION_INSTANCES = 32
#: ... or more, until it holds about this many instance-steps (~0.5 s on 2 cores).
CALIBRATION_STEPS = 2**19


def estimate(
    plan: Plan, instance_steps: int, *, device: str = "cpu", threads: int | None = None
) -> dict:
    """The kernel time of ``instance_steps`` of ``plan`` (strict JSON), measured: a
    calibration launch integrates instances spread evenly over the plan (at least
    :data:`CALIBRATION_INSTANCES`, about :data:`CALIBRATION_STEPS` instance-steps, after one
    instance that loads the compiled kernel) and scales its wall time by planned
    instance-steps. ``estimated_seconds`` [s] (the kernel only: writing and verifying the
    Parquet parts add about 20 % at 10^6 instances, reports/benchmarks.md) and
    ``calibration``: its instances, instance-steps, wall time [s] and rate [instance-steps/s].
    Nothing is written."""
    order = np.concatenate(plan.parts) if plan.parts else np.zeros(0, np.int64)
    mean = float(plan.steps.mean()) if len(order) else 0.0
    m = min(len(order), max(CALIBRATION_INSTANCES, math.ceil(CALIBRATION_STEPS / max(mean, 1.0))))
    if m == 0 or instance_steps <= 0:
        return {"estimated_seconds": 0.0, "calibration": None}
    at = np.unique(np.linspace(0, len(order) - 1, m).round().astype(np.int64))
    ids = order[at]
    engine.run_ensemble(plan.design.columns(ids[:1]), ids[:1], device=device, threads=threads)
    got = engine.run_ensemble(plan.design.columns(ids), ids, device=device, threads=threads)
    planned = int(plan.steps[at].sum())
    wall = max(float(got.wall_time), 1e-9)
    return {
        "estimated_seconds": wall * instance_steps / planned,
        "calibration": {
            "instances": len(ids),
            "instance_steps": got.instance_steps,
            "seconds": wall,
            "rate": got.instance_steps / wall,
        },
    }
