"""Helpers shared by the study-runner tests (tiny study files, the CLI, dataset comparison)."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds
import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[1]

#: A tiny study: 2 x 2 grid cells x 4 replicates = 16 instances in 6 parts of 3, with random
#: draws (scrambled Sobol) and histories for replicate 0 of every cell.
TINY = """\
name = "{name}"
seed = {seed}
replicates = 4

[model]
load = 150.0
n_max = 6

[grid]
D = [1.3, 1.7]
speed_rph = [12000, 18000]

[random.mesh_damping]
dist = "uniform"
low = 2000.0
high = 3000.0

[random.te_amplitude]
dist = "truncnormal"
mean = 2e-6
std = 1e-6
low = 0.5e-6
high = 4e-6

[sampling]
method = "sobol"

[integration]
warmup_periods = {warmup}
record_periods = {record}
part_size = {part_size}

[histories]
replicates = [0]
samples_per_period = 16
"""


def write_study(
    directory: Path,
    name: str = "tiny",
    *,
    seed: int = 7,
    warmup: int = 3,
    record: int = 3,
    part_size: int = 3,
    text: str | None = None,
) -> Path:
    """Write a study file and return its path."""
    path = Path(directory) / f"{name}.toml"
    body = text if text is not None else TINY
    path.write_text(
        body.format(name=name, seed=seed, warmup=warmup, record=record, part_size=part_size)
    )
    return path


def cli_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("SLURM_")}
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.update(extra)
    return env


def gearsweep(
    *args: str,
    env: dict | None = None,
    timeout: float = 300,
) -> subprocess.CompletedProcess:
    """Run the real ``gearsweep`` CLI in a subprocess."""
    return subprocess.run(
        [sys.executable, "-m", "gearsweep.study.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env or cli_env(),
        cwd=ROOT,
    )


def error_lines(stderr: str) -> list[str]:
    """Our lines on stderr (Warp prints a CUDA-driver notice on machines without a GPU)."""
    return [ln for ln in stderr.splitlines() if ln and not ln.startswith("Warp CUDA warning")]


def _columns(table) -> dict[str, np.ndarray]:
    out = {}
    for name in table.column_names:
        col = table.column(name)
        if pa.types.is_list(col.type):  # list column (poincare_dte): lengths + flat values
            lengths = pc.list_value_length(col).to_numpy().astype(np.float64)
            out[name] = np.concatenate([lengths, pc.list_flatten(col).to_numpy()])
            continue
        out[name] = (
            np.asarray(col.to_pylist(), dtype=object) if col.type == "string" else col.to_numpy()
        )
    return out


def read_tables(root: Path) -> tuple[dict, dict, dict]:
    """(instance columns, history columns, study file) of a dataset, sorted by instance."""
    import json

    inst = ds.dataset(Path(root) / "instances").to_table().sort_by("instance")
    hist_dir = Path(root) / "_histories"
    hist = (
        ds.dataset(hist_dir, format="parquet")
        .to_table()
        .sort_by([("instance", "ascending"), ("sample", "ascending")])
        if hist_dir.exists()
        else None
    )
    study = json.loads((Path(root) / "_study.json").read_text())
    return _columns(inst), (_columns(hist) if hist is not None else {}), study


def assert_same_dataset(a: Path, b: Path) -> None:
    """Both datasets hold bit-identical instance and history tables and the same study."""
    ia, ha, sa = read_tables(a)
    ib, hb, sb = read_tables(b)
    assert sa["hash"] == sb["hash"]
    assert list(ia) == list(ib)
    for name in ia:
        assert ia[name].dtype == ib[name].dtype, name
        if ia[name].dtype == object:
            assert list(ia[name]) == list(ib[name]), name
        else:
            assert ia[name].tobytes() == ib[name].tobytes(), name
    assert list(ha) == list(hb)
    for name in ha:
        assert ha[name].tobytes() == hb[name].tobytes(), name


def part_files(root: Path) -> list[Path]:
    return sorted((Path(root) / "instances").glob("part-*.parquet"))


def part_meta(path: Path) -> dict[str, str]:
    meta = pq.read_schema(path).metadata
    return {k.decode(): v.decode() for k, v in meta.items()}


def one_error_line(stderr: str) -> str:
    """The single error line of ``stderr``; fails on a traceback or several lines."""
    lines = [ln for ln in error_lines(stderr) if not ln.startswith("gearsweep: study '")]
    assert "Traceback" not in stderr, stderr
    errors = [ln for ln in lines if ln.startswith("gearsweep: error:")]
    assert len(errors) == 1, stderr
    return errors[0]


def run_main(capsys, *args: str) -> tuple[int, str, str]:
    """``gearsweep ARGS`` in this process: (exit code, stdout, stderr)."""
    from gearsweep.study.cli import main

    code = main.main(list(args))
    got = capsys.readouterr()
    return code, got.out, got.err


def tiny_dataset(tmp_path_factory, name: str) -> tuple[Path, Path]:
    """The tiny study (16 instances, 6 parts) run once in a fresh folder ``name``: (study
    file, dataset); tests copy the dataset (:func:`copy_dataset`)."""
    tmp = tmp_path_factory.mktemp(name)
    study = write_study(tmp)
    out = tmp / "tiny"
    proc = gearsweep("run", str(study), "--output", str(out))
    assert proc.returncode == 0, proc.stderr
    return study, out


def copy_dataset(src: Path, dst: Path) -> Path:
    """A copy of a dataset without its locks and temporary files."""
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".locks", ".tmp"))
    return dst


@contextlib.contextmanager
def run_until_first_part(
    path: Path, out: Path, log: Path, *, timeout: float = 120.0
) -> Iterator[subprocess.Popen]:
    """``gearsweep run PATH --output OUT --threads 1`` in its own process (stdout and stderr
    to ``log``), yielded as soon as its first part is written (or it ended, or ``timeout`` s
    passed); killed on leaving if it still runs."""
    with open(log, "w") as fh:
        proc = subprocess.Popen(
            [sys.executable, "-m", "gearsweep.study.cli", "run", str(path), "--output", str(out)]
            + ["--threads", "1"],
            stdout=fh,
            stderr=subprocess.STDOUT,
            env=cli_env(),
            cwd=ROOT,
        )
        try:
            deadline = time.monotonic() + timeout
            while not part_files(out) and proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.005)
            yield proc
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=30)


def finalize_from(**signals: np.ndarray) -> dict[str, np.ndarray]:
    """Statistics of one instance whose steady window saw the given step signals (the other
    step signals 0): the accumulators filled as the kernel fills them, then
    ``outputs.finalize``."""
    from gearsweep.kernels import outputs

    n = len(next(iter(signals.values())))
    sig = {s.name: np.zeros(n) for s in outputs.STEP_SIGNALS}
    sig["one"] = np.ones(n)
    sig.update(signals)
    ops = {
        "sum": np.sum,
        "sq": lambda x: np.sum(x * x),
        "min": np.min,
        "max": np.max,
        "peak": lambda x: np.max(np.abs(x)),
        "quad": lambda x: np.sum((x * x) * (x * x)),
    }
    acc = outputs.initial_accumulators(1)
    for k, a in enumerate(outputs.ACCUMULATORS):
        if a.when == "step":
            acc[0, k] = ops[a.op](sig[a.signal])
    one = np.ones(1)
    return outputs.finalize(
        acc, np.zeros(1), steps_per_period=one, omega_pinion=one, omega_gear=one
    )
