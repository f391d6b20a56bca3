"""The ``gearsweep`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import numpy as np

from kernels.inputs import InputError
from kernels.integrator import HISTORY_CHANNELS
from kernels.statistics import STATISTICS


def _parse_sets(pairs: Sequence[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep or not name.strip():
            raise InputError(f"--set {pair!r} is not KEY=VALUE (e.g. --set D=1.3)")
        out[name.strip()] = value.strip()
    return out


def _simulate(args: argparse.Namespace) -> int:
    from study import engine, keys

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
    from study.keys import KEYS

    for key in KEYS.values():
        gear = " (per gear: _pinion/_gear)" if key.per_gear else ""
        print(f"{key.name:22s} default {key.default!s:>10} [{key.unit}]  {key.doc}{gear}")
        print(f"{'':22s} allowed {key.range_text()}")
    return 0


def _run(args: argparse.Namespace) -> int:
    from study import runner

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
    from study import runner

    return runner.status(args.dataset, verify=args.verify, as_json=args.json)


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
