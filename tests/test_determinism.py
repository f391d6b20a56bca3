"""Instance i's results do not depend on the ensemble size, the chunking or the thread count."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import run

from gearsweep.kernels import rng

SHORT = {
    "load": 150.0,
    "wm_phases": "random",
    "seed": 11,
    "n_max": 6,
    "warmup_periods": 3,
    "record_periods": 3,
}


def _draws(n: int) -> dict:
    """Per-instance D values keyed by instance id (counter-based, so independent of n)."""
    u = rng.uniform(5, np.arange(n), 99, 0)
    return dict(SHORT, D=1.1 + 0.8 * u)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype == object:
        return a.tolist() == b.tolist()
    return a.tobytes() == b.tobytes()


@pytest.fixture(scope="module")
def big():
    return run(_draws(1000), n=1000, history_ids=[7, 500])


def test_instance_alone_equals_instance_in_big_ensemble(big):
    cols = _draws(1000)
    one = run(dict(cols, D=cols["D"][7]), n=1, instance=[7], history_ids=[7])
    for name, values in one.stats.items():
        assert _same(values[0], big.stats[name][7]), name
    assert _same(one.state[0], big.state[7])
    for ch, series in one.histories[7].items():
        assert _same(series, big.histories[7][ch]), ch


@pytest.mark.parametrize(("threads", "chunks"), [(1, 1), (2, 2), (2, 7)])
def test_chunks_and_threads_bit_identical(big, threads, chunks):
    other = run(_draws(1000), n=1000, threads=threads, chunks=chunks, history_ids=[7, 500])
    assert _same(other.state, big.state)
    for name in big.stats:
        assert _same(other.stats[name], big.stats[name]), name
    assert _same(other.histories[500]["mesh_force"], big.histories[500]["mesh_force"])


@pytest.mark.parametrize("contact", ["linear", "hertz"])
def test_segmenting_is_invisible(contact):
    """One launch per mesh period gives the same bits as a single launch for the whole run
    (random phases put b_m jumps at every mesh period, where segments begin)."""
    settings = dict(_draws(50), contact=contact, lyapunov="on")
    one = run(settings, n=50, segment_periods=1)
    whole = run(settings, n=50, segment_periods=1000)
    assert _same(one.state, whole.state)
    assert _same(one.strobes, whole.strobes)


def test_random_phases_differ_between_instances_and_seeds():
    from gearsweep.kernels import wm

    n, valid = wm.term_indices(np.zeros(3, int), np.full(3, 10))
    a = wm.phases(
        np.array(["random"] * 3), seed=np.zeros(3, int), instance=np.arange(3), stream=1, n=n
    )
    b = wm.phases(
        np.array(["random"] * 3), seed=np.ones(3, int), instance=np.arange(3), stream=1, n=n
    )
    assert not np.allclose(a[0], a[1]) and not np.allclose(a, b)
    assert np.all((a >= 0) & (a < 2 * np.pi))


def test_uniform_generator_statistics():
    """Counter-based uniforms: mean, variance and lag-1 correlation of 1e6 draws."""
    u = rng.uniform(3, np.arange(1000)[:, None], 1, np.arange(1000)[None, :]).ravel()
    assert abs(u.mean() - 0.5) < 3e-3
    assert abs(u.var() - 1 / 12) < 1e-3
    assert abs(np.corrcoef(u[:-1], u[1:])[0, 1]) < 5e-3
