"""``gearsweep bench``."""

from __future__ import annotations

import argparse


def run(args: argparse.Namespace) -> int:
    from gearsweep.bench import run as bench_run

    return bench_run.main(args)


def add_parser(sub) -> None:
    """Register ``gearsweep bench``."""
    be = sub.add_parser(
        "bench",
        help="throughput of the Warp kernel against NumPy and Numba RK4 baselines",
        description="Instance-steps/s of the Warp kernel, NumPy and Numba baselines on the "
        "same instances; scaling in N and cores, peak memory, compile time, flop count; "
        "writes reports/benchmarks.md under the current directory (bench/run.py).",
    )
    be.add_argument(
        "--quick",
        action="store_true",
        help="tiny sizes, one round (CI); the record goes to ./reports/benchmarks-quick.md",
    )
    be.add_argument("--device", default="cpu", help="Warp device: cpu or cuda:0 (default cpu)")
    be.add_argument(
        "-o",
        "--output",
        metavar="FILE.md",
        help="the long record (default ./reports/benchmarks.md; --quick: benchmarks-quick.md)",
    )
    be.add_argument("--out", dest="output", help=argparse.SUPPRESS)  # deprecated spelling
    be.add_argument(
        "--json",
        nargs="?",
        const=True,
        default=False,
        metavar="",
        help="print the raw results as JSON on stdout",
    )
    be.add_argument("--json-file", metavar="FILE.json", help="write the raw results as JSON")
    be.add_argument(
        "--sizes", metavar="N,N,...", help="instance counts (default 100,1000,10000,100000)"
    )
    be.add_argument("--threads", metavar="K,K,...", help="core counts (default 1 and all)")
    be.add_argument("--repeat", type=int, help="interleaved rounds (default 3; --quick 1)")
    be.add_argument("--target", type=float, help="seconds per measurement (default 1.5)")
    be.add_argument("--no-numba", action="store_true", help="skip the Numba rows")
    be.add_argument(
        "--no-jax",
        action="store_true",
        help="skip the JAX peer's rows (bench/jax_peer.py; run where JAX is installed, "
        "never with --quick)",
    )
    be.set_defaults(func=run)
