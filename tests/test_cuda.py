"""The same kernels on CUDA (skipped where Warp sees no GPU): statistics agree with the CPU."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from conftest import run

wp.init()
HAS_CUDA = wp.is_cuda_available()
pytestmark = [pytest.mark.cuda, pytest.mark.skipif(not HAS_CUDA, reason="no CUDA device")]

SETTINGS = {
    "load": 5000.0,
    "wm_phases": "random",
    "seed": 9,
    "warmup_periods": 20,
    "record_periods": 10,
    "lyapunov": "on",
}


@pytest.mark.parametrize(("precision", "tol"), [("float64", 1e-9), ("float32", 1e-3)])
def test_cuda_matches_cpu(precision, tol):
    """Periodic orbits: CPU and GPU differ only by rounding (libm vs CUDA intrinsics)."""
    cpu = run(dict(SETTINGS, precision=precision), n=64)
    gpu = run(dict(SETTINGS, precision=precision), n=64, device="cuda:0")
    for name in ("dte_rms", "force_std", "omega_pinion_std", "lle"):
        assert np.allclose(gpu.stats[name], cpu.stats[name], rtol=tol, atol=0), name
    assert list(gpu.stats["regime"]) == list(cpu.stats["regime"])


def test_cuda_histories_and_strobes():
    gpu = run(dict(SETTINGS), n=8, device="cuda:0", history_ids=[3])
    cpu = run(dict(SETTINGS), n=8, history_ids=[3])
    assert np.allclose(
        gpu.histories[3]["mesh_force"], cpu.histories[3]["mesh_force"], rtol=1e-6, atol=1e-6
    )
    assert np.allclose(gpu.strobes, cpu.strobes, rtol=1e-6, atol=1e-15)
