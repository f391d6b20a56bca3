"""``gearsweep run --dask``: a real ``dask scheduler`` and two ``dask worker`` processes on
127.0.0.1, started and torn down here; the dataset equals the local run's bit for bit."""

from __future__ import annotations

import contextlib
import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_study_common import (
    ROOT,
    assert_same_dataset,
    cli_env,
    gearsweep,
    part_files,
    part_meta,
    write_study,
)

distributed = pytest.importorskip("distributed")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask(*args: str) -> list[str]:
    exe = Path(sys.executable).parent / "dask"
    if exe.exists():
        return [str(exe), *args]
    module = {
        "scheduler": "distributed.cli.dask_scheduler",
        "worker": "distributed.cli.dask_worker",
    }
    return [sys.executable, "-m", module[args[0]], *args[1:]]  # pragma: no cover


@pytest.fixture
def cluster(tmp_path):
    """A scheduler and two one-thread workers on 127.0.0.1; yields the scheduler address."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = cli_env()
    logs = contextlib.ExitStack()
    procs: list[subprocess.Popen] = []

    def start(name: str, *args: str) -> None:
        log = logs.enter_context(open(tmp_path / f"{name}.log", "w"))  # noqa: SIM115
        procs.append(
            subprocess.Popen(_dask(*args), stdout=log, stderr=subprocess.STDOUT, env=env, cwd=ROOT)
        )

    try:
        start(
            "scheduler", "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"
        )
        for i in range(2):
            start(
                f"worker{i}",
                "worker",
                address,
                "--nthreads",
                "1",
                "--no-nanny",
                "--host",
                "127.0.0.1",
                "--no-dashboard",
                "--name",
                f"w{i}",
                "--local-directory",
                str(tmp_path / f"w{i}"),
                "--death-timeout",
                "60",
            )
        with distributed.Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=90)
        yield address
    finally:
        # workers first, each gone before the scheduler stops (a worker terminated together
        # with its scheduler waits for it until killed: 20 s of teardown per test)
        for proc in reversed(procs):
            if proc.poll() is None:
                proc.terminate()
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        logs.close()


def test_dask_cluster_run_equals_local_run(tmp_path, cluster):
    study = write_study(tmp_path)
    local = tmp_path / "local"
    proc = gearsweep("run", str(study), "--output", str(local), "--threads", "2")
    assert proc.returncode == 0, proc.stderr
    remote = tmp_path / "remote"
    t0 = time.monotonic()
    proc = gearsweep("run", str(study), "--output", str(remote), "--dask", cluster, timeout=240)
    assert proc.returncode == 0, proc.stderr
    assert f"on Dask {cluster}" in proc.stderr
    assert "16 instances run now" in proc.stdout and "complete, 6 of 6 parts" in proc.stdout
    assert time.monotonic() - t0 < 240
    assert_same_dataset(remote, local)
    runs = [json.loads(part_meta(p)["gearsweep.run"]) for p in part_files(remote)]
    assert all(r["run"] == "all" for r in runs)
    # resuming through the cluster after losing a part redoes just that part
    # (part 1 holds replicate 0 of cell 3, whose history is kept: ids replicate * 4 + cell)
    for p in (part_files(remote)[1], remote / "_histories" / "part-00001.pq"):
        p.unlink()
    proc = gearsweep("run", str(study), "--output", str(remote), "--dask", cluster, timeout=240)
    assert proc.returncode == 0, proc.stderr
    assert "3 instances run now, 13 already done" in proc.stdout
    assert_same_dataset(remote, local)


def test_dask_without_a_scheduler_is_one_line_exit_2(tmp_path):
    study = write_study(tmp_path)
    out = tmp_path / "x"
    proc = gearsweep(
        "run",
        str(study),
        "--output",
        str(out),
        "--dask",
        f"tcp://127.0.0.1:{_free_port()}",
        timeout=120,
        env=cli_env(GEARSWEEP_DASK_TIMEOUT="2"),
    )
    assert proc.returncode == 2
    assert "no Dask scheduler answers there" in proc.stderr
    assert not out.exists()
