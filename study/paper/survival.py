"""Settling time as survival data (claim 1e): a run that never settles within its record is
right-censored at the end of the record, not a value. Kaplan-Meier medians per D with their
95 % intervals (``scipy.stats.ecdf`` on ``scipy.stats.CensoredData``; log-log pointwise bands,
the median interval where the band crosses 1/2, Brookmeyer & Crowley 1982) and the log-rank test
for a trend of the hazard across D (Tarone 1975): scores w = D, statistic
U = sum over event times of (sum of w over the events - d_j * mean of w over the risk set),
with its permutation (hypergeometric) variance; for two groups z^2 is the log-rank chi-square
(``scipy.stats.logrank``)."""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy import stats as sps

CONF_LEVEL = 0.95


def km_median(time: np.ndarray, event: np.ndarray) -> tuple[float, float, float]:
    """Kaplan-Meier median [s] of durations ``time`` (``event`` true: observed, false:
    right-censored) with its 95 % interval: (median, low, high), ``inf`` where the survival
    curve (or its band) never falls to 1/2 within the data, NaN without data."""
    time = np.asarray(time, dtype=float)
    event = np.asarray(event, dtype=bool)
    if len(time) == 0:
        return math.nan, math.nan, math.nan
    if not event.any():
        return math.inf, math.inf, math.inf
    data = sps.CensoredData(uncensored=time[event], right=time[~event])
    sf = sps.ecdf(data).sf
    with warnings.catch_warnings():  # the log-log band is undefined where S is 0 or 1: NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        band = sf.confidence_interval(CONF_LEVEL, method="log-log")

    def crossing(t: np.ndarray, p: np.ndarray) -> float:
        below = np.flatnonzero(np.nan_to_num(p, nan=1.0) <= 0.5 + 1e-12)
        return float(t[below[0]]) if len(below) else math.inf

    t = sf.quantiles
    return (
        crossing(t, sf.probabilities),
        crossing(t, band.low.probabilities),
        crossing(t, band.high.probabilities),
    )


def logrank_trend(time: np.ndarray, event: np.ndarray, score: np.ndarray) -> tuple[float, float]:
    """(z, two-sided p) of the log-rank trend test of durations against ``score`` (e.g. D):
    z > 0 where the hazard rises with the score (shorter durations at higher scores)."""
    time = np.asarray(time, dtype=float)
    event = np.asarray(event, dtype=bool)
    w = np.asarray(score, dtype=float)
    u = v = 0.0
    for tj in np.unique(time[event]):
        risk = time >= tj
        n = int(risk.sum())
        dead = event & (time == tj)
        d = int(dead.sum())
        s1, s2 = w[risk].sum(), (w[risk] ** 2).sum()
        u += w[dead].sum() - d * s1 / n
        if n > 1:
            v += d * (n - d) / (n - 1) * (s2 / n - (s1 / n) ** 2)
    if v <= 0:
        return math.nan, math.nan
    z = u / math.sqrt(v)
    return z, float(2 * sps.norm.sf(abs(z)))
