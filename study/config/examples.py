"""The study files bundled with the package (``studies/*.toml`` of ``gearsweep.study``,
shipped as package data; a continuation is a study with a ``[continuation]`` table): listed
with their one-line description, copied out for a user to edit (``gearsweep examples``)."""

from __future__ import annotations

import difflib
import re
import tomllib
from dataclasses import dataclass
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

from gearsweep.errors import InputError

#: Package-data folder of ``gearsweep.study`` -> the kind of file it holds.
FOLDERS = {"studies": "study"}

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
        return "run"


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
    near = [n for n in names if len(stem) >= 2 and n.startswith(stem)]  # config may not
    near += difflib.get_close_matches(stem, [n for n in names if n not in near], n=3)  # use console
    hint = f" (did you mean {' or '.join(repr(n) for n in near[:3])}?)" if near else ""
    raise InputError(
        f"examples: no bundled study file {name!r}{hint}: "
        f"allowed {', '.join(names)} (gearsweep examples lists them)"
    )


def target_path(directory: str | Path, filename: str) -> Path:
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
    target = target_path(directory, example.filename)
    with target.open("x", encoding="utf-8") as out:  # "x": a file made meanwhile is kept
        out.write(example.resource.read_text(encoding="utf-8"))
    return target
