"""The JAX peer of the lane benchmark (bench/jax_peer.py) integrates the same model: against
the Warp scalar kernel on a periodic case (no flank touches) the final state agrees to 1e-11
in float64 and 1e-3 in float32, and the RMS transmission error to 1e-12 / 1e-4; it refuses
what it does not model. (Its speed is measured by ``python -m gearsweep.bench.lanes --jax``,
never asserted.)"""

from __future__ import annotations

import numpy as np
import pytest

from gearsweep.bench import jax_peer
from gearsweep.bench.common import cols

pytestmark = pytest.mark.skipif(not jax_peer.available(), reason="JAX is not installed")


@pytest.mark.parametrize(
    ("precision", "state", "rms"), [("float64", 1e-11, 1e-12), ("float32", 1e-3, 1e-4)]
)
def test_jax_peer_reproduces_the_scalar_kernel_on_a_periodic_case(precision, state, rms):
    got = jax_peer.validate(precision, n=6, periods=12)
    assert got["touched"] == 0  # no impact: the kernel's substeps never ran
    assert got["state"] < state and got["dte_rms"] < rms, got


def test_jax_peer_refuses_what_it_does_not_model():
    c = cols(2, 1, "float64", {"lyapunov": "on"})
    with pytest.raises(ValueError, match="Lyapunov"):
        jax_peer.inputs(c, np.arange(2), "float64")
    c = cols(2, 1, "float64", {"ramp_time": 0.01})
    with pytest.raises(ValueError, match="ramp"):
        jax_peer.inputs(c, np.arange(2), "float64")


def test_gearsweep_bench_puts_the_jax_rows_beside_the_lane_rows():
    """The full ``gearsweep bench`` plan (not ``--quick``) has a JAX row for every lane row of
    a case the peer covers, at the same size and cores; ``--no-jax`` and ``--quick`` have none.
    (The configurations are built, not measured.)"""
    import argparse

    from gearsweep.bench import lanes
    from gearsweep.bench import run as bench_run

    def plan(**kw):
        base = {"quick": False, "device": "cpu", "sizes": "10000", "threads": "1,2"}
        base |= {"repeat": None, "target": None, "no_numba": True, "no_jax": False}
        return bench_run.make_plan(argparse.Namespace(**(base | kw)))

    full = plan()
    assert full.with_jax and not plan(no_jax=True).with_jax and not plan(quick=True).with_jax
    _, lane_cfgs = bench_run.measured_configs(full, 40, "cpu", {})
    peers = {(c.variant, c.precision, c.threads, c.n) for c in lane_cfgs if c.impl == lanes.JAX}
    covered = [c for c in lane_cfgs if c.impl.startswith(lanes.LANES) and "LLE" not in c.variant]
    assert peers and all((c.variant, c.precision, c.threads, c.n) in peers for c in covered)
    assert not any("LLE" in v for v, *_ in peers)
