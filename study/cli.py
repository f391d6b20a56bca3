"""The ``gearsweep`` command line."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

import numpy as np

from gearsweep.errors import InputError
from gearsweep.study import console, faults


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
    if args.series:
        _check_writable_file(args.series, "--series")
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
        print(console.dumps(_simulate_record(args, result, stats, derived)))
        return 0
    _print_simulate(args, result, stats, derived)
    return 0


def _simulate_record(args: argparse.Namespace, result, stats: dict, derived: dict) -> dict:
    """The ``simulate --json`` record: versions, device, instance, statistics, derived."""
    import warp

    import gearsweep

    return {
        "gearsweep": gearsweep.__version__,
        "warp": warp.__version__,
        "device": args.device,
        "instance": args.instance,
        "instance_steps": int(result.instance_steps),
        "statistics": stats,
        "derived": derived,
    }


def _print_simulate(args: argparse.Namespace, result, stats: dict, derived: dict) -> None:
    """The human table: engineering units, 4 significant digits."""
    from gearsweep.study.dataset import stat_unit

    print(
        f"gear pair instance {args.instance}: {result.instance_steps} RK4 steps, "
        f"dt = {console.eng(derived['dt'], 's')} ({int(derived['steps_per_period'])} per mesh "
        f"period), {result.wall_time:.3f} s wall"
    )
    for name, value in stats.items():
        unit, doc = stat_unit(name)
        print(f"  {name:20s} {console.eng(value, unit):>14s}   {doc}")


def _scalar(value: object) -> object:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    return value if isinstance(value, str) else float(value)


def _write_series(path: str, series: dict[str, np.ndarray], cols: dict, instance: int) -> None:
    """The time history as Parquet: one field per channel with its unit and meaning in the
    field metadata; the settings as typed JSON (numbers stay numbers)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from gearsweep.kernels.outputs import HISTORY

    fields = [
        pa.field(
            c.name,
            pa.from_numpy_dtype(np.asarray(series[c.name]).dtype),
            metadata={"unit": c.unit, "description": c.doc},
        )
        for c in HISTORY
    ]
    table = pa.table({c.name: series[c.name] for c in HISTORY}, schema=pa.schema(fields))
    meta = {k: _scalar(v[0]) for k, v in cols.items()}
    meta["instance"] = instance
    table = table.replace_schema_metadata({"gearsweep.settings": console.dumps(meta, indent=None)})
    pq.write_table(table, path, compression="zstd")


def _keys(args: argparse.Namespace) -> int:
    import shutil

    from gearsweep.study import keylist

    found = keylist.matching(args.pattern)
    if args.json:
        print(console.dumps(keylist.as_records(found)))
        return 0
    width = max(shutil.get_terminal_size((100, 24)).columns, 60)
    print("\n".join(keylist.table_lines(found, width)))
    return 0


def _plot(args: argparse.Namespace) -> int:
    from gearsweep.study import plot

    return plot.main(args)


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


#: Largest ``report --bootstrap`` (memory and time grow with it).
MAX_BOOTSTRAP = 100_000


def _check_writable_file(path: str, option: str) -> None:
    """Refuse, before any computing, a file path that cannot be written (one line)."""
    target = os.path.abspath(path)
    folder = os.path.dirname(target)
    if os.path.isdir(target):
        raise InputError(f"{option} {path}: is a folder: give a file name")
    if not os.path.isdir(folder):
        raise InputError(f"{option} {path}: folder {folder} does not exist: create it first")
    existed = os.path.exists(target)
    with open(target, "ab"):  # an OSError (read-only, permissions) names the path: exit 3
        pass
    if not existed:
        os.unlink(target)


def _check_out_dir(path: str) -> None:
    """Refuse, before any computing, an output folder that cannot be written."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise InputError(f"--output {path}: is a file, not a folder: remove it or choose another")
    os.makedirs(path, exist_ok=True)
    _check_writable_file(os.path.join(path, ".gearsweep-write-check"), "--output")


def _report(args: argparse.Namespace) -> int:
    from gearsweep.study import report

    if not 100 <= args.bootstrap <= MAX_BOOTSTRAP:
        raise InputError(f"--bootstrap {args.bootstrap}: allowed 100 <= N <= {MAX_BOOTSTRAP}")
    if not 0.0 < args.threshold < 1.0:
        raise InputError(f"--threshold {args.threshold}: allowed 0 < T < 1 (0.10 is +-10 %)")
    if args.output:
        _check_out_dir(args.output)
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
    import gearsweep

    parser.add_argument("--version", action="version", version=f"gearsweep {gearsweep.__version__}")
    _verbosity_flags(parser, 0)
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
    pl = sub.add_parser(
        "plot",
        help="time histories, spectra and Poincaré section of one instance",
        description="One instance at a glance: a kept history of DATASET (--instance N), or a "
        "fresh simulation with --set KEY=VALUE. Writes plot_<dataset>_instance-N.png (and .svg) "
        "in the current directory unless --output.",
    )
    pl.add_argument("dataset", nargs="?", metavar="DATASET", help="dataset directory")
    pl.add_argument("--instance", type=int, default=0, help="instance id (default 0)")
    pl.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="simulate instead"
    )
    pl.add_argument("-o", "--output", metavar="FILE.png", help="the PNG (an SVG beside it)")
    pl.add_argument("--device", default="cpu", help="Warp device of --set: cpu or cuda:0")
    pl.set_defaults(func=_plot)
    k = sub.add_parser(
        "keys",
        help="list the model keys, defaults and ranges, by section",
        description="The model keys grouped by section, wrapped to the terminal; PATTERN "
        "filters by part of a name or meaning, a glob (hertz_*) or a section name.",
    )
    k.add_argument("pattern", nargs="?", metavar="PATTERN", help="filter, e.g. hertz_* or mesh")
    k.add_argument("--json", action="store_true", help="print JSON (sections -> key records)")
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
    r.add_argument("-o", "--output", metavar="DIR", help="dataset directory (default data/<name>)")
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
    rp.add_argument(
        "-o",
        "--output",
        metavar="DIR",
        help="output directory (default reports/<dataset directory name>)",
    )
    rp.add_argument("--out", dest="output", help=argparse.SUPPRESS)  # deprecated spelling
    rp.add_argument(
        "--allow-incomplete",
        action="store_true",
        help="report a dataset whose run is not finished (flagged on the page and figures)",
    )
    rp.add_argument(
        "--facets",
        metavar="AXIS=V[|V],...",
        help="combinations the bifurcation and history sections show (default: all)",
    )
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
    rp.add_argument(
        "--threshold",
        type=float,
        default=0.10,
        metavar="T",
        help="practical threshold of the paper verdicts' effect sizes (0.10: +-10 %%)",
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
    be.set_defaults(func=_bench)
    from gearsweep.study import analysis_cmds  # sensitivity, compare, export

    analysis_cmds.add_parsers(sub)
    from gearsweep.study import refine  # refine (issue 11)

    refine.add_parsers(sub)
    return parser


def _verbosity_flags(parser: argparse.ArgumentParser, default) -> None:
    """``-q`` / ``-v`` (before or after the subcommand)."""
    parser.add_argument(
        "-q", "--quiet", action="store_true", default=default, help="results and errors only"
    )
    parser.add_argument(
        "-v", "--verbose", action="count", default=default, help="more detail (repeatable)"
    )


def _subparsers(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return [p for a in actions for p in dict.fromkeys(a.choices.values())]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (2 for bad input)."""
    parser = build_parser()
    for choice in _subparsers(parser):
        _verbosity_flags(choice, argparse.SUPPRESS)
    args = parser.parse_args(argv)
    console.set_verbosity(getattr(args, "quiet", False), getattr(args, "verbose", 0))
    try:
        return args.func(args)
    except InputError as err:
        print(f"gearsweep: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("gearsweep: interrupted (Ctrl-C); complete parts stay", file=sys.stderr)
        return faults.EXIT_INTERRUPTED
    except OSError as err:
        print(f"gearsweep: error: {faults.os_error_line(err)}", file=sys.stderr)
        return faults.EXIT_IO
    except Exception as err:  # never a traceback: one line, exit 1 (GEARSWEEP_TRACEBACK=1 shows it)
        if os.environ.get("GEARSWEEP_TRACEBACK"):
            raise
        print(f"gearsweep: error: {faults.unexpected_line(err)}", file=sys.stderr)
        return faults.EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
