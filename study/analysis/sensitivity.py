"""Global sensitivity indices of a dataset: which drawn or swept parameters drive irregular
motion (and any chosen statistic), with bootstrap intervals and design-respecting nulls.

* A study designed for it (``[sampling] method = "saltelli"``): first-order and total Sobol
  indices (``SALib.analyze.sobol``) of the random parameters, per grid cell (the Saltelli
  design is built within each cell, so the grid parameters are fixed there).
* Any other dataset, three views that respect the design (grid factors crossed, drawn inputs
  within each grid cell):

  - ``pawn``: the given-data PAWN index (a distribution-based measure; KS distances as
    ``scipy.stats.ks_2samp``) of every varying grid and random parameter, against a
    **stratified permutation null**: the parameter is permuted only within the cells of the
    other grid factors (a drawn input within the grid cells), so the null keeps the balance of
    the design. ``pawn_null`` is the null's mean (``high``: its 95 % point), ``pawn_excess`` =
    pawn - null with a percentile-bootstrap interval, ``p`` the permutation p-value.
  - ``anova`` (a full factorial grid): the exact variance decomposition of the output into the
    cell means' main effects, two-factor interactions, higher-order interactions and the
    within-cell variance (replicates, drawn inputs, W-M phases); each share of the total
    variance with a bootstrap interval (instances resampled within cells). A main effect's share
    is the first-order index of a grid factor; its ``p`` is a stratified permutation p-value.
  - ``mantel`` (a 0/1 output, e.g. ``irregular``): the Mantel (1963) trend test of the flag
    against each parameter's values, stratified by the cells of the other grid factors
    (the stratified Cochran-Armitage / linear-by-linear test); value z, two-sided normal ``p``.

An output without variation gets ``undefined (no variance)`` (NaN values) for every index.

The output "irregular" (the default) is the 0/1 indicator of
:func:`gearsweep.study.analysis.maps.irregular` over the settled, non-diverged instances: its
first-order index is the share of the variance of the indicator, i.e. of P(irregular),
explained by one parameter. Unsettled and diverged instances are dropped from it (counted in
the ``dropped`` column), as diverged instances (NaN statistics) are from a statistic's
analysis. Statistics cover the recorded window of each instance. The output "unstable" is the
old rule (:func:`gearsweep.study.analysis.maps.unstable`: chaotic or diverged or aperiodic-DSI,
every instance counted), kept so that scripts that asked for it still run.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Sequence

import numpy as np
import pandas as pd
from scipy import stats as sps

from gearsweep.errors import InputError
from gearsweep.study.analysis import maps

#: Columns of the result table.
COLUMNS = (
    "output",
    "parameter",
    "method",
    "index",
    "value",
    "low",
    "high",
    "p",
    "n",
    "dropped",
    "cell",
    "note",
)
CONF_LEVEL = 0.95
#: The note of every index of an output that does not vary.
UNDEFINED = "undefined (no variance)"
#: Said when ``--of`` names the old rule.
OLD_RULE_NOTE = (
    "--of unstable is the old rule (chaotic or diverged or aperiodic-DSI, every instance "
    "counted); the maps use 'irregular' (chaotic or aperiodic-DSI over the settled, "
    "non-diverged instances)"
)
#: PAWN conditioning groups per input (and the most levels treated as discrete).
SLICES = 10
#: Fewest instances for given-data indices.
MIN_GIVEN_DATA = 50
#: Permutations of the stratified nulls (p-values resolve 1 / (PERMUTATIONS + 1)).
PERMUTATIONS = 999
#: Most output values the decomposition's resamples or permutations hold at once (in blocks).
BLOCK_VALUES = 4_000_000
#: Permutations of a 0/1 output's table drawn at once (:func:`dealt_ones`).
DRAW_CHUNK = 64
#: Parameter names of the decomposition's rest terms.
HIGHER_ORDER, WITHIN = "(higher-order interactions)", "(within cells)"

#: (value, low, high, p) arrays over the names of one index.
Interval = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _rows(output, names, method, index, interval, n, dropped, cell, note="") -> list[dict]:
    """Result rows of one index; ``interval`` = (value, low, high[, p]) arrays over ``names``."""
    value, low, high, *rest = interval
    p = rest[0] if rest else np.full(len(names), np.nan)
    return [
        {
            "output": output,
            "parameter": name,
            "method": method,
            "index": index,
            "value": float(v),
            "low": float(lo),
            "high": float(hi),
            "p": float(pv),
            "n": int(n),
            "dropped": int(dropped),
            "cell": cell,
            "note": note,
        }
        for name, v, lo, hi, pv in zip(names, value, low, high, p, strict=True)
    ]


def sobol_saltelli(
    y: np.ndarray, names: list[str], *, resamples: int, seed: int
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """First-order and total Sobol indices (value, low, high of SALib's 95 % bootstrap
    interval, value -+ 1.96 std) from outputs ``y`` in the order of a Saltelli design without
    second-order rows."""
    from SALib.analyze import sobol

    problem = {"num_vars": len(names), "names": names, "bounds": [[0.0, 1.0]] * len(names)}
    res = sobol.analyze(
        problem,
        np.asarray(y, dtype=float),
        calc_second_order=False,
        num_resamples=resamples,
        conf_level=CONF_LEVEL,
        seed=seed,
    )
    return {k: (res[k], res[k] - res[f"{k}_conf"], res[k] + res[f"{k}_conf"]) for k in ("S1", "ST")}


def stratified_permutation(gen: np.random.Generator, strata: np.ndarray) -> np.ndarray:
    """A random row permutation that maps every row to a row of the same stratum (``x[perm]``
    shuffles ``x`` within each stratum only)."""
    base = np.argsort(strata, kind="stable")
    u = gen.random(len(strata))
    shuffled = None
    if len(strata) and strata.min() >= 0 and strata.max() < 1 << 10:
        # u = k / 2^53 exactly (k < 2^53): one int64 key (stratum, k) orders the rows as
        # lexsort((u, strata)) does; an unstable sort is that order unless two keys tie
        key = strata.astype(np.int64) << 53 | (u * 2.0**53).astype(np.int64)
        shuffled = np.argsort(key)
        ranked = key[shuffled]
        if (ranked[1:] == ranked[:-1]).any():
            shuffled = None
    if shuffled is None:
        shuffled = np.lexsort((u, strata))
    perm = np.empty(len(strata), dtype=np.int64)
    perm[base] = shuffled
    return perm


def permutation_p(observed: float, null: np.ndarray) -> float:
    """One-sided permutation p-value (1 + #{null >= observed}) / (1 + #null) (Phipson & Smyth
    2010: never 0)."""
    return float((1 + np.sum(null >= observed - 1e-12 * abs(observed))) / (1 + len(null)))


def pawn_given_data(
    x: np.ndarray,
    y: np.ndarray,
    names: list[str],
    *,
    resamples: int,
    seed: int,
    strata: list[np.ndarray] | None = None,
    permutations: int = PERMUTATIONS,
) -> dict[str, Interval]:
    """Given-data PAWN index of inputs ``x`` [N, d] on output ``y`` against a stratified
    permutation null: (value, low, high, p) of ``pawn`` (p: the permutation p-value),
    ``pawn_null`` (the null's mean; high: its 95 % point) and ``pawn_excess`` (pawn - null mean,
    with the 95 % percentile interval of the index over ``resamples`` row resamples less their
    mean null level, a permuted copy's index on the same resamples: the ties of a resample
    raise both alike).

    PAWN (Pianosi & Wagener 2015): the median, over conditioning groups of one input, of the
    Kolmogorov-Smirnov distance between the output's distribution in the group and overall.
    Groups: each level of an input with at most :data:`SLICES` distinct values (a grid axis),
    else :data:`SLICES` equal-probability slices. ``strata[j]``: the stratum of each row for
    input j (the cell of the other grid factors; None: one stratum, a plain permutation). A
    finite sample gives every input a positive KS distance; the permutation null measures that
    bias within the design."""
    if len(y) < MIN_GIVEN_DATA:
        raise InputError(
            f"given-data indices need at least {MIN_GIVEN_DATA} instances with a finite output "
            f"(got {len(y)}): run more replicates"
        )
    gen = np.random.default_rng(seed)
    d = len(names)
    strata = strata or [np.zeros(len(y), dtype=np.int64)] * d
    groups = [_groups(x[:, j]) for j in range(d)]
    if is_binary(y):
        return pawn_counts(gen, groups, strata, y, resamples=resamples, permutations=permutations)
    ranked = _ranked(y)  # y sorted once for the index and every permutation
    value = np.array([_pawn(g, ranked) for g in groups])
    null = np.empty((permutations, d))
    for b in range(permutations):
        for j, (g, s) in enumerate(zip(groups, strata, strict=True)):
            null[b, j] = _pawn(g[stratified_permutation(gen, s)], ranked)
    boot, dummy = np.empty((resamples, d)), np.empty((resamples, d))
    for b in range(resamples):
        r = gen.integers(0, len(y), len(y))
        ranked_r = _ranked(y[r])  # once per resample, for every input and its permuted copy
        for j, (g, s) in enumerate(zip(groups, strata, strict=True)):
            boot[b, j] = _pawn(g[r], ranked_r)
            dummy[b, j] = _pawn(g[stratified_permutation(gen, s)][r], ranked_r)
    return _pawn_result(value, null, boot, dummy)


def _pawn_result(
    value: np.ndarray, null: np.ndarray, boot: np.ndarray, dummy: np.ndarray
) -> dict[str, Interval]:
    """:func:`pawn_given_data`'s indices from the observed PAWN [d], its permutation null
    [permutations, d], the bootstrap resamples [resamples, d] and their permuted copies."""
    d = len(value)
    # the resamples' null level (ties raise it) averaged over all resamples, so the interval
    # carries the sampling spread of the index and not a second, permuted copy's noise
    excess = boot - dummy.mean(axis=0)
    alpha = 100 * (1 - CONF_LEVEL) / 2
    elo, ehi = np.percentile(excess, [alpha, 100 - alpha], axis=0)
    p = np.array([permutation_p(value[j], null[:, j]) for j in range(d)])
    none = np.full(d, np.nan)
    mean = null.mean(axis=0)
    return {
        "pawn": (value, none, none, p),
        "pawn_null": (mean, none, np.percentile(null, 100 * CONF_LEVEL, axis=0), none),
        "pawn_excess": (value - mean, elo, ehi, p),
    }


def _groups(col: np.ndarray) -> np.ndarray:
    """Conditioning group index per instance (levels, or equal-probability slices)."""
    levels, inverse = np.unique(col, return_inverse=True)
    if len(levels) <= SLICES:
        return inverse
    edges = np.quantile(col, np.linspace(0.0, 1.0, SLICES + 1))
    return np.clip(np.searchsorted(edges, col, side="right") - 1, 0, SLICES - 1)


def _ranked(y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What :func:`_pawn` needs of an output ``y``: (sort order, the run of equal values of
    each sorted position, the overall ECDF at the end of each run)."""
    order = np.argsort(y, kind="stable")
    ys = y[order]
    last = np.append(ys[1:] != ys[:-1], True)  # the last of each run of equal values
    run = np.concatenate(([0], np.cumsum(last[:-1])))
    return order, run, (np.flatnonzero(last) + 1.0) / len(y)


def _pawn(group: np.ndarray, ranked: tuple[np.ndarray, np.ndarray, np.ndarray]) -> float:
    """Median over the non-empty groups of the two-sample Kolmogorov-Smirnov distance between
    the output in the group and the output overall (``ranked``: :func:`_ranked` of it;
    ``scipy.stats.ks_2samp``'s statistic, computed for all groups at once from the ECDFs at
    the distinct output values)."""
    order, run, ecdf = ranked
    width = int(group.max()) + 1
    # per (run of equal output values, group) counts, accumulated over the runs: the group's
    # ECDF numerators at the distinct values; the empty groups dropped
    counts = np.bincount(run * width + group[order], minlength=len(ecdf) * width)
    cum = np.cumsum(counts.reshape(len(ecdf), width), axis=0)
    cum = cum[:, cum[-1] > 0]
    ecdf_g = cum / cum[-1]
    return float(np.median(np.abs(ecdf_g - ecdf[:, None]).max(axis=0)))


def is_binary(y: np.ndarray) -> bool:
    """Whether every value of ``y`` is 0 or 1 (a flag such as ``irregular``)."""
    return bool(np.isin(y, (0.0, 1.0)).all())


def dealt_ones(
    gen: np.random.Generator, rows: np.ndarray, ones: np.ndarray, draws: int
) -> np.ndarray:
    """The 1s of a 0/1 output per (stratum, group) [draws, S, G] when the group labels are
    permuted within each stratum: stratum s has ``rows[s].sum()`` rows, ``ones[s]`` of them 1s,
    and group g keeps ``rows[s, g]`` of its rows, so its 1s are multivariate hypergeometric
    (drawn as successive hypergeometric draws, group by group). This is the exact distribution
    of the counts that :func:`stratified_permutation` of the labels gives, at the cost of the
    table instead of the rows."""
    n_strata, n_groups = rows.shape
    out = np.empty((draws, n_strata, n_groups), dtype=np.int64)
    # in chunks of DRAW_CHUNK draws (each group's draws of a chunk at once): the same draws
    # whatever blocks of whole chunks a caller asks for
    for c in range(0, draws, DRAW_CHUNK):
        m = min(DRAW_CHUNK, draws - c)
        good = np.broadcast_to(ones, (m, n_strata)).astype(np.int64)
        left = np.broadcast_to(rows.sum(axis=1), (m, n_strata)).astype(np.int64)
        for g in range(n_groups):
            take = np.broadcast_to(rows[:, g], (m, n_strata))
            out[c : c + m, :, g] = gen.hypergeometric(good, left - good, take)
            good = good - out[c : c + m, :, g]
            left = left - take
    return out


def _chunked_block(values_per_draw: int) -> int:
    """Draws per block of :func:`dealt_ones` within :data:`BLOCK_VALUES`: whole chunks."""
    return max(1, BLOCK_VALUES // (values_per_draw * DRAW_CHUNK)) * DRAW_CHUNK


def _tables(group: np.ndarray, stratum: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
    """(rows, ones) [S, G] of a 0/1 output ``y`` per (stratum, group) (codes from 0)."""
    n_strata, n_groups = int(stratum.max()) + 1, int(group.max()) + 1
    key = stratum.astype(np.int64) * n_groups + group
    shape = (n_strata, n_groups)
    rows = np.bincount(key, minlength=n_strata * n_groups).reshape(shape)
    ones = np.bincount(key[y == 1.0], minlength=n_strata * n_groups).reshape(shape)
    return rows, ones


def _pawn_binary(zeros: np.ndarray, size: np.ndarray) -> np.ndarray:
    """PAWN of a 0/1 output from its 0s [..., G] and rows [..., G] per group: the median over
    the non-empty groups of the KS distance |zeros_g / n_g - zeros / N| (the two ECDFs differ
    only below 1; the values :func:`_pawn` computes from the rows, bit for bit)."""
    total = (zeros.sum(axis=-1) / size.sum(axis=-1))[..., None]
    with np.errstate(invalid="ignore", divide="ignore"):
        ks = np.where(size > 0, np.abs(zeros / size - total), np.nan)
    return np.nanmedian(ks, axis=-1)


def _group_ones(
    gen: np.random.Generator, rows: np.ndarray, ones: np.ndarray, draws: int
) -> np.ndarray:
    """The 1s per group [draws, G] of :func:`dealt_ones`, summed over the strata."""
    return dealt_ones(gen, rows, ones, draws).sum(axis=1)


def _cell_components(
    gen: np.random.Generator,
    rows: np.ndarray,
    ones: np.ndarray,
    cell: tuple[np.ndarray, np.ndarray],
    count: np.ndarray,
    shape: tuple[int, ...],
    draws: int,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_components` of ``draws`` permutations of a 0/1 output: the 1s of each stratum
    (``rows``, ``ones`` per (stratum, level)) dealt to its cells, read per cell at
    ``cell`` = (stratum, level) of every cell."""
    k = dealt_ones(gen, rows, ones, draws)[:, cell[0], cell[1]].astype(float)
    return _components(k, k, count, shape)


def _resampled_pawn(
    gen: np.random.Generator, n: int, ones: np.ndarray, size: np.ndarray
) -> np.ndarray:
    """PAWN [B] of ``n`` rows resampled with replacement from each of B tables of a 0/1 output
    (``ones`` [B, G] 1s among groups of ``size`` [G] rows): multinomial over the (group,
    value) cells."""
    pvals = np.stack([size - ones, ones], axis=-1).reshape(len(ones), -1) / n
    drawn = gen.multinomial(n, pvals).reshape(len(ones), -1, 2)
    return _pawn_binary(drawn[..., 0], drawn.sum(axis=-1))


def pawn_counts(
    gen: np.random.Generator,
    groups: list[np.ndarray],
    strata: list[np.ndarray],
    y: np.ndarray,
    *,
    resamples: int,
    permutations: int,
) -> dict[str, Interval]:
    """:func:`pawn_given_data` of a 0/1 output from its (stratum, group) tables: the same
    index, and nulls and resamples of the same distributions as the row-level ones (the
    permuted tables by :func:`dealt_ones`; a resample of the N rows is multinomial over the
    (group, value) cells of the table, drawn per input: only each input's own distribution
    enters its interval), at a cost that does not grow with N beyond one pass to count."""
    n, d = len(y), len(groups)
    value, null = np.empty(d), np.empty((permutations, d))
    boot, dummy = np.empty((resamples, d)), np.empty((resamples, d))
    for j, (g, s) in enumerate(zip(groups, strata, strict=True)):
        rows, ones = _tables(g, s, y)
        size, ones_g = rows.sum(axis=0), ones.sum(axis=0)
        value[j] = _pawn_binary(size - ones_g, size)
        block = _chunked_block(rows.size)
        deal = functools.partial(_group_ones, gen, rows, ones.sum(axis=1))
        dealt = np.concatenate(_in_blocks(permutations, block, deal))
        null[:, j] = _pawn_binary(size - dealt, np.broadcast_to(size, dealt.shape))
        boot[:, j] = _resampled_pawn(gen, n, np.broadcast_to(ones_g, (resamples, len(size))), size)
        permuted = np.concatenate(_in_blocks(resamples, block, deal))
        dummy[:, j] = _resampled_pawn(gen, n, permuted, size)
    return _pawn_result(value, null, boot, dummy)


def factorial_cells(codes: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]] | None:
    """(flat cell index per row, levels per factor) of level codes [N, k] (0 .. L_f - 1), or
    None unless they form a full factorial with at least 2 rows in every cell."""
    if codes.shape[1] == 0:
        return None
    shape = tuple(int(c.max()) + 1 for c in codes.T)
    flat = np.ravel_multi_index(tuple(codes.T), shape).astype(np.int64)
    if np.bincount(flat, minlength=math.prod(shape)).min() < 2:
        return None
    return flat, shape


def _terms(k: int) -> list[tuple[int, ...]]:
    """Main effects and two-factor interactions of k factors."""
    return [(a,) for a in range(k)] + list(itertools.combinations(range(k), 2))


def _decompose(
    ys: np.ndarray, flat: np.ndarray, shape: tuple[int, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """Variance components of outputs ``ys`` [B, N] (rows of each cell ``flat``, a full
    factorial of ``shape``): ([B, terms + 2] the main effects, two-factor interactions, the
    higher-order rest and the within-cell part, [B] the total: the variance of the equally
    weighted cell means plus their mean within-cell variance, so the parts sum to it).

    The plug-in component of a term, (1 / C) ||P_T m||^2 over the C cell means m, carries the
    sampling noise of the means: its expectation exceeds the true component by df_T v / C
    (v: the mean over cells of s_c^2 / n_c, df_T: the term's degrees of freedom; the diagonal
    of the projector P_T is df_T / C). That bias is subtracted (the method-of-moments ANOVA
    estimate, which is unbiased and may be negative where a term has no effect) and assigned
    to the within-cell part."""
    n_cells = math.prod(shape)
    order = np.argsort(flat, kind="stable")
    sorted_ys = ys[:, order]
    start = np.searchsorted(flat[order], np.arange(n_cells))  # every cell has rows
    count = np.bincount(flat, minlength=n_cells).astype(float)
    # per-row sums in the rows' order: a row's components do not depend on how many rows
    # are decomposed at once (a matrix product's do, in the last bits)
    sums = np.add.reduceat(sorted_ys, start, axis=1)
    return _components(sums, np.add.reduceat(sorted_ys**2, start, axis=1), count, shape)


def _components(
    sums: np.ndarray, squares: np.ndarray, count: np.ndarray, shape: tuple[int, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_decompose` from the sums and sums of squares [B, C] of the output per cell
    (``count`` rows in each)."""
    n_cells = math.prod(shape)
    mean = sums / count
    pop = (squares / count - mean**2).clip(min=0.0)
    noise = (pop / (count - 1.0)).mean(axis=1) / n_cells  # v / C
    m = mean.reshape(len(sums), *shape)
    axes = tuple(range(1, len(shape) + 1))
    grand = m.mean(axis=axes, keepdims=True)
    total = ((m - grand) ** 2).mean(axis=axes) + pop.mean(axis=1)
    marg: dict[tuple[int, ...], np.ndarray] = {}
    comps, dfs = [], []
    for term in _terms(len(shape)):
        other = tuple(a + 1 for a in range(len(shape)) if a not in term)
        e = m.mean(axis=other, keepdims=True) - grand
        for sub in [t for t in marg if set(t) < set(term)]:
            e = e - marg[sub]
        marg[term] = e
        comps.append((np.broadcast_to(e, m.shape) ** 2).mean(axis=axes))
        dfs.append(math.prod(shape[a] - 1 for a in term))
    between = ((m - grand) ** 2).mean(axis=axes)
    rest = between - np.sum(comps, axis=0)
    dfs.append(n_cells - 1 - sum(dfs))
    raw = np.column_stack([*comps, rest])
    parts = raw - np.outer(noise, dfs)
    return np.column_stack([parts, total - parts.sum(axis=1)]), total


def _in_blocks(count: int, block: int, draw: Callable[[int], object]) -> list:
    """``draw(m)`` for consecutive blocks of at most ``block`` of ``count`` draws."""
    return [draw(min(block, count - i)) for i in range(0, count, block)]


def _blocks(
    count: int, block: int, part: Callable[[int], tuple[np.ndarray, np.ndarray]]
) -> tuple[np.ndarray, np.ndarray]:
    """``part(m)`` for consecutive blocks of at most ``block`` of ``count`` rows, its two
    results stacked along the first axis."""
    results = _in_blocks(count, block, part)
    return np.concatenate([r[0] for r in results]), np.concatenate([r[1] for r in results])


def factorial_decomposition(
    codes: np.ndarray,
    y: np.ndarray,
    names: list[str],
    *,
    resamples: int,
    seed: int,
    permutations: int = PERMUTATIONS,
) -> tuple[list[str], list[str], Interval] | None:
    """Exact variance decomposition of ``y`` on a full factorial of grid factors ``names``
    (level codes [N, k]): (term names, index kinds, (share, low, high, p)) over the main
    effects (``main``), two-factor interactions (``interaction``), the higher-order rest and the
    within-cell variance, as shares of the total variance (they sum to 1). Intervals:
    percentile bootstrap, rows resampled within their cell; p of a main effect: its share's
    stratified permutation p-value (the factor permuted within the cells of the others). None
    when the grid is not a full factorial with 2 or more rows per cell."""
    cells = factorial_cells(codes)
    if cells is None:
        return None
    flat, shape = cells
    k = len(shape)
    parts, total = _decompose(y[None, :], flat, shape)
    share = parts[0] / total[0]
    gen = np.random.default_rng(seed)
    if is_binary(y):
        bparts, btotal, null = _decomposition_counts(gen, flat, shape, y, resamples, permutations)
    else:
        bparts, btotal, null = _decomposition_rows(
            gen, codes, flat, shape, y, resamples, permutations
        )
    alpha = 100 * (1 - CONF_LEVEL) / 2
    # a resample without variance (every drawn row equal, e.g. a rare outcome not drawn) has no
    # shares: it is left out of the percentiles (before, 0 / 0 made the whole interval NaN);
    # NaN only where no resample varies
    varies = btotal > 0
    lo, hi = np.full(len(share), np.nan), np.full(len(share), np.nan)
    if varies.any():
        ratios = bparts[varies] / btotal[varies, None]
        lo, hi = np.percentile(ratios, [alpha, 100 - alpha], axis=0)
    p = np.full(len(share), np.nan)
    for a, (nparts, ntotal) in enumerate(null):
        p[a] = permutation_p(share[a], nparts[:, a] / ntotal)
    terms = _terms(k)
    labels = [":".join(names[a] for a in t) for t in terms] + [HIGHER_ORDER, WITHIN]
    kinds = ["main" if len(t) == 1 else "interaction" for t in terms] + ["interaction", "within"]
    if k <= 2:  # no higher-order term
        keep = [i for i, lab in enumerate(labels) if lab != HIGHER_ORDER]
        labels, kinds = [labels[i] for i in keep], [kinds[i] for i in keep]
        share, lo, hi, p = share[keep], lo[keep], hi[keep], p[keep]
    return labels, kinds, (share, lo, hi, p)


#: Resampled components (parts [B, terms + 2], total [B]) and per main effect the same of
#: its permutations.
Resampled = tuple[np.ndarray, np.ndarray, list[tuple[np.ndarray, np.ndarray]]]


def _other_strata(codes: np.ndarray, shape: tuple[int, ...], a: int) -> np.ndarray:
    """The cell of the factors other than ``a`` of every row of ``codes`` (0 with one)."""
    others = [b for b in range(len(shape)) if b != a]
    if not others:
        return np.zeros(len(codes), dtype=np.int64)
    return np.ravel_multi_index(tuple(codes[:, b] for b in others), [shape[b] for b in others])


def _decomposition_rows(
    gen: np.random.Generator,
    codes: np.ndarray,
    flat: np.ndarray,
    shape: tuple[int, ...],
    y: np.ndarray,
    resamples: int,
    permutations: int,
) -> Resampled:
    """The decomposition's resamples (rows drawn within their cell) and each main effect's
    stratified permutations, row by row (any output)."""
    order = np.argsort(flat, kind="stable")
    start = np.searchsorted(flat[order], flat[order])
    size = np.bincount(flat)[flat[order]]
    # resamples and permutations in blocks of at most BLOCK_VALUES values (the same draws in
    # the same order: [B, N] arrays of every resample at once took 2.9 GB at N = 10^5)
    block = max(1, BLOCK_VALUES // len(y))
    bparts, btotal = _blocks(
        resamples,
        block,
        lambda m: _decompose(
            y[order[start + (gen.random((m, len(y))) * size).astype(np.int64)]],
            flat[order],
            shape,
        ),
    )
    null = []
    for a in range(len(shape)):
        strata = _other_strata(codes, shape, a)
        null.append(
            _blocks(
                permutations,
                block,
                lambda m, s=strata: _decompose(
                    y[np.array([stratified_permutation(gen, s) for _ in range(m)])], flat, shape
                ),
            )
        )
    return bparts, btotal, null


def _decomposition_counts(
    gen: np.random.Generator,
    flat: np.ndarray,
    shape: tuple[int, ...],
    y: np.ndarray,
    resamples: int,
    permutations: int,
) -> Resampled:
    """:func:`_decomposition_rows` of a 0/1 output from its 1s per cell, with the same
    distributions: a cell's resample holds Binomial(n_c, k_c / n_c) 1s, a main effect's
    permutation deals each stratum's 1s to its cells (:func:`dealt_ones`); the sums of
    squares equal the sums. The cost does not grow with N."""
    n_cells = math.prod(shape)
    count = np.bincount(flat, minlength=n_cells)
    ones = np.bincount(flat[y == 1.0], minlength=n_cells)
    fcount = count.astype(float)
    block = _chunked_block(n_cells)

    def resampled(m: int) -> tuple[np.ndarray, np.ndarray]:
        k = gen.binomial(count, ones / count, size=(m, n_cells)).astype(float)
        return _components(k, k, fcount, shape)

    bparts, btotal = _blocks(resamples, block, resampled)
    cell_codes = np.column_stack(np.unravel_index(np.arange(n_cells), shape))
    null = []
    for a in range(len(shape)):
        stratum = _other_strata(cell_codes, shape, a)
        level = cell_codes[:, a]
        rows, cell_ones = (np.zeros((stratum.max() + 1, shape[a]), np.int64) for _ in range(2))
        rows[stratum, level], cell_ones[stratum, level] = count, ones

        deal = functools.partial(
            _cell_components, gen, rows, cell_ones.sum(axis=1), (stratum, level), fcount, shape
        )
        null.append(_blocks(permutations, block, deal))
    return bparts, btotal, null


def mantel_trend(x: np.ndarray, y: np.ndarray, strata: np.ndarray) -> tuple[float, float]:
    """Mantel's (1963) stratified trend test of ``y`` (e.g. a 0/1 flag) against scores ``x``:
    z = (T - E T) / sqrt(Var T), T = sum x y, with the permutation moments within each stratum
    (E T_h = n_h mean(x)_h mean(y)_h, Var T_h = Sxx_h Syy_h / (n_h - 1)); two-sided normal p.
    One stratum: z^2 = (N - 1) r^2, the Mantel-Haenszel M^2 (Agresti 2002, section 3.4)."""
    t = e = v = 0.0
    for h in np.unique(strata):
        sel = strata == h
        n = int(sel.sum())
        if n < 2:
            continue
        xh, yh = x[sel], y[sel]
        t += float(xh @ yh)
        e += n * xh.mean() * yh.mean()
        v += float(((xh - xh.mean()) ** 2).sum() * ((yh - yh.mean()) ** 2).sum()) / (n - 1)
    if v <= 0:
        return math.nan, math.nan
    z = (t - e) / math.sqrt(v)
    return z, float(2 * sps.norm.sf(abs(z)))


def columns(of: Sequence[str]) -> set[str]:
    """The instance columns :func:`analyze` reads for the outputs ``of`` besides the swept
    axes (a reader can project a large dataset onto them)."""
    return {*maps.CLASS_COLUMNS, *of}


def outputs_of(frame: pd.DataFrame, of: list[str]) -> dict[str, np.ndarray]:
    """The analysed outputs per instance: ``irregular`` (0/1, NaN where unsettled or
    diverged), ``unstable`` (the old rule, 0/1) or a numeric statistic column."""
    out = {}
    for name in of:
        if name == "irregular":
            out[name] = np.where(maps.counted(frame), maps.irregular(frame), np.nan)
        elif name == "unstable":
            out[name] = maps.unstable(frame).astype(float)
        elif name in frame and pd.api.types.is_numeric_dtype(frame[name]):
            out[name] = frame[name].to_numpy(dtype=float)
        else:
            numeric = [c for c in frame.columns if pd.api.types.is_numeric_dtype(frame[c])]
            raise InputError(
                f"--of {name!r} is not a numeric column of the dataset: allowed 'irregular', "
                f"'unstable' (the old rule) or "
                f"one of {', '.join(numeric[:12])}, ..."
            )
    return out


def _levels(column: pd.Series) -> np.ndarray:
    """An input column as numbers: its values, or for a choice-valued grid axis (``contact =
    ["linear", "hertz"]``) the code of each level (PAWN conditions on levels, not on order)."""
    if pd.api.types.is_numeric_dtype(column):
        return column.to_numpy(dtype=float)
    return pd.factorize(column.astype(str))[0].astype(float)


def _varying(frame: pd.DataFrame, columns: list[str]) -> list[str]:
    return [c for c in columns if c in frame and frame[c].nunique() > 1]


def _codes(frame: pd.DataFrame, columns: list[str]) -> np.ndarray:
    """Level codes [N, len(columns)] (0 .. levels - 1 per column)."""
    if not columns:
        return np.zeros((len(frame), 0), dtype=np.int64)
    return np.column_stack(
        [np.unique(frame[c].to_numpy(), return_inverse=True)[1] for c in columns]
    ).astype(np.int64)


def _strata(codes: np.ndarray) -> np.ndarray:
    """One stratum id per distinct row of ``codes`` (all zero without columns)."""
    if codes.shape[1] == 0:
        return np.zeros(len(codes), dtype=np.int64)
    key = np.ravel_multi_index(tuple(codes.T), tuple(codes.max(axis=0) + 1))
    return np.unique(key, return_inverse=True)[1].reshape(-1).astype(np.int64)


def analyze(
    frame: pd.DataFrame,
    *,
    grid: list[str],
    drawn: list[str],
    method: str,
    replicates: int,
    of: list[str],
    resamples: int = 200,
    seed: int = 0,
    permutations: int = PERMUTATIONS,
) -> pd.DataFrame:
    """Sensitivity table (:data:`COLUMNS`) of the outputs ``of`` of an instance table sorted by
    instance id, whose study has grid columns ``grid``, random columns ``drawn``, sampling
    ``method`` and ``replicates`` per cell; ``permutations`` per stratified null."""
    ys = outputs_of(frame, of)
    rows: list[dict] = []
    if method == "saltelli":
        names = list(drawn)
        for cell in np.unique(frame["cell"]):
            sel = (frame["cell"] == cell).to_numpy()
            if sel.sum() != replicates:
                raise InputError(
                    f"cell {cell} has {sel.sum()} of its {replicates} instances: Sobol indices "
                    "need the complete Saltelli design of a cell (finish the run first)"
                )
            for out, y in ys.items():
                rows += _one_sobol(out, y[sel], names, int(cell), resamples, seed)
        return pd.DataFrame(rows, columns=list(COLUMNS))
    names = _varying(frame, [*grid, *drawn])
    if not names:
        raise InputError("the dataset varies no parameter: nothing to analyse")
    grid_v = [g for g in grid if g in names]
    levels = np.column_stack([_levels(frame[c]) for c in names])
    for out, y in ys.items():
        ok = np.isfinite(y)
        n, dropped = int(ok.sum()), int((~ok).sum())
        if not ok.any() or np.ptp(y[ok]) == 0:
            rows += _undefined(out, names, "pawn", ("pawn", "pawn_null", "pawn_excess"), ok)
            continue
        sub, yo = frame[ok], y[ok]
        codes = _codes(sub, grid_v)
        strata = [
            _strata(codes[:, [b for b, g in enumerate(grid_v) if g != name]]) for name in names
        ]
        x = levels[ok]
        res = pawn_given_data(
            x, yo, names, resamples=resamples, seed=seed, strata=strata, permutations=permutations
        )
        for index, interval in res.items():
            rows += _rows(out, names, "pawn", index, interval, n, dropped, "all")
        dec = factorial_decomposition(
            codes, yo, grid_v, resamples=resamples, seed=seed, permutations=permutations
        )
        if dec is not None:
            labels, kinds, (share, lo, hi, p) = dec
            for i, (label, kind) in enumerate(zip(labels, kinds, strict=True)):
                one = (share[i : i + 1], lo[i : i + 1], hi[i : i + 1], p[i : i + 1])
                rows += _rows(out, [label], "anova", kind, one, n, dropped, "all")
        if set(np.unique(yo)) <= {0.0, 1.0}:
            trend = np.array([mantel_trend(x[:, j], yo, s) for j, s in enumerate(strata)])
            none = np.full(len(names), np.nan)
            interval = (trend[:, 0], none, none, trend[:, 1])
            rows += _rows(out, names, "mantel", "trend_z", interval, n, dropped, "all")
    return pd.DataFrame(rows, columns=list(COLUMNS))


def _undefined(
    out: str, names: list[str], method: str, index: tuple[str, ...], ok: np.ndarray, cell="all"
) -> list[dict]:
    """An output without variation: every index is undefined (NaN), stated as such."""
    nan = np.full(len(names), np.nan)
    return [
        r
        for i in index
        for r in _rows(
            out, names, method, i, (nan, nan, nan), ok.sum(), (~ok).sum(), cell, UNDEFINED
        )
    ]


def _one_sobol(out, y, names, cell: int, resamples: int, seed: int) -> list[dict]:
    ok = np.isfinite(y)
    if not ok.all():
        raise InputError(
            f"output {out!r} is NaN for {(~ok).sum()} instances of cell {cell} (diverged or "
            "unsettled): "
            "Sobol indices need every point of the design; analyse 'unstable' (the old rule, "
            "every instance counted) instead"
        )
    if np.ptp(y) == 0:
        return _undefined(out, names, "sobol", ("S1", "ST"), ok, cell)
    res = sobol_saltelli(y, names, resamples=resamples, seed=seed)
    rows = []
    for index, interval in res.items():
        rows += _rows(out, names, "sobol", index, interval, len(y), 0, cell)
    return rows
