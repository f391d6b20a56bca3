"""``report()``: one dataset's report, section by section, into ``reports/<name>/``; and the
``gearsweep report`` subcommand (``main``)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pandas as pd
from markupsafe import Markup

from gearsweep.errors import InputError
from gearsweep.kernels.outputs import STATISTICS
from gearsweep.study import console
from gearsweep.study.analysis import maps
from gearsweep.study.dataset import record
from gearsweep.study.dataset.read import Data, find_paper, load
from gearsweep.study.paper.claims import case_frames
from gearsweep.study.report import output
from gearsweep.study.report.attractors import attractor_section
from gearsweep.study.report.bifurcation import bifurcation_section
from gearsweep.study.report.common import parse_facets
from gearsweep.study.report.histories import history_pairs, history_sections
from gearsweep.study.report.paper_section import claims_on_dataset, paper_section
from gearsweep.study.report.render import Report, default_workers, render
from gearsweep.study.report.stability import map_section

#: Default practical threshold of the paper verdicts' effect sizes (``--threshold``).
PAPER_THRESHOLD = 0.10


#: Names of the studies about the seed paper (the bundled paper cases, readings and robustness
#: studies): their reports carry the paper's claims without ``--paper``.
PAPER_STUDIES = ("paper_", "readings_", "robust_")


def paper_wanted(name: str, paper: bool | None) -> bool:
    """Whether the report of study ``name`` has a paper section: ``paper`` where given
    (``--paper`` / ``--no-paper``), else only for the paper studies (:data:`PAPER_STUDIES`)."""
    return paper if paper is not None else name.startswith(PAPER_STUDIES)


#: Default statistic of the median maps.
DEFAULT_STATS = ("dte_rms",)


#: Columns that are never statistics (for --stat).
_NOT_STATS = {"instance", "cell", "replicate", "poincare_dte"}


#: The fixed settings the page header lists (where the study resolves them).
HEADER_KEYS = (
    "load",
    "speed_rph",
    "ramp_time",
    "te_amplitude",
    "roughness_rms_pinion",
    "backlash",
    "wm_amplitude",
    "wm_phases",
    "G_pinion",
    "gamma",
    "n_min",
    "n_max",
    "contact",
    "mesh_damping",
    "drive_stiffness",
    "drive_damping",
    "warmup_periods",
    "startup_periods",
    "record_periods",
    "lyapunov",
    "poincare_points",
    "precision",
)


#: Besides ``maps.COLUMNS``, the swept axes and the statistics: the columns the sections of a
#: report without a paper section read (header, chaos floor, bifurcation diagram, histories).
REPORT_COLUMNS = (
    "diverged",
    "lle_per_period",
    "poincare_period",
    "poincare_dte",
    "mesh_frequency",
    "settle_periods",
    "omega_gear",
)
#: The fixed settings ``Data.setting`` reads from the rows where the study does not resolve
#: them.
_SETTINGS = (
    "backlash",
    "initial",
    "load",
    "ramp_time",
    "record_periods",
    "startup_periods",
    "te_amplitude",
    "warmup_periods",
    "wm_amplitude",
)


def report_columns(
    dataset_path: str, stats: list[str], paper: bool | None, paper_arg: str | None
) -> set[str] | None:
    """The instance columns the report of ``dataset_path`` reads (a large dataset is read
    only in these); None (every column) with a paper section, coexisting attractors or a
    continuation's branches, whose sections read many more."""
    content = record.read_study_file(Path(dataset_path)) if Path(dataset_path).is_dir() else None
    if content is None:
        return None  # load() says what is wrong
    study = content["study"]
    model = study.get("resolved_model", {})
    if paper_wanted(study["name"], True if paper_arg else paper):
        return None
    if model.get("initial", "random") in ("random", "set"):  # not resolved: swept
        return None
    if content.get("chain"):  # a continuation: its branch sections read the chains' columns
        return None
    settings = [s for s in _SETTINGS if s not in model]
    return {
        *maps.COLUMNS,
        *REPORT_COLUMNS,
        *stats,
        *settings,
        *(f"{s}_pinion" for s in settings),
    }


def _choose_axes(data: Data, axes: list[str] | None) -> list[str]:
    swept = data.grid_axes + data.drawn_axes
    if axes:
        for a in axes:
            if a not in swept:
                allowed = ", ".join(swept) if swept else "none (this study has one cell)"
                raise InputError(
                    f"--axes: '{a}' is not a swept axis of study '{data.name}': allowed {allowed}"
                )
        if len(axes) > 2 or len(set(axes)) != len(axes):
            raise InputError(f"--axes {','.join(axes)}: give one or two different axes")
        return list(axes)
    # the study's grid order (x first), from the study file, not from the rows present: an
    # incomplete dataset gets the same axes as the complete one
    grid = data.study.get("grid", {})
    varying = [g for g in data.grid_axes if _levels(grid, g) > 1]
    varying += [r for r in data.drawn_axes if data.frame[r].nunique() > 1]
    return varying[:2]


def _levels(grid: dict, column: str) -> int:
    """Number of values the study file gives a grid axis (``dt_requested`` is key ``dt``)."""
    values = grid.get(column, grid.get(column.removesuffix("_requested")))
    return len(values) if isinstance(values, list) else 1


def _check_stats(data: Data, stats: list[str]) -> None:
    numeric = [c for c in data.numeric_columns() if c not in _NOT_STATS]
    for s in stats:
        if s not in numeric:
            known = [k for k in STATISTICS if k in numeric]
            raise InputError(
                f"--stat: '{s}' is not a numeric statistic of the dataset: "
                f"allowed {', '.join(known)} (or another numeric column)"
            )


def _header(data: Data) -> Markup:
    study = data.study
    n_div = int(data.frame["diverged"].sum()) if "diverged" in data.frame else 0
    complete = data.n == data.content.get("n_instances")
    versions = ", ".join(f"{k} {v}" for k, v in data.versions.items())
    draws = "; ".join(
        f"{k}: {', '.join(f'{a}={b}' for a, b in v.items())}"
        for k, v in study.get("random", {}).items()
    )
    rows = [
        ("study", f"{data.name} — {study.get('description', '')}"),
        ("dataset", str(data.root)),
        ("study hash", data.content.get("hash", "")),
        (
            "instances",
            f"{data.n} of {data.content.get('n_instances')} "
            f"({'complete' if complete else 'INCOMPLETE'}), {n_div} diverged",
        ),
        ("cells × replicates", f"{data.content.get('n_cells')} × {data.content.get('replicates')}"),
        ("grid", "; ".join(f"{k} = {v}" for k, v in study.get("grid", {}).items()) or "none"),
        ("random draws", draws or "none"),
        ("sampling", json.dumps(study.get("sampling", {}))),
        ("versions (first part)", versions or "unknown"),
        ("device", data.device or "unknown"),
        ("report", f"gearsweep report, {time.strftime('%Y-%m-%d %H:%M:%S')}"),
    ]
    fixed = [(k, data.model[k]) for k in HEADER_KEYS if k in data.model]
    return render("header.html", rows=rows, fixed=fixed)


def _check(data: Data, bifurcation: str | None, n_boot: int) -> None:
    swept = data.grid_axes + data.drawn_axes
    if bifurcation is not None and bifurcation not in swept:
        raise InputError(
            f"--bifurcation: '{bifurcation}' is not a swept axis of study "
            f"'{data.name}': allowed {', '.join(swept) or 'none'}"
        )
    if bifurcation is not None and not pd.api.types.is_numeric_dtype(data.frame[bifurcation]):
        raise InputError(
            f"--bifurcation: '{bifurcation}' takes choices, not numbers: a bifurcation diagram "
            "needs a numeric axis"
        )
    if n_boot < 100:
        raise InputError(f"--bootstrap {n_boot}: allowed >= 100")


def _claims_here(
    rep: Report, data: Data, n_boot: int, seed: int, summary: dict, threshold: float
) -> None:
    """Without the paper datasets: the paper's claims on this dataset's cells, if it has any."""
    if not case_frames(data):
        console.warn(
            f"no paper section: '{data.name}' has no cells at the paper's operating points "
            "(load 0 / 150 N at 12,000 / 18,000 r/h) with three or more D levels"
        )
        return
    sec = rep.section("The paper's claims on this dataset")
    g = claims_on_dataset(
        rep,
        sec,
        data,
        n_boot=n_boot,
        seed=seed,
        stem="claims",
        what="This dataset",
        threshold=threshold,
    )
    summary["verdicts"] = g.to_dict("records")
    rep.add(sec, "claims_note.html")


def _paper(rep, cases: dict, n_boot: int, seed: int, conventions, summary: dict, threshold) -> None:
    res = paper_section(
        rep, cases, n_boot=n_boot, seed=seed, conventions_arg=conventions, threshold=threshold
    )
    summary["verdicts"] = res["groups"].to_dict("records")
    summary["balance"] = {k: res["balance"].get(k) for k in ("verdict", "reason")}
    if "conventions_groups" in res:
        summary["conventions"] = res["conventions_groups"].to_dict("records")
    if "steady_groups" in res:
        summary["steady"] = res["steady_groups"].to_dict("records")
    if res.get("best_reading"):
        summary["best_reading"] = res["best_reading"]


def completeness(data: Data) -> str:
    """'' for a complete dataset, else the flag text (INCOMPLETE DATASET: k of N instances)."""
    total = data.content.get("n_instances")
    if total is None or data.n >= int(total):
        return ""
    return f"INCOMPLETE DATASET: {data.n} of {total} instances ({data.root.name})"


def _check_complete(datasets: list[Data], allow: bool) -> str:
    """Refuse incomplete datasets unless ``allow``; the flag text of the incomplete ones."""
    flags = [(d, completeness(d)) for d in datasets]
    bad = [(d, f) for d, f in flags if f]
    if bad and not allow:
        d = bad[0][0]
        raise InputError(
            f"dataset '{d.root}' is incomplete: {d.n} of {d.content.get('n_instances')} "
            "instances done; finish it (`gearsweep run STUDY.toml` resumes) or pass "
            "--allow-incomplete"
        )
    for _, f in bad:
        console.warn(f"{f}: the report says so on every figure and at the top of the page")
    return "; ".join(f for _, f in bad)


def report(
    dataset_path: str,
    *,
    out: str | None = None,
    axes: list[str] | None = None,
    stats: list[str] | None = None,
    paper: bool | None = None,
    paper_arg: str | None = None,
    conventions: str | None = None,
    bifurcation: str | None = None,
    n_boot: int = maps.N_BOOT,
    seed: int = 0,
    allow_incomplete: bool = False,
    facets: str | None = None,
    threshold: float = PAPER_THRESHOLD,
) -> dict:
    """Build the report of a dataset into ``out`` (default ``reports/<dataset folder name>``)
    through a temporary folder swapped into place; returns a summary (paths, verdicts).
    ``paper``: with the paper section (True), without (False), or only for the paper studies
    (None, :func:`paper_wanted`); ``paper_arg`` names the three paper-case datasets."""
    started = time.perf_counter()
    stats = list(stats or DEFAULT_STATS)
    data = load(dataset_path, columns=report_columns(dataset_path, stats, paper, paper_arg))
    axes = _choose_axes(data, axes)
    _check_stats(data, stats)
    _check(data, bifurcation, n_boot)
    chosen = parse_facets(facets, data.frame, data.grid_axes)
    if paper is False and paper_arg:
        raise InputError("--paper C1,C2,C3 and --no-paper: give one of them")
    wanted = paper_wanted(data.name, True if paper_arg else paper)
    cases = find_paper(data, paper_arg) if wanted else {}
    flag = _check_complete([data, *[c for c in cases.values() if c is not data]], allow_incomplete)
    final = Path(out) if out else output.default_output(dataset_path)
    output.check_target(final)
    tmp = output.staging(final)
    try:
        summary = _build(
            tmp,
            data,
            cases,
            flag,
            axes,
            stats,
            bifurcation,
            n_boot,
            seed,
            conventions,
            chosen,
            paper=wanted,
            threshold=threshold,
        )
        output.write_marker(tmp, data.root, data.content.get("hash", ""), not flag)
        output.swap(tmp, final)
    except BaseException:
        output.discard(tmp)
        raise
    summary["out"] = str(final)
    summary["html"] = str(final / "index.html")
    summary["incomplete"] = flag
    summary["wall_time"] = time.perf_counter() - started
    return summary


def _build(
    tmp,
    data,
    cases,
    flag,
    axes,
    stats,
    bifurcation,
    n_boot,
    seed,
    conventions,
    facets,
    *,
    paper: bool,
    threshold: float = PAPER_THRESHOLD,
):
    """The sections into the folder ``tmp`` (progress on stderr); the summary."""
    steps = console.Steps(5 if paper else 4, "gearsweep report")
    n_figures = 4 + len(stats) + 2 * history_pairs(data, facets)  # maps, bifurcation, histories
    rep = Report(tmp, flag=flag, workers=default_workers(n_figures))
    rep.on_figure = lambda stem: console.note(f"  {stem}", level=1)
    try:
        steps.step("stability maps")
        header = _header(data)
        map_stem = map_section(rep, data, axes, stats, seed, n_boot)
        steps.step("bifurcation diagram")
        bifurcation_section(rep, data, bifurcation, facets)
        steps.step("time histories and spectra")
        history_stems = history_sections(rep, data, facets=facets)
        attractor_section(rep, data)
        summary = {"map": map_stem, "histories": history_stems}
        if paper:
            steps.step("paper claims" if cases else "the paper's claims on this dataset")
        if cases:
            _paper(rep, cases, n_boot, seed, conventions, summary, threshold)
        elif paper:
            _claims_here(rep, data, n_boot, seed, summary, threshold)
        steps.step("figures and page")
        title = f"gearsweep report: {data.name} ({data.n} instances)"
        (tmp / "index.html").write_text(rep.page(title, header), encoding="utf-8")
        rep.wait()
    except BaseException:
        steps.close(done=False)
        raise
    finally:
        rep.close()
    steps.close()
    summary["files"] = len(rep.files) + 1
    return summary
