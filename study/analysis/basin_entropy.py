"""Basin entropy S_b and boundary basin entropy S_bb (Daza, Wagemakers, Georgeot, Guery-Odelin
& Sanjuan, "Basin entropy: a new tool to analyze uncertainty in dynamical systems", Sci. Rep.
6, 31416 (2016)).

The initial-state region is cut into boxes; in box i the attractors' shares p_ij give the Gibbs
entropy S_i = -sum_j p_ij ln p_ij. S_b is the mean of S_i over all boxes, S_bb the mean over
the *boundary boxes* (S_i > 0). The ln 2 criterion: S_bb > ln 2 proves a fractal boundary
(a smooth boundary between two basins gives at most ln 2 per box, and boxes where three or more
basins meet are a zero share of a smooth picture); it is sufficient, not necessary: with only
two attractors it can never fire. Both come with a percentile-bootstrap 95 % interval over the
boxes (boundary boxes for S_bb).

On a regular grid (:func:`grid_entropy`) a box is n x n grid points (Daza et al. use n = 5);
for scattered initial states (:func:`scatter_entropy`, a Sobol cover of a cell's start square)
a box is a cell of a B x B partition of the square and holds the states that fall in it. The
plug-in entropy of a box of m states is biased low for small m (a box of m states resolves
shares of 1/m only), so values are comparable only at the same points per box. Points labelled
below 0 (:data:`gearsweep.study.analysis.attractors.UNSETTLED`: reached no attractor) are left
out; a box left without points is no box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Grid points per box side (Daza et al. 2016).
BOX = 5
#: Bootstrap resamples of the boxes.
N_BOOT = 2000
#: The ln 2 criterion's threshold for S_bb.
LOG2 = math.log(2.0)


@dataclass(frozen=True)
class BasinEntropy:
    """S_b and S_bb [nats] with their 95 % bootstrap intervals, the number of boxes and of
    boundary boxes, the mean points per box, and whether S_bb > ln 2 (a fractal boundary
    proven; the lower end of the interval above ln 2: ``fractal_low``)."""

    s_b: float
    s_b_low: float
    s_b_high: float
    s_bb: float
    s_bb_low: float
    s_bb_high: float
    n_boxes: int
    n_boundary: int
    points_per_box: float

    @property
    def fractal(self) -> bool:
        """S_bb > ln 2 (the ln 2 criterion)."""
        return bool(self.s_bb > LOG2)

    @property
    def fractal_low(self) -> bool:
        """The lower end of S_bb's interval is above ln 2."""
        return bool(self.s_bb_low > LOG2)

    def as_dict(self, prefix: str = "") -> dict:
        """The numbers as a flat dict (keys prefixed), for a table row."""
        keys = ("s_b", "s_b_low", "s_b_high", "s_bb", "s_bb_low", "s_bb_high")
        out = {f"{prefix}{k}": getattr(self, k) for k in keys}
        out[f"{prefix}n_boxes"] = self.n_boxes
        out[f"{prefix}n_boundary"] = self.n_boundary
        out[f"{prefix}points_per_box"] = self.points_per_box
        out[f"{prefix}fractal_log2"] = self.fractal
        return out


def box_entropies(box: np.ndarray, label: np.ndarray) -> np.ndarray:
    """Gibbs entropy [nats] of the label shares per box (``box``: a box number per point,
    ``label``: an attractor number per point; points with a label below 0 left out), one value
    per box that holds a point, in box-number order."""
    box, label = np.asarray(box).ravel(), np.asarray(label).ravel()
    if box.shape != label.shape:
        raise ValueError("box and label need one value per point")
    keep = label >= 0
    box, label = box[keep], label[keep]
    if not len(box):
        return np.zeros(0)
    _, b = np.unique(box, return_inverse=True)
    _, a = np.unique(label, return_inverse=True)
    counts = np.zeros((b.max() + 1, a.max() + 1))
    np.add.at(counts, (b, a), 1.0)
    p = counts / counts.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0, -p * np.log(p), 0.0)
    return terms.sum(axis=1)


def _mean_interval(s: np.ndarray, n_boot: int, rng: np.random.Generator) -> tuple[float, ...]:
    """Mean of ``s`` with its percentile-bootstrap 95 % interval (NaN for no values)."""
    if not len(s):
        return (math.nan, math.nan, math.nan)
    mean = float(s.mean())
    if len(s) == 1:
        return (mean, mean, mean)
    means = s[rng.integers(0, len(s), size=(n_boot, len(s)))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return (mean, float(lo), float(hi))


def entropy_of_boxes(
    box: np.ndarray, label: np.ndarray, *, n_boot: int = N_BOOT, seed: int = 0
) -> BasinEntropy:
    """S_b and S_bb of points grouped in boxes (:func:`box_entropies`); S_bb NaN where no box
    is on a boundary (one basin)."""
    s = box_entropies(box, label)
    keep = np.asarray(label).ravel() >= 0
    rng = np.random.default_rng(seed)
    s_b = _mean_interval(s, n_boot, rng)
    boundary = s[s > 1e-12]
    s_bb = _mean_interval(boundary, n_boot, rng)
    per_box = float(keep.sum() / len(s)) if len(s) else math.nan
    return BasinEntropy(*s_b, *s_bb, len(s), len(boundary), per_box)


def grid_boxes(shape: tuple[int, int], box: int = BOX) -> np.ndarray:
    """Box number per point of a grid of ``shape`` cut into ``box`` x ``box`` boxes (a
    trailing strip narrower than ``box`` is left out: box number -1)."""
    if box < 1:
        raise ValueError(f"box {box}: allowed box >= 1 grid points")
    ny, nx = shape
    iy, ix = np.meshgrid(np.arange(ny) // box, np.arange(nx) // box, indexing="ij")
    full = (iy < ny // box) & (ix < nx // box)
    return np.where(full, iy * (nx // box) + ix, -1)


def grid_entropy(
    labels: np.ndarray, *, box: int = BOX, n_boot: int = N_BOOT, seed: int = 0
) -> BasinEntropy:
    """S_b and S_bb of a regular grid of attractor labels (2-D, one label per initial state,
    below 0 for none) in boxes of ``box`` x ``box`` grid points."""
    labels = np.asarray(labels)
    if labels.ndim != 2:
        raise ValueError("labels: a 2-D grid of attractor numbers")
    number = grid_boxes(labels.shape, box)
    inside = number >= 0
    return entropy_of_boxes(number[inside], labels[inside], n_boot=n_boot, seed=seed)


def scatter_boxes(
    x: np.ndarray, y: np.ndarray, boxes: int, bounds: tuple[float, float, float, float]
) -> np.ndarray:
    """Box number per scattered point (x, y) of a ``boxes`` x ``boxes`` partition of the
    rectangle ``bounds`` = (x_low, x_high, y_low, y_high); the upper edges belong to the last
    box, a point outside the rectangle gets -1."""
    if boxes < 1:
        raise ValueError(f"boxes {boxes}: allowed boxes >= 1 per side")
    x0, x1, y0, y1 = bounds
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"bounds {bounds}: allowed x_low < x_high and y_low < y_high")
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ix = np.floor((x - x0) / (x1 - x0) * boxes).astype(np.int64)
    iy = np.floor((y - y0) / (y1 - y0) * boxes).astype(np.int64)
    ix = np.where(x == x1, boxes - 1, ix)
    iy = np.where(y == y1, boxes - 1, iy)
    inside = (ix >= 0) & (ix < boxes) & (iy >= 0) & (iy < boxes)
    return np.where(inside, iy * boxes + ix, -1)


def boxes_for(n_points: int, per_box: int = 4) -> int:
    """Boxes per side of a square partition with about ``per_box`` points per box (at least
    1): floor(sqrt(n_points / per_box))."""
    return max(1, int(math.isqrt(max(n_points, 0) // max(per_box, 1))))


def scatter_entropy(
    x: np.ndarray,
    y: np.ndarray,
    label: np.ndarray,
    *,
    boxes: int,
    bounds: tuple[float, float, float, float],
    n_boot: int = N_BOOT,
    seed: int = 0,
) -> BasinEntropy:
    """S_b and S_bb of scattered initial states (x, y) with their attractor ``label`` in a
    ``boxes`` x ``boxes`` partition of ``bounds`` (:func:`scatter_boxes`)."""
    number = scatter_boxes(x, y, boxes, bounds)
    inside = number >= 0
    label = np.asarray(label)
    return entropy_of_boxes(number[inside], label[inside], n_boot=n_boot, seed=seed)
