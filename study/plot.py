"""``gearsweep plot``: one instance at a glance: its time histories, amplitude spectra in mesh
orders and Poincaré section (δ, dδ/dt once per mesh period), from a kept history of a dataset
(``gearsweep plot DATASET --instance N``) or from a fresh simulation (``gearsweep plot --set
KEY=VALUE ... --instance N``). Writes a PNG (and an SVG beside it) where the command runs."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from gearsweep.errors import InputError
from gearsweep.study import figures

#: Time-history rows: (column, label, unit, scale to the unit shown).
ROWS = (
    ("dte", "dynamic TE δ", "µm", 1e6),
    ("omega_gear", "gear angular velocity", "rad/s", 1.0),
    ("mesh_force", "mesh force F_m", "N", 1.0),
    ("torque_gear", "driven-gear torque", "N m", 1.0),
)


@dataclass
class Instance:
    """What the figure needs of one instance."""

    name: str  # title
    history: pd.DataFrame  # the HISTORY channels
    mesh_frequency: float  # [Hz]
    strobe: np.ndarray  # [K, 2] Poincaré points (δ [m], dδ/dt [m/s])
    regime: str
    ramp_time: float  # [s]


def _strobe_from_history(h: pd.DataFrame, f_mesh: float) -> np.ndarray:
    """(δ, dδ/dt) once per mesh period from a kept history (dδ/dt by central differences)."""
    t = h["t"].to_numpy(dtype=float)
    d = h["dte"].to_numpy(dtype=float)
    if len(t) < 3:
        return np.zeros((0, 2))
    v = np.gradient(d, t)
    per = max(int(round(1.0 / (f_mesh * float(np.median(np.diff(t)))))), 1)
    return np.column_stack([d[::per], v[::per]])


def from_dataset(path: str, instance: int) -> Instance:
    """A kept instance of a dataset (one line naming the kept ids when it is not kept)."""
    from gearsweep.study.report.data import load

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
        _strobe_from_history(h, fm),
        str(row["regime"]),
        data.ramp(),
    )


def from_simulation(settings: dict[str, str], instance: int, device: str) -> Instance:
    """A fresh simulation of one instance with ``settings`` (``--set`` pairs)."""
    from gearsweep.kernels.outputs import HISTORY_CHANNELS
    from gearsweep.study import engine, keys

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


#: Mesh periods of the time histories shown (the last ones of the record; the spectra use all).
SHOWN_PERIODS = 10


def instance_figure(inst: Instance, periods: float = SHOWN_PERIODS):
    """Time histories of the last ``periods`` mesh periods (left), amplitude spectra in mesh
    orders of the whole record and the Poincaré section (right) of one instance."""
    pyplot = figures.plt()
    fig = pyplot.figure(figsize=(12.0, 8.0), layout="constrained")
    left, right = fig.subfigures(1, 2, width_ratios=[1.5, 1.0])
    axes = left.subplots(len(ROWS), 1, sharex=True)
    t = inst.history["t"].to_numpy()
    win = t >= t.max() - periods / inst.mesh_frequency
    for ax, (col, lab, unit, scale) in zip(axes, ROWS, strict=True):
        y = inst.history[col].to_numpy()[win] * scale
        ax.plot(t[win], y, lw=0.7, color="C0", rasterized=True)
        if col == "dte":
            b = inst.history["backlash"].to_numpy()[win] * 1e6
            ax.plot(t[win], b, lw=0.6, color="0.5", ls="--", label="± b_m: flank contact beyond")
            ax.plot(t[win], -b, lw=0.6, color="0.5", ls="--")
            ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 1.0), frameon=False)
        if inst.ramp_time > 0 and t[win].min() < inst.ramp_time:
            ax.axvline(inst.ramp_time, color="0.5", lw=0.6, ls=":")
        ax.set_ylabel(f"{lab}\n[{unit}]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel(f"time t [s] (the last {periods:g} mesh periods of the record)", fontsize=8)
    sp, po = right.subplots(2, 1)
    t0 = inst.ramp_time + 10.0 / inst.mesh_frequency if inst.ramp_time > 0 else float(t.min())
    for col, lab, colour in (
        ("mesh_force", "mesh force [N]", "C0"),
        ("alpha_gear", "gear angular acceleration [rad/s²]", "C3"),
    ):
        order, amp = figures.amplitude_spectrum(
            t, inst.history[col].to_numpy(), inst.mesh_frequency, t0
        )
        keep = (order > 0) & (order <= 20)
        sp.semilogy(order[keep], amp[keep], lw=0.8, color=colour, label=lab)
    sp.set_xlabel("frequency / mesh frequency (mesh order)", fontsize=8)
    sp.set_ylabel("RMS amplitude", fontsize=8)
    sp.legend(fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 1.0), frameon=False)
    sp.grid(alpha=0.3, which="both")
    sp.tick_params(labelsize=7)
    pts = inst.strobe[np.isfinite(inst.strobe).all(axis=1)] if len(inst.strobe) else inst.strobe
    po.scatter(
        pts[:, 0] * 1e6, pts[:, 1] * 1e3, s=8, color=figures.REGIME_COLOURS.get(inst.regime, "k")
    )
    po.set_xlabel("δ [µm] (once per mesh period)", fontsize=8)
    po.set_ylabel("dδ/dt [mm/s]", fontsize=8)
    po.set_title(f"Poincaré section: {len(pts)} points, regime {inst.regime}", fontsize=9)
    po.grid(alpha=0.3)
    po.tick_params(labelsize=7)
    figures.suptitle(fig, inst.name)
    return fig


def main(args: argparse.Namespace) -> int:
    """The ``gearsweep plot`` subcommand; prints the PNG's path."""
    from gearsweep.study.cli import _parse_sets

    if args.dataset and args.set:
        raise InputError("plot: give a DATASET or --set KEY=VALUE settings, not both")
    if args.dataset:
        inst = from_dataset(args.dataset, args.instance)
        stem = f"plot_{Path(args.dataset).resolve().name}_instance-{args.instance}"
    else:
        inst = from_simulation(_parse_sets(args.set), args.instance, args.device)
        stem = f"plot_simulate_instance-{args.instance}"
    out = Path(args.output) if args.output else Path(f"{stem}.png")
    if out.suffix.lower() != ".png":
        raise InputError(f"--output '{out}': give a .png file (an .svg is written beside it)")
    paths = figures.save(instance_figure(inst), out.parent, out.stem)
    print(paths[0])
    return 0
