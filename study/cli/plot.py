"""``gearsweep plot``: one instance, from a kept history of a dataset or a fresh simulation."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from gearsweep.errors import InputError
from gearsweep.study.cli.common import parse_sets

if TYPE_CHECKING:  # the figure modules pull in matplotlib: imported when a plot is drawn
    from gearsweep.study.figures.instance import Instance


def from_dataset(path: str, instance: int) -> Instance:
    """A kept instance of a dataset (one line naming the kept ids when it is not kept)."""
    from gearsweep.study.dataset.read import load
    from gearsweep.study.figures.instance import Instance, strobe_from_history

    data = load(path)
    if instance not in set(data.frame["instance"]):
        raise InputError(
            f"--instance {instance}: not in dataset '{data.root}': allowed 0 .. "
            f"{int(data.frame['instance'].max())} (instances done so far)"
        )
    kept = sorted(data.hist["instance"].unique()) if data.hist is not None else []
    if instance not in kept:
        shown = ", ".join(str(int(k)) for k in kept[:8]) + (", ..." if len(kept) > 8 else "")
        raise InputError(
            f"--instance {instance}: dataset '{data.root}' keeps no history of it: allowed "
            f"{shown or 'none (the study keeps no [histories])'}; or plot a fresh simulation "
            "with `gearsweep plot --set KEY=VALUE --instance N`"
        )
    row = data.frame.loc[data.frame["instance"] == instance].iloc[0]
    h = data.hist[data.hist["instance"] == instance].reset_index(drop=True)
    fm = float(row["mesh_frequency"])
    cell = ", ".join(f"{g} = {row[g]:g}" for g in data.grid_axes if not isinstance(row[g], str))
    return Instance(
        f"{data.name}: instance {instance}" + (f" ({cell})" if cell else ""),
        h,
        fm,
        strobe_from_history(h, fm),
        str(row["regime"]),
        data.ramp(),
    )


def from_simulation(settings: dict[str, str], instance: int, device: str) -> Instance:
    """A fresh simulation of one instance with ``settings`` (``--set`` pairs)."""
    import numpy as np
    import pandas as pd

    from gearsweep.kernels.outputs import HISTORY_CHANNELS
    from gearsweep.study.config import keys
    from gearsweep.study.figures.instance import Instance
    from gearsweep.study.run import engine

    cols = keys.resolve(settings, 1)
    result = engine.run_ensemble(cols, [instance], device=device, history_ids=[instance])
    h = pd.DataFrame({c: result.histories[instance][c] for c in HISTORY_CHANNELS})
    shown = ", ".join(f"{k} = {v}" for k, v in settings.items())
    return Instance(
        f"simulate instance {instance}" + (f" ({shown})" if shown else ""),
        h,
        float(result.derived["mesh_frequency"][0]),
        np.asarray(result.strobes[0], dtype=float),
        str(result.stats["regime"][0]),
        float(cols["ramp_time"][0]),
    )


def run(args: argparse.Namespace) -> int:
    """``gearsweep plot``; prints the PNG's path."""
    from gearsweep.study.figures import style
    from gearsweep.study.figures.instance import instance_figure

    if args.dataset and args.set:
        raise InputError("plot: give a DATASET or --set KEY=VALUE settings, not both")
    if args.dataset:
        inst = from_dataset(args.dataset, args.instance)
        stem = f"plot_{Path(args.dataset).resolve().name}_instance-{args.instance}"
    else:
        inst = from_simulation(parse_sets(args.set), args.instance, args.device)
        stem = f"plot_simulate_instance-{args.instance}"
    out = Path(args.output) if args.output else Path(f"{stem}.png")
    if out.suffix.lower() != ".png":
        raise InputError(f"--output '{out}': give a .png file (an .svg is written beside it)")
    paths = style.save(instance_figure(inst), out.parent, out.stem)
    print(paths[0])
    return 0


def add_parser(sub) -> None:
    """Register ``gearsweep plot``."""
    pl = sub.add_parser(
        "plot",
        help="time histories, spectra and Poincaré section of one instance",
        description="One instance at a glance: a kept history of DATASET (--instance N), or a "
        "fresh simulation with --set KEY=VALUE. Writes plot_<dataset>_instance-N.png (and .svg) "
        "in the current directory unless --output.",
    )
    pl.add_argument("dataset", nargs="?", metavar="DATASET", help="dataset directory")
    pl.add_argument("--instance", type=int, default=0, help="instance id (default 0)")
    pl.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="simulate instead"
    )
    pl.add_argument("-o", "--output", metavar="FILE.png", help="the PNG (an SVG beside it)")
    pl.add_argument("--device", default="cpu", help="Warp device of --set: cpu or cuda:0")
    pl.set_defaults(func=run)
