"""The study files bundled with the package (``studies/*.toml`` and ``continuations/*.toml`` of
``gearsweep.study``, shipped as package data): listed with their one-line description, copied
out for a user to edit, and a small commented starter study for ``gearsweep init``."""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

from gearsweep.errors import InputError
from gearsweep.study import console

#: Package-data folder of ``gearsweep.study`` -> the kind of file it holds.
FOLDERS = {"studies": "study", "continuations": "continuation"}

#: The end of a comment's first sentence (a period after a word, not inside ``1.1 ... 1.9``).
_SENTENCE_END = re.compile(r"(?<=[A-Za-z0-9)'])\.(\s|$)")


@dataclass(frozen=True)
class Example:
    """One bundled study file: its name (the file stem), kind and one-line description."""

    name: str
    kind: str
    description: str
    resource: Traversable

    @property
    def filename(self) -> str:
        return f"{self.name}.toml"

    @property
    def command(self) -> str:
        """The gearsweep command that runs it."""
        return "run" if self.kind == "study" else "continuation"


def describe(text: str) -> str:
    """One line about a study file: its ``description`` key, else the first sentence of its
    leading comment block (up to a colon); '' where it has neither."""
    try:
        description = tomllib.loads(text).get("description", "")
    except tomllib.TOMLDecodeError:
        description = ""
    if isinstance(description, str) and description.strip():
        return description.strip()
    lines = []
    for line in text.splitlines():
        if not line.startswith("#") or not line.strip("# "):
            break
        lines.append(line.lstrip("#").strip())
    comment = " ".join(lines)
    end = _SENTENCE_END.search(comment)
    first = comment[: end.start()] if end else comment
    return first.split(": ")[0]  # the clause before its explanation


def bundled() -> list[Example]:
    """Every bundled study file, studies first, each group by name."""
    root = resources.files("gearsweep.study")
    found = []
    for folder, kind in FOLDERS.items():
        files = [f for f in root.joinpath(folder).iterdir() if f.name.endswith(".toml")]
        for f in sorted(files, key=lambda f: f.name):
            text = f.read_text(encoding="utf-8")
            found.append(Example(f.name.removesuffix(".toml"), kind, describe(text), f))
    return found


def find(name: str) -> Example:
    """The bundled study file called ``name`` (with or without ``.toml``); an unknown name:
    :class:`InputError` with the closest names."""
    examples = bundled()
    stem = name.removesuffix(".toml")
    for example in examples:
        if example.name == stem:
            return example
    names = [e.name for e in examples]
    raise InputError(
        f"examples: no bundled study file {name!r}{console.did_you_mean(stem, names)}: "
        f"allowed {', '.join(names)} (gearsweep examples lists them)"
    )


def _target(directory: str | Path, filename: str) -> Path:
    """``directory/filename`` where nothing is there yet (the folder created where missing);
    otherwise :class:`InputError`: a file is never overwritten."""
    folder = Path(directory)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"-o '{folder}' is not a folder: give a directory to write into")
    path = folder / filename
    if path.exists() or path.is_symlink():
        raise InputError(
            f"'{path}' already exists: it is not overwritten; remove or rename it, or choose "
            "another folder (-o DIR) or name"
        )
    folder.mkdir(parents=True, exist_ok=True)
    return path


def copy(name: str, *, directory: str | Path = ".") -> Path:
    """Copy the bundled study file ``name`` into ``directory`` (created where missing); refuses
    to overwrite a file. Returns the written path."""
    example = find(name)
    target = _target(directory, example.filename)
    with target.open("x", encoding="utf-8") as out:  # "x": a file made meanwhile is kept
        out.write(example.resource.read_text(encoding="utf-8"))
    return target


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
    from gearsweep.study.config.studyfile import NAME_RE  # here: it imports scipy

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
    target = _target(directory, f"{name}.toml")
    with target.open("x", encoding="utf-8") as out:
        out.write(text)
    return target
