"""The continuation file: a study file (the same tables and rules as :mod:`.studyfile`) with one
``[continuation]`` table naming the stepped axis::

    name = "continuation_speed"
    replicates = 4
    [model]
    D = 1.5
    [integration]
    warmup_periods = 60     # per step
    [grid]
    load = [0.0, 150.0]
    [continuation]
    axis = "speed_rph"
    values = [12000, 18000, 24000]
    direction = "both"      # up, down or both

The axis may set no column that a ``[model]`` or ``[grid]`` setting sets (``D`` with
``D_pinion``). ``[random]``, ``[sampling]`` and ``[histories]`` are refused (a chain continues
one state per grid cell and replicate; it draws nothing and keeps no history). ``name``
defaults to the file name and follows the study-name rule (it names ``reports/<name>/``)."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from gearsweep.errors import InputError, StudyError
from gearsweep.study.config import keys
from gearsweep.study.config.studyfile import Study, from_data

#: Keys of the ``[continuation]`` table.
CONTINUATION_KEYS = ("axis", "values", "direction")
#: Study tables a continuation file may not hold.
NOT_IN_CONTINUATION = ("random", "sampling", "histories")
DIRECTIONS = ("up", "down", "both")


@dataclass(frozen=True)
class Continuation:
    """A validated continuation file: the study (model, integration, grid, replicates) and the
    stepped axis with its increasing values."""

    study: Study
    axis: str
    values: list[float]
    direction: str


def load(path: str | Path) -> Continuation:
    """Read and validate a continuation file; refused in one line naming the file and the key."""
    if Path(path).exists() and not Path(path).is_file():  # a FIFO would block the read
        raise StudyError(f"continuation file '{path}' is not a regular file: give the TOML file")
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise StudyError(f"continuation file '{path}' does not exist") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise StudyError(f"continuation file '{path}' cannot be read: {err}") from None
    except RecursionError:  # tomllib recurses per nesting level
        raise StudyError(
            f"continuation file '{path}' is nested too deeply to read (thousands of levels): "
            "allowed a study file with one [continuation] table"
        ) from None
    cont = data.pop("continuation", None)
    if not isinstance(cont, dict) or not {"axis", "values"} <= set(cont):
        got = "absent" if cont is None else f"= {cont!r}"[:80]
        raise StudyError(
            f"{path}: [continuation] {got}: allowed a [continuation] table with axis and values"
        )
    extra = sorted(set(cont) - set(CONTINUATION_KEYS))
    if extra:
        raise StudyError(
            f"{path}: [continuation] {extra[0]}: allowed {', '.join(CONTINUATION_KEYS)}"
        )
    for table in NOT_IN_CONTINUATION:
        if table in data:
            raise StudyError(
                f"{path}: [{table}] is not part of a continuation file (allowed: name, "
                "description, seed, replicates, [model], [integration], [grid], [continuation])"
            )
    data.setdefault("name", Path(path).stem)
    study = from_data(data, source=str(path))
    axis, values = cont["axis"], cont["values"]
    direction = cont.get("direction", "both")
    if not isinstance(axis, str) or axis in study.grid or axis in study.model:
        raise StudyError(
            f"{path}: [continuation] axis = {axis!r}: allowed a model key that is neither in "
            "[model] nor in [grid]"
        )
    _check_axis_columns(path, axis, study)
    if not isinstance(values, list) or not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in values
    ):
        raise StudyError(f"{path}: [continuation] values = {values!r}: allowed a list of numbers")
    if direction not in DIRECTIONS:
        raise StudyError(
            f"{path}: [continuation] direction = {direction!r}: allowed {', '.join(DIRECTIONS)}"
        )
    return Continuation(study, axis, [float(v) for v in values], direction)


def _check_axis_columns(path: str | Path, axis: str, study: Study) -> None:
    """Refuse an axis that sets a column [model] or [grid] also sets (``D`` with
    ``D_pinion``: the fixed value would win on that gear and the sweep move only the other)."""
    try:
        _, columns = keys.lookup(axis)
    except InputError as err:
        raise StudyError(f"{path}: [continuation] axis: {err}") from None
    for table, names in (("[model]", study.model), ("[grid]", study.grid)):
        for name in names:
            shared = sorted(set(columns) & set(keys.lookup(name)[1]))
            if shared:
                raise StudyError(
                    f"{path}: [continuation] axis = {axis!r}: {table} {name} sets "
                    f"{', '.join(shared)} too: allowed an axis whose columns neither [model] "
                    "nor [grid] sets (move the other setting into the axis or drop it)"
                )
