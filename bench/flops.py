"""Floating-point work per RK4 step of the Warp kernel (``kernels/integrator.py`` and its parts),
counted from the source, and the fraction of a CPU's peak it reaches.

Counted: every ``+ - * /`` and negation of a floating-point value in the code a time step runs
(state precision and float64 alike; a vector operation on a ``vec6`` counts 6). Not counted:
comparisons, ``min``/``max``/``abs``, ``floor``/``round``, casts, integer and address arithmetic,
loads and stores. Code path: the default model -- linear contact, no friction (``mu = 0``: the
friction block is skipped), steady speed (phasor path), no impact substeps (no flank opens or
closes inside the step; none does without load), ``lyapunov = off``, every step recorded
(statistics on), no time history. Work done once per mesh period (re-anchoring the phasors,
the exact right-limit excitation at the mesh-period boundary, the Poincare strobe) is spread
over the ``spp`` steps of the period.

:func:`per_step` gives the table; :func:`source_counts` counts the operators of the
branch-free pieces (``dte`` in ``kernels/contact.py``, one term of ``backlash_pair`` in
``kernels/excitation.py``) directly in the kernel's source, and the test suite checks that they
still equal the numbers used here. The statistics' work follows from the outputs table
(:data:`STATISTICS`: one flop per ``sum`` accumulator, two per ``sq``, none for ``min`` /
``max`` / ``peak``, plus the arithmetic of the step signals).
"""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

from gearsweep.kernels import outputs

#: Per-piece counts [flop]; the comments give the expressions.
DTE = 20  # delta and delta_dot: 10 each (4 mul, 6 add/sub)
ACCEL = DTE + 47  # -d (1); penetration (3); k_m f (1); + c_m dd (2); torque2 (2);
# accelerations: x1 7, y1 7, theta1 9, x2 6, y2 6, theta2 3
RK4 = 2 + 6 * 12 + 2 * 36  # h/2, h/6; 6 stage states q + c v (12 each); q, v update (36 each)
EXCITATION = 49  # nominal rotation 1; mesh phase 3; mesh phasor rotation 6; k_m 6; e 4;
# edot 5; z1 dPhi 2; flank phase 3; force projections g_x, g_y 12, arms 6, gear accel 1
TIMES = 4  # t = k h, t + h/2 (2), (k + 1) h
WM_TERM = 18  # per W-M term: two complex rotations of Q_n (12), two sums (2), two rates (4)
WM_TAIL = 8  # b0 - z (1) and -zd * rate * dPhi (3), for both evaluations
HIGHPASS = 18  # two transposed direct-form-II biquads (float64)
LOWPASS = 18  # the 4th-order low-pass of the gear speed (omega_gear_lf_rms): two biquads
#: Flops of one accumulator update per op (``observers.apply_op``; comparisons not counted).
OP_FLOPS = {"sum": 1, "sq": 2, "min": 0, "max": 0, "peak": 0, "quad": 3}
SIGNALS = 6  # step signals: squared radial displacements q0^2 + q1^2, q3^2 + q4^2 (3 each)
#: The per-step accumulators of the outputs table over the recorded window (float64).
STATISTICS = SIGNALS + sum(OP_FLOPS[a.op] for a in outputs.ACCUMULATORS if a.when == "step")
DIVERGENCE = 10  # delta at the new step start (its rate is dead code)
#: Extra work of ``lyapunov = on`` per step: four tangent accelerations (2 dte 40, dF 2,
#: six components 37) and the tangent RK4 combination.
TANGENT = 4 * 79 + RK4


def per_step(n_terms: int = 11, steps_per_period: int = 462, lyapunov: bool = False) -> dict:
    """Flops of one RK4 step of the default model, by piece (and ``"total"``).

    ``n_terms`` W-M terms (n_max - n_min + 1; 11 by default), ``steps_per_period`` for the
    once-per-period work (about 11 sin/cos pairs and 2 n_terms + 60 flops: not counted in the
    total, below 0.5 flop per step at the default 462).
    """
    rows = {
        "accelerations (4 x accel)": 4 * ACCEL,
        "RK4 stage states and update": RK4,
        "excitation at t + h/2 and t + h (2 x)": 2 * EXCITATION + TIMES,
        f"W-M sums by phasor rotation ({n_terms} terms, 2 times)": n_terms * WM_TERM + WM_TAIL,
        "high-pass filter (float64)": HIGHPASS,
        "low-pass filter (float64)": LOWPASS,
        "statistics (float64)": STATISTICS,
        "divergence test": DIVERGENCE,
    }
    if lyapunov:
        rows["tangent equations (lyapunov = on)"] = TANGENT
    rows["total"] = sum(rows.values())
    rows["once per period, per step (not in total)"] = (2 * n_terms + 60) / steps_per_period
    return rows


def transcendentals_per_step(n_terms: int = 11, direct: bool = False) -> float:
    """sin/cos pairs per step: none on the phasor path (re-anchoring: ``n_terms + 1`` pairs
    once per period); 2 (n_terms + 1) with ``wm_evaluation = direct``."""
    return 2.0 * (n_terms + 1) if direct else 0.0


def _count(node: ast.AST) -> int:
    """Arithmetic operators in ``node``: binary + - * /, augmented assignments, unary minus on
    a non-constant, and the kernels' product template ``times(a, b)`` (one multiply; see
    :mod:`gearsweep.kernels.twins`)."""
    arith = (ast.Add, ast.Sub, ast.Mult, ast.Div)
    n = 0
    for sub in ast.walk(node):
        binary = isinstance(sub, ast.BinOp) and isinstance(sub.op, arith)
        augmented = isinstance(sub, ast.AugAssign) and isinstance(sub.op, (ast.Add, ast.Sub))
        negation = (
            isinstance(sub, ast.UnaryOp)
            and isinstance(sub.op, ast.USub)
            and not isinstance(sub.operand, ast.Constant)
        )
        product = (
            isinstance(sub, ast.Call) and isinstance(sub.func, ast.Name) and sub.func.id == "times"
        )
        n += binary or augmented or negation or product
    return n


def source_counts(path: str | Path | None = None) -> dict[str, int]:
    """Operator counts of ``dte`` and of one loop iteration of the W-M sums of ``backlash_pair``
    (``wm_sums``, the template both kernels compile) in the kernel source
    (``kernels/contact.py`` and ``kernels/excitation.py`` by default; ``path``: one file
    holding both)."""
    if path is None:
        from gearsweep.kernels import contact, excitation

        paths = [inspect.getsourcefile(contact), inspect.getsourcefile(excitation)]
    else:
        paths = [path]
    funcs = {
        f.name: f
        for p in paths
        for f in ast.walk(ast.parse(Path(p).read_text()))
        if isinstance(f, ast.FunctionDef)
    }
    dte = funcs["dte"]
    body = [s for s in dte.body if not isinstance(s, (ast.Expr, ast.Return))]
    sums = funcs.get("wm_sums", funcs["backlash_pair"])
    loop = next(s for s in ast.walk(sums) if isinstance(s, ast.For))
    return {"dte": sum(_count(s) for s in body), "wm_term": sum(_count(s) for s in loop.body)}


def peaks(ghz: float, dp_flops_per_cycle: int = 16, scalar_flops_per_cycle: int = 4) -> dict:
    """Per-core peaks [GFLOP/s]: vector float64 (``dp_flops_per_cycle``; 16 for two 256-bit
    FMA pipes), vector float32 (twice that) and scalar (one lane: 2 FMA pipes = 4 flop/cycle)."""
    return {
        "vector_f64": ghz * dp_flops_per_cycle,
        "vector_f32": ghz * 2 * dp_flops_per_cycle,
        "scalar": ghz * scalar_flops_per_cycle,
    }


if __name__ == "__main__":  # pragma: no cover
    for name, value in per_step().items():
        print(f"{name:56s} {value:8.1f}")
    print(source_counts())
