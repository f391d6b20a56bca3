"""Scale benchmark (issues 11 and 23): a synthetic study of N instances with one recorded mesh
period, end to end: ``gearsweep run``, ``status``, ``report``, the analysis commands
(the notebook API's ``maps``, ``sensitivity``, ``compare``, ``export``) and a duckdb aggregation by
cell, each in its own process (peak RSS from ``getrusage`` of that child), against the kernel
alone (``run_ensemble`` on a sample of the same instances). Also the file count and bytes per
instance of the dataset, and what the partition rule gives for an overnight study.

    python -m gearsweep.bench.scale --instances 1000000 --workdir /tmp/scale
    python -m gearsweep.bench.scale --instances 1000000 --workdir /tmp/scale --reuse

``--reuse`` measures the analysis of the dataset a previous run left in ``--workdir`` (no
kernel, no ``gearsweep run``); ``--skip report,export`` leaves steps out.

Not a test: it measures wall times. Results: a Markdown block on stdout and JSON with ``--json``.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

#: The analysis steps (``--skip`` names them).
ANALYSIS = ("status", "report", "maps", "sensitivity", "compare", "export", "duckdb")
#: The notebook API's ``maps`` in a process of its own.
MAPS = """
import sys, gearsweep
print([len(gearsweep.maps(sys.argv[1], of=of)) for of in ("irregular", "dte_rms")])
"""

#: The synthetic study: 100 cells (D x speed), random W-M phases, a drawn backlash, one
#: recorded mesh period without warm-up, no Lyapunov exponent, no histories.
STUDY = """\
name = "scale"
seed = 11
replicates = {replicates}

[model]
te_amplitude = 4e-6
roughness_rms = 2e-6
n_max = 6

[grid]
D = [1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7, 1.8, 1.9, 1.95]
speed_rph = [12000, 18000, 24000, 30000, 36000, 42000, 48000, 54000, 60000, 72000]

[random.backlash]
dist = "uniform"
low = 4e-6
high = 6e-6

[integration]
warmup_periods = 0
record_periods = 1
"""
N_CELLS = 100

DUCKDB = """
import duckdb, sys, time
root = sys.argv[1]
t = time.perf_counter()
rows = duckdb.sql(f"select cell, count(*), avg(dte_rms), avg(frac_drive) from "
                  f"read_parquet('{root}/instances/*.parquet') group by cell").fetchall()
t_all = time.perf_counter() - t
t = time.perf_counter()
one = duckdb.sql(f"select count(*), avg(dte_rms) from read_parquet('{root}/instances/*.parquet') "
                 f"where cell = 7").fetchall()
print(len(rows), t_all, time.perf_counter() - t, one[0][0])
"""


def measured(cmd: list[str]) -> dict:
    """Run ``cmd`` in a fresh child of a fresh process: wall time [s], peak RSS [MiB] of
    the command alone, return code and the last lines of its output."""
    probe = (
        "import resource, subprocess, sys, time, json\n"
        "t = time.perf_counter()\n"
        "p = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
        "w = time.perf_counter() - t\n"
        "m = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024\n"
        "print(json.dumps({'rc': p.returncode, 'wall_s': w, 'peak_mib': m, "
        "'tail': (p.stdout + p.stderr)[-600:]}))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe, *cmd], capture_output=True, text=True)
    return json.loads(out.stdout)


def kernel_alone(study_path: Path, sample: int) -> dict:
    """Instances/s and instance-steps/s of ``run_ensemble`` alone on ``sample`` instances of
    the study (its design columns, all cores; the compile is warmed up first)."""
    from gearsweep.study.config.design import build_design
    from gearsweep.study.config.studyfile import load
    from gearsweep.study.run import engine

    design = build_design(load(study_path))
    ids = np.arange(sample, dtype=np.int64)
    engine.run_ensemble(design.columns(ids[:64]), ids[:64])  # compile
    t = time.perf_counter()
    result = engine.run_ensemble(design.columns(ids), ids)
    wall = time.perf_counter() - t
    return {
        "instances": sample,
        "wall_s": wall,
        "instances_per_s": sample / wall,
        "instance_steps_per_s": result.instance_steps / wall,
        "steps_per_instance": result.instance_steps / sample,
    }


def files_and_bytes(root: Path) -> dict:
    """Files and bytes of a dataset's parts, per instance."""
    files = [p for p in root.rglob("*") if p.is_file() and not p.name.endswith(".lock")]
    parts = list((root / "instances").glob("*.parquet"))
    n = json.loads((root / "_study.json").read_text())["n_instances"]
    size = sum(p.stat().st_size for p in files)
    return {
        "files": len(files),
        "instance_parts": len(parts),
        "bytes": size,
        "bytes_per_instance": size / n,
        "study_json_bytes": (root / "_study.json").stat().st_size,
    }


def partitions(instances: int, steps_per_instance: float) -> dict:
    """Parts of a study of ``instances`` with ``steps_per_instance`` under the old rule
    (about 2**22 steps per part, unbounded) and today's (at most 1024 parts)."""
    from gearsweep.study.run import plan

    total = instances * steps_per_instance
    old = max(1, math.ceil(total / plan.TARGET_PART_STEPS))
    new = min(old, plan.MAX_PARTS)
    new = max(new, math.ceil(instances / plan.MAX_PART_ROWS))
    return {"old_parts": old, "new_parts": new, "rows_per_part_new": math.ceil(instances / new)}


def bench(
    instances: int,
    workdir: Path,
    sample: int,
    bootstrap: int,
    *,
    reuse: bool = False,
    skip: tuple[str, ...] = (),
) -> dict:
    """The whole benchmark (see the module docstring); ``reuse``: only the analysis of the
    dataset already in ``workdir``; ``skip``: analysis steps (:data:`ANALYSIS`) left out."""
    workdir.mkdir(parents=True, exist_ok=True)
    replicates = max(1, instances // N_CELLS)
    study = workdir / "scale.toml"
    root = workdir / "data" / "scale"
    gs = [sys.executable, "-m", "gearsweep.study.cli"]
    out: dict = {"instances": replicates * N_CELLS, "cells": N_CELLS, "bootstrap": bootstrap}
    if not reuse:
        study.write_text(STUDY.format(replicates=replicates))
        out["kernel"] = kernel_alone(study, min(sample, replicates * N_CELLS))
        out["run"] = measured([*gs, "-q", "run", str(study), "--output", str(root), "--overwrite"])
        out["run"]["instances_per_s"] = out["instances"] / out["run"]["wall_s"]
    out["instances"] = json.loads((root / "_study.json").read_text())["n_instances"]
    steps = {
        "status": [[*gs, "status", str(root)]],
        "report": [
            [
                *gs,
                "-q",
                "report",
                str(root),
                "-o",
                str(workdir / "report"),
                "--bootstrap",
                str(bootstrap),
            ]
        ],
        "maps": [[sys.executable, "-c", MAPS, str(root)]],
        "sensitivity": [[*gs, "-q", "sensitivity", str(root), "-o", str(workdir / "sens")]],
        "compare": [[*gs, "-q", "compare", str(root), str(root), "-o", str(workdir / "cmp")]],
        "export": [[*gs, "-q", "export", str(root), "--netcdf", str(workdir / "scale.nc")]],
    }
    for name, cmds in steps.items():
        if name not in skip:
            out[name] = measured(cmds[0])
    if "status" not in skip:
        out["status_verify"] = measured([*gs, "status", str(root), "--verify"])
    if "duckdb" not in skip:
        out["duckdb"] = measured([sys.executable, "-c", DUCKDB, str(root)])
        groups, t_all, t_one, n_one = out["duckdb"]["tail"].split()
        out["duckdb"].update(groups=int(groups), all_s=float(t_all), one_cell_s=float(t_one))
        out["duckdb"]["one_cell_rows"] = int(n_one)
    out["layout"] = files_and_bytes(root)
    if "kernel" in out:
        steps_per = out["kernel"]["steps_per_instance"]
        out["partition_this_study"] = partitions(out["instances"], steps_per)
    out["partition_overnight_1e11_steps"] = partitions(10**6, 1e5)
    return out


def markdown(r: dict) -> str:
    """The results as the Markdown block of reports/benchmarks.md."""
    lines = [
        f"N = {r['instances']:,} instances ({r['cells']} cells)",
        "",
        "| step | wall [s] | peak RSS [MiB] | note |",
        "|---|---|---|---|",
    ]
    if "kernel" in r:
        k, run = r["kernel"], r["run"]
        lines += [
            f"| kernel alone (run_ensemble, {k['instances']:,} instances) | {k['wall_s']:.1f} | - "
            f"| {k['instances_per_s']:.4g} instances/s, {k['instance_steps_per_s']:.3g} steps/s, "
            f"{k['steps_per_instance']:.0f} RK4 steps each |",
            f"| `gearsweep run` (whole pipeline) | {run['wall_s']:.1f} | {run['peak_mib']:.0f} | "
            f"{run['instances_per_s']:.4g} instances/s |",
        ]
    rows = {
        "status": "`gearsweep status`",
        "status_verify": "`gearsweep status --verify`",
        "report": f"`gearsweep report --bootstrap {r.get('bootstrap')}`",
        "maps": "notebook API `maps` (irregular, dte_rms)",
        "sensitivity": "`gearsweep sensitivity`",
        "compare": "`gearsweep compare A A`",
        "export": "`gearsweep export --netcdf`",
    }
    for key, name in rows.items():
        if key in r:
            m = r[key]
            lines.append(f"| {name} | {m['wall_s']:.1f} | {m['peak_mib']:.0f} | rc {m['rc']} |")
    if "duckdb" in r:
        d = r["duckdb"]
        lines.append(
            f"| duckdb group by cell | {d['all_s']:.2f} | {d['peak_mib']:.0f} | "
            f"one cell: {d['one_cell_s']:.2f} s |"
        )
    lay = r["layout"]
    lines += [
        "",
        f"Files: {lay['files']} ({lay['instance_parts']} instance parts), "
        f"{lay['bytes'] / 1e6:.1f} MB, {lay['bytes_per_instance']:.0f} bytes per instance.",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m gearsweep.bench.scale``."""
    ap = argparse.ArgumentParser(prog="python -m gearsweep.bench.scale", description=__doc__)
    ap.add_argument("--instances", type=int, default=1_000_000, help="study size (default 1e6)")
    ap.add_argument("--workdir", default="scale-bench", help="where the dataset goes")
    ap.add_argument("--sample", type=int, default=50_000, help="instances of the kernel run")
    ap.add_argument("--bootstrap", type=int, default=2000, help="report --bootstrap")
    ap.add_argument("--json", action="store_true", help="print the raw results as JSON")
    ap.add_argument("--reuse", action="store_true", help="analyse the dataset in --workdir")
    ap.add_argument("--skip", default="", metavar="STEP,...", help=f"of {', '.join(ANALYSIS)}")
    args = ap.parse_args(argv)
    skip = tuple(s.strip() for s in args.skip.split(",") if s.strip())
    unknown = sorted(set(skip) - set(ANALYSIS))
    if unknown:
        ap.error(f"--skip {','.join(unknown)}: allowed {', '.join(ANALYSIS)}")
    root = Path(args.workdir) / "data" / "scale"
    if args.reuse and not (root / "_study.json").is_file():
        ap.error(f"--reuse: no dataset in {root} (run without --reuse first)")
    r = bench(
        args.instances,
        Path(args.workdir),
        args.sample,
        args.bootstrap,
        reuse=args.reuse,
        skip=skip,
    )
    print(json.dumps(r, indent=1) if args.json else markdown(r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
