"""The ``gearsweep`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import numpy as np

from gearsweep.errors import InputError
from gearsweep.kernels.outputs import HISTORY_CHANNELS, STATISTICS


def _parse_sets(pairs: Sequence[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep or not name.strip():
            raise InputError(f"--set {pair!r} is not KEY=VALUE (e.g. --set D=1.3)")
        out[name.strip()] = value.strip()
    return out


def _simulate(args: argparse.Namespace) -> int:
    from gearsweep.study import engine, keys

    cols = keys.resolve(_parse_sets(args.set), 1)
    result = engine.run_ensemble(
        cols,
        [args.instance],
        device=args.device,
        history_ids=[args.instance] if args.series else (),
    )
    stats = {k: _scalar(v[0]) for k, v in result.stats.items()}
    derived = {k: float(v[0]) for k, v in result.derived.items()}
    if args.series:
        _write_series(args.series, result.histories[args.instance], cols, args.instance)
    if args.json:
        print(json.dumps({"statistics": stats, "derived": derived}, indent=2))
        return 0
    print(
        f"gear pair instance {args.instance}: {result.instance_steps} RK4 steps, "
        f"dt = {derived['dt']:.6g} s ({int(derived['steps_per_period'])} per mesh period), "
        f"{result.wall_time:.3f} s wall"
    )
    for name, value in stats.items():
        print(f"  {name:20s} {value!s:>24}   {STATISTICS[name]}")
    return 0


def _scalar(value: object) -> object:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    return value if isinstance(value, str) else float(value)


def _write_series(path: str, series: dict[str, np.ndarray], cols: dict, instance: int) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table({name: series[name] for name in HISTORY_CHANNELS})
    meta = {k: str(v[0]) for k, v in cols.items()}
    meta["instance"] = str(instance)
    table = table.replace_schema_metadata({"gearsweep.settings": json.dumps(meta)})
    pq.write_table(table, path, compression="zstd")


def _keys(args: argparse.Namespace) -> int:
    from gearsweep.study.keys import KEYS

    for key in KEYS.values():
        gear = " (per gear: _pinion/_gear)" if key.per_gear else ""
        print(f"{key.name:22s} default {key.default!s:>10} [{key.unit}]  {key.doc}{gear}")
        print(f"{'':22s} allowed {key.range_text()}")
    return 0


def _run(args: argparse.Namespace) -> int:
    from gearsweep.study import runner

    options = runner.RunOptions(
        output=args.output,
        device=args.device,
        overwrite=args.overwrite,
        shard=args.shard,
        dask=args.dask,
        threads=args.threads,
    )
    return runner.run(args.study, options)


def _status(args: argparse.Namespace) -> int:
    from gearsweep.study import runner

    return runner.status(args.dataset, verify=args.verify, as_json=args.json)


def _report(args: argparse.Namespace) -> int:
    from gearsweep.study import report

    return report.main(args)


def _bench(args: argparse.Namespace) -> int:
    from gearsweep.bench import run as bench_run

    return bench_run.main(args)


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``gearsweep``."""
    parser = argparse.ArgumentParser(
        prog="gearsweep",
        description="Helical gear pair with fractal (W-M) backlash: Warp ensemble simulations.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="run one instance and print its statistics")
    sim.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="model setting (repeatable); `gearsweep keys` lists them",
    )
    sim.add_argument("--json", action="store_true", help="print JSON")
    sim.add_argument("--series", metavar="FILE.parquet", help="write the time history")
    sim.add_argument(
        "--instance",
        type=int,
        default=0,
        help="instance id (keys the random W-M phases); default 0",
    )
    sim.add_argument("--device", default="cpu", help="Warp device: cpu or cuda:0")
    sim.set_defaults(func=_simulate)
    k = sub.add_parser("keys", help="list the model keys, defaults and ranges")
    k.set_defaults(func=_keys)
    r = sub.add_parser(
        "run",
        help="run (or resume) a study file into a Parquet dataset",
        description="Run a TOML study file into data/<name>/ (docs/study.md); "
        "running it again resumes.",
    )
    r.add_argument(
        "study", metavar="STUDY.toml", help="study file, e.g. study/studies/default.toml"
    )
    r.add_argument("--output", metavar="DIR", help="dataset directory (default data/<name>)")
    r.add_argument("--device", default="cpu", help="Warp device: cpu or cuda:0 (default cpu)")
    r.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing dataset (another study, or a fresh start)",
    )
    r.add_argument(
        "--shard",
        metavar="I/N",
        help="run only the I-th of N disjoint shares of the parts (default: from "
        "SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT, else all)",
    )
    r.add_argument(
        "--dask",
        metavar="tcp://HOST:PORT",
        help="run the parts on this Dask distributed scheduler's workers",
    )
    r.add_argument(
        "--threads",
        type=int,
        metavar="N",
        help="CPU threads of a local run (default: every core this process may use)",
    )
    r.set_defaults(func=_run)
    st = sub.add_parser("status", help="report how far a dataset is")
    st.add_argument("dataset", metavar="DATASET", help="dataset directory, e.g. data/default")
    st.add_argument(
        "--verify",
        action="store_true",
        help="read every part back and check its checksum (default: footers only)",
    )
    st.add_argument("--json", action="store_true", help="print JSON")
    st.set_defaults(func=_status)
    rp = sub.add_parser(
        "report",
        help="stability maps, bifurcation diagram, histories and paper verdicts of a dataset",
        description="Turn a dataset into reports/<name>/: an HTML page with the figures "
        "(PNG, SVG) and the CSV tables behind them (docs/report.md).",
    )
    rp.add_argument("dataset", metavar="DATASET", help="dataset directory, e.g. data/default")
    rp.add_argument("--out", metavar="DIR", help="output directory (default reports/<name>)")
    rp.add_argument(
        "--axes",
        metavar="A[,B]",
        help="one or two swept axes of the maps (default: the first two grid axes)",
    )
    rp.add_argument(
        "--stat", metavar="NAME[,NAME]", help="statistic(s) of the median maps (default dte_rms)"
    )
    rp.add_argument(
        "--paper",
        metavar="C1,C2,C3",
        help="the three paper-case datasets (default: paper_case1..3 beside a paper case)",
    )
    rp.add_argument(
        "--conventions",
        metavar="DIR",
        help="amplitude-convention comparison dataset (default: paper_conventions next to the "
        "paper datasets)",
    )
    rp.add_argument("--bifurcation", metavar="AXIS", help="axis of the bifurcation diagram")
    rp.add_argument(
        "--bootstrap", type=int, default=2000, metavar="N", help="bootstrap resamples (2000)"
    )
    rp.set_defaults(func=_report)
    be = sub.add_parser(
        "bench",
        help="throughput of the Warp kernel against NumPy and Numba RK4 baselines",
        description="Instance-steps/s of the Warp kernel, NumPy and Numba baselines on the "
        "same instances; scaling in N and cores, peak memory, compile time, flop count; "
        "writes reports/benchmarks.md under the current directory (bench/run.py).",
    )
    be.add_argument(
        "--quick", action="store_true", help="tiny sizes, one round (CI); no file unless --out"
    )
    be.add_argument("--device", default="cpu", help="Warp device: cpu or cuda:0 (default cpu)")
    be.add_argument(
        "--out", metavar="FILE.md", help="report (default ./reports/benchmarks.md; none if --quick)"
    )
    be.add_argument("--json", metavar="FILE.json", help="also write the raw results")
    be.add_argument(
        "--sizes", metavar="N,N,...", help="instance counts (default 100,1000,10000,100000)"
    )
    be.add_argument("--threads", metavar="K,K,...", help="core counts (default 1 and all)")
    be.add_argument("--repeat", type=int, help="interleaved rounds (default 3; --quick 1)")
    be.add_argument("--target", type=float, help="seconds per measurement (default 1.5)")
    be.add_argument("--no-numba", action="store_true", help="skip the Numba rows")
    be.set_defaults(func=_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (2 for bad input)."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except InputError as err:
        print(f"gearsweep: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
