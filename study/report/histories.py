"""Section 3: paper-like time histories and their spectra in mesh orders, from the histories
a study keeps (one figure per combination of the grid axes other than D, one column per D)."""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from gearsweep.study.dataset.read import Data
from gearsweep.study.figures import dynamics
from gearsweep.study.report.common import combos, file_value, keep_combos, select, spread
from gearsweep.study.report.common import value_text as _value_text
from gearsweep.study.report.render import Report, Section

#: At most this many columns (e.g. D values) in a time-history figure.
MAX_HISTORY_COLUMNS = 6
#: Mesh periods at the end of a record that a history figure of the recorded window shows
#: (over the record's range); a start-up history shows the whole record.
ZOOM_PERIODS = 5
#: Mesh periods after the ramp that the spectra skip (settling).
SETTLE_PERIODS = 10


def history_columns(data: Data):
    """(kept rows, column axis, other axes) for the history figures of a dataset."""
    if data.hist is None:
        return None
    kept = data.frame[data.frame["instance"].isin(data.hist["instance"].unique())]
    varying = [g for g in data.grid_axes if kept[g].nunique() > 1]
    col_axis = "D" if "D" in varying else (varying[0] if varying else None)
    others = [g for g in varying if g != col_axis]
    return kept, col_axis, others


@dataclass
class _Columns:
    """The kept histories of one figure: (name, history) columns, spectra inputs, nominal Ω₂."""

    columns: list[tuple[str, pd.DataFrame]]
    spectra: list[tuple[str, pd.DataFrame, float]]
    nominal: list[float]


def _columns(data: Data, rows: pd.DataFrame, col_axis: str | None) -> _Columns:
    levels = sorted(rows[col_axis].unique()) if col_axis else [None]
    levels = spread(levels, MAX_HISTORY_COLUMNS)
    got = _Columns([], [], [])
    for lev in levels:
        cell = rows if lev is None else rows[rows[col_axis] == lev]
        inst = int(cell.sort_values("replicate")["instance"].iloc[0])
        h = data.hist[data.hist["instance"] == inst]
        name = _value_text(col_axis, lev, data.units) if lev is not None else f"instance {inst}"
        name += f" (instance {inst})" if lev is not None else ""
        got.columns.append((name, h))
        got.nominal.append(
            float(data.frame.loc[data.frame["instance"] == inst, "omega_gear"].iloc[0])
        )
        got.spectra.append((name.split(" (")[0], h, data.mesh_frequency(inst)))
    return got


def windows(
    data: Data, f_mesh: float, t_min: float, warm: int | None = None
) -> dict[str, tuple[float, float]]:
    """The statistics' time windows [s] that a history starting at ``t_min`` shows: start-up
    (t = 0 through the ramp and ``startup_periods`` mesh periods) and steady (after the
    warm-up: ``warm`` mesh periods where given, the instance's own ``settle_periods`` under
    adaptive settling); none where the history is the recorded window only."""
    periods = data.periods()
    if periods is None:
        return {}
    study_warm, rec, start = periods
    warm = study_warm if warm is None else warm
    if warm == 0 or t_min >= warm / f_mesh:
        return {}
    end = (warm + rec) / f_mesh
    out = {}
    if start > 0:
        out["start-up window"] = (0.0, min(data.ramp() + start / f_mesh, end))
    out["steady window"] = (warm / f_mesh, end)
    return out


def _figures(rep: Report, data: Data, cols: _Columns, stem: str, head: str, where: str) -> dict:
    """The time-history and spectrum figures of one combination."""
    ramp = data.ramp()
    on = f" — {where}" if where else ""
    t_min = float(cols.columns[0][1]["t"].min())
    fm = cols.spectra[0][2]
    shown_each = [
        windows(data, fm, t_min, data.settle_periods(int(h["instance"].iloc[0])))
        for _, h in cols.columns
    ]
    shown = max(shown_each, key=lambda w: w.get("steady window", (0.0, 0.0))[0])
    in_ramp = ramp > 0 and t_min < ramp
    zoom = None if in_ramp or shown else [ZOOM_PERIODS / f for _, _, f in cols.spectra]
    history = rep.draw(
        stem,
        dynamics.history_figure,
        cols.columns,
        ramp_time=ramp,
        nominal=cols.nominal if in_ramp else None,
        windows=shown_each,
        zoom=zoom,
        title=f"{head}: time histories{on} ({len(cols.columns)} kept histories of "
        f"{data.n} instances)",
    )
    # the spectra cover the steady window where the history shows it (the latest start of the
    # columns' windows), else the history from SETTLE_PERIODS after the ramp
    t0 = max(t_min, ramp + SETTLE_PERIODS / fm if ramp > 0 else t_min)
    if "steady window" in shown:
        t0 = shown["steady window"][0]
    spectrum = rep.draw(
        stem.replace("history", "spectrum", 1),
        dynamics.spectrum_figure,
        cols.spectra,
        t0=t0,
        title=f"{head}: amplitude spectra in mesh orders{on} (t ≥ {t0:.3f} s, Welch)",
    )
    return {
        "history": history,
        "spectrum": spectrum,
        "in_ramp": in_ramp,
        "zoom": ZOOM_PERIODS if zoom else None,
        "t0": t0,
        "windows": shown,
    }


def history_pairs(data: Data, facets: dict | None = None) -> int:
    """How many history / spectrum figure pairs :func:`history_sections` draws."""
    got = history_columns(data)
    if got is None:
        return 0
    kept, _, others = got
    return len(keep_combos(combos(kept, others), others, facets or {}))


def history_sections(
    rep: Report,
    data: Data,
    *,
    prefix: str = "",
    title: str | None = None,
    section: Section | None = None,
    facets: dict | None = None,
) -> list[str]:
    """Paper-like time-history and spectrum figures from the kept histories, one pair per
    combination of the other grid axes (all, or those ``facets`` selects), built and drawn
    by the report's drawing processes where it has them; returns stems."""
    sec = section or rep.section("Time histories and spectra")
    got = history_columns(data)
    if got is None:
        rep.add(sec, "histories.html", kept=False)
        return []
    kept, col_axis, others = got
    found = combos(kept, others)
    n_combos = len(found)
    found = keep_combos(found, others, facets or {})
    shown = []
    for combo in found:
        cols = _columns(data, kept[select(kept, others, combo)], col_axis)
        pairs = list(zip(others, combo, strict=True))
        where = ", ".join(_value_text(n, v, data.units) for n, v in pairs)
        suffix = "_".join(f"{n}-{file_value(v)}" for n, v in pairs)
        stem = f"{prefix}history" + (f"_{suffix}" if suffix else "")
        shown.append(_figures(rep, data, cols, stem, title or data.name, where))
    rep.add(
        sec,
        "histories.html",
        kept=True,
        n_combos=n_combos,
        n_shown=len(found),
        others=", ".join(others),
        shown=shown,
        ramp=data.ramp(),
        settle=SETTLE_PERIODS,
    )
    return [s["history"].stem for s in shown]
