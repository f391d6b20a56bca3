"""The analysis commands of the overnight-sweep workflow: ``gearsweep sensitivity``,
``gearsweep compare`` and ``gearsweep export`` (a table on stdout or strict JSON with
``--json``; CSV and figures under ``-o/--output``, by default ``reports/<dataset>-sensitivity/`` and
``reports/<A>-vs-<B>/`` under the current directory)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from gearsweep.errors import InputError
from gearsweep.study import console


def _split(text: str | None, default: list[str]) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()] if text else default


def _print(frame: pd.DataFrame, args: argparse.Namespace, out=None) -> None:
    out = out or sys.stdout
    if args.json:
        out.write(console.dumps(frame.to_dict(orient="records"), indent=1) + "\n")
    else:
        out.write(frame.to_string(index=False, float_format=lambda v: f"{v:.4g}") + "\n")


def _out_dir(arg: str | None, default: str) -> Path:
    path = Path(arg) if arg else Path("reports") / default
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f"--output {path}: cannot create the folder ({err.strerror})") from None
    return path


# --- sensitivity -------------------------------------------------------------------------------


def sensitivity_main(args: argparse.Namespace) -> int:
    """``gearsweep sensitivity DATASET``."""
    from gearsweep.study import sensitivity
    from gearsweep.study.report.data import load

    if args.resamples < 10 or args.resamples > 100_000:
        raise InputError(f"--resamples {args.resamples}: allowed 10 <= N <= 100000")
    data = load(args.dataset)
    method = data.study.get("sampling", {}).get("method", "random")
    table = sensitivity.analyze(
        data.frame,
        grid=data.grid_axes,
        drawn=data.drawn_axes,
        method=method,
        replicates=int(data.study["replicates"]),
        of=_split(args.of, ["unstable"]),
        resamples=args.resamples,
        seed=args.seed,
    )
    out = _out_dir(args.out, f"{Path(args.dataset).resolve().name}-sensitivity")
    table.to_csv(out / "sensitivity.csv", index=False)
    sensitivity_figure(table, out / "sensitivity.png", title=data.name)
    _print(table, args)
    console.note(f"wrote {out / 'sensitivity.csv'} and {out / 'sensitivity.png'}")
    return 0


def sensitivity_figure(table: pd.DataFrame, path: Path, *, title: str) -> None:
    """Point-range chart of the main indices per output and parameter with their 95 %
    intervals (Sobol: S1 and ST; PAWN: the excess over the dummy input), averaged over cells
    for per-cell indices; an output without variation is said so in its panel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = table[table["index"].isin(["S1", "ST", "pawn_excess"])]
    cols = ["value", "low", "high", "n"]
    agg = shown.groupby(["output", "index", "parameter"], sort=False)[cols].mean().reset_index()
    outputs = list(dict.fromkeys(agg["output"]))
    n_cells = table["cell"].nunique()
    fig, axes = plt.subplots(
        len(outputs), 1, figsize=(7.5, 1.0 + 1.5 * len(outputs)), squeeze=False, sharex=True
    )
    for k, (ax, name) in enumerate(zip(axes[:, 0], outputs, strict=True)):
        part = agg[agg["output"] == name]
        params = list(dict.fromkeys(part["parameter"]))
        indices = list(dict.fromkeys(part["index"]))
        constant = bool((part[["value", "low", "high"]] == 0).all(axis=None))
        for j, index in enumerate(indices):
            rows = part[part["index"] == index].set_index("parameter").loc[params]
            y = np.arange(len(params)) + (j - (len(indices) - 1) / 2) * 0.25
            err = np.abs(np.stack([rows["value"] - rows["low"], rows["high"] - rows["value"]]))
            ax.errorbar(rows["value"], y, xerr=err, fmt="o", ms=4, capsize=3, label=index)
        ax.set_yticks(np.arange(len(params)), params)
        ax.set_ylim(-0.6, len(params) - 0.4)
        ax.axvline(0.0, color="k", lw=0.6)
        note = "  (no variation in this output: every index is 0)" if constant else ""
        ax.set_title(f"{name}{note}", fontsize=9, loc="left")
        if k == 0:
            ax.legend(fontsize=8, loc="lower left", bbox_to_anchor=(1.01, 0.0), frameon=False)
    sobol = "ST" in set(agg["index"])
    method = "Sobol indices (Saltelli design)" if sobol else "PAWN excess over a dummy input"
    scope = (
        f"mean over {n_cells} cells" if n_cells > 1 else "one cell" if sobol else "all instances"
    )
    axes[-1, 0].set_xlabel("index with 95 % bootstrap interval")
    fig.suptitle(f"{title}: {method}, n = {int(agg['n'].max())} ({scope})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


# --- compare -------------------------------------------------------------------------------------


def compare_main(args: argparse.Namespace) -> int:
    """``gearsweep compare A B``."""
    from gearsweep.study import compare
    from gearsweep.study.report.data import load

    a, b = load(args.a), load(args.b)
    axes = [ax for ax in a.grid_axes if ax in b.grid_axes]
    if not axes:
        raise InputError(
            f"'{args.a}' (grid {', '.join(a.grid_axes) or 'none'}) and '{args.b}' (grid "
            f"{', '.join(b.grid_axes) or 'none'}) have no grid axis in common: nothing to match"
        )
    table = compare.compare(a.frame, b.frame, axes, of=_split(args.of, []), seed=args.seed)
    name = f"{Path(args.a).resolve().name}-vs-{Path(args.b).resolve().name}"
    out = _out_dir(args.out, name)
    table.to_csv(out / "compare.csv", index=False)
    compare_figure(table, axes, out / "compare_unstable.png", title=f"{b.name} - {a.name}")
    _print(table, args)
    n_sig = int(table["dp_excludes_0"].sum())
    console.note(
        f"{len(table)} shared cells, {n_sig} with a difference in P(unstable) whose 95 % "
        f"interval excludes 0; wrote {out / 'compare.csv'}"
    )
    return 0


def compare_figure(table: pd.DataFrame, axes: list[str], path: Path, *, title: str) -> None:
    """Heat map of the difference in P(unstable) per shared cell (a star where its interval
    excludes 0)."""

    def text(row) -> str:
        return f"{row['dp']:+.2f}" + ("*" if row["dp_excludes_0"] else "")

    cell_map(
        table,
        axes,
        "dp",
        path,
        text=text,
        title=title,
        label="ΔP(unstable), * : 95 % interval excludes 0",
        cmap="RdBu_r",
        limits=(-1.0, 1.0),
    )


def cell_map(
    table: pd.DataFrame,
    axes: list[str],
    column: str,
    path: Path | None,
    *,
    text,
    title: str,
    label: str,
    cmap: str,
    limits: tuple[float, float],
) -> None:
    """Heat map of ``column`` per grid cell over the first two ``axes`` (further axes as
    panels), each cell annotated with ``text(row)``; saved to ``path``, or returned as a
    matplotlib figure where ``path`` is None."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = axes[0]
    y = axes[1] if len(axes) > 1 else None
    rest = axes[2:]
    groups = list(table.groupby(rest, sort=False)) if rest else [((), table)]
    fig, panels = plt.subplots(
        1, len(groups), figsize=(4.2 * len(groups) + 1.2, 3.6), squeeze=False
    )
    xs = list(dict.fromkeys(table[x]))
    ys = list(dict.fromkeys(table[y])) if y else [0]
    image = None
    colours = plt.get_cmap(cmap)
    for ax, (key, part) in zip(panels[0], groups, strict=True):
        grid = np.full((len(ys), len(xs)), np.nan)
        for _, row in part.iterrows():
            i, j = (ys.index(row[y]) if y else 0), xs.index(row[x])
            grid[i, j] = row[column]
            r, g, b, _ = colours((row[column] - limits[0]) / (limits[1] - limits[0]))
            ink = "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "white"
            ax.text(j, i, text(row), ha="center", va="center", fontsize=7, color=ink)
        image = ax.imshow(
            grid, cmap=cmap, vmin=limits[0], vmax=limits[1], origin="lower", aspect="auto"
        )
        ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs], fontsize=7)
        ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys] if y else [""], fontsize=7)
        ax.set_xlabel(x)
        if y:
            ax.set_ylabel(y)
        if rest:
            key = key if isinstance(key, tuple) else (key,)
            ax.set_title(", ".join(f"{n} = {v:g}" for n, v in zip(rest, key, strict=True)))
    fig.colorbar(image, ax=panels[0].tolist(), label=label)
    fig.suptitle(title, fontsize=10)
    return save_or_return(fig, path)


def save_or_return(fig, path: Path | None):
    """Save ``fig`` as ``path`` (PNG, 120 dpi) and close it; or return it where ``path`` is
    None (the report saves it)."""
    if path is None:
        return fig
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return None


# --- export ---------------------------------------------------------------------------------------


def export_main(args: argparse.Namespace) -> int:
    """``gearsweep export DATASET --netcdf FILE``."""
    from gearsweep.study import labelled

    out = Path(args.netcdf)
    if not out.parent.is_dir():
        raise InputError(f"--netcdf {out}: the folder {out.parent} does not exist")
    labelled.export_netcdf(args.dataset, out)
    console.note(f"wrote {out}")
    return 0


def add_parsers(sub) -> None:
    """Register ``sensitivity``, ``compare`` and ``export`` on the CLI's subparsers."""
    se = sub.add_parser(
        "sensitivity",
        help="sensitivity indices of P(unstable) and statistics to every varied parameter",
        description="Sobol S1/ST (studies with [sampling] method = 'saltelli', per grid cell) "
        "or given-data PAWN indices with their excess over a dummy input (any other study), "
        "with 95 % bootstrap intervals (docs/study.md).",
    )
    se.add_argument("dataset", metavar="DATASET")
    se.add_argument("--of", metavar="NAME,...", help="outputs: 'unstable' and/or statistic columns")
    se.add_argument("--resamples", type=int, default=200, metavar="N", help="bootstrap (200)")
    se.add_argument("--seed", type=int, default=0, help="bootstrap seed (0)")
    se.add_argument("--json", action="store_true", help="print the table as strict JSON")
    se.add_argument(
        "-o",
        "--output",
        dest="out",
        metavar="DIR",
        help="CSV and figure (reports/<dataset>-sensitivity)",
    )
    se.add_argument("--out", dest="out", help=argparse.SUPPRESS)  # old spelling
    se.set_defaults(func=sensitivity_main)
    co = sub.add_parser(
        "compare",
        help="difference of two datasets per shared grid cell",
        description="P(unstable) of B minus A per shared cell with Newcombe's hybrid score "
        "interval; medians of --of statistics with bootstrap intervals.",
    )
    co.add_argument("a", metavar="A")
    co.add_argument("b", metavar="B")
    co.add_argument("--of", metavar="STAT,...", help="statistics whose medians are compared")
    co.add_argument("--seed", type=int, default=0, help="bootstrap seed (0)")
    co.add_argument("--json", action="store_true", help="print the table as strict JSON")
    co.add_argument(
        "-o", "--output", dest="out", metavar="DIR", help="CSV and figure (reports/<A>-vs-<B>)"
    )
    co.add_argument("--out", dest="out", help=argparse.SUPPRESS)  # old spelling
    co.set_defaults(func=compare_main)
    ex = sub.add_parser(
        "export",
        help="the dataset as a labelled netCDF file (xarray)",
        description="Grid axes and replicate as dimensions, statistics and drawn parameters "
        "as variables with units (gearsweep.open_dataset).",
    )
    ex.add_argument("dataset", metavar="DATASET")
    ex.add_argument("--netcdf", metavar="FILE.nc", required=True, help="output file")
    ex.set_defaults(func=export_main)
    from gearsweep.study import basins_cmd, continuation_cmd

    basins_cmd.add_parser(sub)
    continuation_cmd.add_parser(sub)
