"""The ``[continuation]`` table of a study file: one model key stepped up and down as a chain,
each step starting from the final state of the step before it::

    name = "continuation_speed"
    replicates = 4          # chains per grid cell (they differ by their W-M phases)
    [model]
    D = 1.5
    [integration]
    warmup_periods = 60     # per step (with settling = "adaptive": each step settles)
    [grid]
    load = [0.0, 150.0]     # chained side by side
    [continuation]
    axis = "speed_rph"
    values = [12000, 18000, 24000]
    direction = "both"      # up, down or both

The axis is a real-valued key that sets no column a ``[model]``, ``[integration]`` or
``[grid]`` setting sets (``D`` with ``D_pinion``), with at least 2 increasing values inside its
range. ``[random]`` draws and ``[histories]`` are refused (a chain continues one state
per grid cell and replicate; it draws nothing and keeps no history). ``gearsweep run`` writes
one part per step (:mod:`gearsweep.study.run.continuation`)."""

from __future__ import annotations

from gearsweep.errors import InputError, StudyError
from gearsweep.study.config import keys

#: Keys of the ``[continuation]`` table.
CONTINUATION_KEYS = ("axis", "values", "direction")
DIRECTIONS = ("up", "down", "both")


def check_table(
    source: str,
    data: dict,
    model: dict,
    integration: dict,
    grid: dict[str, list],
    *,
    drawn: tuple[str, ...] = (),
    kept: int = 0,
) -> dict:
    """The validated ``[continuation]`` table of the parsed study file ``data`` (its
    validated ``[model]``, ``[integration]`` and ``[grid]``, the ``drawn`` [random] keys and
    the number of instances ``kept`` with histories): ``{"axis", "values" (floats),
    "direction"}``; refused in one line naming the file, the key, its value and what is
    allowed."""
    where = f"{source}: [continuation]"
    cont = data["continuation"]
    if not isinstance(cont, dict) or not {"axis", "values"} <= set(cont):
        raise StudyError(
            f"{where} = {cont!r}"[: len(where) + 83]
            + ": allowed a [continuation] table with axis and values"
        )
    extra = sorted(set(cont) - set(CONTINUATION_KEYS))
    if extra and extra[0] in (*keys.SETTLING_KEYS, "warmup_periods", "record_periods"):
        raise StudyError(
            f"{where} {extra[0]}: a step's settling and windows are [integration]'s (they apply "
            f"to every step): allowed {', '.join(CONTINUATION_KEYS)} here"
        )
    if extra:
        raise StudyError(f"{where} {extra[0]}: allowed {', '.join(CONTINUATION_KEYS)}")
    for table, used in (("random", drawn), ("histories", kept)):
        if used:
            raise StudyError(
                f"{source}: [{table}] is not part of a continuation study (a chain draws "
                "nothing and keeps no history): allowed name, description, seed, replicates, "
                "[model], [integration], [grid], [continuation]"
            )
    axis, values = cont["axis"], cont["values"]
    direction = cont.get("direction", "both")
    if not isinstance(axis, str) or axis in grid or axis in model:
        raise StudyError(
            f"{where} axis = {axis!r}: allowed a model key that is neither in [model] nor in [grid]"
        )
    try:
        key, columns = keys.lookup(axis)
    except InputError as err:
        raise StudyError(f"{where} axis: {err}") from None
    if key.kind != "float":
        raise StudyError(f"{where} axis = {axis!r}: allowed a real-valued key (not {key.kind})")
    for table, names in (("[model]", model), ("[integration]", integration), ("[grid]", grid)):
        for name in names:
            shared = sorted(set(columns) & set(keys.lookup(name)[1]))
            if shared:
                raise StudyError(
                    f"{where} axis = {axis!r}: {table} {name} sets {', '.join(shared)} too: "
                    "allowed an axis whose columns neither [model] nor [grid] sets (move the "
                    "other setting into the axis or drop it)"
                )
    if not isinstance(values, list) or not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in values
    ):
        raise StudyError(f"{where} values = {values!r}: allowed a list of numbers"[:300])
    ordered = [float(v) for v in values]
    if len(ordered) < 2 or any(b <= a for a, b in zip(ordered, ordered[1:], strict=False)):
        raise StudyError(
            f"{where} values = {values!r}: allowed at least 2 strictly increasing values"[:300]
        )
    for v in ordered:
        try:
            keys.resolve({**model, **integration, axis: v}, 1)
        except InputError as err:
            raise StudyError(f"{where} values: {err}") from None
    if direction not in DIRECTIONS:
        raise StudyError(f"{where} direction = {direction!r}: allowed {', '.join(DIRECTIONS)}")
    return {"axis": axis, "values": ordered, "direction": direction}


def path(cont: dict) -> list[tuple[str, int]]:
    """The steps of a chain in the order they run: (branch, index into ``values``), the up
    branch from the lowest value, then the down branch from the highest."""
    n = len(cont["values"])
    up = [("up", j) for j in range(n)]
    down = [("down", j) for j in reversed(range(n))]
    return {"up": up, "down": down, "both": up + down}[cont["direction"]]
