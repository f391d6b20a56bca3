"""Nothing a user sees changes in a refactor: the golden tables of ``tests/data`` (written by
the code before the package refactor, see ``tests/golden_cases.py``) are reproduced bit for
bit. Columns added since (new statistics) are allowed; every golden column must be equal.

Two deliberate re-bases: the Lyapunov columns (``lle``, ``lle_per_period``) of the three tables
were rewritten when the tangent vector's norm became the energy norm (docs/model.md section 8;
the regime labels did not change); and the rows that redo impact steps on the phasor path
(``rattle``, ``rattle_lle``, ``friction_drive`` of the instance table, all 16 rattling
instances of the study tables) were rewritten when those substeps took their excitations from
rotated phasors instead of direct cosines (issue 24, docs/model.md section 7; no regime label
changed). The rows without impacts or on the direct path (no contact, single-sided, Hertz, the
ramp, direct W-M) are still the pre-refactor values bit for bit.

``golden_study.toml`` pins ``pairing = "instance"`` (W-M phases and initial states keyed by
(seed, instance id), the keying the table was written with): a study's default is now
``"replicate"`` (common random numbers across the cells, docs/study.md), which would give the
instances of one replicate the same phases in every cell and so other values. The golden
tables themselves are unchanged."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from golden_cases import golden_table

import gearsweep
from gearsweep.study.cli import main
from gearsweep.study.dataset.schema import field_units

DATA = Path(__file__).parent / "data"


def _assert_same(new: pd.DataFrame, old: pd.DataFrame) -> None:
    missing = sorted(set(old.columns) - set(new.columns))
    assert not missing, f"columns lost: {missing}"
    for name in old.columns:
        a, b = new[name].to_numpy(), old[name].to_numpy()
        assert len(a) == len(b), name
        same = [_bits(x) == _bits(y) for x, y in zip(a, b, strict=True)]
        assert all(same), f"column {name} differs: {a} vs {b}"


def _bits(value) -> bytes | str:
    """Exact bytes of a number or list of numbers (NaN and -0.0 compared bitwise)."""
    arr = np.asarray(value)
    return arr.tobytes() if arr.dtype.kind in "fiub" else repr(value)


def test_instance_table_is_bit_identical():
    new = golden_table(gearsweep.resolve, gearsweep.run_ensemble)
    _assert_same(new, pd.read_parquet(DATA / "golden.parquet"))


def _by_cell_replicate(frame: pd.DataFrame) -> pd.DataFrame:
    return frame.sort_values(["cell", "replicate"], kind="stable").reset_index(drop=True)


@pytest.mark.slow
def test_study_dataset_is_bit_identical(tmp_path):
    """golden_study.parquet: the replicate-major dataset (format 2), rows matched by (cell,
    replicate)."""
    out = tmp_path / "golden"
    assert main.main(["run", str(DATA / "golden_study.toml"), "--output", str(out)]) == 0
    parts = sorted((out / "instances").glob("part-*.parquet"))
    new = pq.read_table(parts[0]).replace_schema_metadata(None)
    old = pq.read_table(DATA / "golden_study.parquet")
    # the units and descriptions of every golden column are kept too (the golden file spells
    # the units' key ``unit``, today's parts ``units``)
    for fld in old.schema:
        got = new.schema.field(fld.name)
        assert set(got.metadata) == {b"units", b"description"}, fld.name
        assert field_units(got) == field_units(fld) == fld.metadata[b"unit"].decode(), fld.name
        assert got.metadata[b"description"] == fld.metadata[b"description"], fld.name
    _assert_same(_by_cell_replicate(new.to_pandas()), _by_cell_replicate(old.to_pandas()))


#: Columns that depend on the W-M phases or the initial state, i.e. on the instance id that
#: keys them; every other column of a (cell, replicate) is the same under both numberings.
KEYED = {"instance", "backlash_mean", "dte_initial", "dte_rate_initial", "poincare_dte"}


def test_keying_change_is_only_the_instance_id():
    """The cell-major golden table (format 1, ``instance = cell * replicates + replicate``)
    is reproduced bit for bit by today's engine given those old ids as keys; and per (cell,
    replicate) the parameters, draws and phase-independent derived values of the replicate-
    major golden table equal the old ones. So the regenerated table differs only by the
    keying change."""
    from gearsweep.study.config.design import build_design
    from gearsweep.study.config.studyfile import load

    study = load(DATA / "golden_study.toml")
    design = build_design(study)
    old = _by_cell_replicate(pq.read_table(DATA / "golden_study_cell_major.parquet").to_pandas())
    cell, rep = old["cell"].to_numpy(), old["replicate"].to_numpy()
    new_ids = rep * study.n_cells + cell
    result = gearsweep.run_ensemble(design.columns(new_ids), instance=old["instance"].to_numpy())
    again = pd.DataFrame({**design.parameters(new_ids), **result.stats, **result.derived})
    again["poincare_dte"] = list(result.strobes[:, :, 0])
    for name in ("cell", "replicate"):
        again[name] = old[name]
    again["instance"] = cell * study.replicates + rep
    _assert_same(again[list(old.columns)], old)
    new = _by_cell_replicate(pd.read_parquet(DATA / "golden_study.parquet"))
    assert list(new["instance"]) == list(new_ids)
    stats = set(result.stats) - {"dte_mean"}  # dte_mean below: statistics are keyed
    same = [c for c in old.columns if c not in KEYED | stats | {"dte_mean"}]
    assert {"cell", "replicate", "D", "load", "backlash", "mesh_damping", "dt"} <= set(same)
    _assert_same(new[same], old[same])
