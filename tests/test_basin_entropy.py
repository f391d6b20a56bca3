"""Basin entropy and the uncertainty exponent against known answers: synthetic grids whose box
entropies follow from their geometry (one basin, a straight boundary, a random two-colour
grid), and the map of McDonald, Grebogi, Ott & Yorke (Physica D 17, 125 (1985)), whose basin
boundary is a Weierstrass curve of exactly known dimension."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from gearsweep.study.analysis import attractors
from gearsweep.study.analysis import basin_entropy as be


def h(p: float) -> float:
    """Two-basin Gibbs entropy of shares p, 1 - p [nats]."""
    return -sum(q * math.log(q) for q in (p, 1.0 - p) if q > 0)


def test_one_basin_has_no_entropy_and_no_boundary():
    out = be.grid_entropy(np.zeros((50, 50), dtype=int))
    assert (out.s_b, out.s_b_low, out.s_b_high) == (0.0, 0.0, 0.0)
    assert out.n_boundary == 0 and math.isnan(out.s_bb) and not out.fractal
    assert out.n_boxes == 100 and out.points_per_box == 25.0


def test_a_straight_boundary_gives_the_entropy_of_its_box_geometry():
    # a vertical line 2 columns into a column of 5 x 5 boxes: every boundary box holds the
    # shares 2/5 and 3/5, and 1 box column in 20 is on the boundary
    grid = np.zeros((100, 100), dtype=int)
    grid[:, 52:] = 1
    out = be.grid_entropy(grid)
    assert out.n_boundary == 20 and out.n_boxes == 400
    assert out.s_bb == pytest.approx(h(0.4), rel=1e-12)
    assert out.s_b == pytest.approx(h(0.4) / 20, rel=1e-12)
    assert out.s_bb_low == pytest.approx(out.s_bb) and out.s_bb_high == pytest.approx(out.s_bb)
    # the diagonal i >= j: each diagonal box holds 15 of 25 points on one side
    i, j = np.indices((100, 100))
    out = be.grid_entropy((i >= j).astype(int))
    assert out.n_boundary == 20 and out.s_bb == pytest.approx(h(0.6), rel=1e-12)
    assert not out.fractal  # a smooth boundary never passes the ln 2 criterion
    # aligned with the boxes, the line crosses none
    grid[:, 50:] = 1
    assert be.grid_entropy(grid).n_boundary == 0


def test_a_random_two_colour_grid_approaches_log_2():
    rng = np.random.default_rng(4)
    grid = rng.integers(0, 2, size=(200, 200))
    out = be.grid_entropy(grid)
    # the exact expectation for boxes of 25 fair coin flips: E[h(K / 25)], K ~ Bin(25, 1/2)
    k = np.arange(26)
    expected = float(np.sum(stats.binom.pmf(k, 25, 0.5) * [h(v / 25) for v in k]))
    assert out.s_b_low <= expected <= out.s_b_high
    assert expected < be.LOG2
    big = be.grid_entropy(grid, box=50)  # 2500 points per box: within 1e-3 of ln 2
    assert big.s_b == pytest.approx(be.LOG2, abs=1e-3)
    # three colours mixed in every box: S_bb > ln 2, the criterion fires
    three = be.grid_entropy(rng.integers(0, 3, size=(100, 100)))
    assert three.fractal and three.fractal_low


def test_unsettled_points_and_scattered_states():
    grid = np.zeros((10, 10), dtype=int)
    grid[:, 5:] = 1
    grid[0, 0] = attractors.UNSETTLED  # left out: its box stays pure
    assert be.grid_entropy(grid).n_boundary == 0
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-3, 3, 4000), rng.uniform(-3, 3, 4000)
    out = be.scatter_entropy(x, y, (x > 0).astype(int), boxes=4, bounds=(-3, 3, -3, 3))
    assert out.n_boxes == 16 and out.n_boundary == 0  # x = 0 is a box edge
    out = be.scatter_entropy(x, y, (x > 0.75).astype(int), boxes=4, bounds=(-3, 3, -3, 3))
    assert out.n_boundary == 4 and out.s_bb == pytest.approx(h(0.5), abs=0.02)
    assert be.boxes_for(64) == 4 and be.boxes_for(3) == 1
    with pytest.raises(ValueError, match="bounds"):
        be.scatter_boxes(x, y, 4, (1.0, 1.0, 0.0, 1.0))


def mgoy(x: np.ndarray, y: np.ndarray, lx: int, ly: float, n: int = 60) -> np.ndarray:
    """The attractor each start of x' = lx x mod 1, y' = ly y + cos(2 pi x) reaches: 1 for
    y -> +inf, 0 for y -> -inf (decided once |y| > 1 / (ly - 1)), -1 if undecided after n."""
    x, y = np.array(x, dtype=float), np.array(y, dtype=float)
    for _ in range(n):
        x, y = (lx * x) % 1.0, ly * y + np.cos(2.0 * np.pi * x)
    bound = 1.0 / (ly - 1.0)
    return np.where(y > bound, 1, np.where(y < -bound, 0, -1))


@pytest.mark.parametrize(
    ("lx", "ly", "eps", "alpha"),
    [
        # the boundary y = -sum ly^-(j+1) cos(2 pi lx^j x) has box dimension 2 - ln ly / ln lx
        # for lx > ly > 1 (McDonald, Grebogi, Ott & Yorke 1985), so alpha = ln 1.5 / ln 3
        (3, 1.5, 10.0 ** -np.arange(2, 7), math.log(1.5) / math.log(3.0)),
        # ly > lx: a smooth curve, alpha = 1
        (2, 3.0, np.array([3e-2, 1e-2, 3e-3, 1e-3, 3e-4]), 1.0),
    ],
)
def test_uncertainty_exponent_and_basin_entropy_of_the_mgoy_map(lx, ly, eps, alpha):
    rng = np.random.default_rng(1)
    b = 1.0 / (ly - 1.0)
    x0, y0 = rng.random(20000), rng.uniform(-b, b, 20000)
    base = mgoy(x0, y0, lx, ly)
    k, n = [], []
    for e in eps:  # twins started e away in x
        twin = mgoy(x0 + e, y0, lx, ly)
        both = (base >= 0) & (twin >= 0)
        k.append(int((base[both] != twin[both]).sum()))
        n.append(int(both.sum()))
    est, lo, hi = attractors.uncertainty_exponent(eps, np.array(k), np.array(n))
    # measured 0.363 [0.352, 0.374] (exact 0.369) and 0.977 [0.934, 1.019] (exact 1)
    assert lo <= alpha <= hi, (est, lo, hi, k)
    assert est == pytest.approx(alpha, abs=0.05) and hi - lo < 0.1
    # S_b of 5 x 5 boxes falls like the box side ^ alpha (Daza et al. 2016): measured slope
    # 0.43 over 100 ... 400 points a side for alpha = 0.369, 0.997 for the smooth curve
    res = np.array([100, 200, 400])
    s_b, s_bb = [], []
    for r in res:
        grid_x, grid_y = np.meshgrid(
            (np.arange(r) + 0.5) / r, b * (2 * (np.arange(r) + 0.5) / r - 1)
        )
        out = be.grid_entropy(mgoy(grid_x, grid_y, lx, ly), n_boot=100)
        s_b.append(out.s_b)
        s_bb.append(out.s_bb)
        assert not out.fractal  # two attractors: the ln 2 criterion cannot fire
    slope = np.polyfit(np.log(1.0 / res), np.log(s_b), 1)[0]
    if alpha == 1.0:
        assert slope == pytest.approx(1.0, abs=0.05)
    else:
        assert 0.3 < slope < 0.5


def double_well(x: np.ndarray, v: np.ndarray, *, dt: float = 0.1, t: float = 40.0) -> np.ndarray:
    """The well each start of x'' + 0.15 x' - x + x^3 = 0 (unforced double-well Duffing,
    classic RK4 with step ``dt`` [s] up to ``t`` [s]) ends in: 1 for x = +1, 0 for x = -1,
    -1 where its energy is still above the barrier."""

    def rate(x, v):
        return v, -0.15 * v + x - x**3

    for _ in range(int(round(t / dt))):
        k1 = rate(x, v)
        k2 = rate(x + 0.5 * dt * k1[0], v + 0.5 * dt * k1[1])
        k3 = rate(x + 0.5 * dt * k2[0], v + 0.5 * dt * k2[1])
        k4 = rate(x + dt * k3[0], v + dt * k3[1])
        x = x + dt / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        v = v + dt / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
    energy = 0.5 * v * v - 0.5 * x * x + 0.25 * x**4
    return np.where(energy < 0.0, (x > 0.0).astype(int), -1)


def test_uncertainty_exponent_of_an_ode_with_a_smooth_basin_boundary():
    # the two wells' basins are separated by the stable manifold of the saddle at the origin,
    # a smooth curve: alpha = 1 (measured 1.016 [0.878, 1.154])
    rng = np.random.default_rng(2)
    x0, v0 = rng.uniform(-2, 2, 3000), rng.uniform(-2, 2, 3000)
    eps = np.array([0.1, 0.03, 0.01, 0.003])
    ends = double_well(np.concatenate([x0, *(x0 + e for e in eps)]), np.tile(v0, 5))
    base, twins = ends[:3000], ends[3000:].reshape(4, 3000)
    both = (base >= 0) & (twins >= 0)
    k = ((base != twins) & both).sum(axis=1)
    est, lo, hi = attractors.uncertainty_exponent(eps, k, both.sum(axis=1))
    assert lo <= 1.0 <= hi and hi - lo < 0.4, (est, lo, hi, k)


def grebogi_map(theta: np.ndarray, x: np.ndarray, n: int = 60) -> np.ndarray:
    """The attractor each start of the map of Grebogi, McDonald, Ott & Yorke (Phys. Lett. A 99,
    415 (1983)), theta' = theta + 1.32 sin 2 theta - 0.9 sin 4 theta - x sin theta (mod 2 pi),
    x' = -0.3 cos theta, reaches after ``n`` steps: 0 for the fixed point theta = 0, 1 for
    theta = pi, -1 for neither (within 0.1 rad)."""
    for _ in range(n):
        step = theta + 1.32 * np.sin(2 * theta) - 0.9 * np.sin(4 * theta) - x * np.sin(theta)
        theta, x = np.mod(step, 2 * np.pi), -0.3 * np.cos(theta)
    near0 = np.minimum(theta, 2 * np.pi - theta) < 0.1
    return np.where(near0, 0, np.where(np.abs(theta - np.pi) < 0.1, 1, -1))


def test_uncertainty_exponent_of_the_published_fractal_boundary():
    # the map of the paper that introduced the uncertainty exponent: its fractal basin boundary
    # has alpha = 0.2, dimension 1.8 (Grebogi et al. 1983; ChaosTools.jl tests 0.2 <= alpha <=
    # 0.3 on it); measured 0.195 [0.179, 0.211] with twins eps away in x
    rng = np.random.default_rng(1)
    theta, x = rng.uniform(0, 2 * np.pi, 6000), rng.uniform(-0.5, 0.5, 6000)
    base = grebogi_map(theta, x)
    assert (base >= 0).all()
    eps = 10.0 ** -np.arange(2, 7)
    twins = np.array([grebogi_map(theta, x + e) for e in eps])
    k = (twins != base).sum(axis=1)
    est, lo, hi = attractors.uncertainty_exponent(eps, k, np.full(len(eps), 6000))
    assert est == pytest.approx(0.2, abs=0.03) and hi < 0.3, (est, lo, hi, k)
