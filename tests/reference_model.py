"""Independent float64 reference of the helical gear-pair model (MODEL.md sections 3-6).

This module is written from the specification only. It integrates the 6-DOF equations of
motion with SciPy's ``solve_ivp(method="DOP853")`` at tight tolerances and evaluates the same
statistics the kernels report, so that the kernel results can be checked against it.

Input is one instance: a plain ``dict`` of resolved SI scalars / arrays (see
``seed_instance`` for the full key set). Main entry points:

* ``seed_instance(**overrides) -> dict``  the seed gear pair as an instance dict.
* ``simulate_reference(inst, ...) -> dict``  statistics over the recorded window.
* ``ReferenceModel(inst)``  with ``.rhs(t, y)`` and ``.evaluate(t, q, v)``.
* ``rhs(t, y, inst)`` / ``make_rhs(inst)``  the right-hand side as a plain function.
* ``energy(inst, q, v)``  total mechanical energy for the conservative special case.
* ``static_equilibrium(inst)``  static state of the mean system under the load.
* ``instance_from_keys(cols, row, instance) -> dict``  the instance dict of one row of resolved
  key columns (``gearsweep.study.config.keys.resolve`` or a study design), every derived input
  computed here and nothing imported from ``gearsweep.kernels``: geometry (``gear_geometry``:
  base radii, transverse / operating pressure angles, base helix angle, contact ratios, path of
  contact, base pitch), ISO 6336-1 method B mean mesh stiffness (``iso6336_stiffness``), the
  stiffness
  harmonic from the contact-line length (``stiffness_harmonic``, exact integration of the
  piecewise-linear contact length, not the sinc series), the Hertz constant
  (``hertz_constant``), the W-M amplitudes of the ``seed`` / ``mb`` / ``rms`` conventions
  (``wm_amplitudes``), the random W-M phases by the documented counter-based SplitMix64 keying
  re-implemented in pure Python integers (``keyed_uniform``, ``wm_phase_draws``), the exact
  mean backlash, the automatic time step (``natural_frequency_max``) and the initial state
  (``equilibrium_state``: static equilibrium of a steady run; rest for a start-up ramp).
  ``derived`` in the result names them as the kernel's ``inputs.build(...).derived`` does.

Integration detail: every discontinuity of the right-hand side that is known in advance from
the nominal motion alone (the wrap ``x = s mod L`` of the W-M profile, the changes of the set of
tooth pairs in contact and of their sliding directions, the end of the start-up ramp) is a
segment boundary. Inside a segment the discrete state (wrap index, contact set, lambda_j) is
frozen at its value at the segment midpoint and the continuous expressions are continued
smoothly, so the integrator never steps across such a jump. State-dependent switches (a flank
entering or leaving contact) are located as terminal events with a 1e-14 m hysteresis band;
between them the contact state is frozen too (the force law continued smoothly through p = 0),
and the extrema of the penetrations are tracked so that a contact or a separation that begins
and ends inside one step is found and the integration restarted there. ``max_step`` is a
fraction of the mesh period and of the shortest W-M wavelength time. Samples are evaluated with
the plain formulas (``x = s mod L``, contact state from the signs) at the sample instant.

Accuracy (see tests/test_reference_model.py): energy drift ~2e-10 over 200 mesh periods of
impacting motion at rtol = 1e-12; the linear frequency response to ~1e-11; the rigid-bearing SDOF
reduction to ~1e-9. Rattling runs are sensitive to initial conditions (differences grow about
5-10x per mesh period in the seed 150 N case), so for those only statistics are comparable.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

__all__ = [
    "ReferenceModel",
    "energy",
    "make_rhs",
    "mesh_period",
    "rhs",
    "seed_instance",
    "simulate_reference",
    "static_equilibrium",
    "wm_amplitudes",
]

# ---------------------------------------------------------------------------------------------
# Seed instance
# ---------------------------------------------------------------------------------------------

_SEED_TIP_RADIUS = 0.161918 + 0.0035  # r_a = r + m_n (x = 0) [m]


def _hertz_K_seed(beta_b: float, alpha_wt: float) -> float:
    """K = 4/3 E* sqrt(R*), E = 206 GPa, nu = 0.3, rho_i = r_i sin(alpha_wt) / cos(beta_b)."""
    E, nu = 206e9, 0.3
    e_star = 1.0 / (2.0 * (1.0 - nu**2) / E)
    r_pitch = 0.161918
    rho = r_pitch * math.sin(alpha_wt) / math.cos(beta_b)
    r_star = 1.0 / (2.0 / rho)
    return 4.0 / 3.0 * e_star * math.sqrt(r_star)


def mesh_period(inst: dict) -> float:
    """Steady mesh period 2 pi / (z1 omega1) [s]."""
    return 2.0 * math.pi / (float(inst["z1"]) * float(inst["omega1"]))


def seed_instance(**overrides: Any) -> dict:
    """The seed gear pair (MODEL.md section 1-2 values) as an instance dict.

    Keyword overrides replace any key. Quantities derived from others (``rho_pitch``,
    ``line_of_action``, ``rho_end``, ``rho_start``, ``sample_length``, ``dt``, the phase arrays,
    ``q0``, ``v0``) are derived *after* the overrides are applied, unless they are overridden
    themselves. ``q0`` defaults to the static equilibrium of the mean system under ``load``
    (zero when there is no load), ``v0`` to zero. ``dt`` defaults to T_mesh / 256 with
    100 warm-up and 50 recorded mesh periods. ``rho_end`` uses the seed tip radius
    r_a = 0.161918 + 0.0035 m.
    """
    inst: dict[str, Any] = {
        "omega1": 2.0 * math.pi * 12000.0 / 3600.0,
        "ramp_time": 0.0,
        "z1": 88,
        "z2": 88,
        "R1": 0.155858,
        "R2": 0.155858,
        "psi": 0.27462,
        "beta": 0.30318,
        "m1": 25.0,
        "m2": 25.0,
        "I1": 0.4,
        "I2": 0.4,
        "kx1": 6e8,
        "ky1": 6e8,
        "kx2": 6e8,
        "ky2": 6e8,
        "cx1": 2.8e4,
        "cy1": 2.8e4,
        "cx2": 2.8e4,
        "cy2": 2.8e4,
        "k_mean": 1.2e9,
        "kappa1": 0.015,
        "phase_k1": 0.0,
        "e1": 2e-6,
        "phase_e1": 0.0,
        "c_m": 2.5e3,
        "damping_contact_only": False,
        "b0": 5e-6,
        "gamma": 1.5,
        "n_min": 0,
        "n_max": 10,
        "D_pinion": 1.5,
        "D_gear": 1.5,
        "wm_amplitude": "rms",
        "G_pinion": 1e-9,
        "G_gear": 1e-9,
        "roughness_rms_pinion": 0.5e-6,
        "roughness_rms_gear": 0.5e-6,
        "contact": "linear",
        "hertz_K": _hertz_K_seed(0.30318, 0.27462),
        "hertz_exponent": 1.5,
        "hertz_cmax": 2.5e3,
        "hertz_dmax": 1e-7,
        "mu": 0.0,
        "p_bt": 0.011128,
        "load": 0.0,
        "k_in": 0.0,
        "c_in": 0.0,
        "warmup_steps": 100 * 256,
        "record_steps": 50 * 256,
    }
    inst.update(overrides)
    R1, psi = float(inst["R1"]), float(inst["psi"])
    if "rho_pitch" not in overrides:
        inst["rho_pitch"] = R1 * math.tan(psi)
    if "line_of_action" not in overrides:
        inst["line_of_action"] = 2.0 * R1 * math.tan(psi)
    if "rho_end" not in overrides:
        inst["rho_end"] = math.sqrt(_SEED_TIP_RADIUS**2 - R1**2)
    if "rho_start" not in overrides:
        inst["rho_start"] = inst["line_of_action"] - inst["rho_end"]
    if "sample_length" not in overrides:
        inst["sample_length"] = inst["p_bt"]
    if "dt" not in overrides:
        inst["dt"] = mesh_period(inst) / 256.0
    n_terms = int(inst["n_max"]) - int(inst["n_min"]) + 1
    for key in ("phases_pinion", "phases_gear"):
        if key not in overrides:
            inst[key] = np.zeros(n_terms)
    if "q0" not in overrides:
        inst["q0"] = static_equilibrium(inst)
    if "v0" not in overrides:
        inst["v0"] = np.zeros(6)
    return inst


# ---------------------------------------------------------------------------------------------
# Model pieces
# ---------------------------------------------------------------------------------------------


def wm_amplitudes(inst: dict) -> tuple[float, float]:
    """W-M amplitudes (A_pinion, A_gear) for the instance's amplitude convention."""
    conv = str(inst["wm_amplitude"])
    gamma = float(inst["gamma"])
    L = float(inst["sample_length"])
    n = np.arange(int(inst["n_min"]), int(inst["n_max"]) + 1, dtype=float)
    out = []
    for name in ("pinion", "gear"):
        D = float(inst[f"D_{name}"])
        if conv == "seed":
            A = float(inst[f"G_{name}"]) ** (D - 1.0)
        elif conv == "mb":
            A = float(inst[f"G_{name}"]) ** (D - 1.0) * L ** (2.0 - D)
        elif conv == "rms":
            rq = float(inst[f"roughness_rms_{name}"])
            A = rq / math.sqrt(0.5 * float(np.sum(gamma ** (-2.0 * (2.0 - D) * n))))
        else:
            raise ValueError(f"unknown wm_amplitude {conv!r}")
        out.append(A)
    return out[0], out[1]


def _fp(d: float, b: float) -> float:
    """f'(d, b) = max(d - b, 0) + min(d + b, 0)."""
    return max(d - b, 0.0) + min(d + b, 0.0)


def _step(p: float, dmax: float) -> float:
    """Adams STEP(p; 0, dmax) = u^2 (3 - 2u), u = clip(p / dmax, 0, 1)."""
    u = min(max(p / dmax, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


class ReferenceModel:
    """Right-hand side and mesh quantities of the 6-DOF model for one instance."""

    N_PAIRS = 4

    def __init__(self, inst: dict):
        f = lambda k: float(inst[k])  # noqa: E731
        self.inst = inst
        self.omega1, self.t_r = f("omega1"), f("ramp_time")
        self.z1, self.z2 = f("z1"), f("z2")
        self.R1, self.R2 = f("R1"), f("R2")
        self.psi, self.beta = f("psi"), f("beta")
        self.spsi, self.cpsi = math.sin(self.psi), math.cos(self.psi)
        self.sbeta, self.cbeta = math.sin(self.beta), math.cos(self.beta)
        self.m1, self.m2, self.I1, self.I2 = f("m1"), f("m2"), f("I1"), f("I2")
        self.kx1, self.ky1, self.kx2, self.ky2 = f("kx1"), f("ky1"), f("kx2"), f("ky2")
        self.cx1, self.cy1, self.cx2, self.cy2 = f("cx1"), f("cy1"), f("cx2"), f("cy2")
        self.k_mean, self.kappa1, self.phase_k1 = f("k_mean"), f("kappa1"), f("phase_k1")
        self.e1, self.phase_e1 = f("e1"), f("phase_e1")
        self.c_m = f("c_m")
        self.contact_only = bool(inst["damping_contact_only"])
        self.b0 = f("b0")
        self.contact = str(inst["contact"])
        if self.contact not in ("linear", "hertz"):
            raise ValueError(f"unknown contact law {self.contact!r}")
        if self.contact == "hertz":
            self.hK, self.hexp = f("hertz_K"), f("hertz_exponent")
            self.hC, self.hdmax = f("hertz_cmax"), f("hertz_dmax")
        self.mu = f("mu")
        self.rho_start, self.rho_end = f("rho_start"), f("rho_end")
        self.rho_pitch, self.p_bt, self.loa = f("rho_pitch"), f("p_bt"), f("line_of_action")
        self.load, self.k_in, self.c_in = f("load"), f("k_in"), f("c_in")
        self.T1, self.T2 = self.load * self.R1, self.load * self.R2

        # Weierstrass-Mandelbrot terms of both flanks, stacked: Z1 + Z2 = sum w cos(k x + ph)
        self.L = f("sample_length")
        self.gamma = f("gamma")
        n = np.arange(int(inst["n_min"]), int(inst["n_max"]) + 1, dtype=float)
        self.A1, self.A2 = wm_amplitudes(inst)
        ph1 = np.asarray(inst["phases_pinion"], dtype=float).reshape(-1)
        ph2 = np.asarray(inst["phases_gear"], dtype=float).reshape(-1)
        if ph1.size != n.size or ph2.size != n.size:
            raise ValueError("phase arrays must have n_max - n_min + 1 entries")
        D1, D2 = f("D_pinion"), f("D_gear")
        kn = 2.0 * math.pi * self.gamma**n / self.L
        self.wm_k = np.concatenate([kn, kn])
        self.wm_w = np.concatenate(
            [self.A1 * self.gamma ** (-(2.0 - D1) * n), self.A2 * self.gamma ** (-(2.0 - D2) * n)]
        )
        self.wm_wk = self.wm_w * self.wm_k
        self.wm_ph = np.concatenate([ph1, ph2])
        self.wm_on = bool(np.any(self.wm_w != 0.0))
        self.wm_kmax = float(np.max(kn)) if n.size else 0.0

    # ---- nominal motion -------------------------------------------------------------------

    def kinematics(self, t: float) -> tuple[float, float, float]:
        """(Phi1, Phi1_dot, Phi1_ddot) of the nominal pinion rotation."""
        w, tr = self.omega1, self.t_r
        if tr <= 0.0:
            return w * t, w, 0.0
        u = t / tr
        if u < 1.0:
            return (
                w * tr * (u**3 - 0.5 * u**4),
                w * (3.0 * u * u - 2.0 * u**3),
                w / tr * (6.0 * u - 6.0 * u * u),
            )
        return w * tr * 0.5 + w * (t - tr), w, 0.0

    def rolling(self, t: float) -> float:
        """Rolling distance s(t) = R1 Phi1(t)."""
        return self.R1 * self.kinematics(t)[0]

    def time_of_rolling(self, s: float) -> float:
        """Inverse of s(t) (s >= 0)."""
        w, tr, R1 = self.omega1, self.t_r, self.R1
        if tr <= 0.0:
            return s / (R1 * w)
        s_r = R1 * w * tr * 0.5
        if s >= s_r:
            return tr + (s - s_r) / (R1 * w)
        target = s / (R1 * w * tr)
        if target <= 0.0:
            return 0.0
        u = brentq(lambda u: u**3 - 0.5 * u**4 - target, 0.0, 1.0, xtol=1e-15, rtol=1e-15)
        return u * tr

    # ---- discrete (piecewise-constant) state ----------------------------------------------

    def discrete_state(self, s: float) -> tuple:
        """(wrap index of x = s mod L, wrap index of s / p_bt, contact mask, lambda_j)."""
        iL = math.floor(s / self.L)
        ip = math.floor(s / self.p_bt)
        frac = s / self.p_bt - ip
        mask, lam = [], []
        for j in range(self.N_PAIRS):
            rho = self.rho_start + (frac + j) * self.p_bt
            mask.append(rho <= self.rho_end)
            lam.append(1.0 if rho < self.rho_pitch else -1.0)
        return iL, ip, tuple(mask), tuple(lam)

    def break_times(self, t_end: float) -> np.ndarray:
        """Times in (0, t_end) where the right-hand side jumps independently of the state."""
        s_end = self.rolling(t_end)
        s_breaks: list[np.ndarray] = []
        if self.wm_on:
            s_breaks.append(self.L * np.arange(1, math.floor(s_end / self.L) + 1))
        if self.mu != 0.0:
            offs = {0.0}
            for rho in (self.rho_end, self.rho_pitch):
                for j in range(self.N_PAIRS):
                    fo = (rho - self.rho_start) / self.p_bt - j
                    if 0.0 <= fo < 1.0:
                        offs.add(fo)
            m = np.arange(0, math.floor(s_end / self.p_bt) + 2)
            for fo in offs:
                s_breaks.append((m + fo) * self.p_bt)
        times = [self.time_of_rolling(s) for s in np.concatenate(s_breaks)] if s_breaks else []
        if 0.0 < self.t_r < t_end:
            times.append(self.t_r)
        tb = np.unique(np.asarray(times, dtype=float))
        tb = tb[(tb > 0.0) & (tb < t_end)]
        if tb.size > 1:  # merge near-coincident breaks
            keep = np.concatenate([[True], np.diff(tb) > 1e-12 * t_end])
            tb = tb[keep]
        return tb

    # ---- mesh quantities ------------------------------------------------------------------

    def _gaps(
        self, t: float, y, seg: tuple | None
    ) -> tuple[float, float, tuple, float, float, float, float, float, float, float]:
        """Flank penetrations and the quantities they are built from.

        Returns (p_drive, p_back, seg, delta, delta_dot, b_m, b_m_dot, e, e_dot, s).
        """
        Phi1, Phi1d, _ = self.kinematics(t)
        phm, phmd = self.z1 * Phi1, self.z1 * Phi1d
        s, sd = self.R1 * Phi1, self.R1 * Phi1d
        if seg is None:
            seg = self.discrete_state(s)
        ae = phm + self.phase_e1
        e = self.e1 * math.sin(ae)
        ed = self.e1 * math.cos(ae) * phmd
        x1, y1, th1, x2, y2, th2, vx1, vy1, vth1, vx2, vy2, vth2 = y
        sp, cp = self.spsi, self.cpsi
        delta = self.R1 * th1 - self.R2 * th2 + (x1 - x2) * sp + (y1 - y2) * cp - e
        deltad = self.R1 * vth1 - self.R2 * vth2 + (vx1 - vx2) * sp + (vy1 - vy2) * cp - ed
        # fractal backlash b_m = b0 - Z1(x) - Z2(x), x = s - iL L (= s mod L at the sample)
        if self.wm_on:
            arg = self.wm_k * (s - seg[0] * self.L) + self.wm_ph
            bm = self.b0 - float(np.dot(self.wm_w, np.cos(arg)))
            bmd = float(np.dot(self.wm_wk, np.sin(arg))) * sd
        else:
            bm, bmd = self.b0, 0.0
        return delta - bm, -delta - bm, seg, delta, deltad, bm, bmd, e, ed, s

    def _core(self, t: float, y: list, seg: tuple | None, mode: tuple | None = None) -> tuple:
        """Accelerations and mesh quantities; y is a list of 12 floats [q, v].

        ``mode`` = (drive flank in contact, back flank in contact) freezes the contact state
        (the force laws are then continued smoothly across p = 0); ``None`` takes it from the
        signs of the penetrations.
        """
        pd, pb, seg, delta, deltad, bm, bmd, e, ed, s = self._gaps(t, y, seg)
        iL, ip, mask, lam = seg
        Phi1, _, Phi1dd = self.kinematics(t)
        km = self.k_mean * (1.0 + self.kappa1 * math.cos(self.z1 * Phi1 + self.phase_k1))
        x1, y1, th1, x2, y2, th2, vx1, vy1, vth1, vx2, vy2, vth2 = y
        sp, cp = self.spsi, self.cpsi
        xw = s - iL * self.L
        on_d, on_b = (pd > 0.0, pb > 0.0) if mode is None else mode

        # contact law; f'(delta, b) = max(p_d, 0) - max(p_b, 0)
        if self.contact == "linear":
            damp = self.c_m * deltad
            if self.contact_only and not (on_d or on_b):
                damp = 0.0
            F = damp + km * ((pd if on_d else 0.0) - (pb if on_b else 0.0))
        else:
            Fd = Fb = 0.0
            if on_d:
                p = max(pd, 0.0)
                Fd = max(
                    self.hK * p**self.hexp + self.hC * _step(p, self.hdmax) * (deltad - bmd), 0.0
                )
            if on_b:
                p = max(pb, 0.0)
                Fb = max(
                    self.hK * p**self.hexp + self.hC * _step(p, self.hdmax) * (-deltad - bmd), 0.0
                )
            F = Fd - Fb

        # friction: pairs in contact, sliding directions and arms
        mu = self.mu
        lb = s1 = s2 = 0.0
        nc = 0
        if mu != 0.0:
            frac = s / self.p_bt - ip
            for j in range(self.N_PAIRS):
                if mask[j]:
                    rho = self.rho_start + (frac + j) * self.p_bt
                    nc += 1
                    lb += lam[j]
                    s1 += lam[j] * rho / self.R1
                    s2 += lam[j] * (self.loa - rho) / self.R2
            if nc:
                lb /= nc
                s1 /= nc
                s2 /= nc

        # equations of motion (MODEL.md section 6)
        sb, cb = self.sbeta, self.cbeta
        gx = cb * sp - mu * (sb * cp + lb * sp)
        gy = cb * cp + mu * (sb * sp - lb * cp)
        Phi2dd = self.z1 / self.z2 * Phi1dd
        torque1 = self.R1 * (F * cb - mu * F * (sb + s1))
        torque2 = self.R2 * (F * cb + mu * F * (sb + s2))
        acc = (
            (-F * gx - self.cx1 * vx1 - self.kx1 * x1) / self.m1,
            (-F * gy - self.cy1 * vy1 - self.ky1 * y1) / self.m1,
            (self.T1 - torque1 - self.I1 * Phi1dd - self.k_in * th1 - self.c_in * vth1) / self.I1,
            (F * gx - self.cx2 * vx2 - self.kx2 * x2) / self.m2,
            (F * gy - self.cy2 * vy2 - self.ky2 * y2) / self.m2,
            (-self.T2 + torque2 - self.I2 * Phi2dd) / self.I2,
        )
        mesh = (F, delta, deltad, bm, bmd, pd, pb, km, e, ed, xw, s, lb, s1, s2, nc, torque2)
        return acc, mesh

    _MESH_KEYS = (
        "F",
        "delta",
        "delta_dot",
        "b_m",
        "b_m_dot",
        "p_drive",
        "p_back",
        "k_m",
        "e",
        "e_dot",
        "x_wm",
        "s",
        "lam_bar",
        "S1",
        "S2",
        "n_c",
        "torque2",
    )

    def evaluate(self, t: float, q, v, seg: tuple | None = None) -> dict:
        """Mesh quantities at time t for positions q and velocities v (6 each).

        ``seg`` freezes the discrete state (see ``discrete_state``); ``None`` means the plain
        formulas at t (x = s mod L, contact set from frac(s / p_bt)).
        """
        return self.accelerations(t, q, v, seg)[1]

    def accelerations(self, t: float, q, v, seg: tuple | None = None) -> tuple[np.ndarray, dict]:
        """(q_ddot, dict of mesh quantities) from the equations of motion."""
        y = [float(a) for a in q] + [float(a) for a in v]
        acc, mesh = self._core(float(t), y, seg)
        return np.array(acc), dict(zip(self._MESH_KEYS, mesh, strict=True))

    def rhs(self, t: float, y, seg: tuple | None = None, mode: tuple | None = None) -> np.ndarray:
        """First-order right-hand side dy/dt, y = [q (6), v (6)].

        ``seg`` / ``mode`` freeze the kinematic discrete state / the contact state (both
        ``None``: the plain model at t).
        """
        yl = y.tolist() if isinstance(y, np.ndarray) else [float(a) for a in y]
        acc, _ = self._core(t, yl, seg, mode)
        return np.array(yl[6:] + list(acc))


def make_rhs(inst: dict) -> Callable[[float, np.ndarray], np.ndarray]:
    """rhs(t, y) closure for one instance (plain formulas, no frozen segment state)."""
    model = ReferenceModel(inst)
    return model.rhs


def rhs(t: float, y, inst: dict) -> np.ndarray:
    """Right-hand side dy/dt at (t, y) for the instance (builds the model on every call)."""
    return ReferenceModel(inst).rhs(t, np.asarray(y, dtype=float))


def energy(inst: dict, q, v) -> float:
    """Total mechanical energy for constant k = k_mean, constant b = b0 and e = 0.

    sum 1/2 m v^2 + sum 1/2 I theta_dot^2 + sum 1/2 k_b (x^2 + y^2) + cos(beta) V(delta), with
    V = k_mean (1/2 max(delta - b0, 0)^2 + 1/2 min(delta + b0, 0)^2) for the linear law and
    V = K (p_d^(e+1) + p_b^(e+1)) / (e + 1) over positive penetrations for the hertz law.
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    f = lambda k: float(inst[k])  # noqa: E731
    x1, y1, th1, x2, y2, th2 = q
    vx1, vy1, vth1, vx2, vy2, vth2 = v
    ke = 0.5 * f("m1") * (vx1**2 + vy1**2) + 0.5 * f("m2") * (vx2**2 + vy2**2)
    ke += 0.5 * f("I1") * vth1**2 + 0.5 * f("I2") * vth2**2
    pe = 0.5 * (f("kx1") * x1**2 + f("ky1") * y1**2 + f("kx2") * x2**2 + f("ky2") * y2**2)
    sp, cp = math.sin(f("psi")), math.cos(f("psi"))
    delta = f("R1") * th1 - f("R2") * th2 + (x1 - x2) * sp + (y1 - y2) * cp
    b0 = f("b0")
    if str(inst["contact"]) == "hertz":
        ex, K = f("hertz_exponent"), f("hertz_K")
        vm = sum(K * p ** (ex + 1.0) / (ex + 1.0) for p in (delta - b0, -delta - b0) if p > 0.0)
    else:
        vm = f("k_mean") * (0.5 * max(delta - b0, 0.0) ** 2 + 0.5 * min(delta + b0, 0.0) ** 2)
    return float(ke + pe + math.cos(f("beta")) * vm)


def static_equilibrium(inst: dict) -> np.ndarray:
    """Static q of the mean system (k = k_mean, b = b0, e = 0, mu = 0) under the load.

    Drive flank loaded with F_m = load / cos(beta); bearings deflected by the projected force;
    theta2 = 0 and theta1 chosen to give the static delta. Zero when there is no load.
    """
    f = lambda k: float(inst[k])  # noqa: E731
    load = f("load")
    q = np.zeros(6)
    if load == 0.0:
        return q
    cb, sp, cp = math.cos(f("beta")), math.sin(f("psi")), math.cos(f("psi"))
    Fm = load / cb
    sign = 1.0 if Fm > 0 else -1.0
    if str(inst["contact"]) == "hertz":
        pen = (abs(Fm) / f("hertz_K")) ** (1.0 / f("hertz_exponent"))
    else:
        pen = abs(Fm) / f("k_mean")
    delta = sign * (f("b0") + pen)
    q[0] = -Fm * cb * sp / f("kx1")
    q[1] = -Fm * cb * cp / f("ky1")
    q[3] = Fm * cb * sp / f("kx2")
    q[4] = Fm * cb * cp / f("ky2")
    q[2] = (delta - (q[0] - q[3]) * sp - (q[1] - q[4]) * cp) / f("R1")
    return q


# ---------------------------------------------------------------------------------------------
# Driver
# ---------------------------------------------------------------------------------------------


def _atol(model: ReferenceModel, scale: float) -> np.ndarray:
    """Absolute tolerance per state: scale [m] along translations, scale / R for angles,
    scale * omega_ref for velocities (omega_ref an upper bound of the natural frequencies)."""
    kb = max(model.kx1, model.ky1) / model.m1 + max(model.kx2, model.ky2) / model.m2
    km = model.k_mean * (1.0 + abs(model.kappa1))
    if model.contact == "hertz":
        km = max(km, model.hK * 1e-3)  # K p^(e-1) at p ~ 1 um for e = 1.5
    w2 = kb + km * (model.R1**2 / model.I1 + model.R2**2 / model.I2 + 1 / model.m1 + 1 / model.m2)
    w_ref = math.sqrt(w2)
    pos = np.array([scale, scale, scale / model.R1, scale, scale, scale / model.R2])
    return np.concatenate([pos, pos * w_ref])


def _max_step(
    model: ReferenceModel, fraction_mesh: float, fraction_wm: float, speed: float | None = None
) -> float:
    """max_step = min(fraction_mesh * T_mesh, fraction_wm * shortest W-M wavelength time).

    T_mesh is the steady mesh period; the W-M wavelength time is taken at the pinion speed
    ``speed`` [rad/s] (default: the steady speed; during a start-up ramp the segment's highest
    speed, so the guard still spans the same fraction of the shortest wavelength rolled)."""
    t_mesh = 2.0 * math.pi / (model.z1 * model.omega1)
    h = fraction_mesh * t_mesh
    if model.wm_on:
        w = model.omega1 if speed is None else min(max(speed, 1e-3 * model.omega1), model.omega1)
        t_wm = 2.0 * math.pi / (model.wm_kmax * model.R1 * w)
        h = min(h, fraction_wm * t_wm)
    return h


def _stats(x: np.ndarray) -> tuple[float, float, float, float]:
    return float(np.mean(x)), float(np.std(x)), float(np.min(x)), float(np.max(x))


def simulate_reference(
    inst: dict,
    *,
    rtol: float = 1e-10,
    atol_scale: float | None = None,
    max_step: float | None = None,
    fraction_mesh: float = 1.0 / 32.0,
    fraction_wm: float = 1.0 / 8.0,
    use_events: bool = True,
    return_series: bool = False,
) -> dict:
    """Integrate one instance with DOP853 and return the window statistics (SI).

    Samples t_k = k dt, k = warmup_steps ... warmup_steps + record_steps - 1, from the dense
    output; accelerations and mesh force from the right-hand side at those points. The run goes
    from 0 to (warmup_steps + record_steps) dt; ``q_end``, ``v_end`` are the state there.
    With ``return_series`` the key ``series`` holds the sampled arrays (t, q, v, a, delta, F,
    b_m, torque2).

    Tolerances: ``rtol`` and an absolute tolerance of ``atol_scale`` metres on translations
    (``atol_scale / R_i`` on angles, ``atol_scale * omega_ref`` on velocities); the default
    ``atol_scale = 1e-8 m * rtol`` relates it to a 10 nm displacement, so that tightening rtol
    tightens both (the states are micrometres: 1e-16 m alone would cap accuracy at ~1e-10).

    Contact switches are located as events (with a 1e-14 m hysteresis band); inside each
    piece the contact state is frozen and the force law continued smoothly, and extrema of
    the penetrations are checked so that a contact (or separation) that begins and ends inside
    one step is still found (``use_events=False``: plain right-hand side, step-size control only).
    """
    model = ReferenceModel(inst)
    dt = float(inst["dt"])
    nw, nr = int(inst["warmup_steps"]), int(inst["record_steps"])
    if nr <= 0:
        raise ValueError("record_steps must be positive")
    t_end = (nw + nr) * dt
    t_s = dt * np.arange(nw, nw + nr, dtype=float)
    y = np.concatenate([np.asarray(inst["q0"], float), np.asarray(inst["v0"], float)])
    if y.shape != (12,):
        raise ValueError("q0 and v0 must have 6 entries each")
    atol = _atol(model, 1e-8 * rtol if atol_scale is None else atol_scale)
    h_steady = max_step if max_step is not None else _max_step(model, fraction_mesh, fraction_wm)
    h_max = h_steady
    edges = np.concatenate([[0.0], model.break_times(t_end), [t_end]])
    Y = np.empty((nr, 12))
    filled = np.zeros(nr, dtype=bool)
    counters = {"nfev": 0, "n_ivp": 0, "n_events": 0, "n_grazes": 0}
    g_tol = 1e-14  # [m] half-width of the contact-switch hysteresis (far above root error)
    chunk = 0.25 * 2.0 * math.pi / (model.z1 * model.omega1)  # restart horizon [s]

    def store(sol, ta: float, t_stop: float, inclusive: bool) -> None:
        sel = (t_s >= ta) & ((t_s <= t_stop) if inclusive else (t_s < t_stop))
        if np.any(sel):
            Y[sel] = sol.sol(t_s[sel]).T
            filled[sel] = True

    def ivp(ta, tb, y0, seg, mode, events):
        sol = solve_ivp(
            model.rhs,
            (ta, tb),
            y0,
            method="DOP853",
            rtol=rtol,
            atol=atol,
            max_step=h_max,
            dense_output=True,
            args=(seg, mode),
            events=events,
        )
        if sol.status < 0:
            raise RuntimeError(f"solve_ivp failed on [{ta}, {tb}]: {sol.message}")
        counters["nfev"] += sol.nfev
        counters["n_ivp"] += 1
        return sol

    def gap(t, yy, seg, j):
        return model._gaps(t, yy.tolist(), seg)[j]

    def gap_rate(t, yy, seg, j):
        g = model._gaps(t, yy.tolist(), seg)
        return (g[4] - g[6]) if j == 0 else (-g[4] - g[6])  # d/dt of p_drive / p_back

    def piece(t0, t1, y0, seg, mode):
        """Integrate with frozen contact mode until it must change; -> (t, y, new mode)."""
        offs = [g_tol if mode[j] else -g_tol for j in range(2)]
        events = []
        for j in range(2):  # switch when p leaves the hysteresis band of the current mode

            def ev(t, yy, _s, _m, j=j):
                return gap(t, yy, _s, j) + offs[j]

            ev.terminal, ev.direction = True, (-1.0 if mode[j] else 1.0)
            events.append(ev)
        for j in range(2):  # extrema of p: catch excursions that start and end inside a step

            def ex(t, yy, _s, _m, j=j):
                return gap_rate(t, yy, _s, j)

            ex.terminal, ex.direction = False, (1.0 if mode[j] else -1.0)
            events.append(ex)
        sol = ivp(t0, t1, y0, seg, tuple(mode), events)
        t_stop, y_stop, new_mode = float(sol.t[-1]), sol.y[:, -1].copy(), list(mode)
        t_miss, j_miss = math.inf, -1
        for j in range(2):
            for te, ye in zip(sol.t_events[2 + j], sol.y_events[2 + j], strict=True):
                g = gap(te, ye, seg, j)
                if (g > g_tol and not mode[j]) or (g < -g_tol and mode[j]):
                    if te < t_miss:
                        t_miss, j_miss = float(te), j
                    break
        if j_miss >= 0:
            counters["n_grazes"] += 1
            k = int(np.searchsorted(sol.t, t_miss, side="left"))
            t_lo = float(sol.t[max(k - 1, 0)])

            def f(t):
                return gap(t, sol.sol(t), seg, j_miss) + offs[j_miss]

            t_stop = (
                brentq(f, t_lo, t_miss, xtol=1e-15, rtol=4.0 * np.finfo(float).eps)
                if f(t_lo) * f(t_miss) < 0.0
                else t_lo
            )
            y_stop = sol.sol(t_stop)
            new_mode[j_miss] = not mode[j_miss]
        elif sol.status == 1:
            counters["n_events"] += 1
            for j in range(2):
                if sol.t_events[j].size and sol.t_events[j][-1] >= t_stop:
                    new_mode[j] = not mode[j]
        return sol, t_stop, y_stop, new_mode

    for i in range(edges.size - 1):
        ta, tb = float(edges[i]), float(edges[i + 1])
        final = i == edges.size - 2
        seg = model.discrete_state(model.rolling(0.5 * (ta + tb)))
        if max_step is None and ta < model.t_r:  # ramp: the speed rises monotonically
            h_max = _max_step(model, fraction_mesh, fraction_wm, model.kinematics(tb)[1])
        else:
            h_max = h_steady
        if not use_events:
            sol = ivp(ta, tb, y, seg, None, None)
            store(sol, ta, tb, final)
            y = sol.y[:, -1].copy()
            continue
        g0 = model._gaps(ta, y.tolist(), seg)
        mode = [g0[0] > 0.0, g0[1] > 0.0]
        t_cur, stalls = ta, 0
        while t_cur < tb:
            t_next = min(tb, t_cur + chunk)
            if stalls > 20:  # chattering at a grazing contact: one plain step without events
                t_next = min(tb, t_cur + h_max)
                sol = ivp(t_cur, t_next, y, seg, None, None)
                store(sol, t_cur, t_next, final and t_next == tb)
                t_cur, y, stalls = t_next, sol.y[:, -1].copy(), 0
                g = model._gaps(t_cur, y.tolist(), seg)
                mode = [g[0] > 0.0, g[1] > 0.0]
                continue
            sol, t_stop, y_new, mode_new = piece(t_cur, t_next, y, seg, mode)
            done = t_stop >= tb and mode_new == mode
            store(sol, t_cur, t_stop, final and done)
            if mode_new != mode:
                g = model._gaps(t_stop, y_new.tolist(), seg)
                for j in range(2):  # a flank that did not just switch takes the sign of p
                    if mode_new[j] == mode[j]:
                        mode_new[j] = g[j] > 0.0
                stalls = stalls + 1 if t_stop - t_cur < 1e-9 * h_max else 0
            t_cur, y, mode = t_stop, np.asarray(y_new, dtype=float), mode_new
    if not np.all(filled):
        raise RuntimeError("internal error: some samples were not covered")
    n_fev = counters["nfev"]

    acc = np.empty((nr, 6))
    delta = np.empty(nr)
    F = np.empty(nr)
    bm = np.empty(nr)
    tq2 = np.empty(nr)
    for k in range(nr):
        a, mq = model.accelerations(float(t_s[k]), Y[k, :6], Y[k, 6:])
        acc[k] = a
        delta[k], F[k], bm[k], tq2[k] = mq["delta"], mq["F"], mq["b_m"], mq["torque2"]

    drive = (delta - bm) > 0.0
    back = (-delta - bm) > 0.0
    w1, w2 = Y[:, 8], Y[:, 11]
    a1, a2 = acc[:, 2], acc[:, 5]
    out: dict[str, Any] = {}
    out["dte_mean"] = float(np.mean(delta))
    out["dte_rms"] = float(np.sqrt(np.mean(delta**2)))
    out["dte_min"] = float(np.min(delta))
    out["dte_max"] = float(np.max(delta))
    (out["force_mean"], out["force_std"], out["force_min"], out["force_max"]) = _stats(F)
    out["frac_drive"] = float(np.mean(drive))
    out["frac_back"] = float(np.mean(back))
    out["frac_gap"] = float(np.mean(~drive & ~back))
    out["frac_interference"] = float(np.mean(bm < 0.0))
    out["omega1_std"] = float(np.std(w1))
    out["omega1_p2p"] = float(np.max(w1) - np.min(w1))
    out["omega2_std"] = float(np.std(w2))
    out["omega2_p2p"] = float(np.max(w2) - np.min(w2))
    out["accel1_rms"] = float(np.sqrt(np.mean(a1**2)))
    out["accel1_peak"] = float(np.max(np.abs(a1)))
    out["accel2_rms"] = float(np.sqrt(np.mean(a2**2)))
    out["accel2_peak"] = float(np.max(np.abs(a2)))
    out["torque2_std"] = float(np.std(tq2))
    out["bearing1_rms"] = float(np.sqrt(np.mean(Y[:, 0] ** 2 + Y[:, 1] ** 2)))
    out["bearing2_rms"] = float(np.sqrt(np.mean(Y[:, 3] ** 2 + Y[:, 4] ** 2)))
    out["q_end"] = y[:6].copy()
    out["v_end"] = y[6:].copy()
    out["n_fev"] = int(n_fev)
    out["n_segments"] = int(counters["n_ivp"])
    out["n_contact_events"] = int(counters["n_events"])
    out["n_grazes"] = int(counters["n_grazes"])
    if return_series:
        out["series"] = {
            "t": t_s,
            "q": Y[:, :6],
            "v": Y[:, 6:],
            "a": acc,
            "delta": delta,
            "F": F,
            "b_m": bm,
            "torque2": tq2,
        }
    return out


# ---------------------------------------------------------------------------------------------
# From the resolved keys (MODEL.md sections 1-6; docs/model.md sections 2-4 and 8)
# ---------------------------------------------------------------------------------------------
# Everything below is computed here from the key columns of ``gearsweep.study.config.keys.resolve``;
# nothing is taken from ``gearsweep.kernels``. The random W-M phases are re-derived with the
# documented counter-based SplitMix64 keying (docs/model.md section 4).

_MASK64 = (1 << 64) - 1
_SM_GOLDEN = 0x9E3779B97F4A7C15
_SM_M1 = 0xBF58476D1CE4E5B9
_SM_M2 = 0x94D049BB133111EB
_SM_SEED_OFFSET = 0x632BE59BD9B4E019
_SM_INDEX_OFFSET = 0x2545F4914F6CDD1D
#: W-M phase streams: 1 for the pinion, 2 for the gear (docs/model.md section 4).
PHASE_STREAMS = {"pinion": 1, "gear": 2}

#: ISO 6336-1:2006 method B flexibility coefficients C1..C9 [mm um / N] (docs/model.md section 2).
_ISO_C = (0.04723, 0.15551, 0.25791, -0.00635, -0.11654, -0.00193, -0.24188, 0.00529, 0.00182)


def involute(a: float) -> float:
    """inv(a) = tan(a) - a, with its Taylor series near 0 (no cancellation)."""
    if abs(a) < 1e-3:
        a2 = a * a
        return a * a2 * (1.0 / 3.0 + a2 * (2.0 / 15.0 + a2 * 17.0 / 315.0))
    return math.tan(a) - a


def involute_inverse(v: float) -> float:
    """The angle a in [0, pi/2) with inv(a) = v >= 0 (bracketed root, full precision)."""
    if v == 0.0:
        return 0.0
    hi = min(math.pi / 2.0 - 1e-12, (3.0 * v) ** (1.0 / 3.0) * 1.01 + 1e-9)
    return brentq(lambda a: involute(a) - v, 0.0, hi, xtol=1e-17, rtol=4.0 * np.finfo(float).eps)


def gear_geometry(
    *,
    z1: float,
    z2: float,
    m_n: float,
    alpha_n_deg: float,
    beta_deg: float,
    b: float,
    x1: float = 0.0,
    x2: float = 0.0,
) -> dict:
    """Involute helical pair geometry (MODEL.md section 2, docs/model.md section 2) [SI].

    Keys: alpha_t, alpha_wt, beta_b, r1, r2, R1, R2, ra1, ra2, a, a_w, p_bt, eps_alpha,
    eps_beta, line_of_action (T1T2), rho_start (A), rho_end (E), rho_pitch (C), all measured
    from the pinion's tangency point T1 along the line of action.
    """
    an, beta = math.radians(alpha_n_deg), math.radians(beta_deg)
    alpha_t = math.atan(math.tan(an) / math.cos(beta))
    beta_b = math.atan(math.tan(beta) * math.cos(alpha_t))
    r1 = m_n * z1 / (2.0 * math.cos(beta))
    r2 = m_n * z2 / (2.0 * math.cos(beta))
    R1, R2 = r1 * math.cos(alpha_t), r2 * math.cos(alpha_t)
    ra1, ra2 = r1 + m_n * (1.0 + x1), r2 + m_n * (1.0 + x2)
    a = r1 + r2
    if x1 + x2 == 0.0:
        alpha_wt = alpha_t
    else:
        alpha_wt = involute_inverse(involute(alpha_t) + 2.0 * (x1 + x2) * math.tan(an) / (z1 + z2))
    a_w = a * math.cos(alpha_t) / math.cos(alpha_wt)
    p_bt = math.pi * m_n * math.cos(alpha_t) / math.cos(beta)
    t1t2 = a_w * math.sin(alpha_wt)
    g1 = math.sqrt(ra1 * ra1 - R1 * R1)  # T1 -> E (pinion tip)
    g2 = math.sqrt(ra2 * ra2 - R2 * R2)  # T2 -> A (gear tip)
    return {
        "alpha_t": alpha_t,
        "alpha_wt": alpha_wt,
        "beta_b": beta_b,
        "r1": r1,
        "r2": r2,
        "R1": R1,
        "R2": R2,
        "ra1": ra1,
        "ra2": ra2,
        "a": a,
        "a_w": a_w,
        "p_bt": p_bt,
        "eps_alpha": (g1 + g2 - t1t2) / p_bt,
        "eps_beta": b * math.sin(beta) / (math.pi * m_n),
        "line_of_action": t1t2,
        "rho_start": t1t2 - g2,
        "rho_end": g1,
        "rho_pitch": R1 * math.tan(alpha_wt),
    }


def iso6336_stiffness(
    *,
    z1: float,
    z2: float,
    alpha_n_deg: float,
    beta_deg: float,
    b: float,
    eps_alpha: float,
    x1: float = 0.0,
    x2: float = 0.0,
) -> float:
    """Mean mesh stiffness k = c_gamma_alpha b [N/m], ISO 6336-1:2006 method B."""
    beta = math.radians(beta_deg)
    alpha_t = math.atan(math.tan(math.radians(alpha_n_deg)) / math.cos(beta))
    beta_b = math.atan(math.tan(beta) * math.cos(alpha_t))
    zn1 = z1 / (math.cos(beta_b) ** 2 * math.cos(beta))
    zn2 = z2 / (math.cos(beta_b) ** 2 * math.cos(beta))
    c = _ISO_C
    q = (
        c[0]
        + c[1] / zn1
        + c[2] / zn2
        + c[3] * x1
        + c[4] * x1 / zn1
        + c[5] * x2
        + c[6] * x2 / zn2
        + c[7] * x1 * x1
        + c[8] * x2 * x2
    )
    c_b = (1.0 + 0.5 * (1.2 - 1.25)) * (1.0 - 0.02 * (20.0 - alpha_n_deg))
    c_single = (1.0 / q) * 0.8 * 1.0 * c_b * math.cos(beta)  # C_M = 0.8, C_R = 1
    return c_single * (0.75 * eps_alpha + 0.25) * (b * 1e3) * 1e6


def contact_length(u: float, eps_alpha: float, eps_beta: float) -> float:
    """Contact-line length of one tooth pair [face widths * eps_beta] against the rolling
    position u [base pitches] of its mid-face point (u = 0: mid-face point at A): the part of
    the transverse span [u - eps_beta/2, u + eps_beta/2] inside the path of contact [0, eps_a]."""
    if eps_beta <= 0.0:
        return 1.0 if 0.0 <= u <= eps_alpha else 0.0
    return max(0.0, min(u + 0.5 * eps_beta, eps_alpha) - max(u - 0.5 * eps_beta, 0.0))


def stiffness_harmonic(eps_alpha: float, eps_beta: float, h: int = 1) -> tuple[float, float]:
    """(kappa_h, phase_h) with k_m / k_mean = 1 + kappa_h cos(h phi_m + phase_h) + ..., the mesh
    stiffness taken proportional to the total contact-line length of all pairs in mesh.

    The pair sum is 1-periodic in u = phi_m / 2 pi, so its Fourier coefficients are integrals of
    one pair's contact length over the whole line. That length is piecewise linear in u
    (``contact_length``), and each linear piece is integrated against exp(-2 pi i h u) in closed
    form; this does not use the sinc series of docs/model.md section 2."""
    eb = max(eps_beta, 0.0)
    knots = sorted({-0.5 * eb, 0.5 * eb, eps_alpha - 0.5 * eb, eps_alpha + 0.5 * eb})
    w = 2.0 * math.pi * h
    total = 0.0 + 0.0j  # int l(u) exp(-i w u) du

    def prim(u: float, c0: float, c1: float) -> complex:
        # antiderivative of (c0 + c1 u) exp(-i w u)
        e = complex(math.cos(w * u), -math.sin(w * u))
        return e * ((c0 + c1 * u) * 1j / w + c1 / (w * w))

    if eb == 0.0:  # spur limit: a box of height 1 on [0, eps_alpha]
        total = prim(eps_alpha, 1.0, 0.0) - prim(0.0, 1.0, 0.0)
        mean = eps_alpha
    else:
        for lo, hi in zip(knots[:-1], knots[1:], strict=True):
            if hi <= lo:
                continue
            f_lo = contact_length(lo, eps_alpha, eb)
            f_hi = contact_length(hi, eps_alpha, eb)
            c1 = (f_hi - f_lo) / (hi - lo)
            c0 = f_lo - c1 * lo
            total += prim(hi, c0, c1) - prim(lo, c0, c1)
        mean = eps_alpha * eb  # integral of one pair = mean of the periodic sum
    # l(u)/mean = 1 + a cos(w u) + b sin(w u) + ...: a - i b = 2 total / mean
    a_h, b_h = 2.0 * total.real / mean, -2.0 * total.imag / mean
    # a cos(x) + b sin(x) = kappa cos(x + phase), kappa >= 0, phase in (-pi, pi]
    return math.hypot(a_h, b_h), math.atan2(-b_h, a_h)


def hertz_constant(
    *,
    r1: float,
    r2: float,
    alpha_wt: float,
    beta_b: float,
    E1: float,
    E2: float,
    nu1: float,
    nu2: float,
) -> float:
    """K = (4/3) E* sqrt(R*) [N/m^1.5], rho_i = r_i sin(alpha_wt) / cos(beta_b) (MODEL.md 5)."""
    e_star = 1.0 / ((1.0 - nu1 * nu1) / E1 + (1.0 - nu2 * nu2) / E2)
    rho1 = r1 * math.sin(alpha_wt) / math.cos(beta_b)
    rho2 = r2 * math.sin(alpha_wt) / math.cos(beta_b)
    return 4.0 / 3.0 * e_star * math.sqrt(1.0 / (1.0 / rho1 + 1.0 / rho2))


def _splitmix_finalise(x: int) -> int:
    x &= _MASK64
    x = ((x ^ (x >> 30)) * _SM_M1) & _MASK64
    x = ((x ^ (x >> 27)) * _SM_M2) & _MASK64
    return x ^ (x >> 31)


def keyed_uniform(seed: int, instance: int, stream: int, index: int) -> float:
    """Counter-based uniform in [0, 1): three SplitMix64 finaliser rounds over (seed),
    (instance, stream) and (index), 53-bit mantissa; pure Python integers modulo 2**64."""
    x = _splitmix_finalise(int(seed) * _SM_GOLDEN + _SM_SEED_OFFSET)
    x = _splitmix_finalise(x ^ ((int(instance) * _SM_GOLDEN + int(stream)) & _MASK64))
    x = _splitmix_finalise(x ^ (((int(index) & _MASK64) * _SM_M1 + _SM_INDEX_OFFSET) & _MASK64))
    return (x >> 11) * (1.0 / 9007199254740992.0)


def wm_phase_draws(
    mode: str, seed: int, instance: int, gear: str, n_min: int, n_max: int
) -> np.ndarray:
    """W-M phases phi_{i,n} [rad], n = n_min..n_max: 0 (``zero``) or 2 pi U(seed, instance,
    stream_i, n) (``random``)."""
    n = range(int(n_min), int(n_max) + 1)
    if mode == "zero":
        return np.zeros(len(n))
    if mode != "random":
        raise ValueError(f"unknown wm_phases {mode!r}")
    return np.array(
        [2.0 * math.pi * keyed_uniform(seed, instance, PHASE_STREAMS[gear], k) for k in n]
    )


def wm_mean(inst: dict) -> float:
    """Exact mean of Z_1 + Z_2 over one sample length [m] (x in [0, L))."""
    gamma = float(inst["gamma"])
    n = np.arange(int(inst["n_min"]), int(inst["n_max"]) + 1, dtype=float)
    total = 0.0
    for name, A in zip(("pinion", "gear"), wm_amplitudes(inst), strict=True):
        a = A * gamma ** (-(2.0 - float(inst[f"D_{name}"])) * n)
        ph = np.asarray(inst[f"phases_{name}"], dtype=float)
        w = 2.0 * math.pi * gamma**n  # per unit x / L
        # (1/L) int_0^L cos(w x / L + ph) dx = (sin(w + ph) - sin(ph)) / w
        total += float(np.sum(a * (np.sin(w + ph) - np.sin(ph)) / w))
    return total


def natural_frequency_max(inst: dict, k_contact: float) -> float:
    """Highest natural angular frequency [rad/s] of the linearised undamped 6-DOF system with
    the mesh spring cos(beta) k_contact along g (and the drive spring k_in on theta_1)."""
    from scipy.linalg import eigh

    sp, cp = math.sin(inst["psi"]), math.cos(inst["psi"])
    g = np.array([sp, cp, inst["R1"], -sp, -cp, -inst["R2"]])
    K = math.cos(inst["beta"]) * k_contact * np.outer(g, g)
    K += np.diag([inst["kx1"], inst["ky1"], inst["k_in"], inst["kx2"], inst["ky2"], 0.0])
    M = np.diag([inst["m1"], inst["m1"], inst["I1"], inst["m2"], inst["m2"], inst["I2"]])
    return float(math.sqrt(max(eigh(K, M, eigvals_only=True)[-1], 0.0)))


def static_delta(force: float, b: float, inst: dict) -> float:
    """DTE delta_0 at which the mean contact force (no damping) equals ``force`` [m]."""
    if force == 0.0 and b >= 0.0:
        return 0.0
    if str(inst["contact"]) == "hertz":
        K, ex = float(inst["hertz_K"]), float(inst["hertz_exponent"])
        if b >= 0.0:
            return b + (force / K) ** (1.0 / ex)

        def fc(d):
            return K * (max(d - b, 0.0) ** ex - max(-d - b, 0.0) ** ex) - force

        span = abs(b) + (abs(force) / K) ** (1.0 / ex) + 1e-12
        return brentq(fc, -span, span, xtol=1e-22, rtol=4.0 * np.finfo(float).eps)
    k = float(inst["k_mean"])
    if b >= 0.0:
        return b + force / k
    # b < 0: both flanks compressed for |delta| < -b, where f' = 2 delta
    return force / (2.0 * k) if force <= -2.0 * k * b else force / k + b


def equilibrium_state(inst: dict) -> np.ndarray:
    """Initial q of a steady run (docs/model.md section 8): static equilibrium of the mean
    frictionless system, theta_1 = 0, theta_2 such that delta(0) = delta_0 with e(0) =
    e_1 sin(phase_e1); b_m replaced by its mean over one sample length."""
    cb, sp, cp = math.cos(inst["beta"]), math.sin(inst["psi"]), math.cos(inst["psi"])
    F0 = float(inst["load"]) / cb
    b_mean = float(inst["b0"]) - wm_mean(inst)
    d0 = static_delta(F0, b_mean, inst)
    x1 = -F0 * cb * sp / inst["kx1"]
    y1 = -F0 * cb * cp / inst["ky1"]
    x2 = F0 * cb * sp / inst["kx2"]
    y2 = F0 * cb * cp / inst["ky2"]
    e0 = inst["e1"] * math.sin(inst["phase_e1"])
    th2 = ((x1 - x2) * sp + (y1 - y2) * cp - e0 - d0) / inst["R2"]
    return np.array([x1, y1, 0.0, x2, y2, th2])


def instance_from_keys(cols: dict, row: int = 0, instance: int | None = None) -> dict:
    """The reference's instance dict for row ``row`` of resolved key columns (the dict of
    ``gearsweep.study.config.keys.resolve`` or a study design's ``columns``), everything derived
    here.

    ``instance`` is the instance id that keys the random W-M phases (default: ``row``), unless
    the row's ``rng_key`` is >= 0 (a study under ``pairing = "replicate"``, docs/study.md): the
    phases are then keyed by that number (the replicate), as documented. The
    result has the keys ``simulate_reference`` needs plus ``derived``: a dict of the derived
    quantities under the names of the kernel's ``inputs.build(...).derived`` where one exists
    (``dt``, ``steps_per_period``, ``mesh_stiffness_used``, ...), and the geometry.
    """

    def val(key):
        v = np.asarray(cols[key])[row]
        return v.item() if hasattr(v, "item") else v

    def num(key):
        return float(val(key))

    def auto(key, default):
        v = num(key)
        return default if math.isnan(v) else v

    if "initial" in cols and str(val("initial")) != "equilibrium":
        raise NotImplementedError(
            f"initial = {val('initial')!r}: the reference starts from the "
            "static equilibrium (steady) or from rest (ramp) only"
        )
    inst_id = row if instance is None else int(instance)
    if "rng_key" in cols and int(val("rng_key")) >= 0:  # common random numbers: the replicate
        inst_id = int(val("rng_key"))
    z1, z2 = int(val("teeth_pinion")), int(val("teeth_gear"))
    x1, x2 = num("profile_shift_pinion"), num("profile_shift_gear")
    gear = dict(
        z1=z1,
        z2=z2,
        alpha_n_deg=num("pressure_angle_deg"),
        beta_deg=num("helix_angle_deg"),
        b=num("face_width"),
        x1=x1,
        x2=x2,
    )
    geo = gear_geometry(m_n=num("normal_module"), **gear)
    if not 1.0 <= geo["eps_alpha"] < ReferenceModel.N_PAIRS:
        raise ValueError(f"eps_alpha = {geo['eps_alpha']}: outside [1, 4)")
    k_iso = iso6336_stiffness(eps_alpha=geo["eps_alpha"], **gear)
    kappa, phase_k = stiffness_harmonic(geo["eps_alpha"], geo["eps_beta"])
    K_h = hertz_constant(
        r1=geo["r1"],
        r2=geo["r2"],
        alpha_wt=geo["alpha_wt"],
        beta_b=geo["beta_b"],
        E1=num("youngs_modulus_pinion"),
        E2=num("youngs_modulus_gear"),
        nu1=num("poisson_ratio_pinion"),
        nu2=num("poisson_ratio_gear"),
    )
    omega1 = 2.0 * math.pi * num("speed_rph") / 3600.0
    t_mesh = 2.0 * math.pi / (z1 * omega1)
    psi = auto("loa_angle_deg", math.degrees(geo["alpha_wt"]))
    beta = auto("force_helix_angle_deg", math.degrees(geo["beta_b"]))
    n_min, n_max = int(val("n_min")), int(val("n_max"))
    mode, seed = str(val("wm_phases")), int(val("seed"))
    inst: dict[str, Any] = {
        "omega1": omega1,
        "ramp_time": num("ramp_time"),
        "z1": z1,
        "z2": z2,
        "R1": geo["R1"],
        "R2": geo["R2"],
        "psi": math.radians(psi),
        "beta": math.radians(beta),
        "m1": num("mass_pinion"),
        "m2": num("mass_gear"),
        "I1": num("inertia_pinion"),
        "I2": num("inertia_gear"),
        "kx1": num("bearing_stiffness_pinion"),
        "ky1": num("bearing_stiffness_pinion"),
        "kx2": num("bearing_stiffness_gear"),
        "ky2": num("bearing_stiffness_gear"),
        "cx1": num("bearing_damping_pinion"),
        "cy1": num("bearing_damping_pinion"),
        "cx2": num("bearing_damping_gear"),
        "cy2": num("bearing_damping_gear"),
        "k_mean": auto("mesh_stiffness", k_iso),
        "kappa1": auto("stiffness_variation", kappa),
        "phase_k1": auto("stiffness_phase", phase_k),
        "e1": num("te_amplitude"),
        "phase_e1": num("te_phase"),
        "c_m": num("mesh_damping"),
        "damping_contact_only": str(val("mesh_damping_mode")) == "contact",
        "b0": num("backlash"),
        "gamma": num("gamma"),
        "n_min": n_min,
        "n_max": n_max,
        "D_pinion": num("D_pinion"),
        "D_gear": num("D_gear"),
        "wm_amplitude": str(val("wm_amplitude")),
        "G_pinion": num("G_pinion"),
        "G_gear": num("G_gear"),
        "roughness_rms_pinion": num("roughness_rms_pinion"),
        "roughness_rms_gear": num("roughness_rms_gear"),
        "sample_length": auto("sample_length", geo["p_bt"]),
        "phases_pinion": wm_phase_draws(mode, seed, inst_id, "pinion", n_min, n_max),
        "phases_gear": wm_phase_draws(mode, seed, inst_id, "gear", n_min, n_max),
        "contact": str(val("contact")),
        "hertz_K": auto("hertz_stiffness", K_h),
        "hertz_exponent": num("hertz_exponent"),
        "hertz_cmax": num("hertz_cmax"),
        "hertz_dmax": num("hertz_dmax"),
        "mu": num("mu"),
        "rho_start": geo["rho_start"],
        "rho_end": geo["rho_end"],
        "rho_pitch": geo["rho_pitch"],
        "p_bt": geo["p_bt"],
        "line_of_action": geo["line_of_action"],
        "load": num("load"),
        "k_in": num("drive_stiffness"),
        "c_in": num("drive_damping"),
    }
    # W-M amplitudes and the highest W-M frequency
    A1, A2 = wm_amplitudes(inst)
    active = A1 != 0.0 or A2 != 0.0
    f_wm = geo["R1"] * omega1 * inst["gamma"] ** n_max / inst["sample_length"] if active else 0.0
    # contact stiffness of the time-step estimate (docs/model.md section 8)
    if inst["contact"] == "hertz":
        n = np.arange(n_min, n_max + 1, dtype=float)
        c_sum = np.zeros(n.size)
        s_sum = np.zeros(n.size)
        for name, A in (("pinion", A1), ("gear", A2)):
            a = A * inst["gamma"] ** (-(2.0 - inst[f"D_{name}"]) * n)
            c_sum += a * np.cos(inst[f"phases_{name}"])
            s_sum += a * np.sin(inst[f"phases_{name}"])
        amp_sum = float(np.sum(np.abs(c_sum)) + np.sum(np.abs(s_sum)))
        ex, K = inst["hertz_exponent"], inst["hertz_K"]
        load_mesh = inst["load"] / math.cos(inst["beta"])
        p_ref = max((load_mesh / K) ** (1.0 / ex), inst["e1"] + amp_sum, 1e-6)
        k_c = ex * K * p_ref ** (ex - 1.0)
    else:
        k_c = inst["k_mean"] * (1.0 + inst["kappa1"])
    w_max = natural_frequency_max(inst, k_c)
    dt_key = num("dt")
    if math.isnan(dt_key):
        spp = math.ceil(max(64.0, 20.0 * w_max * t_mesh / (2.0 * math.pi), 8.0 * f_wm * t_mesh))
    else:
        spp = max(round(t_mesh / dt_key), 1)
    inst["dt"] = t_mesh / spp
    inst["warmup_steps"] = spp * int(val("warmup_periods"))
    inst["record_steps"] = spp * int(val("record_periods"))
    steady = inst["ramp_time"] <= 0.0
    inst["q0"] = equilibrium_state(inst) if steady else np.zeros(6)
    inst["v0"] = np.zeros(6)
    inst["derived"] = {
        **{f"geometry_{k}": v for k, v in geo.items()},
        "dt": inst["dt"],
        "steps_per_period": spp,
        "mesh_frequency": 1.0 / t_mesh,
        "mesh_stiffness_iso": k_iso,
        "stiffness_variation_contact_length": kappa,
        "stiffness_phase_contact_length": phase_k,
        "hertz_stiffness_formula": K_h,
        "mesh_stiffness_used": inst["k_mean"],
        "stiffness_variation_used": inst["kappa1"],
        "stiffness_phase_used": inst["phase_k1"],
        "hertz_stiffness_used": inst["hertz_K"],
        "sample_length_used": inst["sample_length"],
        "wm_amplitude_pinion": A1,
        "wm_amplitude_gear": A2,
        "wm_top_frequency": f_wm,
        "backlash_mean": inst["b0"] - wm_mean(inst),
        "natural_frequency_max": w_max / (2.0 * math.pi),
        "eps_alpha": geo["eps_alpha"],
        "eps_beta": geo["eps_beta"],
        "base_radius_pinion": geo["R1"],
        "base_radius_gear": geo["R2"],
        "omega_pinion": omega1,
        "omega_gear": omega1 * z1 / z2,
    }
    return inst
