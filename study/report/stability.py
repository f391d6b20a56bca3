"""Section 1: stability maps over one or two swept axes: P(irregular) and the regime
probabilities with Wilson intervals (the unsettled and diverged counts beside them), the
severity maps (dynamic factor, force std, back-flank share, impact rate, DTE peak-to-peak)
and chosen statistics as medians with bootstrap intervals; the statistics are
:mod:`gearsweep.study.analysis.maps`."""

from __future__ import annotations

import pandas as pd

from gearsweep.study.analysis import converge, maps
from gearsweep.study.dataset.read import Data
from gearsweep.study.figures import maps as figures_maps
from gearsweep.study.report.common import value_text
from gearsweep.study.report.render import Report, table


def regime_counts(data: Data) -> pd.DataFrame:
    """Instances and fraction per (regime, impact class), most frequent first."""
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


def _per_cell_n(data: Data) -> str:
    """ ", n = a .. b per cell" where the cells hold different counts (a refined dataset)."""
    n = data.frame.groupby("cell").size()
    return f", n = {n.min()} .. {n.max()} per cell" if len(n) and n.min() != n.max() else ""


def _probability_figures(rep: Report, data: Data, spec, axes: list[str]) -> dict:
    tag = "_".join(axes)
    labels = maps.regime_labels(data.frame)
    probs = maps.probability_map(data.frame, spec, labels)
    csv = rep.csv(probs, f"map_regimes_{tag}")
    pooled = f" (pooled over {', '.join(spec.pooled)})" if spec.pooled else ""
    drawn_pooled = [r for r in data.drawn_axes if r not in axes]
    note = (
        f"drawn parameters pooled in each cell: {', '.join(drawn_pooled)}" if drawn_pooled else ""
    )
    over = f"{' × '.join(axes)}{pooled}"
    fig = figures_maps.probability_figure(
        probs[probs["label"] == "irregular"],
        spec,
        ["irregular"],
        units=data.units,
        title=f"{data.name}: P(irregular) over {over} — {data.n} instances{_per_cell_n(data)}",
        note="irregular = chaotic, or aperiodic with double-sided impacts (DSI)"
        + (f"; {note}" if note else ""),
    )
    irregular = rep.figure(fig, f"map_irregular_{tag}")
    fig = figures_maps.dominant_figure(
        probs,
        spec,
        labels,
        units=data.units,
        title=f"{data.name}: most frequent regime over {over} — {data.n} instances",
        note=note,
    )
    regimes = rep.figure(fig, f"map_regimes_{tag}")
    return {
        "irregular": irregular,
        "regimes": regimes,
        "regimes_csv": csv,
        "over": over,
        "note": note,
        "n_unsettled": int(maps.unsettled(data.frame).sum()),
        "n_diverged": int(maps.diverged(data.frame).sum()),
    }


def _severity_figures(rep: Report, data: Data, spec, axes, over, note, seed, n_boot) -> dict:
    """The severity maps (``maps.SEVERITY``) as one figure and one long CSV table."""
    tag = "_".join(axes)
    table = maps.severity_maps(
        data.frame,
        spec,
        load=_number(data.setting("load")),
        te_amplitude=_number(data.setting("te_amplitude")),
        n_boot=n_boot,
        seed=seed,
    )
    csv = rep.csv(table, f"map_severity_{tag}")
    fig = figures_maps.severity_figure(
        table,
        spec,
        maps.SEVERITY,
        units=data.units,
        title=f"{data.name}: how harsh — medians over {over}, {data.n} instances",
        note=note,
    )
    return {
        "figure": rep.figure(fig, f"map_severity_{tag}"),
        "csv": csv,
        "quantities": [
            {"name": q.name, "unit": q.unit, "meaning": q.meaning} for q in maps.SEVERITY
        ],
    }


def _number(value) -> float | None:
    """A fixed setting as a float (None where it is not a number)."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def _median_figures(rep, data: Data, spec, axes, stats, over, seed, n_boot) -> list[dict]:
    tag = "_".join(axes)
    out = []
    for stat in stats:
        mt = maps.median_map(data.frame, spec, stat, n_boot=n_boot, seed=seed)
        csv = rep.csv(mt, f"map_{stat}_{tag}")
        fig = figures_maps.median_figure(
            mt,
            spec,
            stat,
            data.units.get(stat, ""),
            units=data.units,
            title=f"{data.name}: median {stat} over {over} — {data.n} instances",
        )
        out.append({"stat": stat, "figure": rep.figure(fig, f"map_{stat}_{tag}"), "csv": csv})
    return out


#: False-positive rate of the chaos threshold above which the report warns (docs/study.md).
FLOOR_WARN_RATE = 0.01


def chaos_floor(frame: pd.DataFrame) -> dict | None:
    """The chaos threshold against this dataset's LLE noise floor (the exponents of its orbits
    with a Poincare period, :func:`gearsweep.study.analysis.converge.lle_floor`), with
    ``warn`` where the false-positive rate's interval lies above :data:`FLOOR_WARN_RATE`;
    None where no periodic orbit has an exponent (``lyapunov = off``)."""
    if "lle_per_period" not in frame or "regime" not in frame:  # a frame without them
        return None
    floor = converge.lle_floor(frame)
    if floor["n"] == 0:
        return None
    return {**floor, "warn": floor["fpr_low"] > FLOOR_WARN_RATE}


def map_section(
    rep: Report, data: Data, axes: list[str], stats: list[str], seed: int, n_boot: int
) -> str | None:
    """The stability-map section; returns the stem of the P(irregular) map (None: no
    axes)."""
    sec = rep.section("Stability maps")
    context = {
        "definition": maps.IRREGULAR_DEFINITION,
        "definitions": [
            maps.REGULAR_DEFINITION,
            maps.UNSETTLED_DEFINITION,
            maps.DIVERGED_DEFINITION,
            maps.UNSTABLE_DEFINITION,
        ],
        "dynamic_factor": maps.DYNAMIC_FACTOR_DEFINITION,
        "classes": table(maps.class_counts(data.frame)),
        "lyapunov": str(data.model.get("lyapunov")),
        "floor": chaos_floor(data.frame),
        "counts": table(regime_counts(data)),
        "maps": None,
        "severity": None,
        "medians": [],
        "n_boot": n_boot,
    }
    if not axes:
        rep.add(sec, "maps.html", **context)
        return None
    spec = maps.map_spec(
        data.frame,
        axes,
        grid_axes=data.grid_axes,
        drawn_axes=data.drawn_axes,
        units=data.units,
        facet_format=lambda n, v: value_text(n, v, data.units),
    )
    context["maps"] = _probability_figures(rep, data, spec, axes)
    over = context["maps"]["over"]
    context["severity"] = _severity_figures(
        rep, data, spec, axes, over, context["maps"]["note"], seed, n_boot
    )
    context["medians"] = _median_figures(rep, data, spec, axes, stats, over, seed, n_boot)
    rep.add(sec, "maps.html", **context)
    return context["maps"]["irregular"].stem
