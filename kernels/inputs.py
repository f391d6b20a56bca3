"""From per-instance model settings to the kernel's inputs: derived geometry, excitations, time
step, W-M coefficients, high-pass filter and the initial state. Pure NumPy, no I/O.

Settings arrive as a dict of NumPy arrays of length N keyed by the canonical config names of
``docs/model.md`` (per-gear keys already split into ``*_pinion`` / ``*_gear``; ``nan`` in a
float column means ``auto``). Consistency errors that need derived numbers (time step too coarse
for the requested W-M terms, friction without drive coupling, contact ratio out of range) raise
:class:`InputError` naming the key, the value and the allowed range.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from gearsweep.errors import InputError
from gearsweep.kernels import geometry, integrator, outputs, rng, wm

#: Automatic time step: at least this many steps per mesh period, per period of the highest
#: natural frequency and per wavelength of the highest W-M term.
STEPS_PER_MESH = 64
STEPS_PER_NATURAL = 20
STEPS_PER_WM = 8
#: A user-given dt is refused below these resolutions (RK4 stability is omega dt < 2.83).
MIN_STEPS_PER_WM = 4
MAX_OMEGA_DT = 2.0
#: Default number of time-history samples per mesh period.
HISTORY_SAMPLES_PER_PERIOD = 64


@dataclass
class ModelInputs:
    """Everything one kernel launch needs, as host (NumPy) arrays of length N."""

    precision: str
    params: np.ndarray  # structured array, dtype of the kernel's Params struct
    state: np.ndarray  # structured array, dtype of the kernel's State struct
    wm_w: np.ndarray  # [N, T] W-M angular wavenumbers per sample length [rad]
    wm_c: np.ndarray  # [N, T] combined cosine amplitudes [m]
    wm_s: np.ndarray  # [N, T] combined sine amplitudes [m]
    wm_rot: np.ndarray  # [N, T, 4] phasor rotation per half step and per step (cos, sin)
    derived: dict[str, np.ndarray]  # reported derived quantities (dt, steps per period, ...)
    #: reading_valid [bool] and reading_issue [str] per instance (statistics columns)
    readings: dict[str, np.ndarray] = field(default_factory=dict)
    #: [N, T, 2] phasor rotation per half impact substep (cos, sin); None: not built
    wm_sub: np.ndarray | None = None

    @property
    def wm_table(self) -> np.ndarray:
        """[N, T, 8] per-term table of the phasor path: w_n, the half-step and full-step
        rotations (cos, sin each), the rotation per half impact substep (cos, sin), padding."""
        table = np.zeros(self.wm_w.shape + (8,))
        table[..., 0] = self.wm_w
        table[..., 1:5] = self.wm_rot
        if self.wm_sub is not None:
            table[..., 5:7] = self.wm_sub
        return table


def _first_bad(mask: np.ndarray, values: np.ndarray) -> object:
    return np.asarray(values)[np.flatnonzero(mask)[0]]


def _auto(col: np.ndarray, default: np.ndarray) -> np.ndarray:
    col = np.asarray(col, dtype=float)
    return np.where(np.isnan(col), default, col)


def natural_frequency_max(
    *, mass: tuple, inertia: tuple, bearing_k: tuple, drive_k, mesh_k, R1, R2, psi, beta
) -> np.ndarray:
    """Highest natural angular frequency [rad/s] of the linearised undamped 6-DOF system."""
    n = np.broadcast(R1, mesh_k).shape[0]
    g = np.stack(
        [np.sin(psi), np.cos(psi), R1, -np.sin(psi), -np.cos(psi), -R2], axis=-1
    ) * np.ones((n, 1))
    K = (np.cos(beta) * mesh_k)[:, None, None] * g[:, :, None] * g[:, None, :]
    diag = np.stack(
        [bearing_k[0], bearing_k[0], drive_k, bearing_k[1], bearing_k[1], np.zeros(n)], axis=-1
    )
    K = K + diag[:, :, None] * np.eye(6)
    m = np.stack([mass[0], mass[0], inertia[0], mass[1], mass[1], inertia[1]], axis=-1)
    s = 1.0 / np.sqrt(m)
    lam = np.linalg.eigvalsh(K * s[:, :, None] * s[:, None, :])
    return np.sqrt(np.maximum(lam[:, -1], 0.0))


def _static_force(delta, b, k, contact_hertz, K, e):
    lin = k * (np.maximum(delta - b, 0.0) + np.minimum(delta + b, 0.0))
    pd = np.maximum(delta - b, 0.0)
    pb = np.maximum(-delta - b, 0.0)
    hz = K * (pd**e - pb**e)
    return np.where(contact_hertz, hz, lin)


def _static_delta(force, b, k, contact_hertz, K, e) -> np.ndarray:
    """Static DTE [m] where the mean contact force equals ``force``; 0 in a free gap."""
    span = np.abs(b) + np.where(contact_hertz, (np.abs(force) / K) ** (1.0 / e), np.abs(force) / k)
    lo = -span - 1e-12
    hi = span + 1e-12
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        above = _static_force(mid, b, k, contact_hertz, K, e) > force
        hi = np.where(above, mid, hi)
        lo = np.where(above, lo, mid)
    delta = 0.5 * (lo + hi)
    return np.where((force == 0.0) & (b >= 0.0), 0.0, delta)


def build(
    cols: dict[str, np.ndarray],
    instance: np.ndarray,
    *,
    precision: str,
    history_samples_per_period: int = HISTORY_SAMPLES_PER_PERIOD,
    history_from_start: bool = False,
    initial_state: tuple[np.ndarray, np.ndarray] | None = None,
) -> ModelInputs:
    """Derive the kernel inputs for N instances (ids ``instance``) from validated settings.

    ``history_samples_per_period`` sets the decimation of time histories (for the instances
    a run keeps), ``history_from_start`` makes them start at t = 0 instead of the end of the
    warm-up; ``initial_state`` = ``(q, v)`` [N, 6] replaces the static equilibrium. Every
    consistency check runs here, before anything is packed."""
    c = {k: np.asarray(v) for k, v in cols.items()}
    n = len(instance)
    f = {k: v.astype(float) for k, v in c.items() if v.dtype.kind in "fiu"}
    f["backlash"] = _backlash(c, f)
    m = _mesh(f)
    w = _wm_terms(c, f, instance, m)
    t = _time_step(c, f, m, w, n)
    _check_drive(f)
    if history_samples_per_period < 1:
        raise InputError(f"history_samples_per_period = {history_samples_per_period}: allowed >= 1")
    p, wm_rot, wm_sub = _params(precision, c, f, m, w, t, history_samples_per_period)
    p["hist_from"] = 0 if history_from_start else p["warmup"]
    s = _state(precision, c, f, m, w, t, initial_state, instance)
    derived = _derived(f, m, w, t)
    derived["dte_initial"], derived["dte_rate_initial"] = _initial_dte_of(s, f, m)
    readings = reading_validity(f, w)
    return ModelInputs(precision, p, s, w.wm_w, w.wm_c, w.wm_s, wm_rot, derived, readings, wm_sub)


def _backlash(c, f) -> np.ndarray:
    """b_0 [m] per instance: the ``backlash`` key (``backlash_model = wm``) or, for a seed-table
    reading (:data:`geometry.SEED_TABLE_READINGS`), the seed paper's table at D (linear between
    its rows; both gears' D equal, 1.1 to 1.9): ``seed_table`` its backlash in um as b_0,
    ``seed_table_total`` half of it (the table's b_tb the total backlash), ``seed_table_centre``
    half the j_bt its printed centre distances imply."""
    model = np.asarray(c.get("backlash_model", np.full(len(f["backlash"]), "wm"))).astype(str)
    table = np.char.startswith(model, "seed_table")
    if not table.any():
        return f["backlash"]
    d1, d2 = f["D_pinion"], f["D_gear"]
    rows = np.array(geometry.SEED_TABLE)
    bad = table & ((d1 != d2) | (d1 < rows[0, 0] - 1e-12) | (d1 > rows[-1, 0] + 1e-12))
    if bad.any():
        i = np.flatnonzero(bad)[0]
        raise InputError(
            f"backlash_model = {model[i]!r} with D_pinion = {d1[i]:g}, D_gear = {d2[i]:g}: "
            f"allowed one D for both gears within the seed table, {rows[0, 0]:g} <= D <= "
            f"{rows[-1, 0]:g}"
        )
    out = f["backlash"].copy()
    for reading in np.unique(model[table]):
        at = model == reading
        out[at] = np.interp(d1[at], rows[:, 0], geometry.seed_table_backlash_um(reading)) * 1e-6
    return out


def reading_validity(f, w: SimpleNamespace) -> dict[str, np.ndarray]:
    """Whether each instance's inputs are a physically meaningful reading, and why not.

    ``wm_rms_exceeds_backlash`` makes a reading invalid: the RMS of the roughness sum
    Z_1 + Z_2 over the flank, sqrt(1/2 sum_n (C_n^2 + S_n^2)) of its combined terms (the R_q of
    the sum, phases included), is >= b_0: the backlash is closed over much of the flank (e.g.
    ``mb`` with G fixed at low D: millimetres of "roughness" on a micrometre backlash). The
    engine adds the note ``roughness_closes_backlash`` after the run where the backlash closed
    locally (b_m < 0 at a recorded step, i.e. ``frac_interference`` > 0): interference, both
    flanks can touch -- a state the model describes and that a sizeable roughness reaches at
    its peaks; such readings stay valid (excluding them would select by D). Reasons are joined
    with ``;``."""
    rms = np.sqrt(0.5 * np.sum(w.wm_c**2 + w.wm_s**2, axis=1))
    bad = (rms >= f["backlash"]) & (w.n_terms > 0)
    issue = np.where(bad, "wm_rms_exceeds_backlash", "")
    return {"reading_valid": ~bad, "reading_issue": issue.astype(str)}


def _mesh(f: dict[str, np.ndarray]) -> SimpleNamespace:
    """Geometry, line-of-action and helix angles, speed, mesh period, stiffness and its
    harmonic, Hertz constant and W-M sample length (``auto`` resolved)."""
    gear_keys = {
        "teeth_pinion": f["teeth_pinion"],
        "teeth_gear": f["teeth_gear"],
        "normal_module": f["normal_module"],
        "pressure_angle_deg": f["pressure_angle_deg"],
        "helix_angle_deg": f["helix_angle_deg"],
        "face_width": f["face_width"],
        "shift_pinion": f["profile_shift_pinion"],
        "shift_gear": f["profile_shift_gear"],
    }
    geo = geometry.helical_geometry(**gear_keys)
    bad = (geo.eps_alpha < 1.0) | (geo.eps_alpha >= integrator.MAX_PAIRS)
    if bad.any():
        raise InputError(
            f"transverse contact ratio eps_alpha = {_first_bad(bad, geo.eps_alpha):.4g} from the "
            f"geometry keys (teeth, normal_module, pressure_angle_deg, helix_angle_deg, "
            f"profile_shift): allowed 1 <= eps_alpha < {integrator.MAX_PAIRS}"
        )
    psi = _auto(np.deg2rad(f["loa_angle_deg"]), geo.alpha_wt)
    beta = _auto(np.deg2rad(f["force_helix_angle_deg"]), geo.beta_b)
    omega = 2.0 * np.pi * f["speed_rph"] / 3600.0
    z1 = f["teeth_pinion"]
    t_mesh = 2.0 * np.pi / (z1 * omega)

    k_iso = geometry.iso6336_mesh_stiffness(**gear_keys, eps_alpha=geo.eps_alpha)
    kap, kph = geometry.stiffness_harmonics(eps_alpha=geo.eps_alpha, eps_beta=geo.eps_beta)
    k_mean = _auto(f["mesh_stiffness"], k_iso)
    kappa = _auto(f["stiffness_variation"], kap[..., 0])
    phase_k = _auto(f["stiffness_phase"], kph[..., 0])
    hertz_K = _auto(
        f["hertz_stiffness"],
        geometry.hertz_constant(
            r1=geo.r1,
            r2=geo.r2,
            alpha_wt=geo.alpha_wt,
            beta_b=geo.beta_b,
            youngs_pinion=f["youngs_modulus_pinion"],
            youngs_gear=f["youngs_modulus_gear"],
            poisson_pinion=f["poisson_ratio_pinion"],
            poisson_gear=f["poisson_ratio_gear"],
        ),
    )
    L = _auto(f["sample_length"], geo.p_bt)
    return SimpleNamespace(
        geo=geo,
        gear_keys=gear_keys,
        psi=psi,
        beta=beta,
        omega=omega,
        z1=z1,
        t_mesh=t_mesh,
        k_mean=k_mean,
        kappa=kappa,
        phase_k=phase_k,
        hertz_K=hertz_K,
        L=L,
    )


def _wm_terms(c, f, instance: np.ndarray, m: SimpleNamespace) -> SimpleNamespace:
    """W-M amplitudes per gear, the combined coefficients, active terms, mean backlash [m] and
    the highest W-M frequency [Hz]."""
    # W-M terms
    nn, valid = wm.term_indices(c["n_min"], c["n_max"])
    gamma = f["gamma"]
    amps = []
    for gear in ("pinion", "gear"):
        amps.append(
            wm.amplitude(
                c["wm_amplitude"],
                D=f[f"D_{gear}"],
                G=f[f"G_{gear}"],
                roughness_rms=f[f"roughness_rms_{gear}"],
                gamma=gamma,
                sample_length=m.L,
                n=nn,
                valid=valid,
            )
        )
    if "backlash_model" in c:
        # a seed-table reading: constant backlash, no W-M
        table = np.char.startswith(np.asarray(c["backlash_model"]).astype(str), "seed_table")
        amps = [np.where(table, 0.0, a) for a in amps]
    ph = [
        wm.phases(c["wm_phases"], seed=c["seed"], instance=_rng_ids(c, instance), stream=s, n=nn)
        for s in (rng.STREAM_WM_PHASE_PINION, rng.STREAM_WM_PHASE_GEAR)
    ]
    wm_w, wm_c, wm_s = wm.combined_coefficients(
        amp_pinion=amps[0],
        amp_gear=amps[1],
        D_pinion=f["D_pinion"],
        D_gear=f["D_gear"],
        gamma=gamma,
        n=nn,
        valid=valid,
        phase_pinion=ph[0],
        phase_gear=ph[1],
    )
    active = (amps[0] != 0.0) | (amps[1] != 0.0)
    n_terms = np.where(active, valid.sum(axis=1), 0)
    n_wrap = _n_wrap(c, f, m)
    wm_w = wm_w * n_wrap[:, None]
    b_mean = f["backlash"] - wm.mean_roughness(wm_w, wm_c, wm_s)
    v_roll = m.geo.rb1 * m.omega
    f_wm = np.where(active, v_roll * gamma ** f["n_max"] / m.L, 0.0)
    return SimpleNamespace(
        amps=amps,
        wm_w=wm_w,
        wm_c=wm_c,
        wm_s=wm_s,
        n_terms=n_terms,
        b_mean=b_mean,
        v_roll=v_roll,
        f_wm=f_wm,
        gamma=gamma,
        n_wrap=n_wrap,
    )


def _n_wrap(c, f, m: SimpleNamespace) -> np.ndarray:
    """Sample lengths per flank-coordinate wrap: 1 for ``wm_coordinate = wrapped``
    (f = (R1 Phi1 / L) mod 1); for ``continuous`` the integer n_wrap = ceil(u_max) + 1 with
    u_max = R1 Omega T_run / L the sample lengths rolled over the whole run at steady speed (an
    upper bound with a ramp), so f = R1 Phi1 / (L n_wrap) never wraps within the run and the W-M
    wavenumbers are scaled by n_wrap: the sum is the unwrapped Z(x) at x = R1 Phi1."""
    n = len(f["backlash"])
    cont = np.asarray(c.get("wm_coordinate", np.full(n, "wrapped"))) == "continuous"
    if not cont.any():
        return np.ones(n)
    if (cont & (np.asarray(c["precision"]) != "float64")).any():
        raise InputError(
            "wm_coordinate = 'continuous' needs precision = 'float64' (the unwrapped W-M phase "
            "grows over the run): allowed with float32: wm_coordinate = 'wrapped'"
        )
    periods = f["warmup_periods"] + f["record_periods"]
    u_max = m.geo.rb1 * m.omega * (periods * m.t_mesh) / m.L
    return np.where(cont, np.ceil(u_max) + 1.0, 1.0)


def _time_step(c, f, m: SimpleNamespace, w: SimpleNamespace, n: int) -> SimpleNamespace:
    """Steps per mesh period and dt (automatic or the user's, rounded), with the refusals of a
    too coarse dt, too many steps and a high-pass cutoff above the sampling limit."""
    # contact stiffness for the time-step estimate
    hertz = c["contact"] == "hertz"
    load_mesh = f["load"] / np.cos(m.beta)
    e_h = f["hertz_exponent"]
    p_ref = np.maximum(
        (load_mesh / m.hertz_K) ** (1.0 / e_h),
        np.maximum(f["te_amplitude"] + np.abs(w.wm_c).sum(1) + np.abs(w.wm_s).sum(1), 1e-6),
    )
    k_contact = np.where(hertz, e_h * m.hertz_K * p_ref ** (e_h - 1.0), m.k_mean * (1.0 + m.kappa))
    omega_max = natural_frequency_max(
        mass=(f["mass_pinion"], f["mass_gear"]),
        inertia=(f["inertia_pinion"], f["inertia_gear"]),
        bearing_k=(f["bearing_stiffness_pinion"], f["bearing_stiffness_gear"]),
        drive_k=f["drive_stiffness"],
        mesh_k=k_contact,
        R1=m.geo.rb1,
        R2=m.geo.rb2,
        psi=m.psi,
        beta=m.beta,
    )
    need = np.maximum.reduce(
        [
            np.full(n, float(STEPS_PER_MESH)),
            STEPS_PER_NATURAL * omega_max * m.t_mesh / (2.0 * np.pi),
            STEPS_PER_WM * w.f_wm * m.t_mesh,
        ]
    )
    dt_user = f["dt"]
    spp = np.where(
        np.isnan(dt_user),
        np.ceil(need - 1e-9),
        np.maximum(np.round(m.t_mesh / np.where(np.isnan(dt_user), 1.0, dt_user)), 1.0),
    ).astype(np.int64)
    dt = m.t_mesh / spp
    user = ~np.isnan(dt_user)
    coarse = user & (w.f_wm * dt > 1.0 / MIN_STEPS_PER_WM)
    if coarse.any():
        i = np.flatnonzero(coarse)[0]
        raise InputError(
            f"dt = {dt_user[i]:.6g} s is too coarse for the W-M term n_max = {c['n_max'][i]} "
            f"(wavelength L/gamma^n_max = {m.L[i] / w.gamma[i] ** f['n_max'][i]:.4g} m rolled at "
            f"{w.v_roll[i]:.4g} m/s): allowed dt <= {1.0 / (MIN_STEPS_PER_WM * w.f_wm[i]):.4g} s, "
            f"or lower n_max, or dt = auto"
        )
    unstable = user & (omega_max * dt > MAX_OMEGA_DT)
    if unstable.any():
        i = np.flatnonzero(unstable)[0]
        raise InputError(
            f"dt = {dt_user[i]:.6g} s is too coarse for the highest natural frequency "
            f"{omega_max[i] / (2 * np.pi):.5g} Hz (RK4): allowed dt <= "
            f"{MAX_OMEGA_DT / omega_max[i]:.4g} s, or dt = auto"
        )
    if int(spp.max()) * int(f["warmup_periods"].max() + f["record_periods"].max()) >= 2**31:
        raise InputError(
            "warmup_periods + record_periods give more than 2**31 steps: lower them or dt"
        )
    for key in ("lf_cutoff_orders", "hf_cutoff_orders"):  # the two Butterworth filters
        above = f[key] * dt / m.t_mesh >= 0.45
        if above.any():
            i = np.flatnonzero(above)[0]
            raise InputError(
                f"{key} = {f[key][i]:g} is above 0.45 x the sampling rate of dt = {dt[i]:.4g} s "
                f"({spp[i]} steps per mesh period): allowed {key} < {0.45 * spp[i]:.4g}, or a "
                "smaller dt"
            )
    return SimpleNamespace(
        hertz=hertz, load_mesh=load_mesh, e_h=e_h, omega_max=omega_max, spp=spp, dt=dt
    )


def _check_drive(f: dict[str, np.ndarray]) -> None:
    """Friction and a start-up ramp need drive coupling."""
    mu = f["mu"]
    nodrive = (mu > 0.0) & (f["drive_stiffness"] <= 0.0)
    if nodrive.any():
        raise InputError(
            f"mu = {_first_bad(nodrive, mu)} needs drive coupling: friction torque drives the "
            f"rigid-body rotation, so set drive_stiffness > 0 (allowed with drive_stiffness = 0: "
            f"mu = 0)"
        )
    ramp_nodrive = (f["ramp_time"] > 0.0) & (f["drive_stiffness"] <= 0.0)
    if ramp_nodrive.any():
        raise InputError(
            f"ramp_time = {_first_bad(ramp_nodrive, f['ramp_time'])} s needs drive coupling: the "
            f"motor spins the pinion up through drive_stiffness > 0 (allowed with "
            f"drive_stiffness = 0: ramp_time = 0)"
        )


def _params(precision, c, f, m, w, t, history_samples_per_period: int):
    """The kernel's ``Params`` rows and the W-M phasor rotations [N, T, 4]."""
    Params, _, _ = integrator.build(precision)
    p = np.zeros(len(f["speed_rph"]), dtype=Params.numpy_dtype())
    p["omega"] = m.omega
    p["ramp_time"] = f["ramp_time"]
    p["z_ratio"] = m.z1 / f["teeth_gear"]
    p["mesh_turns"] = m.z1 / (2.0 * np.pi)
    p["flank_turns"] = m.geo.rb1 / m.L / w.n_wrap
    p["dt"] = t.dt
    p["R1"], p["R2"] = m.geo.rb1, m.geo.rb2
    p["spsi"], p["cpsi"] = np.sin(m.psi), np.cos(m.psi)
    p["cb"], p["sb"] = np.cos(m.beta), np.sin(m.beta)
    p["inv_m1"], p["inv_m2"] = 1.0 / f["mass_pinion"], 1.0 / f["mass_gear"]
    p["inv_I1"], p["inv_I2"] = 1.0 / f["inertia_pinion"], 1.0 / f["inertia_gear"]
    p["kx1"] = p["ky1"] = f["bearing_stiffness_pinion"]
    p["kx2"] = p["ky2"] = f["bearing_stiffness_gear"]
    p["cx1"] = p["cy1"] = f["bearing_damping_pinion"]
    p["cx2"] = p["cy2"] = f["bearing_damping_gear"]
    p["k_mean"], p["kappa"], p["phase_k"] = m.k_mean, m.kappa, m.phase_k
    p["e1"], p["phase_e"] = f["te_amplitude"], f["te_phase"]
    p["cpk"], p["spk"] = np.cos(m.phase_k), np.sin(m.phase_k)
    p["cpe"], p["spe"] = np.cos(f["te_phase"]), np.sin(f["te_phase"])
    steady = f["ramp_time"] <= 0.0
    p["phasor"] = (
        steady & (np.abs(m.L / m.geo.p_bt - 1.0) < 1e-12) & (c["wm_evaluation"] == "phasor")
    )
    p["mrh_c"], p["mrh_s"] = np.cos(np.pi / t.spp), np.sin(np.pi / t.spp)
    p["mrf_c"], p["mrf_s"] = np.cos(2.0 * np.pi / t.spp), np.sin(2.0 * np.pi / t.spp)
    # W-M phasor rotation: the flank fraction advances by 1/(t.spp n_wrap) per step (L = p_bt)
    half = w.wm_w / (2.0 * t.spp[:, None] * w.n_wrap[:, None])
    wm_rot = np.stack([np.cos(half), np.sin(half), np.cos(2 * half), np.sin(2 * half)], axis=-1)
    # ... and by half an impact substep (h / (2 impact_substeps)), for the phasor substeps
    sub = half / c["impact_substeps"].astype(float)[:, None]
    wm_sub = np.stack([np.cos(sub), np.sin(sub)], axis=-1)
    p["c_m"] = f["mesh_damping"]
    p["damp_contact_only"] = c["mesh_damping_mode"] == "contact"
    p["b0"] = f["backlash"]
    p["n_terms"] = w.n_terms
    p["flank_rate"] = m.geo.rb1 / m.L / w.n_wrap
    p["contact"] = np.where(t.hertz, integrator.CONTACT_HERTZ, integrator.CONTACT_LINEAR)
    p["hertz_K"], p["hertz_exp"] = m.hertz_K, t.e_h
    p["hertz_cmax"], p["inv_dmax"] = f["hertz_cmax"], 1.0 / f["hertz_dmax"]
    p["mu"] = f["mu"]
    p["rho_start"], p["rho_end"], p["rho_pitch"] = m.geo.rho_start, m.geo.rho_end, m.geo.rho_pitch
    p["p_bt"], p["los"] = m.geo.p_bt, m.geo.line_of_action
    p["T1"], p["T2"] = f["load"] * m.geo.rb1, f["load"] * m.geo.rb2
    p["k_in"], p["c_in"] = f["drive_stiffness"], f["drive_damping"]
    p["spp"] = t.spp
    p["warmup"] = t.spp * c["warmup_periods"].astype(np.int64)
    p["total"] = p["warmup"] + t.spp * c["record_periods"].astype(np.int64)
    p["div_limit"] = f["divergence_limit"]
    p["hist_stride"] = np.maximum(1, np.round(t.spp / history_samples_per_period))
    p["substeps"] = c["impact_substeps"]
    p["lle"] = c["lyapunov"] == "on"
    I1, I2 = f["inertia_pinion"], f["inertia_gear"]
    free = f["drive_stiffness"] <= 0.0
    denom = I1 / m.geo.rb1**2 + I2 / m.geo.rb2**2
    p["rig_a"] = np.where(free, I1 / m.geo.rb1 / denom, 0.0)
    p["rig_b"] = np.where(free, I2 / m.geo.rb2 / denom, 0.0)
    _set_highpass(p, f["hf_cutoff_orders"] / m.t_mesh, t.dt)
    _set_lowpass(p, f["lf_cutoff_orders"] / m.t_mesh, t.dt)
    p["startup_end"] = startup_end(f, t.spp, t.dt, p["total"])
    return p, wm_rot, wm_sub


def startup_end(f, spp: np.ndarray, dt: np.ndarray, total: np.ndarray) -> np.ndarray:
    """End step of the start-up window: the steps 0 <= k < end cover t = 0 through the ramp
    (ceil(ramp_time / dt) steps) and ``startup_periods`` mesh periods after it; 0 where
    ``startup_periods = 0`` (no window); at most the run's steps."""
    periods = f["startup_periods"].astype(np.int64)
    ramp_steps = np.ceil(f["ramp_time"] / dt - 1e-9).astype(np.int64)
    end = np.minimum(ramp_steps + periods * spp, total)
    return np.where(periods > 0, end, 0)


def _state(precision, c, f, m, w, t, initial_state, instance: np.ndarray) -> np.ndarray:
    """The kernel's initial ``State`` rows: static equilibrium (or the ``initial`` keys' delta_0
    and delta_dot_0, or ``initial_state``), fresh accumulators, the tangent vector's start."""
    n = len(instance)
    _, State, _ = integrator.build(precision)
    s = np.zeros(n, dtype=State.numpy_dtype())
    s["acc"] = outputs.initial_accumulators(n)
    delta0, rate0 = _initial_dte(c, f, m, instance)
    static = _static_delta(t.load_mesh, w.b_mean, m.k_mean, t.hertz, m.hertz_K, t.e_h)
    s["q"] = (
        initial_positions(
            load_mesh=t.load_mesh,
            delta=np.where(np.isnan(delta0), static, delta0),
            psi=m.psi,
            beta=m.beta,
            R2=m.geo.rb2,
            bearing_k=(f["bearing_stiffness_pinion"], f["bearing_stiffness_gear"]),
            e0=f["te_amplitude"] * np.sin(f["te_phase"]),
        )
        * (f["ramp_time"] <= 0.0)[:, None]
    )
    # delta_dot = -R2 theta2_dot - e_dot with every other velocity 0; e_dot(0) = e1 cos(phi_e) w_m
    edot0 = f["te_amplitude"] * np.cos(f["te_phase"]) * m.z1 * m.omega
    s["v"][:, 5] = np.where(np.isnan(rate0), 0.0, -(rate0 + edot0) / m.geo.rb2)
    if initial_state is not None:
        for name, value in zip(("q", "v"), initial_state, strict=True):
            value = np.asarray(value, dtype=float)
            if value.shape != (n, 6) or not np.isfinite(value).all():
                raise InputError(
                    f"initial_state {name} has shape {value.shape} or non-finite values: "
                    f"allowed finite [{n}, 6]"
                )
            s[name] = value
    # tangent vector: a fixed unit direction without rigid-body rotation (theta_1 = theta_2 = 0)
    s["dq"] = np.array([1.0, 1.0, 0.0, -1.0, -1.0, 0.0]) / 2.0
    return s


def _initial_dte_of(s: np.ndarray, f, m) -> tuple[np.ndarray, np.ndarray]:
    """delta(0) [m] and delta_dot(0) [m/s] of the initial state ``s`` (steady TE phase)."""
    q, v = s["q"].astype(float), s["v"].astype(float)
    sp, cp = np.sin(m.psi), np.cos(m.psi)
    e0 = f["te_amplitude"] * np.sin(f["te_phase"]) * (f["ramp_time"] <= 0.0)
    edot0 = f["te_amplitude"] * np.cos(f["te_phase"]) * m.z1 * m.omega * (f["ramp_time"] <= 0.0)
    rb1, rb2 = m.geo.rb1, m.geo.rb2
    d = rb1 * q[:, 2] - rb2 * q[:, 5] + (q[:, 0] - q[:, 3]) * sp + (q[:, 1] - q[:, 4]) * cp - e0
    dd = rb1 * v[:, 2] - rb2 * v[:, 5] + (v[:, 0] - v[:, 3]) * sp + (v[:, 1] - v[:, 4]) * cp
    return d, dd - edot0


def _derived(f, m, w, t) -> dict[str, np.ndarray]:
    """Derived quantities reported with the results."""
    return {
        "dt": t.dt,
        "steps_per_period": t.spp,
        "mesh_frequency": 1.0 / m.t_mesh,
        "mesh_stiffness_used": m.k_mean,
        "stiffness_variation_used": m.kappa,
        "stiffness_phase_used": m.phase_k,
        "hertz_stiffness_used": m.hertz_K,
        "sample_length_used": m.L,
        "wm_amplitude_pinion": w.amps[0],
        "wm_amplitude_gear": w.amps[1],
        "wm_top_frequency": w.f_wm,
        "backlash_mean": w.b_mean,
        "backlash_used": f["backlash"],
        "wm_n_wrap": w.n_wrap,
        "natural_frequency_max": t.omega_max / (2.0 * np.pi),
        "eps_alpha": m.geo.eps_alpha,
        "eps_beta": m.geo.eps_beta,
        "base_radius_pinion": m.geo.rb1,
        "base_radius_gear": m.geo.rb2,
        "omega_pinion": m.omega,
        "omega_gear": m.omega * m.z1 / f["teeth_gear"],
    }


def _rng_ids(c, instance: np.ndarray) -> np.ndarray:
    """Ids that key the random draws with the seed: the ``rng_key`` column where set (>= 0,
    a study's replicate number under pairing = 'replicate'), else the instance id."""
    key = np.asarray(c["rng_key"], dtype=np.int64)
    return np.where(key >= 0, key, np.asarray(instance, dtype=np.int64))


def _initial_dte(c, f, m, instance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """delta_0 [m] and delta_dot_0 [m/s] of the ``initial`` keys; NaN for ``equilibrium``.

    Units: b_0 (1 um where the backlash is 0) and b_0 w_m, w_m = z_1 Omega_1; ``random`` draws
    both uniformly within +-``initial_dte_range`` / +-``initial_rate_range``, keyed by
    (seed, :func:`_rng_ids`) like the W-M phases (stream ``rng.STREAM_INITIAL``)."""
    mode = np.asarray(c["initial"])
    bad = (mode != "equilibrium") & (f["ramp_time"] > 0.0)
    if bad.any():
        raise InputError(
            f"initial = {mode[np.flatnonzero(bad)[0]]!r} needs steady speed: with ramp_time = "
            f"{_first_bad(bad, f['ramp_time'])} s the start-up begins at rest (allowed with a "
            "ramp: initial = 'equilibrium')"
        )
    unit = np.where(f["backlash"] > 0.0, f["backlash"], 1e-6)
    rate_unit = unit * m.z1 * m.omega
    d = np.where(mode == "set", f["initial_dte"], np.nan)
    r = np.where(mode == "set", f["initial_dte_rate"], np.nan)
    rand = mode == "random"
    for seed in np.unique(np.asarray(c["seed"])[rand]):
        rows = rand & (np.asarray(c["seed"]) == seed)
        u = rng.uniform(int(seed), _rng_ids(c, instance)[rows, None], rng.STREAM_INITIAL, [0, 1])
        d[rows] = (2.0 * u[:, 0] - 1.0) * f["initial_dte_range"][rows]
        r[rows] = (2.0 * u[:, 1] - 1.0) * f["initial_rate_range"][rows]
    return d * unit, r * rate_unit


def initial_positions(*, load_mesh, delta, psi, beta, R2, bearing_k, e0) -> np.ndarray:
    """Positions [N, 6] of the mean frictionless system under the load with the dynamic
    transmission error ``delta`` [m] (the static equilibrium for the static delta;
    theta_1 = 0)."""
    gx = np.cos(beta) * np.sin(psi)
    gy = np.cos(beta) * np.cos(psi)
    x1 = -load_mesh * gx / bearing_k[0]
    y1 = -load_mesh * gy / bearing_k[0]
    x2 = load_mesh * gx / bearing_k[1]
    y2 = load_mesh * gy / bearing_k[1]
    theta2 = ((x1 - x2) * np.sin(psi) + (y1 - y2) * np.cos(psi) - e0 - delta) / R2
    zero = np.zeros_like(delta)
    return np.stack([x1, y1, zero, x2, y2, theta2], axis=-1)


def _set_highpass(p: np.ndarray, cutoff: np.ndarray, dt: np.ndarray) -> None:
    """4th-order Butterworth high-pass coefficients (two biquads) at ``cutoff`` [Hz]."""
    _set_butter(p, cutoff, dt, "highpass", "h")


def _set_lowpass(p: np.ndarray, cutoff: np.ndarray, dt: np.ndarray) -> None:
    """4th-order Butterworth low-pass coefficients (two biquads) at ``cutoff`` [Hz]."""
    _set_butter(p, cutoff, dt, "lowpass", "l")


def _set_butter(p: np.ndarray, cutoff: np.ndarray, dt: np.ndarray, btype: str, x: str) -> None:
    """``scipy.signal.butter(4, 2 cutoff dt, btype, output="sos")`` into the Params fields
    ``<x>_b0 ... <x>_d2`` (two biquads, a0 = 1)."""
    from scipy import signal  # deferred: scipy.signal costs about a second to import

    norm = cutoff * dt
    for value in np.unique(norm):
        rows = norm == value
        sos = signal.butter(4, 2.0 * value, btype=btype, output="sos")
        for name, coef in zip(("b0", "b1", "b2"), sos[0, :3], strict=True):
            p[f"{x}_{name}"][rows] = coef
        p[f"{x}_a1"][rows], p[f"{x}_a2"][rows] = sos[0, 4], sos[0, 5]
        for name, coef in zip(("c0", "c1", "c2"), sos[1, :3], strict=True):
            p[f"{x}_{name}"][rows] = coef
        p[f"{x}_d1"][rows], p[f"{x}_d2"][rows] = sos[1, 4], sos[1, 5]
