"""``gearsweep report DATASET``: stability maps, bifurcation diagram, time histories, spectra
and (with the three paper-case datasets) the paper-claim verdicts, as PNG/SVG figures, CSV
tables and one self-contained HTML page in ``reports/<name>/``. See ``docs/report.md``.
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from gearsweep.errors import InputError
from gearsweep.study import dataset as ds_mod
from gearsweep.study import figures, maps, paper

#: Default statistic of the median maps.
DEFAULT_STATS = ("dte_rms",)
#: At most this many figures of one kind (histories, spectra, bifurcation panels).
MAX_FIGURES = 4
#: At most this many columns (e.g. D values) in a time-history figure.
MAX_HISTORY_COLUMNS = 6
#: Mesh periods after the ramp that the spectra skip (settling).
SETTLE_PERIODS = 10
#: Columns that are never statistics (for --stat).
_NOT_STATS = {"instance", "cell", "replicate", "poincare_dte"}


@dataclass
class Data:
    """A dataset read back for the report."""

    root: Path
    content: dict
    frame: pd.DataFrame
    hist: pd.DataFrame | None
    units: dict[str, str]
    versions: dict
    device: str
    grid_axes: list[str] = field(default_factory=list)
    drawn_axes: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.content["study"]["name"]

    @property
    def study(self) -> dict:
        return self.content["study"]

    @property
    def model(self) -> dict:
        return self.study.get("resolved_model", {})

    @property
    def n(self) -> int:
        return len(self.frame)

    def setting(self, name: str):
        """A fixed setting from the resolved study, or the single value of a swept column."""
        if name in self.model:
            return self.model[name]
        for col in (name, f"{name}_pinion"):
            if col in self.frame and self.frame[col].nunique() == 1:
                return self.frame[col].iloc[0]
        return None


def _column(frame: pd.DataFrame, name: str) -> str:
    return name if name in frame else f"{name}_requested"


def load(path: str | Path) -> Data:
    """Read a dataset (instance table, histories, study file, units, versions)."""
    root = Path(path)
    if not root.is_dir():
        raise InputError(f"dataset '{root}' does not exist (run `gearsweep run STUDY.toml` first)")
    content = ds_mod.read_study_file(root)
    if content is None:
        raise InputError(f"'{root}' is not a gearsweep dataset (no {ds_mod.STUDY_FILE})")
    parts = sorted((root / ds_mod.INSTANCES).glob("part-*.parquet"))
    if not parts:
        raise InputError(f"dataset '{root}' has no complete parts yet: run the study first")
    import pyarrow.dataset as pads

    table = pads.dataset([str(p) for p in parts], format="parquet").to_table()
    frame = table.to_pandas().sort_values("instance").reset_index(drop=True)
    units = {}
    for fld in table.schema:
        meta = fld.metadata or {}
        units[fld.name] = meta.get(b"unit", b"").decode()
    meta = ds_mod.read_metadata(parts[0])
    try:
        versions = json.loads(meta.get("gearsweep.versions", "{}"))
    except ValueError:
        versions = {}
    hist = None
    hdir = root / ds_mod.HISTORIES
    hparts = sorted(hdir.glob("part-*.pq")) if hdir.is_dir() else []
    if hparts:
        hist = (
            pads.dataset([str(p) for p in hparts], format="parquet")
            .to_table()
            .to_pandas()
            .sort_values(["instance", "sample"])
            .reset_index(drop=True)
        )
    study = content["study"]
    grid = [_column(frame, g) for g in study.get("grid", {})]
    drawn = [_column(frame, r) for r in study.get("random", {})]
    return Data(
        root,
        content,
        frame,
        hist,
        units,
        versions,
        meta.get("gearsweep.device", ""),
        [g for g in grid if g in frame],
        [r for r in drawn if r in frame],
    )


# --- helpers -----------------------------------------------------------------------------------


def _value_text(name: str, value, units: dict[str, str]) -> str:
    if isinstance(value, str):
        return f"{figures.PRETTY.get(name, name)} = {value}"
    scale, shown = maps.display_scale(units.get(name, ""))
    unit = f" {shown}" if shown and shown != "-" else ""
    return f"{name} = {maps._fmt(value * scale)}{unit}"


def _file_value(value) -> str:
    text = value if isinstance(value, str) else f"{value:g}"
    return re.sub(r"[^A-Za-z0-9.+-]", "_", text)


def _combos(frame: pd.DataFrame, names: list[str]) -> list[tuple]:
    if not names:
        return [()]
    return sorted(frame[names].drop_duplicates().itertuples(index=False, name=None))


def _select(frame: pd.DataFrame, names: list[str], combo: tuple) -> np.ndarray:
    rows = np.ones(len(frame), dtype=bool)
    for n, v in zip(names, combo, strict=True):
        rows &= (frame[n] == v).to_numpy()
    return rows


def _spread(values: list, k: int) -> list:
    if len(values) <= k:
        return list(values)
    idx = np.unique(np.round(np.linspace(0, len(values) - 1, k)).astype(int))
    return [values[i] for i in idx]


def _mesh_frequency(data: Data, inst: int) -> float:
    row = data.frame.loc[data.frame["instance"] == inst]
    return float(row["mesh_frequency"].iloc[0])


def _ramp(data: Data) -> float:
    r = data.setting("ramp_time")
    try:
        return float(r or 0.0)
    except (TypeError, ValueError):
        return 0.0


# --- the sections ------------------------------------------------------------------------------


@dataclass
class Section:
    title: str
    html: list[str] = field(default_factory=list)


class Report:
    """Collects figures, tables and text for one output directory."""

    def __init__(self, out: Path):
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.sections: list[Section] = []
        self.files: list[Path] = []

    def section(self, title: str) -> Section:
        s = Section(title)
        self.sections.append(s)
        return s

    def figure(self, sec: Section, fig, stem: str, caption: str) -> None:
        paths = figures.save(fig, self.out, stem)
        self.files.extend(paths)
        png = base64.b64encode(paths[0].read_bytes()).decode()
        sec.html.append(
            f'<figure><img alt="{html.escape(stem)}" src="data:image/png;base64,{png}">'
            f'<figcaption>{caption} <span class=files>Files: <a href="{paths[0].name}">'
            f'{paths[0].name}</a>, <a href="{paths[1].name}">{paths[1].name}</a></span>'
            "</figcaption></figure>"
        )

    def csv(self, table: pd.DataFrame, stem: str) -> str:
        path = self.out / f"{stem}.csv"
        table.to_csv(path, index=False)
        self.files.append(path)
        return f'<a href="{path.name}">{path.name}</a>'


def _table_html(frame: pd.DataFrame, *, digits: int = 4, classes: str = "") -> str:
    def fmt(v):
        if isinstance(v, (float, np.floating)):
            if not math.isfinite(v):
                return "–"
            return f"{v:.{digits}g}"
        return html.escape(str(v))

    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in frame.columns)
    body = []
    for row in frame.itertuples(index=False):
        cells = []
        for c, v in zip(frame.columns, row, strict=True):
            cls = ""
            if c == "verdict":
                cls = f' class="v-{str(v).replace(" ", "-")}"'
            cells.append(f"<td{cls}>{fmt(v)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f'<table class="{classes}"><tr>{head}</tr>{"".join(body)}</table>'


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
    varying = [g for g in data.grid_axes if data.frame[g].nunique() > 1]
    varying += [r for r in data.drawn_axes if data.frame[r].nunique() > 1]
    # the first two, the one with more levels on x (a wide map rather than a tall one)
    return sorted(
        varying[:2],
        key=lambda a: (
            -min(data.frame[a].nunique(), maps.MAX_BINS + 1)
            if a in data.grid_axes
            else -maps.MAX_BINS
        ),
    )


def _check_stats(data: Data, stats: list[str]) -> None:
    numeric = [
        c
        for c in data.frame.columns
        if c not in _NOT_STATS
        and pd.api.types.is_numeric_dtype(data.frame[c])
        and not pd.api.types.is_bool_dtype(data.frame[c])
    ]
    for s in stats:
        if s not in numeric:
            from gearsweep.kernels.statistics import STATISTICS

            known = [k for k in STATISTICS if k in numeric]
            raise InputError(
                f"--stat: '{s}' is not a numeric statistic of the dataset: "
                f"allowed {', '.join(known)} (or another numeric column)"
            )


def _header(rep: Report, data: Data, started: float) -> str:
    study = data.study
    n_div = int(data.frame["diverged"].sum()) if "diverged" in data.frame else 0
    complete = data.n == data.content.get("n_instances")
    versions = ", ".join(f"{k} {v}" for k, v in data.versions.items())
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
        (
            "random draws",
            "; ".join(
                f"{k}: {', '.join(f'{a}={b}' for a, b in v.items())}"
                for k, v in study.get("random", {}).items()
            )
            or "none",
        ),
        ("sampling", json.dumps(study.get("sampling", {}))),
        ("versions (first part)", versions or "unknown"),
        ("device", data.device or "unknown"),
        ("report", f"gearsweep report, {time.strftime('%Y-%m-%d %H:%M:%S')}"),
    ]
    body = "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in rows
    )
    model = data.model
    keys = [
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
        "record_periods",
        "lyapunov",
        "poincare_points",
        "precision",
    ]
    fixed = [(k, model[k], data.units.get(k, "")) for k in keys if k in model]
    fixed_html = "".join(
        f"<tr><td>{html.escape(k)}</td><td>{html.escape(str(v))}</td></tr>" for k, v, _ in fixed
    )
    return (
        f"<table class=meta>{body}</table>"
        "<details><summary>Fixed settings (selection; all of them: _study.json "
        "<code>resolved_model</code>)</summary>"
        f"<table class=meta><tr><th>key</th><th>value (SI)</th></tr>{fixed_html}</table>"
        "</details>"
    )


def _regime_counts(data: Data) -> pd.DataFrame:
    f = data.frame
    out = (
        f.groupby(["regime", "impact_class"])
        .size()
        .rename("instances")
        .reset_index()
        .sort_values("instances", ascending=False)
    )
    out["fraction"] = out["instances"] / len(f)
    return out


def _map_sections(
    rep: Report, data: Data, axes: list[str], stats: list[str], seed: int, n_boot: int
) -> str | None:
    sec = rep.section("Stability maps")
    sec.html.append(
        f"<p><b>Definition.</b> {html.escape(maps.UNSTABLE_DEFINITION)}. Regime labels are the "
        "engine's (<code>kernels/regime.py</code>, docs/model.md §9): <code>chaotic</code> needs "
        "<code>lyapunov = on</code>; without it a non-periodic orbit is <code>aperiodic</code>."
        f" Lyapunov exponent in this study: <b>{html.escape(str(data.model.get('lyapunov')))}"
        "</b>.</p>"
    )
    sec.html.append(_table_html(_regime_counts(data)))
    if not axes:
        sec.html.append("<p>This study has no swept axis: no maps.</p>")
        return None
    spec = maps.map_spec(
        data.frame,
        axes,
        grid_axes=data.grid_axes,
        drawn_axes=data.drawn_axes,
        units=data.units,
        facet_format=lambda n, v: _value_text(n, v, data.units),
    )
    tag = "_".join(axes)
    labels = maps.regime_labels(data.frame)
    table = maps.probability_map(data.frame, spec, labels)
    link = rep.csv(table, f"map_regimes_{tag}")
    pooled = f" (pooled over {', '.join(spec.pooled)})" if spec.pooled else ""
    drawn_pooled = [r for r in data.drawn_axes if r not in axes]
    note = (
        f"drawn parameters pooled in each cell: {', '.join(drawn_pooled)}" if drawn_pooled else ""
    )
    fig = figures.probability_figure(
        table[table["label"] == "unstable"],
        spec,
        ["unstable"],
        units=data.units,
        title=f"{data.name}: P(unstable) over {' × '.join(axes)}{pooled} — {data.n} instances",
        note="unstable = chaotic or diverged, or aperiodic with double-sided impacts (DSI)"
        + (f"; {note}" if note else ""),
    )
    unstable_stem = f"map_unstable_{tag}"
    rep.figure(
        sec,
        fig,
        unstable_stem,
        "Probability of an unstable regime per cell with its Wilson 95 % interval and n.",
    )
    fig = figures.probability_figure(
        table,
        spec,
        labels + ["unstable"],
        units=data.units,
        title=f"{data.name}: regime probabilities over {' × '.join(axes)}{pooled} — "
        f"{data.n} instances",
        note=note,
    )
    rep.figure(
        sec,
        fig,
        f"map_regimes_{tag}",
        f"Probability of each regime present and of 'unstable'. Table: {link}.",
    )
    for stat in stats:
        mt = maps.median_map(data.frame, spec, stat, n_boot=n_boot, seed=seed)
        link = rep.csv(mt, f"map_{stat}_{tag}")
        fig = figures.median_figure(
            mt,
            spec,
            stat,
            data.units.get(stat, ""),
            units=data.units,
            title=f"{data.name}: median {stat} over {' × '.join(axes)}{pooled} — "
            f"{data.n} instances",
        )
        rep.figure(
            sec,
            fig,
            f"map_{stat}_{tag}",
            f"Median of {stat} per cell with a percentile-bootstrap 95 % interval "
            f"({n_boot} resamples). Table: {link}.",
        )
    return unstable_stem


def _bifurcation_section(rep: Report, data: Data, axis: str | None) -> None:
    sec = rep.section("Bifurcation diagram")
    if "poincare_dte" not in data.frame:
        sec.html.append(
            "<p>This dataset has no <code>poincare_dte</code> column (it was made "
            "before the column existed): rerun the study with "
            "<code>--overwrite</code> for the diagram.</p>"
        )
        return
    swept = [g for g in data.grid_axes + data.drawn_axes if data.frame[g].nunique() > 1]
    if axis is None:
        if "speed_rph" in swept and data.frame["speed_rph"].nunique() > 2:
            axis = "speed_rph"
        elif swept:
            axis = max(swept, key=lambda g: data.frame[g].nunique() if g in data.grid_axes else 0)
        else:
            sec.html.append("<p>No swept axis: no bifurcation diagram.</p>")
            return
    frame = data.frame
    note = []
    if data.content.get("replicates", 1) > 1:
        frame = frame[frame["replicate"] == 0]
        note.append("replicate 0 of each cell")
    others = [g for g in data.grid_axes if g != axis and frame[g].nunique() > 1]
    combos = _combos(frame, others)
    if len(combos) > MAX_FIGURES:
        note.append(f"the first {MAX_FIGURES} of {len(combos)} combinations of {', '.join(others)}")
        combos = combos[:MAX_FIGURES]
    if axis in data.drawn_axes:
        note.append(f"{axis} is a drawn parameter: the other draws vary with it")
    panels = []
    for combo in combos:
        rows = _select(frame, others, combo)
        name = ", ".join(_value_text(n, v, data.units) for n, v in zip(others, combo, strict=True))
        panels.append((name or "all other parameters fixed", frame[rows]))
    fixed = ", ".join(note)
    fig = figures.bifurcation_figure(
        panels,
        axis,
        units=data.units,
        title=f"{data.name}: Poincaré section of δ against {axis} — {len(frame)} of "
        f"{data.n} instances" + (f" ({fixed})" if fixed else ""),
    )
    long = []
    for _, sub in panels:
        for r in sub.itertuples(index=False):
            d = r._asdict()
            for k, v in enumerate(np.asarray(d["poincare_dte"], dtype=float)):
                long.append(
                    {
                        "instance": d["instance"],
                        axis: d[axis],
                        **{o: d[o] for o in others},
                        "regime": d["regime"],
                        "k": k,
                        "poincare_dte": v,
                    }
                )
    link = rep.csv(pd.DataFrame(long), f"bifurcation_{axis}")
    rep.figure(
        sec,
        fig,
        f"bifurcation_{axis}",
        f"δ at the start of each of the last {data.model.get('poincare_points', 'K')} "
        "recorded mesh periods (column <code>poincare_dte</code>) against "
        f"{axis}, coloured by the instance's regime. One periodic orbit gives one point "
        f"per parameter value, period p gives p points. Table: {link}.",
    )


def _history_columns(data: Data):
    """(column axis, other axes, combos) for the history figures of a dataset."""
    if data.hist is None:
        return None
    kept = data.frame[data.frame["instance"].isin(data.hist["instance"].unique())]
    varying = [g for g in data.grid_axes if kept[g].nunique() > 1]
    col_axis = "D" if "D" in varying else (varying[0] if varying else None)
    others = [g for g in varying if g != col_axis]
    return kept, col_axis, others


def _history_sections(
    rep: Report,
    data: Data,
    *,
    prefix: str = "",
    title: str | None = None,
    section: Section | None = None,
) -> list[str]:
    """Paper-like time-history and spectrum figures from the kept histories; returns stems."""
    sec = section or rep.section("Time histories and spectra")
    got = _history_columns(data)
    if got is None:
        sec.html.append("<p>The study keeps no time histories (<code>[histories]</code>).</p>")
        return []
    kept, col_axis, others = got
    combos = _combos(kept, others)
    if len(combos) > MAX_FIGURES:
        sec.html.append(
            f"<p>Histories for the first {MAX_FIGURES} of {len(combos)} "
            f"combinations of {', '.join(others)}.</p>"
        )
        combos = combos[:MAX_FIGURES]
    ramp = _ramp(data)
    stems = []
    for combo in combos:
        rows = kept[_select(kept, others, combo)]
        levels = sorted(rows[col_axis].unique()) if col_axis else [None]
        levels = _spread(levels, MAX_HISTORY_COLUMNS)
        columns, spectra, nominal = [], [], []
        for lev in levels:
            cell = rows if lev is None else rows[rows[col_axis] == lev]
            inst = int(cell.sort_values("replicate")["instance"].iloc[0])
            h = data.hist[data.hist["instance"] == inst]
            name = _value_text(col_axis, lev, data.units) if lev is not None else f"instance {inst}"
            name += f" (instance {inst})" if lev is not None else ""
            columns.append((name, h))
            nominal.append(
                float(data.frame.loc[data.frame["instance"] == inst, "omega_gear"].iloc[0])
            )
            spectra.append((name.split(" (")[0], h, _mesh_frequency(data, inst)))
        where = ", ".join(_value_text(n, v, data.units) for n, v in zip(others, combo, strict=True))
        suffix = "_".join(f"{n}-{_file_value(v)}" for n, v in zip(others, combo, strict=True))
        stem = f"{prefix}history" + (f"_{suffix}" if suffix else "")
        head = title or data.name
        in_ramp = ramp > 0 and float(columns[0][1]["t"].min()) < ramp
        fig = figures.history_figure(
            columns,
            ramp_time=ramp,
            nominal=nominal if in_ramp else None,
            title=f"{head}: time histories{' — ' + where if where else ''} "
            f"({len(columns)} kept histories of {data.n} instances)",
        )
        rep.figure(
            sec,
            fig,
            stem,
            "Gear (driven) angular velocity (total"
            + (", and minus the nominal motion Ω₂ h(t/t_r) of docs/model.md §3" if in_ramp else "")
            + "), angular acceleration (total), mesh force and mesh torque on the "
            "driven gear against time"
            + (f"; dashed: end of the {ramp:g} s start-up ramp" if ramp > 0 else "")
            + ".",
        )
        stems.append(stem)
        t_min = float(columns[0][1]["t"].min())
        fm = spectra[0][2]
        t0 = max(t_min, ramp + SETTLE_PERIODS / fm if ramp > 0 else t_min)
        sstem = stem.replace("history", "spectrum", 1)
        fig = figures.spectrum_figure(
            spectra,
            t0=t0,
            title=f"{head}: amplitude spectra in mesh orders{' — ' + where if where else ''}"
            f" (t ≥ {t0:.3f} s, Welch)",
        )
        rep.figure(
            sec,
            fig,
            sstem,
            f"Welch spectra (Hann windows of 16 mesh periods, half overlap) of the "
            f"kept histories for t ≥ {t0:.3f} s (after the ramp and {SETTLE_PERIODS} "
            "mesh periods, where the record has a ramp), frequency divided by the mesh "
            "frequency; up to the Nyquist order of the history sampling.",
        )
    return stems


# --- paper ---------------------------------------------------------------------------------------


def find_paper(data: Data, paper_arg: str | None) -> dict[int, Data]:
    """The paper-case datasets: from ``--paper A,B,C`` or next to a paper-case dataset."""
    if paper_arg:
        paths = [p.strip() for p in paper_arg.split(",")]
        if len(paths) != 3 or not all(paths):
            raise InputError(
                f"--paper {paper_arg!r}: give three datasets, case 1,2,3 "
                "(e.g. data/paper_case1,data/paper_case2,data/paper_case3)"
            )
        return {
            c: (data if Path(p).resolve() == data.root.resolve() else load(p))
            for c, p in zip((1, 2, 3), paths, strict=True)
        }
    m = re.fullmatch(r"paper_case([123])", data.name)
    if not m:
        return {}
    out = {}
    for c in (1, 2, 3):
        if c == int(m.group(1)):
            out[c] = data
            continue
        sib = data.root.parent / f"paper_case{c}"
        if (sib / ds_mod.STUDY_FILE).exists():
            out[c] = load(sib)
    return out


def _case_warnings(cases: dict[int, Data]) -> list[str]:
    out = []
    for c, d in cases.items():
        want = paper.CASES[c]
        for key in ("load", "speed_rph"):
            got = d.setting(key)
            try:
                ok = got is not None and math.isclose(float(got), want[key])
            except (TypeError, ValueError):
                ok = False
            if not ok:
                out.append(
                    f"case {c} ({d.root}): {key} = {got}, the paper's case has {want[key]:g}"
                )
        if "D" not in d.frame:
            out.append(f"case {c} ({d.root}): no D column")
        elif sorted(d.frame["D"].unique()) != list(paper.PAPER_D):
            out.append(
                f"case {c} ({d.root}): D = {sorted(d.frame['D'].unique())}, the paper "
                f"has {list(paper.PAPER_D)}"
            )
    return out


def _fmt_medians(med: dict) -> str:
    return ", ".join(f"{d:g}: {v:.3g}" for d, v in med.items())


def _claims_table(tab: pd.DataFrame, units: dict[str, str]) -> pd.DataFrame:
    rows = []
    for r in tab.itertuples(index=False):
        scale, shown = maps.display_scale(units.get(r.stat, ""))
        rows.append(
            {
                "claim": r.claim,
                "case": r.case,
                "paper's claim": r.text,
                "statistic": f"{r.stat} [{shown}]",
                "claimed trend": r.expected,
                "n": r.n,
                "Spearman rho": r.rho,
                "95 % CI (bootstrap)": f"[{r.rho_lo:+.3f}, {r.rho_hi:+.3f}]",
                "95 % CI (Fisher z)": f"[{r.fisher_lo:+.3f}, {r.fisher_hi:+.3f}]",
                "medians by D": _fmt_medians({d: v * scale for d, v in r.medians.items()}),
                "median ratio D=1.9/1.1": r.ratio_hi_lo_D,
                "verdict": r.verdict,
                "why": r.reason,
            }
        )
    return pd.DataFrame(rows)


def case_frames(d: Data) -> dict[int, pd.DataFrame]:
    """The rows of a dataset at each paper case's operating point (load and speed, swept or
    fixed), where it has a D column with at least three levels."""
    if "D" not in d.frame or d.frame["D"].nunique() < 3:
        return {}
    frames = {}
    for c, want in paper.CASES.items():
        rows = np.ones(len(d.frame), dtype=bool)
        for key in ("load", "speed_rph"):
            if key in d.frame:
                rows &= np.isclose(d.frame[key].to_numpy(dtype=float), want[key])
            else:
                try:
                    ok = math.isclose(float(d.setting(key) or 0.0), want[key])
                except (TypeError, ValueError):
                    ok = False
                rows &= ok
        if rows.any():
            frames[c] = d.frame[rows]
    return frames


def _claims_on_dataset(
    rep: Report, sec: Section, d: Data, *, n_boot: int, seed: int, stem: str, what: str
) -> pd.DataFrame | None:
    """The paper's claims evaluated on the cells of ``d`` at the paper's operating points."""
    frames = case_frames(d)
    if not frames:
        return None
    primary = tuple(c for c in paper.CLAIMS if c.primary)
    tab = paper.evaluate_claims(frames, primary, n_boot=n_boot, seed=seed)
    groups = paper.group_verdicts(tab)
    m = d.model
    window = (
        f"recorded after {m.get('warmup_periods')} discarded mesh periods for "
        f"{m.get('record_periods')} periods"
    )
    drawn = ", ".join(d.drawn_axes) or "none"
    sec.html.append(
        f"<p>{what}: dataset <code>{d.root}</code> (study hash {d.content.get('hash')}), the "
        f"cells at the paper's operating points (cases {', '.join(map(str, frames))}), "
        f"{window}; drawn per instance: {html.escape(drawn)}; amplitude convention "
        f"<code>{html.escape(convention_name(d))}</code>. Same statistics and verdict rule as "
        "the paper datasets.</p>"
    )
    sec.html.append(_table_html(groups))
    rep.csv(groups, f"{stem}_verdicts")
    sec.html.append(_table_html(_claims_table(tab, d.units), digits=3, classes="small"))
    link = rep.csv(tab.assign(medians=tab["medians"].map(json.dumps)), stem)
    fig = figures.claims_figure(
        frames,
        tab,
        d.units,
        title=f"{d.name}: the paper's claims on its cells at the paper's operating points",
    )
    rep.figure(sec, fig, stem, f"As the paper-claims figure, for {d.name}. Table: {link}.")
    return groups


def _conventions(cases: dict[int, Data], paper_arg_conv: str | None, n_boot: int, seed: int):
    """The amplitude-convention comparison: a dataset with another wm_amplitude over the
    paper's operating points (``paper_conventions`` next to the paper datasets)."""
    if paper_arg_conv:
        path = Path(paper_arg_conv)
    else:
        first = next(iter(cases.values()))
        path = first.root.parent / "paper_conventions"
    if not (path / ds_mod.STUDY_FILE).exists():
        return None, None
    conv = load(path)
    frames = case_frames(conv)
    out = []
    convention = conv.setting("wm_amplitude")
    if "wm_amplitude" in conv.frame:
        groups = list(conv.frame.groupby("wm_amplitude"))
    else:
        groups = [(convention, conv.frame)]
    for name, _ in groups:
        fr = {
            c: f[f["wm_amplitude"] == name] if "wm_amplitude" in f else f for c, f in frames.items()
        }
        tab = paper.evaluate_claims(
            fr, tuple(c for c in paper.CLAIMS if c.primary), n_boot=n_boot, seed=seed
        )
        tab.insert(0, "convention", name)
        out.append(tab)
    return conv, (pd.concat(out, ignore_index=True) if out else None)


def convention_name(d: Data) -> str:
    return str(d.setting("wm_amplitude") or ", ".join(sorted(d.frame["wm_amplitude"].unique())))


def _paper_section(
    rep: Report, cases: dict[int, Data], *, n_boot: int, seed: int, conventions_arg: str | None
) -> dict:
    sec = rep.section("Paper reproduction")
    result = {}
    have = sorted(cases)
    listed = ", ".join(
        f"case {c}: <code>{cases[c].root}</code> ({cases[c].n} instances, hash "
        f"{cases[c].content.get('hash')})"
        for c in have
    )
    sec.html.append(
        "<p>The seed paper's three cases (no load at 12,000 r/h; 150 N at 12,000 r/h; no load "
        "at 18,000 r/h), each over D = 1.1 … 1.9 with Monte Carlo replicates over random W-M "
        f"phases. Datasets: {listed}.</p>"
    )
    missing = [c for c in paper.CASES if c not in cases]
    if missing:
        sec.html.append(
            f"<p class=warn>Missing paper case(s) {missing}: their claims and the "
            "D = 1.5 balance are not evaluated. Run "
            + ", ".join(
                f"<code>gearsweep run study/studies/paper_case{c}.toml</code>" for c in missing
            )
            + ".</p>"
        )
    for w in _case_warnings(cases):
        sec.html.append(f"<p class=warn>Warning: {html.escape(w)}</p>")
    first = cases[have[0]]
    m = first.model
    conv = m.get("wm_amplitude")
    sec.html.append(
        f"<p><b>Amplitude convention:</b> <code>wm_amplitude = {html.escape(str(conv))}</code>"
        + (
            f", R_q = {float(m.get('roughness_rms_pinion', 0)) * 1e6:g} µm per flank at every D "
            "(so D changes only the spectral shape of the roughness, not its RMS)"
            if conv == "rms"
            else ""
        )
        + f"; b_0 = {float(m.get('backlash', first.setting('backlash') or 0)) * 1e6:g} µm, "
        f"e_1 = {float(m.get('te_amplitude', 0)) * 1e6:g} µm, start-up ramp "
        f"{m.get('ramp_time')} s through drive coupling {m.get('drive_stiffness')} N m/rad; "
        f"recorded from t = 0 for {m.get('record_periods')} mesh periods "
        f"(warmup_periods = {m.get('warmup_periods')}), so every statistic includes the "
        "start-up and the first engagements.</p>"
    )
    frames = {c: d.frame for c, d in cases.items()}
    units = first.units
    tab = paper.evaluate_claims(frames, n_boot=n_boot, seed=seed)
    result["claims"] = tab
    groups = paper.group_verdicts(tab)
    result["groups"] = groups
    sec.html.append(
        "<p><b>Verdict rule.</b> Spearman ρ of the claim statistic against D over all "
        "replicates of the case; 95 % interval from a stratified bootstrap "
        f"({n_boot} resamples of the replicates within each D). <i>not reproduced</i>: the "
        f"interval lies inside |ρ| &lt; {paper.NULL_BAND:g} (no trend worth the name, checked "
        "first) or excludes 0 on the side opposite to the claim; <i>reproduced</i>: it excludes "
        "0 on the claimed side; <i>inconclusive</i>: otherwise. A claim of several parts is "
        "reproduced if every part is and not reproduced if any part is not. The Fisher-z "
        "interval is shown for comparison.</p>"
    )
    sec.html.append("<h3>Verdicts</h3>")
    sec.html.append(_table_html(groups))
    rep.csv(groups, "paper_verdicts")
    primary = tab[tab["primary"]]
    shown = _claims_table(primary, units)
    sec.html.append("<h3>Claim statistics</h3>")
    sec.html.append(_table_html(shown, digits=3, classes="small"))
    link = rep.csv(tab.assign(medians=tab["medians"].map(json.dumps)), "paper_claims")
    fig = figures.claims_figure(
        frames,
        primary,
        units,
        title="Paper claims: statistic per D over the Monte Carlo "
        "replicates (boxes: quartiles; whiskers 1.5 IQR)",
    )
    rep.figure(
        sec,
        fig,
        "paper_claims",
        f"Each claim's statistic per D with ρ, its bootstrap interval and the verdict "
        f"(green reproduced, red not reproduced, grey inconclusive). Table: {link}.",
    )
    sens = tab[~tab["primary"]]
    if len(sens):
        sec.html.append("<h3>Sensitivity: other statistics for the same claims</h3>")
        sec.html.append(_table_html(_claims_table(sens, units), digits=3, classes="small"))
    # balance
    sec.html.append("<h3>D = 1.5 as a balance</h3>")
    bal = paper.balance(frames, n_boot=n_boot, seed=seed)
    result["balance"] = bal
    comps = ", ".join(f"case {c} {s}" for c, s in bal.get("components", []))
    sec.html.append(
        "<p><b>Our operationalisation</b> (the paper gives none, and its manufacturing-cost "
        "side is not modelled): every primary claim statistic is a vibration amplitude (lower "
        "is better); each one's median per D is divided by the mean of its five medians, and "
        "the score of a D is the mean of these ratios over the statistics "
        f"({html.escape(comps)}). <i>reproduced</i> if D = 1.5 is among the two lowest scores "
        f"in ≥ {paper.BALANCE_LEVEL:.0%} of bootstrap resamples (replicates resampled within "
        f"each case and D), <i>not reproduced</i> if in ≤ {1 - paper.BALANCE_LEVEL:.0%}, "
        "<i>inconclusive</i> otherwise. The minimax variant (the D whose worst normalised "
        "statistic is smallest) is shown beside it.</p>"
    )
    if "score" in bal:
        btab = pd.DataFrame(
            {
                "D": bal["D"],
                "score": bal["score"],
                "score 95 % lo": bal["score_lo"],
                "score 95 % hi": bal["score_hi"],
                "minimax score": bal["minimax_score"],
            }
        )
        rep.csv(btab, "paper_balance")
        sec.html.append(_table_html(btab))
        sec.html.append(
            f'<p>Verdict: <span class="v-{bal["verdict"].replace(" ", "-")}">'
            f"<b>{bal['verdict']}</b></span> — {html.escape(bal['reason'])}; D = 1.5 ranks "
            f"{bal['rank_of_target']} of {len(bal['D'])} (best D = {bal['best_D']:g}); minimax "
            f"best D = {bal['minimax_D']:g} (D = 1.5 minimax-best in "
            f"{bal['fraction_minimax']:.0%} of resamples).</p>"
        )
        fig = figures.balance_figure(
            bal, title="D = 1.5 balance: combined normalised score (lower is better)"
        )
        rep.figure(
            sec,
            fig,
            "paper_balance",
            "Combined score per D with its bootstrap 95 % interval; dashed: the minimax variant.",
        )
    else:
        sec.html.append(f"<p>Verdict: <b>{bal['verdict']}</b> — {html.escape(bal['reason'])}.</p>")
    # conventions
    sec.html.append("<h3>Amplitude conventions</h3>")
    try:
        amp = paper.amplitude_conventions(
            roughness_rms=float(m.get("roughness_rms_pinion", 2e-6)),
            backlash=float(m.get("backlash", first.setting("backlash") or 5e-6)),
            gamma=float(m.get("gamma", 1.5)),
            n_min=int(m.get("n_min", 0)),
            n_max=int(m.get("n_max", 10)),
            sample_length=float(first.frame["sample_length_used"].iloc[0]),
        )
    except (TypeError, ValueError, KeyError):
        amp = None
    if amp is not None:
        rep.csv(amp, "amplitude_conventions")
        show = pd.DataFrame(
            {
                "D": amp["D"],
                "rms: R_q [µm]": amp["Rq_rms_m"] * 1e6,
                "mb: R_q [µm]": amp["Rq_mb_m"] * 1e6,
                "seed: R_q [µm]": amp["Rq_seed_m"] * 1e6,
                "rms: R_q/b_0": amp["Rq_rms_over_b0"],
                "mb: R_q/b_0": amp["Rq_mb_over_b0"],
                "seed: R_q/b_0": amp["Rq_seed_over_b0"],
            }
        )
        sec.html.append(
            "<p>RMS roughness of one flank per D under the three conventions of docs/model.md "
            f"§4, with G chosen so that <code>mb</code> (G = {amp.attrs['G_mb']:.3g} m) and "
            f"<code>seed</code> (G = {amp.attrs['G_seed']:.3g} m) equal <code>rms</code> at "
            "D = 1.5. Under <code>seed</code>/<code>mb</code> a fixed G makes the roughness "
            "amplitude fall by orders of magnitude from D = 1.1 to 1.9, so any trend with D is "
            "first a trend with the roughness amplitude (and the low-D surfaces are far rougher "
            "than the backlash); under <code>rms</code> only the spectral shape changes. This "
            "is where the convention matters for every claim of the paper.</p>"
        )
        sec.html.append(_table_html(show, digits=3))
    conv_data, conv_tab = _conventions(cases, conventions_arg, n_boot, seed)
    if conv_tab is not None:
        result["conventions"] = conv_tab
        link = rep.csv(
            conv_tab.assign(medians=conv_tab["medians"].map(json.dumps)), "paper_conventions_claims"
        )
        main = primary.set_index("claim")
        rows = []
        for r in conv_tab.itertuples(index=False):
            base = main.loc[r.claim] if r.claim in main.index else None
            rows.append(
                {
                    "claim": r.claim,
                    "statistic": r.stat,
                    "convention": r.convention,
                    "n": r.n,
                    "rho": r.rho,
                    "95 % CI": f"[{r.rho_lo:+.3f}, {r.rho_hi:+.3f}]",
                    "verdict": r.verdict,
                    f"rho ({conv}, main datasets)": base["rho"] if base is not None else math.nan,
                    f"verdict ({conv})": base["verdict"] if base is not None else "",
                }
            )
        n_div = int(conv_data.frame["diverged"].sum())
        sec.html.append(
            f"<p>Simulated comparison: dataset <code>{conv_data.root}</code> "
            f"({conv_data.n} instances, {n_div} diverged; "
            f"<code>wm_amplitude = {conv_data.setting('wm_amplitude')}</code>, "
            f"G = {conv_data.setting('G_pinion')} m), the same claims. Table: {link}.</p>"
        )
        sec.html.append(_table_html(pd.DataFrame(rows), digits=3, classes="small"))
        gv = []
        for name, sub in conv_tab.groupby("convention", sort=False):
            g = paper.group_verdicts(sub)
            g.insert(0, "convention", name)
            gv.append(g)
        gv = pd.concat(gv, ignore_index=True)
        result["conventions_groups"] = gv
        rep.csv(gv, "paper_conventions_verdicts")
        sec.html.append(
            f"<p>Claim verdicts under <code>{html.escape(str(convention_name(conv_data)))}"
            "</code> (diverged instances have no statistics and drop out):</p>"
        )
        sec.html.append(_table_html(gv))
    else:
        sec.html.append(
            "<p>No simulated convention comparison (run "
            "<code>gearsweep run study/studies/paper_conventions.toml</code>; the "
            "report finds <code>paper_conventions</code> next to the paper "
            "datasets).</p>"
        )
    steady = first.root.parent / "default"
    if (steady / ds_mod.STUDY_FILE).exists():
        sec.html.append("<h3>Steady-state check: the default study</h3>")
        g = _claims_on_dataset(
            rep,
            sec,
            load(steady),
            n_boot=n_boot,
            seed=seed,
            stem="paper_steady",
            what="The default study's steady window",
        )
        if g is not None:
            result["steady_groups"] = g
    # seed table
    sec.html.append("<h3>Backlash ↔ centre distance: the seed's table</h3>")
    from gearsweep.kernels.geometry import seed_table_comparison

    seed_rows = pd.DataFrame(seed_table_comparison())
    rep.csv(seed_rows, "seed_table")
    show = pd.DataFrame(
        {
            "D": seed_rows["D"],
            "printed b": seed_rows["seed_backlash_mm"],
            "printed a_w [mm]": seed_rows["seed_centre_distance_mm"],
            "standard, b in µm [mm]": seed_rows["standard_um_reading_mm"],
            "diff [µm]": seed_rows["standard_um_reading_diff_mm"] * 1e3,
            "standard, b in mm [mm]": seed_rows["standard_mm_reading_mm"],
            "diff [mm]": seed_rows["standard_mm_reading_diff_mm"],
            "seed formula, b in µm [mm]": seed_rows["seed_formula_um_reading_mm"],
            "diff [mm] ": seed_rows["seed_formula_um_reading_diff_mm"],
            "seed formula, b in mm [mm]": seed_rows["seed_formula_mm_reading_mm"],
            "diff [mm]  ": seed_rows["seed_formula_mm_reading_diff_mm"],
        }
    )
    sec.html.append(
        "<p>The seed's table of mean backlash and assembly centre distance per D against the "
        "standard relation (j_bt along the line of action) and the seed's own formula, each "
        "with the printed backlash read in µm and in mm (<code>kernels.geometry."
        "seed_table_comparison</code>; diff = computed − printed). Only the standard relation "
        "with b in µm reproduces a row (D = 1.1, +0.5 µm); no single unit fits all rows, and "
        "the seed's formula as printed reproduces none. The dynamics take b_0 directly and do "
        "not use the centre distance.</p>"
    )
    sec.html.append(_table_html(show, digits=7))
    # histories per case
    for c in have:
        d = cases[c]
        sub = rep.section(f"Paper {paper.CASES[c]['title']}: time histories and spectra")
        _history_sections(
            rep, d, prefix=f"paper_case{c}_", title=paper.CASES[c]["title"], section=sub
        )
        if d.hist is not None:
            peaks = paper.startup_peaks(d.hist, _ramp(d))
            peaks = peaks.merge(d.frame[["instance", "D"]], on="instance")
            rep.csv(peaks, f"paper_case{c}_startup_peaks")
            sub.html.append(
                f"<p>Peaks in the kept history of each D (one replicate each: an illustration, "
                f"not a Monte Carlo statistic) during the start-up ramp (t ≤ {_ramp(d):g} s) "
                "and after it:</p>"
            )
            sub.html.append(
                _table_html(
                    peaks[
                        [
                            "D",
                            "instance",
                            "alpha_peak_startup",
                            "alpha_peak_after",
                            "force_peak_startup",
                            "force_peak_after",
                        ]
                    ]
                )
            )
    return result


# --- the page ----------------------------------------------------------------------------------

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1200px;
margin:2em auto;padding:0 1em;color:#222;line-height:1.4}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;margin:.8em 0;font-size:.9em}
td,th{border:1px solid #ccc;padding:.2em .5em;text-align:left;vertical-align:top}
table.small{font-size:.78em}table.meta th{background:#f4f4f4}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.9em;color:#444}.files{color:#777}
.v-reproduced{background:#dff0d8}.v-not-reproduced{background:#f2dede}
.v-inconclusive{background:#eee}.warn{color:#a94442}
"""


def _page(rep: Report, title: str, header: str) -> str:
    toc = "".join(
        f'<li><a href="#s{k}">{html.escape(s.title)}</a></li>' for k, s in enumerate(rep.sections)
    )
    body = "".join(
        f'<h2 id="s{k}">{html.escape(s.title)}</h2>' + "".join(s.html)
        for k, s in enumerate(rep.sections)
    )
    return (
        "<!DOCTYPE html><html lang=en><head><meta charset=utf-8>"
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"
        f"<h1>{html.escape(title)}</h1>{header}<ul>{toc}</ul>{body}"
        "<p class=files>Figures are embedded as PNG; the SVG and CSV files beside this page "
        "hold the same figures and the tables behind them.</p></body></html>"
    )


def report(
    dataset_path: str,
    *,
    out: str | None = None,
    axes: list[str] | None = None,
    stats: list[str] | None = None,
    paper_arg: str | None = None,
    conventions: str | None = None,
    bifurcation: str | None = None,
    n_boot: int = maps.N_BOOT,
    seed: int = 0,
) -> dict:
    """Build the report of a dataset; returns a summary (paths, verdicts)."""
    started = time.perf_counter()
    data = load(dataset_path)
    axes = _choose_axes(data, axes)
    stats = list(stats or DEFAULT_STATS)
    _check_stats(data, stats)
    swept = data.grid_axes + data.drawn_axes
    if bifurcation is not None and bifurcation not in swept:
        raise InputError(
            f"--bifurcation: '{bifurcation}' is not a swept axis of study "
            f"'{data.name}': allowed {', '.join(swept) or 'none'}"
        )
    if n_boot < 100:
        raise InputError(f"--bootstrap {n_boot}: allowed >= 100")
    cases = find_paper(data, paper_arg)
    rep = Report(Path(out) if out else Path("reports") / data.name)
    header = _header(rep, data, started)
    map_stem = _map_sections(rep, data, axes, stats, seed, n_boot)
    _bifurcation_section(rep, data, bifurcation)
    history_stems = _history_sections(rep, data)
    summary = {"out": str(rep.out), "map": map_stem, "histories": history_stems}
    if not cases:
        frames = case_frames(data)
        if frames:
            sec = rep.section("The paper's claims on this dataset")
            g = _claims_on_dataset(
                rep, sec, data, n_boot=n_boot, seed=seed, stem="claims", what="This dataset"
            )
            summary["verdicts"] = g.to_dict("records")
            sec.html.append(
                "<p>For the paper reproduction proper (start-up recorded, 64 "
                "replicates per D, the D = 1.5 balance, conventions, the seed "
                "table) run the paper-case studies and <code>gearsweep report "
                "data/paper_case1</code>.</p>"
            )
    if cases:
        res = _paper_section(rep, cases, n_boot=n_boot, seed=seed, conventions_arg=conventions)
        summary["verdicts"] = res["groups"].to_dict("records")
        summary["balance"] = {k: res["balance"].get(k) for k in ("verdict", "reason")}
        if "conventions_groups" in res:
            summary["conventions"] = res["conventions_groups"].to_dict("records")
        if "steady_groups" in res:
            summary["steady"] = res["steady_groups"].to_dict("records")
    title = f"gearsweep report: {data.name} ({data.n} instances)"
    page = _page(rep, title, header)
    index = rep.out / "index.html"
    index.write_text(page, encoding="utf-8")
    summary["html"] = str(index)
    summary["files"] = len(rep.files) + 1
    summary["wall_time"] = time.perf_counter() - started
    return summary


def main(args) -> int:
    """The ``gearsweep report`` subcommand."""

    def split(text):
        return [a.strip() for a in text.split(",") if a.strip()] if text else None

    summary = report(
        args.dataset,
        out=args.out,
        axes=split(args.axes),
        stats=split(args.stat),
        paper_arg=args.paper,
        conventions=args.conventions,
        bifurcation=args.bifurcation,
        n_boot=args.bootstrap,
    )
    print(
        f"report {summary['html']}: {summary['files']} files in {summary['out']}, "
        f"{summary['wall_time']:.1f} s"
    )
    if summary.get("map"):
        print(f"  stability map: {Path(summary['out']) / (summary['map'] + '.png')}")
    for stem in summary["histories"]:
        print(f"  time histories: {Path(summary['out']) / (stem + '.png')}")
    for v in summary.get("verdicts", []):
        print(f"  claim {v['group']}: {v['verdict']} ({v['parts']})")
    if "balance" in summary:
        print(
            f"  D = 1.5 balance: {summary['balance']['verdict']} ({summary['balance']['reason']})"
        )
    for v in summary.get("conventions", []):
        print(f"  claim {v['group']} under {v['convention']}: {v['verdict']} ({v['parts']})")
    for v in summary.get("steady", []):
        print(
            f"  claim {v['group']} on data/default (steady window): {v['verdict']} ({v['parts']})"
        )
    sys.stdout.flush()
    return 0
