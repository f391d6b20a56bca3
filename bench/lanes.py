"""Lane-kernel rows of ``gearsweep bench``: instance-steps/s of the lane kernel (K instances per
Warp thread in SIMD lanes, kernels/lanes.py) against today's scalar kernel in the same run, at
N = 1e4 and 1e5 on 1 and every core, both precisions, for the configurations of :data:`CASES`
(the steady default model, the impacting default-study pair and paper case 2, the 150 N
rattling case, the impacting ones with the Lyapunov exponent on), plus the lane-width comparison
and the fraction of the vector peak.

Also runnable alone (the full bench takes minutes more)::

    python -m gearsweep.bench.lanes [--sizes 10000,100000] [--threads 1,2] [--repeat 3]
        [--cases "steady default;paper case 2 steady"]

``--jax`` adds the JAX peer (bench/jax_peer.py: a jitted ``vmap`` of a fixed-step RK4
``lax.fori_loop`` of the same model, validated against the scalar kernel first) beside them.

``--adaptive N`` instead times a shipped study as it runs (:func:`adaptive_study`: the first N
instances at 36,000 r/h of study/studies/default.toml with its own settings, adaptive settling
and LLE on, whole runs on both kernels, interleaved rounds, bit-identity checked).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from gearsweep.bench import flops
from gearsweep.bench.common import (
    PRECISIONS,
    WARP,
    Config,
    machine,
    steps_per_period,
    warp_steps,
)
from gearsweep.bench.common import cols as common_cols
from gearsweep.kernels import lanes
from gearsweep.study.config import design, studyfile
from gearsweep.study.run import engine

#: The model settings of the default study (study/studies/default.toml) and the paper cases
#: (study/studies/paper_case2.toml): e_1 = 0.8 b_0, R_q = 0.4 b_0, motor coupling, random phases.
STUDY_MODEL = {
    "wm_phases": "random",
    "te_amplitude": 4e-6,
    "roughness_rms": 2e-6,
    "drive_stiffness": 5e4,
    "drive_damping": 20.0,
    "D": 1.5,
}
DEFAULT_STUDY = {**STUDY_MODEL, "speed_rph": 36000.0, "load": 150.0}
PAPER_CASE2 = {**STUDY_MODEL, "speed_rph": 12000.0, "load": 150.0, "wm_amplitude": "rms"}
#: The four configurations of issue 24: flanks never touch; the default study's pair at
#: 36,000 r/h and 150 N (double-sided-impact rattling); paper case 2's steady window (150 N,
#: 12,000 r/h, rattling, no start-up ramp); the plain defaults at 150 N (drive-flank rattling,
#: always touching); and the two impacting ones with the Lyapunov exponent on.
CASES = {
    "steady default": {},
    "default-study 36,000 r/h": DEFAULT_STUDY,
    "paper case 2 steady": PAPER_CASE2,
    "150 N rattling": {"load": 150.0, "wm_phases": "random"},
    "default-study 36,000 r/h, LLE": {**DEFAULT_STUDY, "lyapunov": "on"},
    "paper case 2 steady, LLE": {**PAPER_CASE2, "lyapunov": "on"},
}
#: Lane widths compared per precision (the first is kernels.lanes.DEFAULT_LANES).
WIDTHS = {"float64": (4, 8), "float32": (8, 16)}
SCALAR = "Warp scalar"
NOTE = (
    "*Warp lanes K=k*: `kernel_variant = lanes` (k instances per Warp thread in SIMD lanes, "
    "kernels/lanes.py); *Warp scalar*: `kernel_variant = scalar` (today's kernel, one instance "
    "per thread), both through `engine.run_ensemble` with k chunks on k threads, interleaved in "
    "the same rounds. GFLOP/s from the counted 781 flop per step of the default path "
    "(bench/flops.py); vector peak = 2 x 256-bit FMA pipes x lanes x clock x cores (16 DP / "
    "32 SP flop per cycle, at the reported clock). Results are bit-identical to the scalar "
    "kernel (tests/test_lanes.py)."
)
LANES = "Warp lanes"
JAX = "JAX vmap+fori_loop"
JAX_NOTE = (
    "*JAX vmap+fori_loop*: bench/jax_peer.py, the same model as a jitted `jax.vmap` of a "
    "fixed-step RK4 `lax.fori_loop` (XLA on the CPU, k chunks on k threads), plain RK4 on "
    "every step (no impact substeps: less work per step than the Warp kernels on the "
    "impacting cases), no Lyapunov tangent (no JAX row for the LLE cases)."
)


def jax_config(precision: str, threads: int, n: int, spp: int, case: str) -> Config | None:
    """The JAX peer (bench/jax_peer.py) on ``case``, ``threads`` chunks on as many threads;
    None where the peer does not cover the case (the Lyapunov tangent)."""
    from gearsweep.bench import jax_peer

    state: dict = {}

    def fn(periods: int) -> tuple[int, float]:
        if "chunks" not in state:
            c = common_cols(n, 1, precision, dict(CASES[case]))
            state["chunks"] = jax_peer.split(jax_peer.inputs(c, np.arange(n), precision), threads)
        steps = periods * spp
        return n * steps, jax_peer.run_threads(state["chunks"], steps)

    if CASES[case].get("lyapunov") == "on":
        return None
    return Config(JAX, precision, threads, n, fn, spp, variant=case)


def lane_config(
    precision: str, threads: int, n: int, spp: int, variant: str, width: int, case: str
) -> Config:
    """A Config of the scalar kernel (``width`` 0) or the lane kernel with ``width`` lanes."""
    extra = dict(CASES[case], kernel_variant="lanes" if width else "scalar")

    def fn(periods: int) -> tuple[int, float]:
        saved = lanes.DEFAULT_LANES[precision]
        lanes.DEFAULT_LANES[precision] = width or saved
        try:
            return warp_steps(n, periods, precision, extra, threads=threads)
        finally:
            lanes.DEFAULT_LANES[precision] = saved

    impl = f"{LANES} K={width}" if width else SCALAR
    return Config(impl, precision, threads, n, fn, spp, variant=case)


def configs(
    sizes: list[int],
    threads_list: list[int],
    spp: int,
    widths: bool = True,
    *,
    cases: list[str] | None = None,
    jax: bool = False,
) -> list[Config]:
    """Scalar and lane rows at every size, thread count, precision and case (``cases``, default
    all of :data:`CASES`); with ``widths`` the other lane width at the largest thread count and
    the first size; with ``jax`` the JAX peer's rows beside them (cases it covers)."""
    out = []
    for case in cases or CASES:
        for precision in PRECISIONS:
            k0 = lanes.DEFAULT_LANES[precision]
            for n in sizes:
                for th in threads_list:
                    out.append(lane_config(precision, th, n, spp, case, 0, case))
                    out.append(lane_config(precision, th, n, spp, case, k0, case))
                    peer = jax_config(precision, th, n, spp, case) if jax else None
                    out += [peer] if peer else []
            for k in WIDTHS[precision] if widths else ():
                if k != k0:
                    out.append(
                        lane_config(precision, max(threads_list), sizes[0], spp, case, k, case)
                    )
    return out


def measure(cfgs: list[Config], repeat: int, target: float, say=print) -> None:
    """Warm up and size every configuration, then ``repeat`` interleaved rounds."""
    for c in cfgs:
        c.prepare(target)
        say(f"  {c.label:<66s} {c.warmup_s:6.1f} s -> {c.amount} periods")
    for r in range(repeat):
        say(f"round {r + 1}/{repeat} (load average {os.getloadavg()[0]:.2f})")
        for c in cfgs:
            say(f"  {c.label:<66s} {c.run():11.4g} instance-steps/s")


def rows(cfgs: list[Config]) -> list[dict]:
    """The record of each lane-comparison row (rates in instance-steps/s)."""
    return [
        {
            "impl": c.impl,
            "case": c.variant,
            "precision": c.precision,
            "threads": c.threads,
            "n": c.n,
            "best": c.best,
            "median": c.median,
        }
        for c in cfgs
    ]


def table(res_rows: list[dict], spp: int, mhz: float) -> str:
    """Markdown: lane rate, scalar rate, ratio and the fractions of the vector peak."""
    per_step = flops.per_step(11, spp)["total"]

    def by(impl: str) -> dict:
        return {
            (r["case"], r["precision"], r["threads"], r["n"]): r
            for r in res_rows
            if r["impl"] == impl
        }

    scalar, peer = by(SCALAR), by(JAX)
    jax_cols = bool(peer)
    out = [
        "| case | precision | K | cores | N | lanes (best) | scalar (best) | lanes / scalar "
        "| medians' ratio | GFLOP/s | % of vector peak |"
        + (" JAX (best) | lanes / JAX | scalar / JAX |" if jax_cols else ""),
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
        + ("---:|" * 3 if jax_cols else ""),
    ]
    for r in res_rows:
        if r["impl"] in (SCALAR, JAX):
            continue
        key = (r["case"], r["precision"], r["threads"], r["n"])
        s = scalar.get(key)
        k = r["impl"].split("K=")[1]
        gf = r["best"] * per_step / 1e9
        flop_per_cycle = 16 if r["precision"] == "float64" else 32  # 2 x 256-bit FMA pipes
        peak = flop_per_cycle * mhz * 1e-3 * r["threads"]
        ratio = r["best"] / s["best"] if s else float("nan")
        mratio = r["median"] / s["median"] if s else float("nan")
        out.append(
            f"| {r['case']} | {r['precision']} | {k} | {r['threads']} | {r['n']} | "
            f"{r['best']:.3e} | {s['best'] if s else float('nan'):.3e} | {ratio:.2f} | "
            f"{mratio:.2f} | {gf:.2f} | {100 * gf / peak:.1f} |"
        )
        if jax_cols:
            j = peer.get(key)
            jb = j["best"] if j else float("nan")
            sb = s["best"] if s else float("nan")
            out[-1] += (
                f" {jb:.3e} | {r['best'] / jb:.2f} | {sb / jb:.2f} |" if j else " - | - | - |"
            )
    return "\n".join(out)


def _identical(a: engine.EnsembleResult, b: engine.EnsembleResult) -> bool:
    """Every statistic, strobe and final state field of ``a`` and ``b`` bit for bit."""
    for name, x in a.stats.items():
        x, y = np.asarray(x), np.asarray(b.stats[name])
        same = x.tolist() == y.tolist() if x.dtype == object else x.tobytes() == y.tobytes()
        if not same:
            return False
    return a.strobes.tobytes() == b.strobes.tobytes() and a.state.tobytes() == b.state.tobytes()


def adaptive_study(
    n: int,
    *,
    threads: int,
    repeat: int,
    study_file: str = os.path.join("study", "studies", "default.toml"),
    speed_rph: float = 36000.0,
    say=print,
) -> dict:
    """Whole runs of the first ``n`` instances at ``speed_rph`` [r/h] of ``study_file`` (its own
    settings: adaptive settling, LLE ...) on the scalar and the lane kernel, interleaved in
    ``repeat`` rounds on ``threads`` threads: best wall times [s], their ratio, the
    instance-steps and whether the results are bit-identical."""
    d = design.build_design(studyfile.load(study_file))
    ids = np.arange(d.n)
    ids = ids[np.asarray(d.columns(ids)["speed_rph"]) == speed_rph][:n]
    if len(ids) == 0:
        raise SystemExit(f"--adaptive: no instance of {study_file} at {speed_rph} r/h")
    cols = d.columns(ids)
    wall = {SCALAR: [], LANES: []}
    res = {}
    for r in range(repeat):
        for impl, variant in ((SCALAR, "scalar"), (LANES, "lanes")):
            c = dict(cols, kernel_variant=np.full(len(ids), variant, dtype=object))
            start = time.perf_counter()
            res[impl] = engine.run_ensemble(c, ids, threads=threads)
            wall[impl].append(time.perf_counter() - start)
            say(f"round {r + 1}/{repeat} {impl:12s} {wall[impl][-1]:8.2f} s")
    best = {k: min(v) for k, v in wall.items()}
    return {
        "n": len(ids),
        "threads": threads,
        "instance_steps": res[SCALAR].instance_steps,
        "scalar_s": best[SCALAR],
        "lanes_s": best[LANES],
        "ratio": best[SCALAR] / best[LANES],
        "identical": _identical(res[SCALAR], res[LANES]),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10000,100000")
    ap.add_argument("--threads", default="")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--target", type=float, default=1.5)
    ap.add_argument("--json", default="")
    ap.add_argument("--no-widths", action="store_true", help="only the default lane width")
    ap.add_argument("--cases", default="", help="';'-separated names of CASES (default: all)")
    ap.add_argument(
        "--adaptive", type=int, default=0, help="time N default-study instances (adaptive)"
    )
    ap.add_argument("--jax", action="store_true", help="the JAX peer's rows (bench/jax_peer.py)")
    args = ap.parse_args(argv)
    if args.adaptive < 0:
        ap.error(f"--adaptive {args.adaptive}: allowed >= 1 instances (0: the lane table)")
    if args.adaptive:
        th = int(args.threads.split(",")[-1]) if args.threads else os.cpu_count() or 1
        out = adaptive_study(args.adaptive, threads=th, repeat=args.repeat)
        print(
            f"{out['n']} default-study instances at 36,000 r/h, {th} threads: scalar "
            f"{out['scalar_s']:.2f} s, lanes {out['lanes_s']:.2f} s, lanes / scalar "
            f"{out['ratio']:.2f}x, {out['instance_steps']:.4e} instance-steps, bit-identical "
            f"{out['identical']}"
        )
        return 0 if out["identical"] else 1
    cases = [c for c in args.cases.split(";") if c] or list(CASES)
    unknown = sorted(set(cases) - set(CASES))
    if unknown:
        ap.error(f"--cases {unknown[0]!r}: allowed {', '.join(CASES)}")
    sizes = [int(s) for s in args.sizes.split(",")]
    ncpu = os.cpu_count() or 1
    threads = sorted({int(t) for t in args.threads.split(",")} if args.threads else {1, ncpu})
    spp = steps_per_period()
    info = machine()
    load0 = os.getloadavg()[0]
    started = time.strftime("%Y-%m-%d %H:%M")
    checks = []
    if args.jax:
        from gearsweep.bench import jax_peer

        if not jax_peer.available():
            ap.error("--jax: JAX is not installed (pip install jax)")
        for precision in PRECISIONS:  # the peer must integrate the same model first
            checks.append(jax_peer.validate(precision))
            print(f"JAX peer against the Warp scalar kernel: {checks[-1]}")
        if next(c for c in checks if c["precision"] == "float64")["state"] > 1e-9:
            print("the JAX peer does not reproduce the kernel: no JAX rows")
            return 1
    cfgs = configs(sizes, threads, spp, widths=not args.no_widths, cases=cases, jax=args.jax)
    measure(cfgs, args.repeat, args.target)
    res = {
        "machine": info,
        "started": started,
        "load": [load0, os.getloadavg()[0]],
        "spp": spp,
        "rows": rows(cfgs),
        "jax_validation": checks,
    }
    print()
    print(table(res["rows"], spp, float(info.get("mhz") or 2596.0)))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1, default=str)
    return 0


__all__ = [
    "CASES",
    "LANES",
    "SCALAR",
    "WARP",
    "adaptive_study",
    "configs",
    "main",
    "measure",
    "rows",
    "table",
]

if __name__ == "__main__":
    raise SystemExit(main())
