"""Nothing a user sees changes in a refactor: the golden tables of ``tests/data`` (written by
the code before the package refactor, see ``tests/golden_cases.py``) are reproduced bit for
bit. Columns added since (new statistics) are allowed; every golden column must be equal."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from golden_cases import golden_table

import gearsweep
from gearsweep.study import cli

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


@pytest.mark.slow
def test_study_dataset_is_bit_identical(tmp_path):
    out = tmp_path / "golden"
    assert cli.main(["run", str(DATA / "golden_study.toml"), "--output", str(out)]) == 0
    parts = sorted((out / "instances").glob("part-*.parquet"))
    new = pq.read_table(parts[0]).replace_schema_metadata(None)
    old = pq.read_table(DATA / "golden_study.parquet")
    # the units and descriptions of every golden column are kept too
    for fld in old.schema:
        assert new.schema.field(fld.name).metadata == fld.metadata, fld.name
    _assert_same(new.to_pandas(), old.to_pandas())
