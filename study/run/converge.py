"""Label convergence (``gearsweep converge DATASET``): rerun a stratified subsample of a
dataset's instances with a doubled warm-up, a doubled record, half the time step, and all three
together, and measure how many regime labels survive (docs/study.md, "Label convergence").

Each rerun instance is rebuilt from the dataset's study record exactly as the run built it (the
study from ``_study.json``, its plan with the recorded refine rounds, ``design.columns(ids)``)
with its own instance id (which keys its random W-M phases and initial state); only the keys of
the variant change. The statistics are :mod:`gearsweep.study.analysis.converge`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from gearsweep.errors import DatasetError, InputError
from gearsweep.kernels.regime import CHAOS_TOL
from gearsweep.study import console
from gearsweep.study.analysis import converge as stats
from gearsweep.study.analysis import maps
from gearsweep.study.config import keys
from gearsweep.study.config.studyfile import from_record
from gearsweep.study.dataset import layout as dataset_layout
from gearsweep.study.dataset.read import Data, load
from gearsweep.study.run import engine
from gearsweep.study.run.plan import Plan, make_plan

#: Default number of instances rerun.
DEFAULT_SAMPLE = 64
#: Keys doubled by a doubled warm-up: ``warmup_periods``, and ``max_warmup_periods`` where this
#: gearsweep has it (the adaptive settling's cap).
WARMUP_KEYS = tuple(k for k in ("warmup_periods", "max_warmup_periods") if k in keys.KEYS)
#: Result columns of a rerun kept beside the original ones.
KEPT = ("regime", "impact_class", "lle_per_period", "poincare_period", "diverged")


@dataclass(frozen=True)
class Variant:
    """A change of the integration settings: factors on the warm-up keys (``WARMUP_KEYS``)
    and on ``record_periods``, and a divisor of the instance's own time step."""

    name: str
    doc: str
    warmup: int = 1
    record: int = 1
    dt_divisor: int = 1

    def changed(self) -> dict[str, str]:
        """Column -> what the variant does to it (empty: nothing changes)."""
        out = {}
        if self.warmup != 1:
            out.update({k: f"x {self.warmup}" for k in WARMUP_KEYS})
        if self.record != 1:
            out["record_periods"] = f"x {self.record}"
        if self.dt_divisor != 1:
            out["dt"] = f"/ {self.dt_divisor}"
        return out

    def apply(self, cols: dict[str, np.ndarray], dt: np.ndarray) -> dict[str, np.ndarray]:
        """The columns of the rerun: ``cols`` with the varied keys changed (``dt`` [s]: the
        step each instance used, set explicitly when the variant halves it)."""
        out = {name: values.copy() for name, values in cols.items()}
        if self.warmup != 1:
            for name in WARMUP_KEYS:
                out[name] = cols[name] * self.warmup
        if self.record != 1:
            out["record_periods"] = cols["record_periods"] * self.record
        if self.dt_divisor != 1:
            out["dt"] = np.asarray(dt, dtype=np.float64) / self.dt_divisor
        return out


#: The published variants: (a) doubled warm-up, (b) doubled record, (c) dt / 2, (d) all three.
VARIANTS = (
    Variant("warmup_x2", "warm-up doubled (" + " and ".join(WARMUP_KEYS) + " x 2)", warmup=2),
    Variant("record_x2", "record_periods x 2", record=2),
    Variant("dt_half", "time step halved (dt / 2)", dt_divisor=2),
    Variant("all", "all three together", warmup=2, record=2, dt_divisor=2),
)
#: A variant that changes nothing: its labels must equal the dataset's bit for bit.
SAME = Variant("same", "nothing changed (rebuild check)")
#: Every variant by name (``--variants``).
BY_NAME = {v.name: v for v in (*VARIANTS, SAME)}
#: The variant whose per-cell shift is flagged and drawn.
SHIFT_VARIANT = "all"


@dataclass
class ConvergeOptions:
    """``gearsweep converge`` settings."""

    sample: int = DEFAULT_SAMPLE  # instances rerun (at least one per cell)
    seed: int = 0
    variants: tuple[Variant, ...] = VARIANTS
    device: str = "cpu"
    threads: int | None = None


@dataclass
class Prepared:
    """A dataset ready for its reruns: the data, its rebuilt plan and the subsample."""

    data: Data
    plan: Plan
    options: ConvergeOptions
    ids: np.ndarray  # sampled instance ids, sorted
    original: pd.DataFrame  # the dataset's rows of ``ids``, in that order
    cols: dict[str, np.ndarray]  # their rebuilt columns
    dt: np.ndarray  # [s] the step each used

    @property
    def name(self) -> str:
        return Path(self.data.root).resolve().name


@dataclass
class Converged:
    """The reruns and every table of the convergence diagnostic."""

    prepared: Prepared
    reruns: dict[str, pd.DataFrame]  # variant name -> the rerun's KEPT columns (+ dt)
    agreement: pd.DataFrame  # one row per variant
    confusion: pd.DataFrame  # variant, old, new, count
    cells: pd.DataFrame  # variant, cell, grid values, the shift of P(class)
    floor: pd.DataFrame  # source, the LLE noise floor
    dt_change: dict  # the LLE magnitude at dt and dt / 2
    runs: dict[str, dict] = field(default_factory=dict)  # variant -> wall time, steps
    class_name: str = stats.MAP_CLASS[0]


def check_options(options: ConvergeOptions) -> None:
    """One line per bad option (before any reading or computing)."""
    n = options.sample
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(
            f"--sample {n}: allowed N >= 1 (instances rerun, at least one per grid cell; "
            f"default {DEFAULT_SAMPLE})"
        )
    s = options.seed
    if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or not 0 <= s < 2**63:
        raise InputError(f"--seed {s}: allowed 0 <= S < 2**63")
    if options.threads is not None and options.threads < 1:
        raise InputError(f"--threads {options.threads}: allowed --threads >= 1")
    if not options.variants:
        raise InputError(f"--variants: give at least one of {', '.join(BY_NAME)}")


def parse_variants(text: str | None) -> tuple[Variant, ...]:
    """``warmup_x2,dt_half`` -> those variants (default: the published four)."""
    if not text:
        return VARIANTS
    names = [s.strip() for s in text.split(",") if s.strip()]
    bad = [n for n in names if n not in BY_NAME]
    if bad or not names:
        raise InputError(f"--variants {text!r}: allowed a comma list of {', '.join(BY_NAME)}")
    return tuple(BY_NAME[n] for n in dict.fromkeys(names))


def _plan(data: Data) -> Plan:
    """The dataset's plan rebuilt from its study record (refused where it resolves otherwise)."""
    root, content = data.root, data.content
    if content.get("format") == dataset_layout.FORMAT_CELL_MAJOR:
        raise DatasetError(
            f"dataset '{root}' is in the old cell-major format {dataset_layout.FORMAT_CELL_MAJOR}"
            ": its instance ids cannot be rebuilt for a rerun; recompute it with `gearsweep run "
            "--overwrite`"
        )
    study = from_record(content["study"], str(Path(root) / dataset_layout.STUDY_FILE))
    plan = make_plan(study, rounds=content.get("rounds"))
    if plan.hash != content["hash"]:
        raise DatasetError(
            f"dataset '{root}': its study resolves to hash {plan.hash} with this gearsweep, "
            f"not {content['hash']} (another version made it): rerun it with that version"
        )
    return plan


def _check_rebuilt(data: Data, plan: Plan, ids: np.ndarray, rows: pd.DataFrame) -> None:
    """The rebuilt parameters of ``ids`` equal the dataset's parameter columns."""
    for name, values in plan.design.parameters(ids).items():
        col = name if name in rows else f"{name}_requested"
        if col in rows and not np.array_equal(rows[col].to_numpy(), np.asarray(values)):
            raise DatasetError(
                f"dataset '{data.root}': the rebuilt values of '{name}' differ from its "
                "instance table: the study record does not describe these instances"
            )


def prepare(path: str | Path, options: ConvergeOptions) -> Prepared:
    """Check the options, read the dataset, rebuild its plan and draw the subsample."""
    check_options(options)
    data = load(path)
    if data.n == 0:
        raise InputError(
            f"dataset '{data.root}' has no verified instances yet: run `gearsweep run` first"
        )
    plan = _plan(data)
    frame = data.frame
    ids = stats.stratified_sample(
        frame["cell"].to_numpy(), frame["instance"].to_numpy(), options.sample, options.seed
    )
    rows = frame.set_index("instance").loc[ids].reset_index()
    _check_rebuilt(data, plan, ids, rows)
    cols = plan.design.columns(ids)
    if "dt" in rows:
        dt = rows["dt"].to_numpy(dtype=np.float64)
    else:  # a table without the derived step: the step the kernel inputs give
        dt = engine.build_checked(cols, ids, precision=str(cols["precision"][0])).derived["dt"]
    return Prepared(data, plan, options, ids, rows, cols, np.asarray(dt, dtype=np.float64))


def rerun_columns(prepared: Prepared, variant: Variant) -> dict[str, np.ndarray]:
    """The columns one variant reruns (the sampled instances' own columns, varied)."""
    return variant.apply(prepared.cols, prepared.dt)


def _rerun(prepared: Prepared, variant: Variant) -> tuple[pd.DataFrame, dict]:
    """Run one variant: its KEPT columns and ``dt`` [s] per sampled instance, and the run's
    wall time [s] and instance-steps."""
    options, hist = prepared.options, prepared.plan.study.histories
    result = engine.run_ensemble(
        rerun_columns(prepared, variant),
        prepared.ids,
        device=options.device,
        threads=options.threads,
        history_samples_per_period=hist.samples_per_period,
        history_from_start=hist.from_start,
    )
    frame = pd.DataFrame({name: result.stats[name] for name in KEPT if name in result.stats})
    frame["dt"] = result.derived["dt"]
    frame.insert(0, "instance", prepared.ids)
    frame.insert(1, "cell", prepared.original["cell"].to_numpy())
    run = {"wall_time": result.wall_time, "instance_steps": result.instance_steps}
    return frame, run


def _with_axes(cells: pd.DataFrame, prepared: Prepared) -> pd.DataFrame:
    """``cells`` with the grid-axis values of each cell."""
    axes = prepared.data.grid_axes
    if not axes:
        return cells
    values = prepared.data.frame.groupby("cell")[axes].first()
    return cells.join(values, on="cell")


def rerun(prepared: Prepared) -> Converged:
    """Run every variant and compute the tables."""
    options = prepared.options
    old = prepared.original
    full = prepared.data.frame
    name, _ = stats.MAP_CLASS
    reruns, runs, agree, conf, cells = {}, {}, [], [], []
    floor = [{"source": "dataset", **stats.lle_floor(full)}]
    floor.append({"source": "sample", **stats.lle_floor(old)})
    for k, variant in enumerate(options.variants, 1):
        console.note(
            f"gearsweep converge: {k}/{len(options.variants)} {variant.name} "
            f"({variant.doc}): {len(prepared.ids)} instances",
            level=0,
        )
        t0 = time.perf_counter()
        new, run = _rerun(prepared, variant)
        run["elapsed"] = time.perf_counter() - t0
        reruns[variant.name], runs[variant.name] = new, run
        changed = "; ".join(f"{c} {what}" for c, what in variant.changed().items()) or "none"
        agree.append(
            {
                "variant": variant.name,
                "changed": changed,
                **stats.agreement(old["regime"], new["regime"]),
            }
        )
        c = stats.confusion(old["regime"], new["regime"])
        c.insert(0, "variant", variant.name)
        conf.append(c)
        shift = stats.cell_shift(full, old, new)
        shift.insert(0, "variant", variant.name)
        cells.append(_with_axes(shift, prepared))
        floor.append({"source": variant.name, **stats.lle_floor(new)})
    half = reruns.get("dt_half", old.iloc[:0])  # without the dt / 2 variant: no pairs
    dt_change = stats.lle_dt_change(old.iloc[: len(half)], half)
    return Converged(
        prepared,
        reruns,
        pd.DataFrame(agree),
        pd.concat(conf, ignore_index=True),
        pd.concat(cells, ignore_index=True),
        pd.DataFrame(floor),
        dt_change,
        runs,
        name,
    )


def converge(path: str | Path, options: ConvergeOptions) -> Converged:
    """:func:`prepare` and :func:`rerun` in one call."""
    return rerun(prepare(path, options))


def shift_cells(result: Converged) -> pd.DataFrame:
    """The per-cell shift of the flagged variant (``all``; else the last one run)."""
    names = list(result.reruns)
    chosen = SHIFT_VARIANT if SHIFT_VARIANT in names else names[-1]
    return result.cells[result.cells["variant"] == chosen].reset_index(drop=True)


def reruns_table(result: Converged) -> pd.DataFrame:
    """Every rerun instance: its original and rerun labels, exponent and time step."""
    old = result.prepared.original
    parts = []
    for name, new in result.reruns.items():
        part = pd.DataFrame(
            {
                "variant": name,
                "instance": new["instance"],
                "cell": new["cell"],
                "replicate": old["replicate"].to_numpy(),
                "regime_old": old["regime"].to_numpy(),
                "regime_new": new["regime"].to_numpy(),
                "impact_class_old": old["impact_class"].to_numpy(),
                "impact_class_new": new["impact_class"].to_numpy(),
                "lle_per_period_old": old["lle_per_period"].to_numpy(dtype=float),
                "lle_per_period_new": new["lle_per_period"].to_numpy(dtype=float),
                "dt_old": result.prepared.dt,
                "dt_new": new["dt"].to_numpy(),
            }
        )
        parts.append(part)
    return pd.concat(parts, ignore_index=True)


def summary(result: Converged) -> dict:
    """Everything as one JSON-ready dict (NaN becomes null in :func:`console.dumps`)."""
    p = result.prepared
    per_cell = np.bincount(p.original["cell"].to_numpy(), minlength=int(p.data.content["n_cells"]))
    per_cell = per_cell[np.isin(np.arange(len(per_cell)), p.data.frame["cell"].unique())]
    shift = shift_cells(result)
    variants = []
    for row in result.agreement.to_dict(orient="records"):
        v = BY_NAME[row["variant"]]
        conf = result.confusion[result.confusion["variant"] == v.name]
        variants.append(
            {
                **row,
                "doc": v.doc,
                "changed": v.changed(),
                "confusion": conf[["old", "new", "count"]].to_dict(orient="records"),
                **result.runs.get(v.name, {}),
            }
        )
    return {
        "dataset": p.data.name,
        "root": str(p.data.root),
        "hash": p.data.content["hash"],
        "n_instances": p.data.n,
        "n_cells": int(p.data.content["n_cells"]),
        "sample": {
            "requested": int(p.options.sample),
            "n": len(p.ids),
            "seed": int(p.options.seed),
            "per_cell_min": int(per_cell.min()),
            "per_cell_max": int(per_cell.max()),
            "instances": p.ids,
        },
        "class": result.class_name,
        "class_definition": {
            "unstable": maps.UNSTABLE_DEFINITION,
            "irregular": maps.IRREGULAR_DEFINITION,
        }.get(result.class_name, ""),
        "methods": {
            "sample": "stratified by grid cell: at least one per cell, the rest in proportion "
            "to the cells' instances (largest remainders), drawn without replacement, seeded",
            "unchanged_share": "Wilson score 95 % interval",
            "cell_shift": "p_new - p_old on the rerun instances with Newcombe's method 10 for "
            "paired proportions (Wilson intervals of both margins, continuity-corrected phi)",
            "beyond_half_width": "|shift| > half the Wilson 95 % interval of the cell's "
            "P(class) over all its instances in the dataset",
            "lle_floor": "percentiles of lle_per_period over periodic-* and subharmonic "
            f"instances; false-positive rate = share above CHAOS_TOL = {CHAOS_TOL:g} per mesh "
            "period, Wilson 95 % interval",
        },
        "variants": variants,
        "shift_variant": str(shift["variant"].iloc[0]) if len(shift) else None,
        "cells": shift.to_dict(orient="records"),
        "cells_beyond_half_width": int(shift["beyond_half_width"].sum()),
        "cells_shift_excludes_0": int(shift["shift_excludes_0"].sum()),
        "lle_floor": {
            "threshold": CHAOS_TOL,
            "sources": result.floor.to_dict(orient="records"),
            "dt_half": result.dt_change,
        },
    }


def write(result: Converged, out: Path) -> list[Path]:
    """CSV tables and ``converge.json`` (strict JSON) into ``out``; the paths written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tables = {
        "agreement.csv": result.agreement,
        "confusion.csv": result.confusion,
        "cells.csv": result.cells,
        "lle_floor.csv": result.floor,
        "reruns.csv": reruns_table(result),
    }
    paths = []
    for name, table in tables.items():
        dataset_layout.write_csv(table, out / name)
        paths.append(out / name)
    (out / "converge.json").write_text(console.dumps(summary(result)) + "\n", encoding="utf-8")
    paths.append(out / "converge.json")
    return paths
