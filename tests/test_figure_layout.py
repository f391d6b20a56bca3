"""Figures that fit (issue 25): the report's map figures of 1-, 2- and 3-axis studies keep
every text inside the figure and their titles, labels, footnotes and legends apart; so do
the instance, compare and basin figures. The check itself fails on a clipped figure."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from figure_layout import cell_text_problems, layout_problems

from gearsweep.study.figures import maps as figures_maps
from gearsweep.study.figures import style
from gearsweep.study.report import render, stability

#: The regimes drawn at random in the synthetic datasets.
REGIMES = ("periodic-NC", "periodic-SSI", "periodic-DSI", "chaotic", "aperiodic", "subharmonic")

UNITS = {"D": "-", "speed_rph": "r/h", "load": "N", "dte_rms": "m", "force_std": "N"}


def synthetic(grid: dict[str, list], replicates: int = 6, seed: int = 0) -> SimpleNamespace:
    """A dataset-like object (what the map section reads) over the ``grid`` with random
    regimes and statistics."""
    rng = np.random.default_rng(seed)
    cells = pd.MultiIndex.from_product(list(grid.values()), names=list(grid)).to_frame(index=False)
    frame = cells.loc[cells.index.repeat(replicates)].reset_index(drop=True)
    frame["cell"] = np.repeat(np.arange(len(cells)), replicates)
    frame["replicate"] = np.tile(np.arange(replicates), len(cells))
    frame["instance"] = np.arange(len(frame))
    n = len(frame)
    frame["regime"] = rng.choice(REGIMES, n)
    frame["impact_class"] = rng.choice(["NC", "SSI", "DSI"], n)
    frame["settled"] = rng.random(n) > 0.1
    frame["diverged"] = rng.random(n) > 0.95
    frame["force_mean"] = 150.0 + rng.random(n)
    frame["force_std"] = 50.0 * rng.random(n)
    frame["force_max"] = 400.0 * rng.random(n) + 150.0
    frame["force_min"] = -100.0 * rng.random(n)
    frame["frac_back"] = rng.random(n)
    frame["impacts_drive"] = rng.random(n)
    frame["impacts_back"] = rng.random(n)
    frame["dte_max"] = 1e-5 * rng.random(n)
    frame["dte_min"] = -1e-5 * rng.random(n)
    frame["dte_rms"] = 5e-6 * rng.random(n)
    frame["mesh_stiffness_used"] = 4e8
    settings = {"load": 150.0, "te_amplitude": 4e-6}
    return SimpleNamespace(
        frame=frame,
        grid_axes=list(grid),
        drawn_axes=[],
        units=UNITS,
        name="synthetic",
        n=n,
        model={"lyapunov": "on"},
        setting=lambda key: settings.get(key),
    )


class Figures(render.Report):
    """A report that keeps each figure's layout problems instead of saving it."""

    def __init__(self, out):
        super().__init__(out)
        self.problems: dict[str, list[str]] = {}

    def figure(self, fig, stem: str) -> render.Figure:
        self.problems[stem] = layout_problems(fig) + cell_text_problems(fig)
        style.plt().close(fig)
        return render.Figure(stem, (f"{stem}.png", f"{stem}.svg"))


STUDIES = {
    "1 axis": ({"D": [1.1, 1.5, 1.9]}, ["D"]),
    "2 axes": ({"D": [1.1, 1.3, 1.5, 1.7, 1.9], "speed_rph": [12000.0, 18000.0]}, None),
    "3 axes": (
        {"D": [1.1, 1.5, 1.9], "speed_rph": [12000.0, 18000.0, 24000.0], "load": [0.0, 150.0]},
        None,
    ),
    "2 axes, one mapped": ({"D": [1.1, 1.5, 1.9], "load": [0.0, 150.0]}, ["D"]),
}


@pytest.mark.parametrize("study", list(STUDIES))
def test_map_figures_fit(study, tmp_path):
    grid, axes = STUDIES[study]
    data = synthetic(grid, replicates=32)  # n=32 as in the default study
    rep = Figures(tmp_path)
    stability.map_section(rep, data, axes or list(grid)[:2], ["dte_rms"], 0, 100)
    assert {s.split("_")[1] for s in rep.problems} >= {"irregular", "regimes", "severity"}
    bad = {stem: p for stem, p in rep.problems.items() if p}
    assert not bad, bad


def test_layout_check_fails_on_a_clipped_figure():
    plt = style.plt()
    fig, ax = plt.subplots(figsize=(4, 3))
    fig.text(0.6, 0.5, "a footnote far too long for this small figure, cut at the edge")
    assert any("leaves the figure" in p for p in layout_problems(fig))
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(4, 3), layout="constrained")
    ax.plot([0, 1], label="a line")
    fig.suptitle("the title")
    fig.legend(loc="upper center", title="legend title")  # on top of the title
    assert any("overlaps" in p for p in layout_problems(fig))
    plt.close(fig)


def test_cell_check_fails_on_crowded_annotations():
    plt = style.plt()
    spec = SimpleNamespace(
        x=SimpleNamespace(labels=["1", "2", "3"], binned=False),
        y=SimpleNamespace(labels=["a", "b"]),
    )
    arr = np.arange(6.0).reshape(2, 3)
    fig, ax = plt.subplots(figsize=(3, 2))
    figures_maps.heat_panel(
        ax, arr, spec, cmap=plt.get_cmap("viridis"), vmin=0, vmax=5, texts=[["0.50"] * 3] * 2
    )
    assert not cell_text_problems(fig)  # short texts fit
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(3, 2))
    long = [["0.50\n[0.31,0.69]\nn=32\nu=1 d=2"] * 3] * 2
    figures_maps.heat_panel(
        ax, arr, spec, cmap=plt.get_cmap("viridis"), vmin=0, vmax=5, texts=long, fs=11
    )
    problems = cell_text_problems(fig)
    assert any("leaves its cell" in p for p in problems)
    assert any("overlaps panel 0 cell" in p for p in problems)
    plt.close(fig)


def _cells(grid: dict[str, list]) -> pd.DataFrame:
    cells = pd.MultiIndex.from_product(list(grid.values()), names=list(grid)).to_frame(index=False)
    return cells.assign(cell=np.arange(len(cells)))


@pytest.mark.parametrize("study", list(STUDIES))
def test_compare_and_basin_maps_fit(study):
    from gearsweep.study.figures.analysis import cell_map
    from gearsweep.study.figures.basins import basin_maps

    grid, axes = STUDIES[study]
    axes = axes or list(grid)
    rng = np.random.default_rng(1)
    cells = _cells({a: grid[a] for a in axes})  # the callers' tables: one row per cell of axes
    table = cells.assign(
        dp=rng.uniform(-1, 1, len(cells)), dp_excludes_0=rng.random(len(cells)) > 0.5
    )
    fig = cell_map(
        table,
        axes,
        "dp",
        None,
        text=lambda r: f"{r['dp']:+.2f}",
        title="b - a",
        label="ΔP(irregular)",
        cmap="RdBu_r",
        limits=(-1.0, 1.0),
        units=UNITS,
    )
    problems = {"compare": layout_problems(fig) + cell_text_problems(fig)}
    summary = cells.assign(
        n=8,
        n_attractors=rng.integers(1, 4, len(cells)),
        safe_basin=0.5,
        safe_basin_low=0.2,
        safe_basin_high=0.8,
    )
    summary["n_unsettled"] = rng.integers(0, 2, len(cells))  # "+k unsettled" must fit too
    for stem, fig in basin_maps(summary, axes, "synthetic", units=UNITS).items():
        problems[stem] = layout_problems(fig) + cell_text_problems(fig)
        if stem == "n_attractors":  # one colour per whole number, integer ticks
            bar = fig.axes[-1]
            assert [float(t) for t in bar.get_yticks()] == [1.0, 2.0, 3.0]
    style.plt().close("all")
    assert not {k: v for k, v in problems.items() if v}, problems


def test_instance_figure_fits_and_gives_each_spectrum_its_unit():
    from gearsweep.study.figures.instance import Instance, instance_figure

    f_mesh, n = 1000.0, 4000
    t = np.arange(n) / (16 * f_mesh)
    wave = np.sin(2 * np.pi * f_mesh * t)
    history = pd.DataFrame(
        {
            "t": t,
            "dte": 4e-6 * wave,
            "backlash": np.full(n, 5e-6),
            "omega_gear": 20.0 + 0.1 * wave,
            "mesh_force": 500.0 * wave,
            "torque_gear": 50.0 * wave,
            "alpha_gear": 300.0 * wave,
        }
    )
    strobe = np.column_stack([np.full(20, 1e-6), np.full(20, 1e-3)])
    fig = instance_figure(
        Instance("synthetic instance", history, f_mesh, strobe, "periodic-NC", 0.0)
    )
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert any("[N]" in lab and "RMS" in lab for lab in labels)
    assert any("[rad/s²]" in lab and "RMS" in lab for lab in labels)
    assert not layout_problems(fig)
    style.plt().close(fig)


def _history(f_mesh: float, periods: int, t0: float = 0.0) -> pd.DataFrame:
    t = t0 + np.arange(periods * 16) / (16 * f_mesh)
    wave = np.sin(2 * np.pi * f_mesh * t)
    return pd.DataFrame(
        {
            "t": t,
            "omega_gear": 20.0 + 0.1 * wave,
            "alpha_gear": 3000.0 * wave,
            "mesh_force": 5000.0 * wave,
            "torque_gear": 500.0 * wave,
        }
    )


@pytest.mark.parametrize("n_columns", [1, 3, 5])
@pytest.mark.parametrize("start_up", [False, True])
def test_history_figures_fit(n_columns, start_up):
    from gearsweep.study.figures import dynamics

    f_mesh = 1000.0
    columns = [
        (f"D = {1.1 + 0.2 * k:.1f} (instance {k})", _history(f_mesh, 50)) for k in range(n_columns)
    ]
    fig = dynamics.history_figure(
        columns,
        title="synthetic: time histories — speed_rph = 12,000 r/h, load = 150 N (5 kept "
        "histories of 1600 instances)",
        ramp_time=0.01 if start_up else 0.0,
        nominal=[20.0] * n_columns if start_up else None,
        windows={"steady window": (0.02, 0.05)} if start_up else None,
        zoom=None if start_up else [5 / f_mesh] * n_columns,
    )
    problems = layout_problems(fig)
    style.plt().close(fig)
    assert not problems, problems
