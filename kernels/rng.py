"""Counter-based random numbers: a value depends only on (seed, instance, stream, index).

Instance ``i`` therefore gets the same draws whatever the ensemble size, the chunking or the
device. The "instance" counter is the id that keys the draws: the instance id, or under a study's
``pairing = "replicate"`` (common random numbers) its replicate number. The mixer is
SplitMix64's finaliser applied to a combination of the four counters
(statistically good, not cryptographic); it runs vectorised in NumPy ``uint64`` arithmetic.
"""

from __future__ import annotations

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)

#: Stream numbers used by the project (one per kind of draw).
STREAM_WM_PHASE_PINION = 1
STREAM_WM_PHASE_GEAR = 2
STREAM_INITIAL = 3  # index 0: delta_0, index 1: delta_dot_0 (initial = 'random')


def _mix(x: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser of ``x`` (uint64, wraps modulo 2**64)."""
    with np.errstate(over="ignore"):
        x = (x ^ (x >> np.uint64(30))) * _M1
        x = (x ^ (x >> np.uint64(27))) * _M2
        return x ^ (x >> np.uint64(31))


def uniform(seed: int, instance: np.ndarray, stream: int, index: np.ndarray) -> np.ndarray:
    """Uniform variates in [0, 1) keyed by counters; broadcasts ``instance`` against ``index``.

    Args:
        seed: study seed (0 <= seed < 2**63).
        instance: instance ids (non-negative integers).
        stream: kind of draw (see the ``STREAM_*`` constants).
        index: position inside the stream (e.g. the W-M term number).
    """
    inst = np.asarray(instance, dtype=np.uint64)
    idx = np.asarray(index, dtype=np.uint64)
    with np.errstate(over="ignore"):
        x = _mix(np.uint64(seed) * _GOLDEN + np.uint64(0x632BE59BD9B4E019))
        x = _mix(x ^ (inst * _GOLDEN + np.uint64(stream)))
        x = _mix(x ^ (idx * _M1 + np.uint64(0x2545F4914F6CDD1D)))
    return (x >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)
