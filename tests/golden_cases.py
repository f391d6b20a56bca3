"""The golden instance table: 16 float64 instances over the model's code paths (no contact,
single-sided, rattling, Hertz, friction with drive coupling, start-up ramp, direct W-M sums,
Lyapunov exponent), run through ``resolve`` + ``run_ensemble``. ``tests/data/golden.parquet``
was written by :func:`golden_table` with the code *before* the package refactor; the test
asserts that today's code reproduces every column bit for bit."""

from __future__ import annotations

import numpy as np
import pandas as pd

SHORT = {"warmup_periods": 30, "record_periods": 20, "precision": "float64"}
RATTLE = {"te_amplitude": 4e-6, "roughness_rms": 2e-6, "wm_phases": "random", "load": 150.0}
DRIVE = {"drive_stiffness": 2e5, "drive_damping": 20.0}

#: (case name, settings, number of instances)
CASES: tuple[tuple[str, dict, int], ...] = (
    ("no_contact", {}, 1),
    ("no_contact_random", {"wm_phases": "random"}, 1),
    ("single_sided", {"load": 5000.0, "wm_phases": "random"}, 2),
    ("rattle", RATTLE, 3),
    ("rattle_lle", {**RATTLE, "lyapunov": "on", "D": 1.2}, 2),
    ("hertz", {"contact": "hertz", "load": 3000.0, "wm_phases": "random"}, 2),
    ("friction_drive", {"mu": 0.05, "load": 2000.0, **DRIVE, "wm_phases": "random"}, 2),
    ("ramp_drive", {"ramp_time": 0.02, "load": 150.0, **DRIVE, **RATTLE}, 1),
    (
        "direct_contact_damping",
        {**RATTLE, "wm_evaluation": "direct", "mesh_damping_mode": "contact", "D": 1.8},
        2,
    ),
)


def golden_table(resolve, run_ensemble) -> pd.DataFrame:
    """One row per instance: case, instance id, every statistic, derived value and final
    state component, from the given ``resolve`` / ``run_ensemble`` functions."""
    frames = []
    first = 0
    for name, settings, n in CASES:
        cols = resolve({**SHORT, **settings}, n)
        ids = np.arange(first, first + n)
        first += n
        res = run_ensemble(cols, ids, threads=1)
        row = {"case": [name] * n, "instance": ids}
        for k, v in res.stats.items():
            row[f"stat_{k}"] = np.asarray(v)
        for k, v in res.derived.items():
            row[f"derived_{k}"] = np.asarray(v)
        for comp in ("q", "v"):
            for j in range(6):
                row[f"state_{comp}{j}"] = res.state[comp][:, j]
        row["strobe_sum"] = res.strobes.reshape(n, -1).sum(axis=1)
        frames.append(pd.DataFrame(row))
    return pd.concat(frames, ignore_index=True)
