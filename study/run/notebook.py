"""A study for a notebook or script: :class:`Study` wraps a validated study file (or a dict of
its tables) with its plan and cost, a run into a dataset folder, and the folder's status; the
same library as ``gearsweep run`` and ``gearsweep status``
(:func:`gearsweep.study.run.local.run_study`, :func:`gearsweep.study.dataset.status.status`).
The analyses of a dataset that ``gearsweep sensitivity``, ``compare``, ``basins`` and
``refine`` print: :func:`sensitivity`, :func:`compare`, :func:`basins` and :func:`refine`
(the commands are thin wrappers over them), as pandas DataFrames.

Example::

    from gearsweep import Study, maps

    study = Study.from_file("study/studies/default.toml")
    study.plan()                      # instances, instance-steps, parts (nothing written)
    path = study.run(output="data/default", progress=True)
    maps(path, axes=["D", "load"])    # per-cell k, n, p and Wilson interval
    sensitivity(path, of=["irregular", "dte_rms"])
"""

from __future__ import annotations

import io
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np
import pandas as pd

from gearsweep.errors import InputError, StudyError
from gearsweep.study import console
from gearsweep.study.analysis import attractors
from gearsweep.study.analysis import compare as pairwise
from gearsweep.study.analysis import sensitivity as indices
from gearsweep.study.analysis.refine import too_wide
from gearsweep.study.config import studyfile
from gearsweep.study.config.keys import KEYS
from gearsweep.study.dataset.read import Data, load
from gearsweep.study.dataset.status import status as dataset_status
from gearsweep.study.run import refine as rounds
from gearsweep.study.run.context import RunOptions
from gearsweep.study.run.local import check_environment, prepare, run_study
from gearsweep.study.run.plan import estimate, load_study, summary


class Study:
    """A validated study (``Study(tables)`` from a dict of the study file's tables, or
    :meth:`from_file`); errors are :class:`gearsweep.StudyError` naming key, value and the
    allowed range, as for ``gearsweep run``."""

    def __init__(self, tables: dict, *, source: str = "<dict>"):
        self.study = studyfile.from_data(dict(tables), source)

    @classmethod
    def from_file(cls, path: str | Path, *, sets: dict[str, str] | None = None) -> Study:
        """The study file ``path``, with ``sets`` overriding it like ``--set KEY=VALUE``
        (:func:`gearsweep.study.run.plan.with_sets`)."""
        self = cls.__new__(cls)
        self.study = load_study(path, sets)
        return self

    @property
    def name(self) -> str:
        return self.study.name

    def default_output(self) -> Path:
        """Where :meth:`run` writes by default: ``data/<name>``."""
        return Path("data") / self.study.name

    def plan(
        self,
        output: str | Path | None = None,
        *,
        device: str = "cpu",
        threads: int | None = None,
    ) -> dict:
        """The cost of running the study into ``output`` (default ``data/<name>``), nothing
        written: ``instances``, ``cells``, ``replicates_min`` / ``replicates_max``,
        ``instance_steps``, ``parts``, ``part_size`` and of those the ``todo_*`` still to
        compute there (a dataset holding fewer replicates of this study: only the new ones);
        ``estimated_seconds`` [s], the kernel time of the ``todo`` instance-steps on
        ``device`` with ``threads``, measured by a small ``calibration`` launch
        (:func:`gearsweep.study.run.plan.estimate`)."""
        root = Path(output) if output is not None else self.default_output()
        plan, mode = prepare(self.study, root)
        cost = summary(plan, root if mode in ("resume", "grow") else None)
        todo = cost["todo_instance_steps"]
        return cost | estimate(plan, todo, device=device, threads=threads)

    def run(
        self,
        output: str | Path | None = None,
        *,
        progress: bool = False,
        device: str = "cpu",
        threads: int | None = None,
        overwrite: bool = False,
    ) -> Path:
        """Run (or resume, or grow) the study into ``output`` (default ``data/<name>``) and
        return that folder; ``progress`` prints the run's progress and summary on stderr
        (else they are kept quiet). A run that does not complete raises
        :class:`gearsweep.StudyError` with its messages."""
        root = Path(output) if output is not None else self.default_output()
        options = RunOptions(output=str(root), device=device, overwrite=overwrite, threads=threads)
        t0 = time.perf_counter()
        check_environment()
        out = sys.stderr if progress else io.StringIO()
        code = run_study(self.study, options, out, out, started=t0)
        if code != 0:
            said = "" if progress else f": {out.getvalue().strip()}"
            raise StudyError(f"study '{self.name}' into {root}: exit code {code}{said}")
        return root

    def status(self, output: str | Path | None = None, *, verify: bool = False) -> dict:
        """How far the dataset in ``output`` is (``gearsweep status --json``): instances and
        parts done, missing, broken, runs holding a lock, ``complete``; ``verify`` reads every
        part (else only the footers)."""
        root = Path(output) if output is not None else self.default_output()
        buf = io.StringIO()
        dataset_status(str(root), verify=verify, as_json=True, out=buf)
        return json.loads(buf.getvalue())


# --- the analyses of a dataset ------------------------------------------------------------------


def check_seed(seed: int, *, name: str = "seed") -> None:
    """Refuse a bootstrap seed that NumPy's generator does not take (``name``: the key or
    option the message names)."""
    if not isinstance(seed, int | np.integer) or not 0 <= seed < 2**128:
        raise InputError(f"{_spelled(name, seed)}: allowed an integer 0 <= seed < 2**128")


def check_count(value: int, *, name: str, low: int, high: int) -> None:
    """Refuse a resample or permutation count outside ``low <= N <= high``."""
    if not isinstance(value, int | np.integer) or not low <= value <= high:
        raise InputError(f"{_spelled(name, value)}: allowed {low} <= N <= {high}")


def _spelled(name: str, value: object) -> str:
    """``--seed -1`` for a command-line option, ``seed = -1`` for a keyword."""
    return f"{name} {value!r}" if name.startswith("--") else f"{name} = {value!r}"


def check_of(
    names: Sequence[str], frames: Sequence[pd.DataFrame], *, extra: Sequence[str] = ()
) -> None:
    """Refuse an ``of`` name that is not ``extra`` nor a numeric column of every frame, with
    the names it begins or is a few edits from (``force_sd`` -> ``force_std``)."""
    numeric = [
        c
        for c in frames[0].columns
        if c not in ("instance", "cell", "replicate")
        and all(c in f and pd.api.types.is_numeric_dtype(f[c]) for f in frames)
        and not pd.api.types.is_bool_dtype(frames[0][c])
    ]
    for name in names:
        if name not in extra and name not in numeric:
            hint = console.did_you_mean(str(name), [*extra, *numeric])
            shown = ", ".join([*extra, *numeric[:10]])
            raise InputError(
                f"of = {name!r} is not a numeric column of the dataset{'s' * (len(frames) > 1)}"
                f"{hint}: allowed {shown}, ... (`gearsweep keys` and docs/analysis.md)"
            )


def _names(of: str | Sequence[str]) -> list[str]:
    """``of`` as a list of names (one name may be given as a string)."""
    names = [of] if isinstance(of, str) else list(of)
    if not names or not all(isinstance(n, str) and n for n in names):
        raise InputError(f"of = {of!r}: give a name or a list of names (e.g. ['irregular'])")
    return names


def sensitivity(
    dataset: str | Path,
    *,
    of: str | Sequence[str] = ("irregular",),
    resamples: int = 200,
    permutations: int | None = None,
    seed: int = 0,
    cell_values: bool = True,
) -> pd.DataFrame:
    """Sensitivity indices of the outputs ``of`` (``irregular`` = P(irregular), statistic
    columns such as ``dte_rms`` [m], or ``unstable``, the old rule) to every varied
    parameter of ``dataset`` (``gearsweep sensitivity``): Sobol S1/ST per grid cell for a
    ``saltelli`` design, else PAWN indices against a stratified permutation null, the
    factorial variance decomposition of the cell means and Mantel's trend test
    (:func:`gearsweep.study.analysis.sensitivity.analyze`). One row per (output, parameter,
    index) with ``value``, ``low``, ``high`` (95 % bootstrap, ``resamples``), ``p`` (against
    ``permutations`` per null, default 999) and ``n``; ``cell_values`` puts the grid values
    of a per-cell row beside its ``cell`` id (their names in ``attrs["cell_values"]``, the
    study's name in ``attrs["study"]``)."""
    permutations = indices.PERMUTATIONS if permutations is None else permutations
    check_count(resamples, name="resamples", low=10, high=100_000)
    check_count(permutations, name="permutations", low=19, high=100_000)
    check_seed(seed)
    names = _names(of)
    data = load(dataset, columns=indices.columns(names))  # only what the indices read
    check_of(names, [data.empty()], extra=("irregular", "unstable"))
    table = indices.analyze(
        data.frame,
        grid=data.grid_axes,
        drawn=data.drawn_axes,
        method=data.study.get("sampling", {}).get("method", "random"),
        replicates=int(data.study["replicates"]),
        of=names,
        resamples=resamples,
        seed=seed,
        permutations=permutations,
    )
    table = with_cell_values(table, data) if cell_values else table
    table.attrs["study"] = data.name
    return table


def with_cell_values(table: pd.DataFrame, data: Data) -> pd.DataFrame:
    """The table with the grid values of each per-cell row beside its ``cell`` id (pooled
    rows, cell 'all', get none); the inserted names in ``attrs["cell_values"]``."""
    axes = [a for a in data.grid_axes if a in data.frame]
    ids = pd.to_numeric(table["cell"], errors="coerce") if "cell" in table else None
    shown = table.copy()
    shown.attrs["cell_values"] = []
    if ids is None or not axes or ids.isna().all():
        return shown
    grid = data.frame.drop_duplicates("cell").set_index("cell")[axes]
    at = list(table.columns).index("cell") + 1
    for k, axis in enumerate(axes):
        shown.insert(at + k, axis, ids.map(grid[axis]))
    shown.attrs["cell_values"] = axes
    return shown


#: Study-file entries that do not change the results (left out of ``Comparison.differences``).
NOT_COMPARED = ("name", "description", "model", "histories")


@dataclass(frozen=True)
class Comparison:
    """Two datasets compared per shared grid cell (:func:`compare`)."""

    #: one row per shared cell (:func:`gearsweep.study.analysis.compare.compare`)
    table: pd.DataFrame
    #: the grid axes the cells are matched on
    axes: list[str]
    #: per side ("A", "B"): its other grid axes that vary, pooled in each of its cells
    pooled: dict[str, list[str]]
    #: the resolved settings that differ: ``setting``, ``a``, ``b``, ``unit``
    differences: pd.DataFrame
    #: (A, B): the two datasets as read
    data: tuple[Data, Data]


def compare(
    a: str | Path,
    b: str | Path,
    *,
    of: str | Sequence[str] = (),
    seed: int = 0,
) -> Comparison:
    """Dataset ``b`` minus dataset ``a`` per grid cell they share (``gearsweep compare``),
    matched on the grid axes they have in common: ``table`` holds per cell n, k and
    P(irregular) of each side (over the settled, non-diverged instances), ``dp = p_b - p_a``
    with Newcombe's hybrid 95 % interval (``dp_low``, ``dp_high``, ``dp_excludes_0``), the
    unsettled and diverged counts, and per statistic in ``of`` (e.g. ``dte_rms`` [m]) the
    medians and their difference with a bootstrap interval (``seed``); ``differences`` lists
    the settings that differ. Raises :class:`gearsweep.InputError` where the grids share no
    axis or no cell."""
    check_seed(seed)
    names = _names(of) if of else []
    da, db = (load(path, columns=pairwise.columns(names)) for path in (a, b))
    axes = [ax for ax in da.grid_axes if ax in db.grid_axes]
    if not axes:
        raise InputError(
            f"'{a}' (grid {', '.join(da.grid_axes) or 'none'}) and '{b}' (grid "
            f"{', '.join(db.grid_axes) or 'none'}) have no grid axis in common: nothing to match"
        )
    pooled = {
        side: pairwise.pooled_axes(d.frame, d.grid_axes, axes) for side, d in (("A", da), ("B", db))
    }
    check_of(names, [da.empty(), db.empty()])
    table = pairwise.compare(da.frame, db.frame, axes, of=names, seed=seed)
    return Comparison(table, axes, pooled, _differences(da, db), (da, db))


def _differences(a: Data, b: Data) -> pd.DataFrame:
    """The resolved settings, grid, draws and sizes that differ between two datasets."""
    kept = [{k: v for k, v in d.study.items() if k not in NOT_COMPARED} for d in (a, b)]
    found: dict[str, tuple] = {}
    for name, va, vb in console.differences(*kept):
        found.setdefault(name.removeprefix("resolved_model."), (va, vb))
    rows = []
    for name, (va, vb) in found.items():
        key = KEYS.get(name.rpartition(".")[2])
        rows.append({"setting": name, "a": va, "b": vb, "unit": key.unit if key else ""})
    return pd.DataFrame(rows, columns=["setting", "a", "b", "unit"], dtype=object)


@dataclass(frozen=True)
class Basins:
    """Coexisting attractors of a dataset (:func:`basins`)."""

    #: one row per (cell, attractor) (:func:`gearsweep.study.analysis.attractors.basins`)
    attractors: pd.DataFrame
    #: one row per cell (:func:`gearsweep.study.analysis.attractors.cell_summary`)
    cells: pd.DataFrame
    #: attractor number of each instance, in instance order (-1: did not settle)
    attractor: np.ndarray
    #: cells whose instances all start from one state (their basin stability measures nothing)
    one_start: list[int]
    #: the dataset as read
    data: Data


def basins(dataset: str | Path, *, tol: float | None = None) -> Basins:
    """Group each grid cell's instances of ``dataset`` by the attractor they reached (their
    Poincare strobes agree within ``tol`` [-] of the cell's scale, default 0.02;
    :mod:`gearsweep.study.analysis.attractors`): ``attractors`` per (cell, attractor) with
    the basin stability k / n and its Wilson 95 % interval, each attractor's median dynamic
    factor [-] and whether it is harsh; ``cells`` per cell with the number of attractors, the
    safe basin stability, P(harsh) with its Wilson interval and the basin entropy S_b and
    boundary basin entropy S_bb [nat] with their bootstrap intervals. Raises
    :class:`gearsweep.InputError` for a ``tol`` outside (0, 1) or a dataset without
    initial-state columns."""
    tol = attractors.TOL if tol is None else tol
    if not isinstance(tol, float | int) or not 0.0 < tol < 1.0:  # NaN fails too
        raise InputError(f"tol {tol!r}: allowed 0 < tol < 1 (default {attractors.TOL})")
    data = load(dataset)
    frame = data.frame
    if any(c not in frame for c in ("dte_initial", "dte_rate_initial", "poincare_dte")):
        raise InputError(
            f"'{dataset}' has no initial-state columns (made before they existed): "
            "rerun it with --overwrite"
        )
    label = attractors.assign(frame, tol=float(tol))
    axes = list(data.grid_axes)
    table = attractors.basins(
        frame, label, axes, load=data.setting("load"), te_amplitude=data.setting("te_amplitude")
    )
    cells = attractors.with_entropy(attractors.cell_summary(table, axes), frame, label)
    return Basins(table, cells, label, attractors.one_start_cells(frame), data)


@dataclass(frozen=True)
class Refinement:
    """A refinement of a dataset (:func:`refine`)."""

    #: per cell: the grid values, ``n`` instances, ``k`` irregular of ``counted`` (settled,
    #: not diverged), ``width`` of the Wilson 95 % interval of P(irregular) (NaN: none
    #: counted) and ``add``, the instances the next round would add
    cells: pd.DataFrame
    #: every cell's interval is at most the target width (cells without a counted instance
    #: aside)
    met: bool
    #: instances of recorded rounds still to compute (the next round is known after them)
    pending: int
    #: the exit code of ``gearsweep refine``: 0 met, 4 budget spent with cells too wide
    code: int


def refine(
    dataset: str | Path,
    *,
    target_width: float = 0.1,
    max_instances: int | None = None,
    dry_run: bool = False,
    device: str = "cpu",
    threads: int | None = None,
    progress: bool = False,
    check: bool = True,
    out: TextIO | None = None,
    err: TextIO | None = None,
) -> Refinement:
    """Add replicates, in rounds, to every grid cell of ``dataset`` whose Wilson 95 % interval
    of P(irregular) is wider than ``target_width`` [-] until all meet it or the dataset would
    hold more than ``max_instances`` (default 10 x the study's) (``gearsweep refine``);
    ``dry_run`` computes nothing and gives what the next round would add. ``progress`` prints
    the rounds (``out``, ``err``: where, default stdout and stderr; else kept quiet).
    ``check`` raises :class:`gearsweep.StudyError` for a run that stopped (exit code other
    than 0 or 4); the per-cell counts are those after the rounds."""
    options = rounds.RefineOptions(
        float(target_width) if type(target_width) is int else target_width,
        max_instances,
        device,
        threads,
    )
    quiet = not progress and out is None and err is None
    said = io.StringIO()
    code = 0
    if not dry_run:
        code = rounds.refine(str(dataset), options, said if quiet else out, said if quiet else err)
        if check and code not in (0, rounds.EXIT_TARGET_MISSED):
            raise StudyError(f"refine {dataset}: exit code {code}: {said.getvalue().strip()}")
    got = rounds.preview(dataset, options)
    if dry_run and not quiet:
        rounds.say_round(Path(dataset), got, out or sys.stdout)
    cells = pd.DataFrame(got["cells"], columns=["cell", "n", "k", "counted", "width", "add"])
    cells["width"] = cells["width"].astype(float)
    grid = got["grid"]
    if grid:
        at = np.unravel_index(cells["cell"].to_numpy(), [len(v) for v in grid.values()])
        for k, (axis, values) in enumerate(grid.items()):
            cells.insert(1 + k, axis, np.asarray(values)[at[k]])
    wide = too_wide(cells["n"], cells["k"], cells["counted"], options.target_width)
    return Refinement(cells, not bool(wide.any()), int(got["pending"]), code)
