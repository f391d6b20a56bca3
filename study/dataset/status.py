"""``gearsweep status DATASET``: how far a dataset is (parts complete, missing, broken, runs
holding a lock), as text or JSON."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from gearsweep import errors
from gearsweep.study.dataset import layout as dataset_layout
from gearsweep.study.dataset import locks, record
from gearsweep.study.dataset import verify as dataset_verify


def _survey(root: Path, content: dict, verify: bool) -> tuple[dict, dict]:
    """(the JSON report, the part checks by state) of a dataset."""
    n_parts, n = content["n_parts"], content["n_instances"]
    layout = dataset_layout.Layout(root, n_parts)
    hist = np.asarray(content["history_instances"], dtype=np.int64)
    checks = []
    for k, ids in enumerate(dataset_layout.partition(content)):
        check = dataset_verify.check_part(
            layout, k, ids, content["hash"], hist, full=verify, keep=verify
        )
        check = dataset_verify.with_grid(check, content)
        check.table = check.history = None
        checks.append(check)
    by = {s: [c for c in checks if c.state == s] for s in ("complete", "missing", "broken")}
    stray = [str(p.relative_to(root)) for p in dataset_verify.strays(root, content)]
    report = {
        "dataset": str(root),
        "study": content["study"]["name"],
        "hash": content["hash"],
        "instances": n,
        "instances_done": sum(c.rows for c in by["complete"]),
        "parts": n_parts,
        "parts_complete": len(by["complete"]),
        "parts_missing": len(by["missing"]),
        "parts_broken": len(by["broken"]),
        "diverged": sum(c.diverged for c in by["complete"]),
        "running": locks.running(root),
        "stray": stray,
        "complete": len(by["complete"]) == n_parts and not stray,
    }
    return report, by


def status(path: str, *, verify: bool = False, as_json: bool = False, out=None) -> int:
    """Print how far a dataset is; exit code 0 (also for an incomplete one)."""
    out = out or sys.stdout
    root = Path(path)
    content = record.read_study_file(root)
    if content is None:
        raise errors.DatasetError(
            f"'{root}' is not a gearsweep dataset (no {dataset_layout.STUDY_FILE})"
        )
    report, by = _survey(root, content, verify)
    if as_json:
        print(json.dumps(report, indent=2), file=out)
        return 0
    rows, n = report["instances_done"], report["instances"]
    pct = 100.0 * rows / n if n else 100.0
    print(f"dataset {root}: study '{report['study']}' (hash {report['hash']})", file=out)
    print(f"  {rows} of {n} instances done ({pct:.1f} %), {report['diverged']} diverged", file=out)
    print(
        f"  parts: {len(by['complete'])} complete, {len(by['missing'])} missing, "
        f"{len(by['broken'])} broken, of {report['parts']} (part size {content['part_size']})",
        file=out,
    )
    for c in by["broken"]:
        print(f"  broken part {c.index}: {c.reason}", file=out)
    for run_name, who in report["running"].items():
        print(f"  running: {run_name} ({who})", file=out)
    for name in report["stray"]:
        print(f"  not a part of this study: {name}", file=out)
    if report["complete"]:
        state = "complete"
    elif len(by["complete"]) == report["parts"]:
        state = (
            f"incomplete: {len(report['stray'])} entries above are not parts of this study "
            "(pandas, pyarrow and duckdb would read them): remove them, or run `gearsweep run "
            "STUDY.toml` again to move them aside"
        )
    else:
        state = "incomplete: run `gearsweep run STUDY.toml` again to finish it"
    print(f"  {state}", file=out)
    return 0
