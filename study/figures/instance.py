"""One instance at a glance: time histories, spectra in mesh orders and its Poincaré section."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from gearsweep.study.figures import dynamics, maps, style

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


def strobe_from_history(h: pd.DataFrame, f_mesh: float) -> np.ndarray:
    """(δ [m], dδ/dt [m/s]) once per mesh period (``f_mesh`` [Hz]) from a kept history
    (dδ/dt by central differences)."""
    t = h["t"].to_numpy(dtype=float)
    d = h["dte"].to_numpy(dtype=float)
    if len(t) < 3:
        return np.zeros((0, 2))
    v = np.gradient(d, t)
    per = max(int(round(1.0 / (f_mesh * float(np.median(np.diff(t)))))), 1)
    return np.column_stack([d[::per], v[::per]])


#: Spectrum rows: (column, label, unit, colour), one panel each (their units differ).
SPECTRA = (
    ("mesh_force", "mesh force", "N", "C0"),
    ("alpha_gear", "gear angular acc.", "rad/s²", "C3"),
)

#: Mesh periods of the time histories shown (the last ones of the record; the spectra use all).
SHOWN_PERIODS = 10


def instance_figure(inst: Instance, periods: float = SHOWN_PERIODS):
    """Time histories of the last ``periods`` mesh periods (left), amplitude spectra in mesh
    orders of the whole record and the Poincaré section (right) of one instance."""
    pyplot = style.plt()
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
    spectra = right.subplots(3, 1, height_ratios=[1.0, 1.0, 1.5])
    sp_axes, po = spectra[:2], spectra[2]
    t0 = inst.ramp_time + 10.0 / inst.mesh_frequency if inst.ramp_time > 0 else float(t.min())
    for sp, (col, lab, unit, colour) in zip(sp_axes, SPECTRA, strict=True):
        order, amp = dynamics.amplitude_spectrum(
            t, inst.history[col].to_numpy(), inst.mesh_frequency, t0
        )
        keep = (order > 0) & (order <= 20)
        sp.semilogy(order[keep], amp[keep], lw=0.8, color=colour)
        limits = dynamics.spectrum_limits([amp[keep]])
        if limits is not None:  # at most the top decades, not the numerical noise floor
            sp.set_ylim(*limits)
        sp.set_ylabel(f"{lab}\nRMS [{unit}]", fontsize=8)
        sp.grid(alpha=0.3, which="both")
        sp.tick_params(labelsize=7)
    sp_axes[0].set_title("amplitude spectra of the record", fontsize=9)
    sp_axes[-1].set_xlabel("frequency / mesh frequency (mesh order)", fontsize=8)
    pts = inst.strobe[np.isfinite(inst.strobe).all(axis=1)] if len(inst.strobe) else inst.strobe
    po.scatter(
        pts[:, 0] * 1e6, pts[:, 1] * 1e3, s=8, color=maps.REGIME_COLOURS.get(inst.regime, "k")
    )
    po.set_xlabel("δ [µm] (once per mesh period)", fontsize=8)
    po.set_ylabel("dδ/dt [mm/s]", fontsize=8)
    po.set_title(f"Poincaré section: {len(pts)} points, regime {inst.regime}", fontsize=9)
    po.grid(alpha=0.3)
    po.tick_params(labelsize=7)
    style.suptitle(fig, inst.name)
    return fig
