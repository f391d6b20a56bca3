"""Regime indicators: Poincare period, largest Lyapunov exponent, impact class, regime label."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SEED_GEOMETRY, run

from gearsweep.kernels import regime

W = 2.0 * np.pi * 300.0  # an arbitrary mesh angular frequency [rad/s]


SCALE = np.array([2e-6])  # range of delta over the whole record [m]


def _points(delta: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """Strobe points (delta [m], delta_dot [m/s]) of one instance, shape [1, K, 2]."""
    return np.stack([delta, W * rate], axis=-1)[None]


@pytest.mark.parametrize("period", [1, 2, 3, 5])
def test_period_of_constructed_orbits(period):
    rng = np.random.default_rng(period)
    cycle = rng.uniform(-1e-6, 1e-6, (2, period))
    noise = rng.normal(0, 1e-12, (2, 32))  # far below the tolerance 1e-3 * 2e-6
    pts = _points(*(np.tile(cycle, 64)[:, :32] + noise))
    got = regime.poincare_period(pts, scale=SCALE, w_mesh=np.array([W]), tol=1e-3)
    assert got[0] == period
    assert regime.distinct_points(pts, scale=SCALE, w_mesh=np.array([W]), tol=1e-3)[0] == period


def test_chaotic_signal_has_no_period():
    x = np.empty(32)
    x[0] = 0.3
    for j in range(1, 32):
        x[j] = 3.9 * x[j - 1] * (1 - x[j - 1])  # logistic map in its chaotic range
    pts = _points(2e-6 * x, 2e-6 * np.roll(x, 1))
    assert regime.poincare_period(pts, scale=SCALE, w_mesh=np.array([W]), tol=1e-3)[0] == 0
    # a few logistic-map iterates fall within the tolerance of each other (measured: 28 of 32)
    assert regime.distinct_points(pts, scale=SCALE, w_mesh=np.array([W]), tol=1e-3)[0] > 16


def test_ring_buffer_order():
    strobe = np.arange(8 * 2, dtype=float).reshape(1, 8, 2)  # slots 0..7
    out = regime.ordered_strobes(strobe, np.array([11]))  # 11 taken: oldest kept is slot 3
    assert out[0, :, 0].tolist() == [6, 8, 10, 12, 14, 0, 2, 4]
    short = regime.ordered_strobes(strobe, np.array([3]))
    assert np.isnan(short[0, 3:, 0]).all() and short[0, :3, 0].tolist() == [0, 2, 4]


def _linear_exponent(derived, *, drive_k=0.0, drive_c=0.0, k=None, c_m=2500.0) -> float:
    """Least negative real part of the eigenvalues of the linearised 6-DOF system in contact
    (the rigid-body pair removed when there is no drive coupling)."""
    g = SEED_GEOMETRY
    psi, beta, rb = float(g.alpha_wt), float(g.beta_b), float(g.rb1)
    gv = np.array([np.sin(psi), np.cos(psi), rb, -np.sin(psi), -np.cos(psi), -rb])
    k = float(derived["mesh_stiffness_used"][0]) if k is None else k
    m = np.diag([25.0, 25.0, 0.4, 25.0, 25.0, 0.4])
    kb = np.diag([6e8, 6e8, drive_k, 6e8, 6e8, 0.0]) + np.cos(beta) * k * np.outer(gv, gv)
    cb = np.diag([2.8e4, 2.8e4, drive_c, 2.8e4, 2.8e4, 0.0]) + np.cos(beta) * c_m * np.outer(gv, gv)
    a = np.block(
        [[np.zeros((6, 6)), np.eye(6)], [-np.linalg.solve(m, kb), -np.linalg.solve(m, cb)]]
    )
    ev = np.linalg.eigvals(a)
    ev = ev[np.argsort(np.abs(ev))]
    if drive_k == 0.0:
        ev = ev[2:]  # the rigid-body rotation: a double zero eigenvalue
    return float(ev.real.max())


IN_CONTACT = dict(
    load=5000.0,
    lyapunov="on",
    stiffness_variation=0.0,
    roughness_rms=0.0,
    warmup_periods=50,
    record_periods=400,
)


@pytest.mark.parametrize(
    "extra",
    [{}, {"drive_stiffness": 1e5, "drive_damping": 50.0}, {"contact": "hertz"}],
    ids=["free", "drive", "hertz"],
)
def test_lle_equals_linear_eigenvalue_when_always_in_contact(extra):
    """Exact fact: on a non-impacting orbit the exponent is the largest real part of the
    linearised system's eigenvalues. Measured: -309.71 vs -309.37, -30.962 vs -30.990,
    -196.93 vs -197.00 1/s (0.1-0.2 %; 400 mesh periods)."""
    r = run(dict(IN_CONTACT, **extra))
    assert r.stats["impact_class"][0] == "NI"
    if extra.get("contact") == "hertz":
        beta = float(SEED_GEOMETRY.beta_b)
        kh = float(r.derived["hertz_stiffness_used"][0])
        pen = (5000.0 / np.cos(beta) / kh) ** (2.0 / 3.0)
        # Hertz: local stiffness 1.5 K sqrt(p) at the static penetration, damping C_max
        expected = _linear_exponent(r.derived, k=1.5 * kh * np.sqrt(pen), c_m=2500.0)
    else:
        expected = _linear_exponent(
            r.derived,
            drive_k=extra.get("drive_stiffness", 0.0),
            drive_c=extra.get("drive_damping", 0.0),
        )
    assert float(r.stats["lle"][0]) == pytest.approx(expected, rel=0.01)


def test_lle_does_not_change_the_trajectory():
    on = run({"load": [150.0, 3000.0], "lyapunov": "on"}, n=2)
    off = run({"load": [150.0, 3000.0], "lyapunov": "off"}, n=2)
    assert on.state["q"].tobytes() == off.state["q"].tobytes()
    assert np.isnan(off.stats["lle"]).all() and np.isfinite(on.stats["lle"]).all()


def test_impact_classes_and_regimes_on_known_contact_states():
    """Defaults with load 0 / 150 / 3000 / 5000 N: in the gap throughout, rattling against
    both flanks (chaotic, DSI), separating from the drive flank only (SSI, period 1) and never
    separating (NI). Measured fractions: 150 N drive 0.216 / back 0.019; 3000 N drive 0.80."""
    loads = [0.0, 150.0, 3000.0, 5000.0]
    r = run({"load": loads, "lyapunov": "on"}, n=4)
    assert list(r.stats["impact_class"]) == ["NC", "DSI", "SSI", "NI"]
    assert list(r.stats["regime"]) == ["periodic-NC", "chaotic", "periodic-SSI", "periodic-NI"]
    assert r.stats["frac_gap"][0] == 1.0 and r.stats["frac_back"][1] > 0
    assert r.stats["frac_back"][2] == 0 and 0 < r.stats["frac_gap"][2] < 1
    assert r.stats["lle_per_period"][1] > regime.CHAOS_TOL


def test_subharmonic_window_under_load():
    """Between the chaotic rattle and period-1 SSI the loaded pair passes period-4 and period-2
    windows (measured at 800 N and 1200 N with the defaults)."""
    r = run({"load": [800.0, 1200.0]}, n=2)
    assert list(r.stats["poincare_period"]) == [4, 2]
    assert list(r.stats["regime"]) == ["subharmonic", "subharmonic"]
    assert list(r.stats["poincare_distinct"]) == [4, 2]


def test_labels_rules():
    cls = regime.impact_class([0, 1, 0.5, 0.4], [0, 0, 0, 0.1], [1, 0, 0.5, 0.5])
    assert list(cls) == ["NC", "NI", "SSI", "DSI"]
    lab = regime.regime_label(
        [False, False, False, False, True],
        np.array([1, 3, 0, 0, 0]),
        [np.nan, np.nan, 0.5, np.nan, np.nan],
        ["NI"] * 5,
    )
    assert list(lab) == ["periodic-NI", "subharmonic", "chaotic", "aperiodic", "diverged"]


def test_periodic_orbits_have_no_positive_exponent_on_a_short_record():
    """The noise floor of the chaos threshold: stable periodic orbits of the default-study
    pair at 72,000 r/h (a 40 Hz drive-line mode against a 1760 Hz mesh) must have a negative
    exponent even on the default 50-period record. With the old norm (velocities over the
    mesh angular frequency) the same orbits read +0.019 per period in the median and up to
    +0.059; with the energy norm -0.0078 ... -0.0064 (docs/model.md section 8)."""
    settings = dict(
        wm_phases="random",
        lyapunov="on",
        te_amplitude=4e-6,
        roughness_rms=2e-6,
        drive_stiffness=5e4,
        drive_damping=20.0,
        speed_rph=72000.0,
        D=1.5,
        warmup_periods=400,
        record_periods=50,
    )
    r = run(settings, n=6)
    periodic = r.stats["poincare_period"] >= 1
    assert periodic.sum() >= 4
    lle = r.stats["lle_per_period"][periodic]
    assert (lle < 0.0).all() and (lle > -0.05).all(), lle
