"""``gearsweep continuation FILE.toml``: a continuation sweep (up and down chains over one
parameter, :mod:`gearsweep.study.continuation`) from a small TOML file::

    name = "continuation_speed"
    replicates = 4                  # chains per grid cell (random W-M phases differ)
    [model]                         # fixed model keys, as in a study
    [grid]                          # optional: settings crossed, each its own chain
    load = [0.0, 150.0]
    [continuation]
    axis = "speed_rph"
    values = [12000, 18000, 24000]  # increasing; up runs them in order, down reversed
    direction = "both"              # up, down or both

Writes ``continuation.csv`` (every step), ``hysteresis.csv`` (per grid cell and axis value:
both branches and whether they differ) and ``bifurcation_continuation.png`` (Poincaré points of
both branches against the axis, hysteresis ranges shaded) to ``-o/--output`` (default
``reports/<name>/`` under the current directory).
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd

from gearsweep.errors import StudyError
from gearsweep.study import console, continuation
from gearsweep.study.analysis_cmds import _out_dir, _print

TABLES = {"name", "description", "replicates", "model", "grid", "continuation"}
CONTINUATION_KEYS = {"axis", "values", "direction"}


def load(path: str) -> dict:
    """The parsed file, refused in one line (naming the file and the key) where it is bad."""
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise StudyError(f"continuation file '{path}' does not exist") from None
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise StudyError(f"continuation file '{path}' cannot be read: {err}") from None
    unknown = sorted(set(data) - TABLES)
    if unknown:
        raise StudyError(
            f"{path}: unknown entry {unknown[0]!r}: allowed {', '.join(sorted(TABLES))}"
        )
    cont = data.get("continuation")
    if not isinstance(cont, dict) or not {"axis", "values"} <= set(cont):
        raise StudyError(f"{path}: [continuation] needs axis and values")
    extra = sorted(set(cont) - CONTINUATION_KEYS)
    if extra:
        raise StudyError(f"{path}: [continuation] {extra[0]}: allowed axis, values, direction")
    reps = data.get("replicates", 1)
    if isinstance(reps, bool) or not isinstance(reps, int) or not 1 <= reps <= 4096:
        raise StudyError(f"{path}: replicates = {reps!r}: allowed an integer 1..4096")
    grid = data.get("grid", {})
    if not all(isinstance(v, list) and v for v in grid.values()):
        raise StudyError(f"{path}: [grid]: every entry must be a non-empty list")
    return data


def figure(table: pd.DataFrame, summary: pd.DataFrame, axis: str, path: Path, title: str):
    """Poincaré delta points of both branches against the axis, one panel per grid cell, the
    ranges where the branches differ shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fixed = continuation.grid_columns(table, axis)
    groups = list(table.groupby(fixed, sort=False)) if fixed else [((), table)]
    fig, axes = plt.subplots(
        len(groups), 1, figsize=(7.5, 2.6 * len(groups) + 0.6), squeeze=False, sharex=True
    )
    for ax, (key, part) in zip(axes[:, 0], groups, strict=True):
        key = key if isinstance(key, tuple) else (key,)
        sel = np.logical_and.reduce(
            [summary[c].to_numpy() == v for c, v in zip(fixed, key, strict=True)]
            or [np.ones(len(summary), bool)]
        )
        half = 0.5 * float(np.diff(np.unique(table[axis])).min())
        for lo, hi in continuation.ranges(summary[sel], axis):
            ax.axvspan(lo - half, hi + half, color="0.88", zorder=0)
        for branch, colour, dx in (("up", "tab:blue", -0.004), ("down", "tab:red", 0.004)):
            rows = part[part["branch"] == branch]
            span = float(np.ptp(table[axis])) or 1.0
            for value, pts in zip(rows[axis], rows["poincare_dte"], strict=True):
                pts = np.asarray(pts, dtype=float)[-16:] * 1e6
                ax.plot(np.full(len(pts), value + dx * span), pts, ".", ms=2.5, color=colour)
            ax.plot([], [], ".", color=colour, label=f"{branch} sweep")
        ax.set_ylabel("Poincaré δ [µm]")
        label = ", ".join(f"{c} = {v:g}" for c, v in zip(fixed, key, strict=True))
        ax.set_title(label or "", fontsize=9, loc="left")
    axes[0, 0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    axes[-1, 0].set_xlabel(axis)
    fig.suptitle(f"{title}: up and down continuation (shaded: branches differ)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def main(args: argparse.Namespace) -> int:
    """``gearsweep continuation FILE.toml``."""
    data = load(args.file)
    cont = data["continuation"]
    axis = cont["axis"]
    name = str(data.get("name", Path(args.file).stem))
    table = continuation.run_chain(
        data.get("model", {}),
        axis,
        cont["values"],
        grid=data.get("grid", {}),
        direction=cont.get("direction", "both"),
        replicates=int(data.get("replicates", 1)),
    )
    out = _out_dir(args.out, name)
    table.drop(columns="poincare_dte").to_csv(out / "continuation.csv", index=False)
    summary = (
        continuation.hysteresis(table, axis) if cont.get("direction", "both") == "both" else None
    )
    if summary is not None:
        summary.to_csv(out / "hysteresis.csv", index=False)
        figure(table, summary, axis, out / "bifurcation_continuation.png", name)
        _print(summary, args)
    console.note(
        f"wrote {out}/continuation.csv"
        + (", hysteresis.csv and the figure" if summary is not None else "")
    )
    return 0


def add_parser(sub) -> None:
    """Register ``continuation`` on the CLI's subparsers."""
    co = sub.add_parser(
        "continuation",
        help="up and down continuation sweep over one parameter (hysteresis)",
        description="Each step starts from the final state of the step before; every grid "
        "cell and replicate chained in parallel (docs/analysis.md).",
    )
    co.add_argument("file", metavar="FILE.toml")
    co.add_argument("--json", action="store_true", help="print the hysteresis table as JSON")
    co.add_argument("-o", "--output", dest="out", metavar="DIR", help="default reports/<name>")
    co.set_defaults(func=main)
