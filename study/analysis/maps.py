"""Stability maps of a study dataset: regime probabilities and P(irregular) with Wilson
intervals, and medians of a statistic or of the severity quantities (dynamic factor, force
std, back-flank share, impact rate, DTE peak-to-peak) with bootstrap intervals, over one or two
swept axes (pure NumPy / pandas).

Every instance is in one class (``CLASSES``): ``diverged`` (a numerical runaway),
``unsettled`` (did not settle within its maximum warm-up), else ``irregular`` (chaotic, or
aperiodic with double-sided impacts) or ``regular``. P(irregular) is over the settled,
non-diverged instances of a cell; the unsettled and diverged ones are counted beside it, never
folded in. ``unstable`` is the old rule (chaotic or diverged or aperiodic-DSI), kept for the
scripts that used it.

A *map* is a long table, one row per (facet, x level, y level[, label]): the facets are the
combinations of the grid axes that are not on the map (each gets its own panel), the draws of
``[random.KEY]`` parameters that are not on the map are pooled (they are part of the Monte Carlo).
A drawn (continuous) parameter put on an axis is cut into equal-count bins.
See ``docs/report.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

from gearsweep.kernels.regime import REGIMES

#: Two-sided 95 % normal quantile.
Z95 = 1.959963984540054
#: A Wilson interval wider than this is marked "wide" (hatched in the figures).
WIDE_INTERVAL = 0.30
#: Bootstrap resamples for the median intervals.
N_BOOT = 2000
#: Above this many finite values a median's interval is the binomial order-statistic one
#: (:func:`median_interval`), not the bootstrap.
ORDER_STAT_N = 1000
#: A drawn (continuous) axis is cut into at most this many equal-count bins.
MAX_BINS = 5
#: At most this many facet panels; beyond it the remaining grid axes are pooled.
MAX_FACETS = 8
#: The classes every instance falls in (one each), in the order the maps list them.
CLASSES = ("irregular", "regular", "unsettled", "diverged")
#: Regime label of an instance that did not settle within its maximum warm-up (adaptive
#: settling); such instances also carry ``settled = False``.
UNSETTLED_REGIME = "unsettled"
IRREGULAR_DEFINITION = (
    "irregular = regime 'chaotic' (no Poincare period and largest Lyapunov exponent above "
    "0.01 per mesh period), or regime 'aperiodic' (no period found, exponent not above 0.01 "
    "or not computed) together with double-sided impacts (impact_class DSI); "
    "P(irregular) = irregular / (settled, non-diverged instances of the cell)"
)
REGULAR_DEFINITION = (
    "regular = a settled, non-diverged instance that is not irregular (periodic, "
    "subharmonic, or aperiodic without back-flank contact)"
)
DIVERGED_DEFINITION = (
    "diverged = regime 'diverged', a numerical runaway (the state left the finite range): "
    "counted and shown per cell, never irregular and not in the denominator of P(irregular)"
)
UNSETTLED_DEFINITION = (
    "unsettled = regime 'unsettled' or settled = False, an instance that did not settle "
    "within its maximum warm-up: counted and shown per cell, never irregular and not in the "
    "denominator of P(irregular) (a dataset without a 'settled' column: every instance settled)"
)
#: Regime labels counted as "unstable" by the old rule (plus aperiodic runs with DSI).
UNSTABLE_REGIMES = ("chaotic", "diverged")
UNSTABLE_DEFINITION = (
    "unstable = the old rule, chaotic or diverged or aperiodic-DSI; datasets and scripts that "
    "used it still read (regime 'chaotic' or 'diverged', or regime 'aperiodic' together with "
    "double-sided impacts, impact_class DSI); the maps use 'irregular' instead"
)


#: The instance columns the classes (:func:`map_classes`, :func:`irregular`, ...) read.
CLASS_COLUMNS = ("cell", "regime", "impact_class", "settled")
#: The instance columns the classes, probability, median and severity maps read (where the
#: dataset has them; ``load`` and ``te_amplitude`` are the fixed settings otherwise): a
#: reader can project a large dataset onto these, the map's axes and its statistics.
COLUMNS = (
    *CLASS_COLUMNS,
    "load",
    "te_amplitude",
    "mesh_stiffness_used",
    "force_mean",
    "force_max",
    "force_min",
    "force_std",
    "frac_back",
    "impacts_drive",
    "impacts_back",
    "dte_max",
    "dte_min",
)


def wilson(k: np.ndarray, n: np.ndarray, z: float = Z95) -> tuple[np.ndarray, ...]:
    """Proportion k/n with its Wilson score interval: ``(p, lo, hi)`` (NaN where n = 0).
    The closed form over arrays, not ``scipy.stats.binomtest(k, n).proportion_ci("wilson")``:
    one call for every cell of a map instead of one scalar call per cell; the two agree to
    rounding (tests/test_report.py)."""
    k = np.asarray(k, dtype=float)
    n = np.asarray(n, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = k / n
        denom = 1.0 + z * z / n
        centre = (p + z * z / (2.0 * n)) / denom
        half = z * np.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / denom
    lo = np.where(n > 0, np.clip(centre - half, 0.0, 1.0), np.nan)
    hi = np.where(n > 0, np.clip(centre + half, 0.0, 1.0), np.nan)
    # exact endpoints at k = 0 and k = n (rounding)
    lo = np.where((n > 0) & (k == 0), 0.0, lo)
    hi = np.where((n > 0) & (k == n), 1.0, hi)
    return np.where(n > 0, p, np.nan), lo, hi


def median_interval(x: np.ndarray) -> tuple[float, float]:
    """Distribution-free 95 % interval of the median of the sample ``x`` (finite
    values, n >= 2): the order statistics x_(q) and x_(n-q+1) with q the 2.5 % point of
    Binomial(n, 1/2), so that the coverage is >= 95 % for every continuous distribution
    (exact, no resampling; O(n) by partitioning)."""
    n = len(x)
    q = int(stats.binom.ppf(0.025, n, 0.5))
    lo_i, hi_i = max(q - 1, 0), min(n - q, n - 1)
    part = np.partition(x, (lo_i, hi_i))
    return float(part[lo_i]), float(part[hi_i])


def bootstrap_median(
    x: np.ndarray, *, n_boot: int = N_BOOT, rng: np.random.Generator | None = None
) -> tuple[float, float, float, int]:
    """Median of the finite values of ``x`` with a 95 % interval: ``(median, lo, hi, n)``; NaN
    where there is no finite value. Up to ``ORDER_STAT_N`` finite values the interval is the
    percentile bootstrap (``n_boot`` resamples from ``rng``); it equals
    ``scipy.stats.bootstrap(..., method="percentile")`` with the same generator (the same
    resamples; tests/test_report.py), which takes 1.6 times as long per cell. Above it the
    interval is the binomial order-statistic one (:func:`median_interval`, coverage >= 95 %,
    ``rng`` not used): the bootstrap would cost n_boot * n per cell (280 s for a report at 10^6
    instances), and at such n the two agree to a small fraction of their width
    (docs/analysis.md, "Large datasets"; tests/test_streaming.py)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    n = len(x)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    med = float(np.median(x))
    if n == 1:
        return med, med, med, 1
    if n > ORDER_STAT_N:
        lo, hi = median_interval(x)
        return med, lo, hi, n
    rng = rng or np.random.default_rng(0)
    idx = rng.integers(0, n, size=(n_boot, n))
    meds = np.median(x[idx], axis=1)
    lo, hi = np.percentile(meds, [2.5, 97.5])
    return med, float(lo), float(hi), n


def unstable(frame: pd.DataFrame) -> np.ndarray:
    """Boolean per instance by the old rule (see ``UNSTABLE_DEFINITION``): chaotic, diverged
    or aperiodic-DSI. Kept so that scripts that used it still read; the maps, ``refine``,
    ``compare`` and ``sensitivity`` use :func:`irregular`."""
    reg = frame["regime"].astype(str).to_numpy()
    cls = frame["impact_class"].astype(str).to_numpy()
    return np.isin(reg, UNSTABLE_REGIMES) | ((reg == "aperiodic") & (cls == "DSI"))


def settled(frame: pd.DataFrame) -> np.ndarray:
    """Boolean per instance: it settled within its warm-up (column ``settled``, missing
    values read as settled; a dataset without the column: every instance settled)."""
    if "settled" not in frame:
        return np.ones(len(frame), dtype=bool)
    col = frame["settled"]
    return col.astype("boolean").fillna(True).to_numpy(dtype=bool)


def diverged(frame: pd.DataFrame) -> np.ndarray:
    """Boolean per instance: regime 'diverged' (see ``DIVERGED_DEFINITION``)."""
    return frame["regime"].astype(str).to_numpy() == "diverged"


def unsettled(frame: pd.DataFrame) -> np.ndarray:
    """Boolean per instance: not diverged, and regime 'unsettled' or ``settled`` False (see
    ``UNSETTLED_DEFINITION``)."""
    reg = frame["regime"].astype(str).to_numpy()
    return ~diverged(frame) & ((reg == UNSETTLED_REGIME) | ~settled(frame))


def counted(frame: pd.DataFrame) -> np.ndarray:
    """Boolean per instance: settled and not diverged, the denominator of P(irregular)."""
    return ~diverged(frame) & ~unsettled(frame)


def irregular(frame: pd.DataFrame) -> np.ndarray:
    """Boolean per instance (see ``IRREGULAR_DEFINITION``): chaotic, or aperiodic with
    double-sided impacts, among the settled, non-diverged instances (an unsettled or
    diverged instance is never irregular)."""
    reg = frame["regime"].astype(str).to_numpy()
    cls = frame["impact_class"].astype(str).to_numpy()
    hit = (reg == "chaotic") | ((reg == "aperiodic") & (cls == "DSI"))
    return hit & counted(frame)


def map_classes(frame: pd.DataFrame) -> np.ndarray:
    """The class of every instance (``CLASSES``): 'diverged' first, then 'unsettled', then
    'irregular' or 'regular'; an array of str."""
    out = np.where(irregular(frame), "irregular", "regular").astype(object)
    out[unsettled(frame)] = "unsettled"
    out[diverged(frame)] = "diverged"
    return out


@dataclass
class Axis:
    """One map axis: a column, its levels, and per-row level codes."""

    name: str
    labels: list[str]  # tick labels, display units
    values: list  # level values (bin medians for binned axes), SI
    codes: np.ndarray  # level index per row
    binned: bool = False

    @property
    def size(self) -> int:
        return len(self.labels)


def _fmt(v) -> str:
    if isinstance(v, str):
        return v
    v = float(v)
    if v == int(v) and abs(v) >= 1000:
        return f"{v:,.0f}"
    return f"{v:.4g}"


def _short(v: float) -> str:
    return f"{v:,.0f}" if abs(v) >= 1000 else f"{v:.3g}"


def display_scale(unit: str) -> tuple[float, str]:
    """(factor, unit) for display: metres are shown in micrometres."""
    if unit == "m":
        return 1e6, "µm"
    if unit == "m/s":
        return 1e6, "µm/s"
    return 1.0, unit


def make_axis(frame: pd.DataFrame, name: str, unit: str, *, drawn: bool) -> Axis:
    """Levels of ``frame[name]``: the distinct values of a grid axis, or equal-count bins of a
    drawn parameter."""
    col = frame[name]
    scale, _ = display_scale(unit)
    if not drawn or col.dtype == object:
        levels = sorted(col.unique(), key=lambda v: (isinstance(v, str), v))
        index = {v: i for i, v in enumerate(levels)}
        codes = col.map(index).to_numpy().astype(int)
        labels = [_fmt(v * scale) if not isinstance(v, str) else v for v in levels]
        return Axis(name, labels, list(levels), codes)
    x = col.to_numpy(dtype=float)
    n_bins = int(max(1, min(MAX_BINS, len(np.unique(x)), len(x) // 4 or 1)))
    edges = np.quantile(x, np.linspace(0.0, 1.0, n_bins + 1))
    codes = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, n_bins - 1)
    values, labels = [], []
    for b in range(n_bins):
        sel = x[codes == b]
        mid = float(np.median(sel)) if len(sel) else float(0.5 * (edges[b] + edges[b + 1]))
        values.append(mid)
        labels.append(f"{_short(edges[b] * scale)}–{_short(edges[b + 1] * scale)}")
    return Axis(name, labels, values, codes, binned=True)


@dataclass
class MapSpec:
    """The axes (x, optional y) and facets of one map."""

    x: Axis
    y: Axis | None
    facet_names: list[str]
    facet_codes: np.ndarray  # facet index per row
    facet_labels: list[str]
    pooled: list[str]  # grid axes pooled because of MAX_FACETS

    @property
    def n_facets(self) -> int:
        return len(self.facet_labels)


def map_spec(
    frame: pd.DataFrame,
    axes: list[str],
    *,
    grid_axes: list[str],
    drawn_axes: list[str],
    units: dict[str, str],
    facet_format=None,
) -> MapSpec:
    """Axes and facets for ``axes`` (one or two swept columns) of ``frame``."""
    built = [make_axis(frame, a, units.get(a, ""), drawn=a in drawn_axes) for a in axes]
    x = built[0]
    y = built[1] if len(built) > 1 else None
    others = [g for g in grid_axes if g not in axes and frame[g].nunique() > 1]
    pooled: list[str] = []
    while others and math.prod(frame[g].nunique() for g in others) > MAX_FACETS:
        pooled.insert(0, others.pop())
    if others:
        keys = frame[others].apply(tuple, axis=1)
        levels = sorted(keys.unique())
        index = {k: i for i, k in enumerate(levels)}
        codes = keys.map(index).to_numpy().astype(int)
        fmt = facet_format or (lambda n, v: f"{n} = {_fmt(v)}")
        labels = [", ".join(fmt(n, v) for n, v in zip(others, k, strict=True)) for k in levels]
    else:
        codes = np.zeros(len(frame), dtype=int)
        labels = [""]
    return MapSpec(x, y, others, codes, labels, pooled)


def _cells(spec: MapSpec):
    ny = spec.y.size if spec.y is not None else 1
    ycodes = spec.y.codes if spec.y is not None else np.zeros_like(spec.x.codes)
    for f in range(spec.n_facets):
        for iy in range(ny):
            for ix in range(spec.x.size):
                rows = (spec.facet_codes == f) & (spec.x.codes == ix) & (ycodes == iy)
                yield f, ix, iy, rows


def _base_row(spec: MapSpec, f: int, ix: int, iy: int) -> dict:
    row = {"facet": spec.facet_labels[f], spec.x.name: spec.x.values[ix]}
    if spec.x.binned:
        row[f"{spec.x.name}_bin"] = spec.x.labels[ix]
    if spec.y is not None:
        row[spec.y.name] = spec.y.values[iy]
        if spec.y.binned:
            row[f"{spec.y.name}_bin"] = spec.y.labels[iy]
    return row


def regime_labels(frame: pd.DataFrame) -> list[str]:
    """Regime labels present in ``frame``, in the order of ``kernels.regime.REGIMES``."""
    present = set(frame["regime"].astype(str))
    return [r for r in REGIMES if r in present] + sorted(present - set(REGIMES))


def probability_map(
    frame: pd.DataFrame, spec: MapSpec, labels: list[str], *, old_rule: bool = False
) -> pd.DataFrame:
    """Long table: per cell and label (each regime in ``labels``, then ``irregular``, and the
    old rule's ``unstable`` with ``old_rule``) the count k, n, p = k/n and its Wilson 95 %
    interval, and whether the interval is wide. For a regime n is every instance of the cell;
    for ``irregular`` n is the settled, non-diverged instances (``counted``). Every row also
    carries the cell's ``n_all``, ``n_unsettled`` and ``n_diverged``."""
    reg = frame["regime"].astype(str).to_numpy()
    irr = irregular(frame)
    ok = counted(frame)
    uns_set = unsettled(frame)
    div = diverged(frame)
    old = unstable(frame)
    extra = ["irregular", *(["unstable"] if old_rule else [])]
    out = []
    for f, ix, iy, rows in _cells(spec):
        n_all = int(rows.sum())
        counts = {
            "n_all": n_all,
            "n_unsettled": int(uns_set[rows].sum()),
            "n_diverged": int(div[rows].sum()),
        }
        for label in [*labels, *extra]:
            if label == "irregular":
                k, n = int(irr[rows].sum()), int(ok[rows].sum())
            elif label == "unstable":
                k, n = int(old[rows].sum()), n_all
            else:
                k, n = int((reg[rows] == label).sum()), n_all
            p, lo, hi = (float(v) for v in wilson(k, n))
            row = _base_row(spec, f, ix, iy)
            row.update(
                label=label,
                k=k,
                n=n,
                p=p,
                lo=lo,
                hi=hi,
                wide=bool(n == 0 or hi - lo > WIDE_INTERVAL),
                **counts,
            )
            out.append(row)
    return pd.DataFrame(out)


def class_counts(frame: pd.DataFrame) -> pd.DataFrame:
    """Instances and fraction of the whole dataset per class (``CLASSES``)."""
    cls = pd.Series(map_classes(frame))
    n = cls.value_counts().reindex(list(CLASSES), fill_value=0)
    count = n.to_numpy()
    return pd.DataFrame(
        {"class": list(CLASSES), "instances": count, "fraction": count / max(len(cls), 1)}
    )


def median_map(
    frame: pd.DataFrame, spec: MapSpec, stat: str, *, n_boot: int = N_BOOT, seed: int = 0
) -> pd.DataFrame:
    """Long table: per cell the median of ``stat`` over the finite values, its percentile
    bootstrap 95 % interval and n."""
    rng = np.random.default_rng(seed)
    values = frame[stat].to_numpy(dtype=float)
    out = []
    for f, ix, iy, rows in _cells(spec):
        med, lo, hi, n = bootstrap_median(values[rows], n_boot=n_boot, rng=rng)
        row = _base_row(spec, f, ix, iy)
        row.update(stat=stat, median=med, lo=lo, hi=hi, n=n)
        out.append(row)
    return pd.DataFrame(out)


def grid_of(table: pd.DataFrame, spec: MapSpec, facet: str, column: str) -> np.ndarray:
    """One facet of a long map table as an array [ny, nx] (in the order of the axes)."""
    ny = spec.y.size if spec.y is not None else 1
    sub = table[table["facet"] == facet]
    arr = np.asarray(sub[column].to_numpy())
    return arr.reshape(ny, spec.x.size)


@dataclass(frozen=True)
class Severity:
    """One severity quantity of the maps: a column of :func:`severity_columns`."""

    name: str
    unit: str
    meaning: str  # one line, for the report and the figure


#: Severity quantities mapped beside P(irregular) (medians with bootstrap intervals).
SEVERITY: tuple[Severity, ...] = (
    Severity(
        "dynamic_factor",
        "-",
        "dynamic factor: peak |F_m| over the recorded window / the static mesh force of the "
        "load (load 0: / k_m e_1, the force of a mesh deflection equal to the TE amplitude)",
    ),
    Severity("force_std", "N", "standard deviation of the mesh force F_m over the window"),
    Severity("frac_back", "-", "share of the window with the back flank in contact"),
    Severity(
        "impact_rate",
        "1/period",
        "contact entries on either flank per mesh period (impacts_drive + impacts_back)",
    ),
    Severity("dte_p2p", "m", "peak-to-peak dynamic transmission error, dte_max - dte_min"),
)
DYNAMIC_FACTOR_DEFINITION = (
    "dynamic factor K = max(|force_max|, |force_min|) / F_ref per instance: the peak |F_m| "
    "over the recorded window (F_m with its damping term c_m d(delta)/dt) over F_ref = "
    "F_static = load x mean(force_mean / load) over the cell's settled, non-diverged "
    "instances (the cell's mean mesh force: a bounded orbit's window mean of F_m is the static "
    "mesh force F_load / cos(beta_b) of the torque balance), and where the load is 0 over "
    "F_ref = k_m e_1 (mesh_stiffness_used x te_amplitude, the mesh force of a deflection "
    "equal to the static TE amplitude); NaN where F_ref is not positive"
)


def _column(frame: pd.DataFrame, name: str, value: float | None) -> np.ndarray:
    """``frame[name]`` as floats, or the fixed setting ``value`` for every row."""
    if name in frame:
        return frame[name].to_numpy(dtype=float)
    if value is None:
        raise ValueError(f"'{name}' is neither a column of the frame nor a given setting")
    return np.full(len(frame), float(value))


def static_force(frame: pd.DataFrame, *, load: float | None = None) -> np.ndarray:
    """F_static per instance [N]: ``load x mean(force_mean / load)`` over the settled,
    non-diverged instances of its cell (column ``cell``; without it the frame is one cell)
    with load > 0, i.e. the cell's mean mesh force for one load per cell; NaN where the load
    is 0 or the cell has no such instance. ``load`` [N] is the fixed setting where the frame
    has no ``load`` column."""
    f_load = _column(frame, "load", load)
    mean = frame["force_mean"].to_numpy(dtype=float)
    cell = frame["cell"].to_numpy() if "cell" in frame else np.zeros(len(frame), dtype=int)
    use = counted(frame) & (f_load > 0) & np.isfinite(mean)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = pd.Series(np.where(use, mean / f_load, np.nan))
    per_cell = ratio.groupby(cell).transform("mean").to_numpy()
    return np.where(f_load > 0, f_load * per_cell, np.nan)


def load_free_reference(frame: pd.DataFrame, *, te_amplitude: float | None = None) -> np.ndarray:
    """k_m e_1 per instance [N]: mean mesh stiffness used [N/m] times the static TE amplitude
    [m] (column ``te_amplitude`` or the fixed setting); NaN where not positive."""
    e1 = _column(frame, "te_amplitude", te_amplitude)
    ref = frame["mesh_stiffness_used"].to_numpy(dtype=float) * e1
    return np.where(ref > 0, ref, np.nan)


def severity_columns(
    frame: pd.DataFrame, *, load: float | None = None, te_amplitude: float | None = None
) -> pd.DataFrame:
    """Per instance the severity quantities (``SEVERITY``) and the dynamic factor's parts:
    ``force_peak`` [N], ``f_ref`` [N], ``reference`` ('static' or 'k_m e_1'),
    ``dynamic_factor`` [-] (``DYNAMIC_FACTOR_DEFINITION``), ``force_std`` [N],
    ``frac_back`` [-], ``impact_rate`` [1/period], ``dte_p2p`` [m]. NaN for the instances
    that are unsettled or diverged (the maps' severity covers the counted instances)."""
    f_load = _column(frame, "load", load)
    peak = np.maximum(
        np.abs(frame["force_max"].to_numpy(dtype=float)),
        np.abs(frame["force_min"].to_numpy(dtype=float)),
    )
    loaded = f_load > 0
    free = load_free_reference(frame, te_amplitude=te_amplitude)
    f_ref = np.where(loaded, static_force(frame, load=load), free)
    with np.errstate(invalid="ignore", divide="ignore"):
        factor = peak / f_ref
    out = pd.DataFrame(
        {
            "force_peak": peak,
            "f_ref": f_ref,
            "reference": np.where(loaded, "static", "k_m e_1"),
            "dynamic_factor": factor,
            "force_std": frame["force_std"].to_numpy(dtype=float),
            "frac_back": frame["frac_back"].to_numpy(dtype=float),
            "impact_rate": frame["impacts_drive"].to_numpy(dtype=float)
            + frame["impacts_back"].to_numpy(dtype=float),
            "dte_p2p": frame["dte_max"].to_numpy(dtype=float)
            - frame["dte_min"].to_numpy(dtype=float),
        },
        index=frame.index,
    )
    numeric = [c for c in out.columns if c != "reference"]
    out.loc[~counted(frame), numeric] = np.nan
    return out


def severity_maps(
    frame: pd.DataFrame,
    spec: MapSpec,
    *,
    load: float | None = None,
    te_amplitude: float | None = None,
    n_boot: int = N_BOOT,
    seed: int = 0,
) -> pd.DataFrame:
    """Long table: per severity quantity (column ``stat``, ``SEVERITY``) and cell the median
    over the settled, non-diverged instances with its percentile-bootstrap 95 % interval and
    n (:func:`median_map`); the dynamic factor's rows also give the cell's ``reference``
    ('static', 'k_m e_1' or 'mixed') and the median ``f_ref`` [N]."""
    sev = severity_columns(frame, load=load, te_amplitude=te_amplitude)
    tables = []
    for i, q in enumerate(SEVERITY):
        mt = median_map(sev, spec, q.name, n_boot=n_boot, seed=seed + i)
        if q.name == "dynamic_factor":
            refs, f_refs = [], []
            kind = sev["reference"].to_numpy()
            f_ref = sev["f_ref"].to_numpy(dtype=float)
            for _, _, _, rows in _cells(spec):
                kinds = set(kind[rows])
                refs.append(kinds.pop() if len(kinds) == 1 else ("mixed" if kinds else ""))
                finite = f_ref[rows][np.isfinite(f_ref[rows])]
                f_refs.append(float(np.median(finite)) if len(finite) else math.nan)
            mt["reference"] = refs
            mt["f_ref"] = f_refs
        tables.append(mt)
    return pd.concat(tables, ignore_index=True)
