"""The small commented starter study of ``gearsweep init``: quick to run, valid as written."""

from __future__ import annotations

from pathlib import Path

from gearsweep.errors import InputError
from gearsweep.study.config.examples import target_path
from gearsweep.study.config.studyfile import NAME_RE

#: The starter study of ``gearsweep init`` (``{name}`` filled in): small and quick, commented.
STARTER = """\
# A starter study for gearsweep (docs/study.md): a small stability map over the fractal
# dimension D x input speed x load, with Monte Carlo replicates over random W-M phases.
# 2 x 2 x 2 cells x 4 replicates = 32 instances (well under a minute on 2 CPU cores).
#
#     gearsweep run {name}.toml --dry-run    # the plan and its cost, nothing written
#     gearsweep run {name}.toml              # -> data/{name}/
#     gearsweep report data/{name}           # -> reports/{name}/
#
# Every model key, its unit, default and allowed range: `gearsweep keys` (e.g. `gearsweep keys
# mesh`). Larger examples to copy: `gearsweep examples`.
name = "{name}"            # names the dataset folder data/<name>/
description = "Starter study: D x speed x load, 4 Monte Carlo replicates per cell"
seed = 1                   # every random draw is keyed by the seed and the instance id
replicates = 4             # instances per grid cell

[model]                    # fixed model keys (anything not given keeps its default)
wm_phases = "random"       # W-M phases random per instance
te_amplitude = 4e-6        # [m] static transmission error e_1
roughness_rms = 2e-6       # [m] RMS roughness per flank

[grid]                     # swept keys: the cartesian product, last axis fastest
D = [1.3, 1.7]             # [-] fractal dimension of the W-M backlash
speed_rph = [12000, 36000] # [r/h] input speed
load = [0.0, 150.0]        # [N] external load

[integration]
warmup_periods = 100       # mesh periods before recording (settling)
record_periods = 50        # mesh periods recorded
"""


def starter(name: str) -> str:
    """The text of the starter study called ``name`` (a valid study name)."""
    if not NAME_RE.fullmatch(name):
        raise InputError(
            f"init: {name!r} is not a valid study name: allowed letters, digits, '.', '_' and "
            "'-', starting with a letter or digit, at most 100 characters"
        )
    return STARTER.format(name=name)


def write_starter(name: str, *, directory: str | Path = ".") -> Path:
    """Write the starter study ``<name>.toml`` into ``directory`` (created where missing);
    refuses to overwrite a file. Returns the written path."""
    text = starter(name)
    target = target_path(directory, f"{name}.toml")
    with target.open("x", encoding="utf-8") as out:
        out.write(text)
    return target
