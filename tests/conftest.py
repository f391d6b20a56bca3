"""Shared helpers for the tests: run instances through the real CLI-facing stack."""

from __future__ import annotations

import numpy as np
import pytest

from study import engine, keys


def run(settings: dict, n: int = 1, **kwargs) -> engine.EnsembleResult:
    """Resolve ``settings`` for ``n`` instances (ids 0..n-1) and run them on the CPU."""
    cols = keys.resolve(settings, n)
    return engine.run_ensemble(cols, kwargs.pop("instance", np.arange(n)), **kwargs)


@pytest.fixture
def runner():
    return run
