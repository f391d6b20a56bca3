"""Study files: a sweep described in TOML, parsed and validated into a :class:`Study`.

Everything a run needs is checked here, before any work starts: unknown names (with a
did-you-mean), values outside a key's range, malformed grid axes and distributions, and designs
that cannot be built. Every mistake raises :class:`StudyError` (an :class:`InputError`, so the
CLI prints one line and exits with code 2). ``docs/study.md`` describes the format.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from gearsweep.errors import InputError, StudyError
from gearsweep.study.config import keys
from gearsweep.study.config.continuation import check_table
from gearsweep.study.config.sampling import (
    DISTRIBUTIONS,
    METHODS,
    Distribution,
    as_written,
    check_design,
    make_distribution,
)

#: Keys that belong in ``[integration]`` rather than ``[model]``.
INTEGRATION_KEYS = (
    "dt",
    "warmup_periods",
    "record_periods",
    *keys.SETTLING_KEYS,
    "impact_substeps",
    "precision",
    "divergence_limit",
    "hf_cutoff_orders",
)
TOP_LEVEL = (
    "name",
    "description",
    "seed",
    "replicates",
    "pairing",
    "model",
    "grid",
    "random",
    "sampling",
    "integration",
    "histories",
    "continuation",
)
SAMPLING_OPTIONS = ("method", "scramble", "strength", "optimization")
#: What keys the random W-M phases and initial states of a study's instances (``pairing``):
#: ``replicate`` (common random numbers: replicate r has the same draws in every grid cell, so
#: cells compare paired; the default) or ``instance`` (every instance its own draws, the keying
#: of datasets written before pairing existed).
PAIRINGS = ("replicate", "instance")
HISTORY_OPTIONS = ("instances", "cells", "replicates", "samples_per_period", "from_start")
#: Largest study (instances) accepted.
MAX_INSTANCES = 100_000_000
#: Largest total number of history samples (instances x samples) accepted.
MAX_HISTORY_SAMPLES = 500_000_000
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")


def _hint(name: str, choices) -> str:
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.5)
    return f" (did you mean '{close[0]}'?)" if close else ""


@dataclass
class HistorySpec:
    """Which instances keep time histories (union of explicit ids and cells x replicates)."""

    instances: list[int] = field(default_factory=list)
    cells: list[int] | None = None
    replicates: list[int] | None = None
    samples_per_period: int = 64
    from_start: bool = False  # from t = 0 (warm-up included), not only the recorded window

    def select(self, n_cells: int, n_replicates: int) -> list[int]:
        """Sorted instance ids whose histories are kept (replicate-major ids, ``replicate *
        n_cells + cell``, of the study's ``n_replicates`` replicates)."""
        ids = set(self.instances)
        if self.cells is not None or self.replicates is not None:
            cells = self.cells if self.cells is not None else range(n_cells)
            reps = self.replicates if self.replicates is not None else range(n_replicates)
            ids.update(r * n_cells + c for c in cells for r in reps)
        return sorted(ids)


@dataclass
class Study:
    """A validated study; :mod:`gearsweep.study.config.design` turns it into per-instance
    columns."""

    source: str
    name: str
    description: str
    seed: int
    replicates: int
    model: dict[str, object]
    grid: dict[str, list]
    random: dict[str, Distribution]
    sampling: dict[str, object]
    integration: dict[str, object]
    part_size: int | None  # None: automatic
    histories: HistorySpec
    #: the validated ``[continuation]`` table (:mod:`.continuation`), None for a plain study
    continuation: dict | None = None
    pairing: str = "replicate"  # one of PAIRINGS

    @property
    def n_cells(self) -> int:
        return math.prod(len(v) for v in self.grid.values())

    @property
    def n_instances(self) -> int:
        return self.n_cells * self.replicates

    @property
    def varied(self) -> list[str]:
        """User-typed names of the per-instance parameters: grid axes, then random draws."""
        return list(self.grid) + list(self.random)

    def constant_settings(self) -> dict[str, object]:
        """Settings shared by every instance: ``[model]``, ``[integration]`` and the seed."""
        out = {"wm_phases": "random"}
        out.update(self.model)
        out.update({k: v for k, v in self.integration.items()})
        out["seed"] = self.seed
        return out

    def to_dict(self) -> dict:
        """The study as written (validated, defaults of the study format filled in)."""
        return {
            "name": self.name,
            "description": self.description,
            "seed": self.seed,
            "replicates": self.replicates,
            # written only where it is not the keying of the datasets written before it
            # existed, so the hash of an instance-paired study is unchanged
            **({"pairing": self.pairing} if self.pairing != "instance" else {}),
            "model": dict(self.model),
            "grid": {k: list(v) for k, v in self.grid.items()},
            "random": {k: d.to_dict() for k, d in self.random.items()},
            "sampling": dict(self.sampling),
            "integration": dict(self.integration, part_size=self.part_size or "auto"),
            "histories": {
                "instances": list(self.histories.instances),
                "cells": self.histories.cells,
                "replicates": self.histories.replicates,
                "samples_per_period": self.histories.samples_per_period,
                # written only where set, so the hash of a study without it is unchanged
                **({"from_start": True} if self.histories.from_start else {}),
            },
            # written only where set, so the hash of a plain study is unchanged
            **({"continuation": dict(self.continuation)} if self.continuation else {}),
        }


class _Checker:
    def __init__(self, source: str):
        self.source = source

    def fail(self, where: str, message: str) -> StudyError:
        prefix = f"{self.source}: " + (f"{where}: " if where else "")
        return StudyError(prefix + message)

    def table(self, data: dict, name: str) -> dict:
        value = data.get(name, {})
        if not isinstance(value, dict):
            raise self.fail("", f"'{name}' must be a table ([{name}]), not {value!r}")
        return value

    def unknown(self, where: str, table: dict, allowed) -> None:
        for name in table:
            if name not in allowed:
                raise self.fail(
                    where,
                    f"unknown name '{name}'{_hint(name, allowed)}; allowed: " + ", ".join(allowed),
                )

    def integer(self, where: str, value, lo: int, hi: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(where, f"{value!r} is not an integer: allowed {lo} <= value <= {hi}")
        if not lo <= value <= hi:
            raise self.fail(where, f"{value} is out of range: allowed {lo} <= value <= {hi}")
        return value

    def int_list(self, where: str, value, hi: int) -> list[int]:
        if value == "all":
            return list(range(hi))
        if not isinstance(value, list) or not value:
            raise self.fail(where, f"{value!r} is not a non-empty list of integers or 'all'")
        out = [self.integer(where, v, 0, hi - 1) for v in value]
        return sorted(set(out))


def load(path: str | Path) -> Study:
    """Read and validate a study file."""
    path = Path(path)
    if path.exists() and not path.is_file():  # a FIFO would block the read, a folder fail
        raise StudyError(f"study file '{path}' is not a regular file: give the TOML file")
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise StudyError(f"study file '{path}' does not exist") from None
    except (OSError, UnicodeDecodeError) as err:
        raise StudyError(f"study file '{path}' cannot be read: {err}") from None
    return loads(text, source=str(path))


def loads(text: str, source: str = "<study>") -> Study:
    """Parse and validate the TOML text of a study file."""
    ck = _Checker(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ck.fail("", f"not valid TOML: {err}") from None
    except RecursionError:  # tomllib recurses per nesting level
        raise ck.fail(
            "", "nested too deeply to read (thousands of levels): not a study file"
        ) from None
    return from_data(data, source)


def from_record(resolved: dict, source: str) -> Study:
    """The study of a dataset's ``_study.json`` (its resolved ``study``), validated again."""
    data = {k: v for k, v in resolved.items() if k not in ("resolved_model", "varied")}
    data.setdefault("pairing", "instance")  # a record without it: written before pairing existed
    data["histories"] = {k: v for k, v in resolved.get("histories", {}).items() if v is not None}
    if not data.get("random"):  # the record writes [sampling]'s defaults even without draws
        data.pop("sampling", None)
    elif "sampling" in data:  # and for method = 'random' the qmc options it does not take
        data["sampling"] = as_written(data["sampling"])
    return from_data(data, source)


def from_data(data: dict, source: str = "<study>") -> Study:
    """Validate the parsed tables of a study file."""
    ck = _Checker(source)
    ck.unknown("", data, TOP_LEVEL)

    name = data.get("name")
    if name is None:
        raise ck.fail("", "missing 'name' (e.g. name = \"my-study\"; it names data/<name>/)")
    if not isinstance(name, str) or not NAME_RE.fullmatch(name):
        raise ck.fail(
            "name",
            f"{name!r} is not a valid study name: allowed letters, digits, "
            "'.', '_' and '-', starting with a letter or digit (it names data/<name>/)",
        )
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ck.fail("description", f"{description!r} is not a string")
    seed = ck.integer("seed", data.get("seed", 0), 0, 2**62)
    replicates = ck.integer("replicates", data.get("replicates", 1), 1, MAX_INSTANCES)
    # a continuation's chains are keyed by their chain id (gearsweep.study.run.continuation)
    chained = "continuation" in data
    pairing = data.get("pairing", "instance" if chained else "replicate")
    if chained and pairing != "instance":
        raise ck.fail(
            "pairing",
            f"{pairing!r} with a [continuation] table: allowed only 'instance' (each chain's "
            "W-M phases and first state are keyed by its chain id)",
        )
    if pairing not in PAIRINGS:
        raise ck.fail(
            "pairing",
            f"{pairing!r} is not a pairing: allowed " + ", ".join(repr(p) for p in PAIRINGS),
        )

    model = _model(ck, ck.table(data, "model"))
    integration, part_size = _integration(ck, ck.table(data, "integration"), model)
    grid = _grid(ck, ck.table(data, "grid"), {**model, **integration})
    random = _random(ck, ck.table(data, "random"))
    _check_overlaps(ck, model, integration, grid, random)
    n_cells = math.prod(len(v) for v in grid.values())
    if n_cells * replicates > MAX_INSTANCES:
        raise ck.fail(
            "",
            f"{n_cells} grid cells x {replicates} replicates = "
            f"{n_cells * replicates} instances: allowed at most {MAX_INSTANCES}",
        )
    sampling = _sampling(ck, ck.table(data, "sampling"), random, replicates)
    histories = _histories(ck, ck.table(data, "histories"), n_cells, replicates)
    n_hist = len(histories.select(n_cells, replicates))
    cont = None
    if "continuation" in data:
        cont = check_table(source, data, model, integration, grid, drawn=tuple(random), kept=n_hist)
    rec = int(integration.get("record_periods", keys.KEYS["record_periods"].default))
    what = "record_periods"
    if histories.from_start:
        rec += int(integration.get("warmup_periods", keys.KEYS["warmup_periods"].default))
        what = "warmup_periods + record_periods"
    if n_hist * rec * histories.samples_per_period > MAX_HISTORY_SAMPLES:
        raise ck.fail(
            "[histories]",
            f"{n_hist} instances x {rec} {what} x "
            f"{histories.samples_per_period} samples_per_period is more than "
            f"{MAX_HISTORY_SAMPLES} samples: keep fewer histories or fewer samples",
        )
    if sampling["method"] == "saltelli" and not constant_phases(model):
        raise ck.fail(
            "[model] wm_phases",
            "'random' with [sampling] method = 'saltelli': each instance's own W-M phases "
            "would be an input outside the design, which the Sobol estimators cannot separate; "
            "set wm_phases = 'zero' (one roughness realisation) or use another sampling method "
            "(`gearsweep sensitivity` then gives given-data indices)",
        )
    # initial = "random" draws each instance's start: replicates then differ by it
    if (
        replicates > 1
        and not random
        and constant_phases(model)
        and model.get("initial") != "random"
    ):
        raise ck.fail(
            "[model] wm_phases",
            "'zero' with replicates > 1 and no [random] draws "
            "makes every replicate identical: use wm_phases = 'random', initial = 'random' or "
            "replicates = 1",
        )
    if replicates > 1 and not random and "zero" in grid.get("wm_phases", []):
        raise ck.fail(
            "[grid] wm_phases",
            "'zero' with replicates > 1 and no [random] draws makes every replicate of "
            "those cells identical: keep wm_phases = 'random', or use replicates = 1",
        )
    return Study(
        source,
        name,
        description,
        seed,
        replicates,
        model,
        grid,
        random,
        sampling,
        integration,
        part_size,
        histories,
        cont,
        pairing,
    )


def constant_phases(model: dict) -> bool:
    return model.get("wm_phases", "random") == "zero"


def _model(ck: _Checker, table: dict) -> dict:
    for name in table:
        if name in INTEGRATION_KEYS:
            raise ck.fail(
                f"[model] {name}", f"'{name}' is an integration setting: put it in [integration]"
            )
        if name == "seed":
            raise ck.fail("[model] seed", "the W-M phase seed is the study's top-level 'seed'")
        if name == "rng_key":
            raise ck.fail(
                "[model] rng_key",
                "a study sets it per instance from its top-level 'pairing' ('replicate' or "
                "'instance')",
            )
        _known(ck, "[model]", name)
    try:
        keys.resolve(table, 1)
    except InputError as err:
        raise ck.fail("[model]", str(err)) from None
    return dict(table)


def _known(ck: _Checker, where: str, name: str) -> None:
    try:
        keys.lookup(name)
    except InputError as err:
        raise ck.fail(where, str(err)) from None


def _integration(ck: _Checker, table: dict, model: dict) -> tuple[dict, int | None]:
    """``[integration]``: its keys checked, and checked together with ``[model]`` (cross-key
    rules such as settle_block_periods >= poincare_points span both tables)."""
    allowed = (*INTEGRATION_KEYS, "part_size")
    for name in table:
        if name not in allowed:
            if name in keys.KEYS or name in keys.column_names():
                raise ck.fail(
                    f"[integration] {name}", f"'{name}' is a model setting: put it in [model]"
                )
            raise ck.fail(
                "[integration]",
                f"unknown name '{name}'{_hint(name, allowed)}; allowed: {', '.join(allowed)}",
            )
    settings = {k: v for k, v in table.items() if k != "part_size"}
    try:
        keys.resolve({**model, **settings}, 1)
    except InputError as err:
        raise ck.fail("[integration]", str(err)) from None
    part = table.get("part_size", "auto")
    part_size = (
        None if part == "auto" else ck.integer("[integration] part_size", part, 1, MAX_INSTANCES)
    )
    return settings, part_size


def _grid(ck: _Checker, table: dict, const: dict) -> dict[str, list]:
    grid: dict[str, list] = {}
    for name, values in table.items():
        where = f"[grid] {name}"
        _known(ck, "[grid]", name)
        if name == "seed":
            raise ck.fail(
                where,
                "the W-M phase seed is the study's top-level 'seed'; "
                "use replicates for Monte Carlo over phases",
            )
        if name == "rng_key":
            raise ck.fail(where, "a study sets it per instance from its top-level 'pairing'")
        if name == "precision":
            raise ck.fail(where, "precision takes one value per study: put it in [integration]")
        if not isinstance(values, list):
            raise ck.fail(
                where,
                f"a grid axis is a list of values, not {values!r} (a single "
                "value belongs in [model])",
            )
        if not values:
            raise ck.fail(where, "empty axis: a grid axis needs at least one value")
        seen: dict[str, object] = {}
        col = keys.lookup(name)[1][0]
        for v in values:
            try:
                resolved = keys.resolve({**const, name: v}, 1)[col][0]
            except InputError as err:
                raise ck.fail(where, str(err)) from None
            same = repr(resolved)  # resolved values: "1.3" is 1.3, "AUTO" is "auto" (NaN)
            if same in seen:
                raise ck.fail(
                    where,
                    f"value {v!r} appears twice on the axis (as {seen[same]!r} too: the "
                    "same value once resolved)",
                )
            seen[same] = v
        grid[name] = list(values)
    return grid


def _random(ck: _Checker, table: dict) -> dict[str, Distribution]:
    out: dict[str, Distribution] = {}
    for name, spec in table.items():
        where = f"[random.{name}]"
        _known(ck, "[random]", name)
        key, _ = keys.lookup(name)
        if key.kind != "float":
            what = "an integer" if key.kind == "int" else "a choice"
            raise ck.fail(
                where,
                f"'{name}' is {what} key: random draws are for real-valued keys; "
                f"put its values on a [grid] axis",
            )
        if name == "seed":
            raise ck.fail(where, "the W-M phase seed is the study's top-level 'seed'")
        if not isinstance(spec, dict):
            raise ck.fail(
                where,
                f"a random parameter is a table with 'dist' and its "
                f'parameters (e.g. [random.{name}] dist = "uniform", low = ..., '
                f"high = ...), not {spec!r}",
            )
        try:
            dist = make_distribution(spec)
        except InputError as err:
            raise ck.fail(where, str(err)) from None
        lo, hi = dist.support()
        lo_bad = lo < key.lo or (key.lo_open and lo <= key.lo)
        hi_bad = hi > key.hi or (key.hi_open and hi >= key.hi)
        if lo_bad or hi_bad:
            raise ck.fail(
                where,
                f"{dist.describe()} has support [{lo:g}, {hi:g}], outside the "
                f"allowed {key.range_text()}: choose parameters inside the range, or "
                "truncate with low / high",
            )
        out[name] = dist
    return out


def _check_overlaps(ck: _Checker, model, integration, grid, random) -> None:
    owner: dict[str, str] = {}
    places = [(f"[grid] {name}", name) for name in grid]
    places += [(f"[random.{name}]", name) for name in random]
    for where, name in places:
        for col in keys.lookup(name)[1]:
            if col in owner:
                raise ck.fail(
                    where,
                    f"sets '{col}', which {owner[col]} sets already: a "
                    "parameter is either fixed, on the grid or drawn",
                )
            owner[col] = where
    for section, names in (("[model]", model), ("[integration]", integration)):
        for name in names:
            for col in keys.lookup(name)[1]:
                if col in owner:
                    raise ck.fail(
                        f"{section} {name}",
                        f"sets '{col}', which {owner[col]} "
                        "varies: a parameter is either fixed, on the grid or drawn",
                    )


def _sampling(ck: _Checker, table: dict, random: dict, replicates: int) -> dict:
    ck.unknown("[sampling]", table, SAMPLING_OPTIONS)
    method = table.get("method", "random")
    if method not in METHODS:
        raise ck.fail(
            "[sampling] method",
            f"{method!r} is not a sampling method"
            f"{_hint(str(method), METHODS)}: allowed " + ", ".join(METHODS),
        )
    scramble = table.get("scramble", True)
    if not isinstance(scramble, bool):
        raise ck.fail("[sampling] scramble", f"{scramble!r} is not true or false")
    strength = ck.integer("[sampling] strength", table.get("strength", 1), 1, 2)
    optimization = table.get("optimization", "none")
    if optimization not in ("none", "random-cd", "lloyd"):
        raise ck.fail(
            "[sampling] optimization",
            f"{optimization!r} is not allowed: one of 'none', 'random-cd', 'lloyd'",
        )
    out = {
        "method": method,
        "scramble": scramble,
        "strength": strength,
        "optimization": optimization,
    }
    if table and not random:
        raise ck.fail("[sampling]", "there are no [random.KEY] parameters to sample")
    try:
        check_design(out, len(random), replicates)
    except InputError as err:
        raise ck.fail("[sampling]", str(err)) from None
    if method == "random" and (strength != 1 or optimization != "none" or "scramble" in table):
        raise ck.fail(
            "[sampling]",
            "scramble, strength and optimization apply to the qmc "
            "methods 'sobol', 'halton' and 'lhs', not to method = 'random'",
        )
    return out


def _histories(ck: _Checker, table: dict, n_cells: int, replicates: int) -> HistorySpec:
    ck.unknown("[histories]", table, HISTORY_OPTIONS)
    spec = HistorySpec()
    n = n_cells * replicates
    if "instances" in table:
        value = table["instances"]
        if not isinstance(value, list):
            raise ck.fail("[histories] instances", f"{value!r} is not a list of instance ids")
        spec.instances = sorted({ck.integer("[histories] instances", v, 0, n - 1) for v in value})
    if "cells" in table:
        spec.cells = ck.int_list("[histories] cells", table["cells"], n_cells)
    if "replicates" in table:
        spec.replicates = ck.int_list("[histories] replicates", table["replicates"], replicates)
    spec.samples_per_period = ck.integer(
        "[histories] samples_per_period", table.get("samples_per_period", 64), 1, 4096
    )
    spec.from_start = table.get("from_start", False)
    if not isinstance(spec.from_start, bool):
        raise ck.fail("[histories] from_start", f"{spec.from_start!r} is not true or false")
    return spec


__all__ = ["DISTRIBUTIONS", "HistorySpec", "Study", "load", "loads"]
