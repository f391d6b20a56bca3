"""Warp structs of the kernel, per precision: ``Params`` (per-instance constants), ``State``
(what a launch carries over to the next) and ``Exc`` (the excitation at one time).

Time, the nominal rotation and the mesh / flank phases are always float64 (they grow without
bound); the state, the forces and the W-M sums use ``real`` (float32 or float64); the streaming
accumulators and the high-pass filter are float64.
"""

import functools
from types import SimpleNamespace

import warp as wp

from gearsweep.kernels.outputs import ACCUMULATORS

#: Bits of ``State.flags``.
FLAG_DRIVE = 1
FLAG_BACK = 2

CONTACT_LINEAR = 0
CONTACT_HERTZ = 1

#: Largest number of tooth pairs looked at on the path of contact (needs eps_alpha < 4).
MAX_PAIRS = 4


@functools.cache
def build(precision: str) -> SimpleNamespace:
    """``real``, ``vec6``, ``vec8``, ``vecA`` and the structs for ``precision`` (cached)."""
    real = {"float32": wp.float32, "float64": wp.float64}[precision]
    f64 = wp.float64
    vec6 = wp.types.vector(length=6, dtype=real)
    #: one W-M term of the phasor path: w_n, the rotation by half a step and by a full step
    #: (cos, sin each), padding -- one contiguous load per term
    vec8 = wp.types.vector(length=8, dtype=real)
    #: the streaming accumulators of outputs.ACCUMULATORS
    vecA = wp.types.vector(length=len(ACCUMULATORS), dtype=f64)

    @wp.struct
    class Params:
        # kinematics (float64)
        omega: f64  # steady pinion speed [rad/s]
        ramp_time: f64  # start-up ramp length t_r [s] (0: steady)
        z_ratio: f64  # z1 / z2
        mesh_turns: f64  # z1 / (2 pi): mesh cycles per pinion radian
        flank_turns: f64  # R1 / L: sample lengths per pinion radian
        dt: f64  # time step [s]
        # geometry and inertia (real)
        R1: real  # base radius of the pinion [m]
        R2: real  # base radius of the gear [m]
        spsi: real  # sin / cos of the line-of-action angle psi
        cpsi: real
        cb: real  # cos / sin of the force helix angle beta
        sb: real
        inv_m1: real  # 1 / mass [1/kg]
        inv_m2: real
        inv_I1: real  # 1 / polar inertia [1/(kg m^2)]
        inv_I2: real
        kx1: real  # bearing stiffness [N/m]
        ky1: real
        kx2: real
        ky2: real
        cx1: real  # bearing damping [N s/m]
        cy1: real
        cx2: real
        cy2: real
        # mesh
        k_mean: real  # mean mesh stiffness [N/m]
        kappa: real  # relative first-harmonic stiffness variation [-]
        phase_k: real  # its phase [rad]
        e1: real  # static transmission error amplitude [m]
        phase_e: real  # its phase [rad]
        cpk: real  # cos / sin of the stiffness and TE phases
        spk: real
        cpe: real
        spe: real
        phasor: int  # 1: steady speed, L = p_bt: harmonics by phasor rotation
        mrh_c: real  # mesh phasor rotation by half a step and by a full step
        mrh_s: real
        mrf_c: real
        mrf_s: real
        c_m: real  # mesh damping [N s/m]
        damp_contact_only: int
        b0: real  # nominal backlash [m]
        n_terms: int
        flank_rate: real  # 2 pi-free rate d f / d Phi1 = R1 / L [1/rad]
        contact: int
        hertz_K: real  # Hertz constant [N/m^e]
        hertz_exp: real
        hertz_cmax: real  # impact damping at full penetration [N s/m]
        inv_dmax: real  # 1 / penetration of full impact damping [1/m]
        # friction
        mu: real
        rho_start: real  # path-of-contact positions [m]
        rho_end: real
        rho_pitch: real
        p_bt: real  # transverse base pitch [m]
        los: real  # line-of-action length between the base-circle tangent points [m]
        # loads and drive
        T1: real  # input torque [N m]
        T2: real  # load torque [N m]
        k_in: real  # drive coupling stiffness [N m/rad]
        c_in: real  # drive coupling damping [N m s/rad]
        # run control
        spp: int  # steps per mesh period
        warmup: int  # steps discarded
        total: int  # warm-up + recorded steps
        div_limit: real  # runaway limit on |delta| and bearing displacements [m]
        hist_stride: int  # steps between history samples
        hist_from: int  # first step of the time histories (warmup, or 0: from t = 0)
        substeps: int  # RK4 substeps for a step in which a flank opens or closes
        lle: int  # 1: integrate the tangent vector for the largest Lyapunov exponent
        rig_a: real  # rigid-body projection coefficients (0 with drive coupling)
        rig_b: real
        # 4th-order Butterworth high-pass (two biquads) on F_m
        h_b0: f64
        h_b1: f64
        h_b2: f64
        h_a1: f64
        h_a2: f64
        h_c0: f64
        h_c1: f64
        h_c2: f64
        h_d1: f64
        h_d2: f64
        # 4th-order Butterworth low-pass (two biquads) on the gear's vibratory speed
        l_b0: f64
        l_b1: f64
        l_b2: f64
        l_a1: f64
        l_a2: f64
        l_c0: f64
        l_c1: f64
        l_c2: f64
        l_d1: f64
        l_d2: f64
        # start-up window: steps 0 <= k < startup_end (0: none; also switches the per-period
        # envelope of the settling time on)
        startup_end: int

    @wp.struct
    class State:
        q: vec6  # displacements x1, y1 [m], theta1 [rad], x2, y2 [m], theta2 [rad]
        v: vec6  # their rates
        dq: vec6  # tangent vector (Lyapunov exponent)
        dv: vec6
        step: int  # steps taken
        strobes: int  # Poincare points taken
        flags: int  # contact flags of the last step
        diverged: int
        hp: wp.vec4d  # delay lines of the high-pass filter (two biquads)
        lp: wp.vec4d  # delay lines of the low-pass filter (two biquads)
        acc: vecA  # streaming accumulators (outputs.ACCUMULATORS)

    @wp.struct
    class Exc:
        km: real  # mesh stiffness [N/m]
        e: real  # static transmission error [m]
        edot: real  # its rate [m/s]
        bm: real  # fractal backlash [m]
        bmdot: real  # its rate [m/s]
        dphi1: f64  # nominal pinion speed [rad/s]
        ddphi1: real  # nominal pinion acceleration [rad/s^2]
        lam: real  # mean sliding direction of the pairs in contact
        fr1: real  # mean lambda_j S_1j
        fr2: real  # mean lambda_j S_2j
        at_wrap: int  # 1 where the flank position wraps (b_m may jump)
        at_mesh: int  # 1 at a mesh-period boundary (a tooth pair enters: friction may jump)
        mzc: real  # mesh phasor cos(phi_m) at this time
        mzs: real  # mesh phasor sin(phi_m)
        # force projections and torque arms (depend on t through the friction terms only;
        # hoisted out of accel(), which uses each excitation up to twice)
        gx: real
        gy: real
        arm1: real  # cos(beta) - mu (sin(beta) + fr1)
        arm2: real  # cos(beta) + mu (sin(beta) + fr2)
        ddphi2: real  # nominal gear acceleration [rad/s^2]

    return SimpleNamespace(
        real=real, f64=f64, vec6=vec6, vec8=vec8, vecA=vecA, Params=Params, State=State, Exc=Exc
    )
