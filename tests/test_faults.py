"""Faults and what happens (issue 15; the table is in docs/study.md, "Faults and what happens").

Each fault is injected for real: stray and junk files, a damaged layout, read-only file systems
(a read-only bind mount: the tests run as root, which ignores permission bits), a full disk (a
small tmpfs), bad environment variables, Ctrl-C, extreme settings, wrong API calls, and on a real
``dask scheduler`` on 127.0.0.1 a cluster without workers and a worker killed mid-run. Every
case must give one line on stderr (no traceback) and its documented exit code, and keep the
data. ``FAULTS`` lists the classes and the test of each case.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_study_common import (
    ROOT,
    cli_env,
    error_lines,
    part_files,
    tiny_dataset,
    write_study,
)
from test_study_common import copy_dataset as _copy
from test_study_common import one_error_line as _one_line
from test_study_common import run_main as _main

import gearsweep as api
from gearsweep.study.config import keys
from gearsweep.study.dataset import layout, locks, read, record, verify
from gearsweep.study.run import context, engine

#: fault class -> [(fault, test that injects it)]
FAULTS: dict[str, list[tuple[str, str]]] = {
    "1 files that are not parts of the study": [
        (
            "copied part, part number the study lacks, junk in instances/ and the root",
            "test_stray_files_are_listed_never_read_and_moved_aside",
        ),
        ("every reader reads exactly the verified parts", "test_readers_read_verified_parts"),
    ],
    "2 the Dask path": [
        (
            "scheduler without workers: waiting lines, refused after the timeout (exit 2)",
            "test_dask_without_workers_waits_then_stops",
        ),
        (
            "scheduler without workers: SIGINT stops within seconds (exit 130)",
            "test_dask_without_workers_waits_then_stops",
        ),
        (
            "the only worker killed mid-run: SIGTERM stops the client, no write afterwards",
            "test_dask_worker_killed_mid_run",
        ),
        (
            "a task whose client stopped or lost its lock writes nothing",
            "test_dask_task_writes_nothing_without_a_live_lock",
        ),
    ],
    "3 I/O faults": [
        (
            "read-only dataset, complete (exit 0) and incomplete (exit 3); read-only output",
            "test_read_only_dataset_and_output",
        ),
        ("disk full mid-run (exit 3, complete parts kept, resumable)", "test_disk_full"),
        ("disk full at the start (exit 3)", "test_disk_full"),
        ("report on a truncated part (exit 2)", "test_report_faults"),
        ("report --out: an existing file (exit 2), read-only (exit 3)", "test_report_faults"),
        (
            "simulate --series into a missing folder: refused before computing",
            "test_simulate_series_path_checked_first",
        ),
        (
            "damaged layout: .locks or instances a file, _study.json [] / {} / null, removed",
            "test_damaged_layout_is_one_line_and_overwrite_recovers",
        ),
        (
            "bad GEARSWEEP_DASK_TIMEOUT / GEARSWEEP_LOG_INTERVAL / WORKER_TIMEOUT",
            "test_bad_environment_variables",
        ),
        ("Ctrl-C during validation (exit 130, nothing written)", "test_ctrl_c_during_validation"),
        ("an unexpected error is one line, exit 1", "test_unexpected_error_is_one_line"),
    ],
    "4 simulate and study checks": [
        (
            "tiny speed, gamma and n_max beyond any dt, instance id out of range",
            "test_simulate_extremes",
        ),
        ("report --bootstrap beyond its bound", "test_simulate_extremes"),
        (
            "big study: validation progress; the auto-dt cause named in a study",
            "test_study_validation_progress_and_causes",
        ),
    ],
    "5 the Python API validates like the CLI": [
        ("wrong types, sizes, columns, values, instance ids, options", "test_api_validation"),
    ],
}


def test_every_listed_fault_has_its_test():
    names = {t for cases in FAULTS.values() for _, t in cases}
    assert all(callable(globals().get(n)) for n in names), sorted(names - set(globals()))
    assert len(FAULTS) == 5


# --- helpers ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny study (16 instances, 6 parts) run once; tests copy its dataset."""
    return tiny_dataset(tmp_path_factory, "faults")


@contextlib.contextmanager
def _mount(kind: str, target: Path, size: str = ""):
    """A read-only bind mount of ``target`` onto itself, or a tmpfs of ``size``; skip where
    this process may not mount."""
    target.mkdir(parents=True, exist_ok=True)
    cmds = (
        [
            ["mount", "--bind", str(target), str(target)],
            ["mount", "-o", "remount,ro,bind", str(target)],
        ]
        if kind == "ro"
        else [["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(target)]]
    )
    mounted = False
    try:
        for cmd in cmds:
            if shutil.which(cmd[0]) is None:
                pytest.skip("no mount command: cannot inject a read-only or full file system")
            r = subprocess.run(cmd, capture_output=True, text=True)
            if r.returncode:
                pytest.skip(f"cannot mount here ({r.stderr.strip()}): fault not injectable")
            mounted = True
        yield target
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(target)], capture_output=True)


# --- 1 files that are not parts of the study ---------------------------------------------------


def _add_strays(root: Path) -> list[str]:
    inst = root / "instances"
    shutil.copy(inst / "part-00001.parquet", inst / "part-00001 (copy).parquet")
    shutil.copy(inst / "part-00002.parquet", inst / "part-00099.parquet")
    (inst / "notes.txt").write_text("junk")
    shutil.copy(inst / "part-00003.parquet", root / "extra.parquet")
    return [
        "extra.parquet",
        "instances/notes.txt",
        "instances/part-00001 (copy).parquet",
        "instances/part-00099.parquet",
    ]


def test_stray_files_are_listed_never_read_and_moved_aside(tiny, tmp_path, capsys):
    study, src = tiny
    root = _copy(src, tmp_path / "d")
    names = _add_strays(root)
    code, out, _ = _main(capsys, "status", str(root), "--verify", "--json")
    rep = json.loads(out)
    assert code == 0 and rep["parts_complete"] == 6
    assert sorted(rep["stray"]) == sorted(names) and rep["complete"] is False
    code, out, _ = _main(capsys, "status", str(root))
    assert "not a part of this study: instances/part-00001 (copy).parquet" in out
    assert "incomplete" in out and "move them aside" in out
    assert len(api.open_table(root)) == 16
    assert api.open_dataset(root).attrs["n_instances"] == 16
    assert read.load(root).n == 16
    code, out, err = _main(capsys, "run", str(study), "--output", str(root))
    assert code == 0 and "complete, 6 of 6 parts" in out
    assert "moved 4 entries that are not parts of this study aside" in err
    assert len(pd.read_parquet(root)) == 16  # the directory readers now see the study only
    import duckdb

    glob = duckdb.sql(f"select count(*) from read_parquet('{root}/**/*.parquet')").fetchall()[0]
    assert glob[0] == 16
    kept = [p for p in (root / ".stray").rglob("*") if p.is_file()]
    assert len(kept) == 4 and all(p.name.endswith(".stray") for p in kept)
    assert json.loads(_main(capsys, "status", str(root), "--json")[1])["complete"] is True


def test_readers_read_verified_parts(tiny, tmp_path):
    _, src = tiny
    root = _copy(src, tmp_path / "d")
    _add_strays(root)
    got = verify.read_verified(root, record.read_study_file(root))
    assert len(got.parts) == 6 and len(got.strays) == 4
    frame = got.table().to_pandas()
    assert sorted(frame["instance"]) == list(range(16))
    (root / "instances" / "part-00004.parquet").unlink()
    assert len(api.open_table(root)) == 13  # a missing part is left out, never guessed
    part = root / "instances" / "part-00002.parquet"
    part.write_bytes(part.read_bytes()[:-100])
    with pytest.raises(api.DatasetError, match=r"part 2 .* is broken"):
        api.open_table(root)


# --- 2 the Dask path ---------------------------------------------------------------------------


def _dask_proc(tmp_path: Path, name: str, *args: str) -> subprocess.Popen:
    from test_study_dask import _dask

    log = open(tmp_path / f"{name}.log", "w")  # noqa: SIM115 - closed with the process
    return subprocess.Popen(
        _dask(*args), stdout=log, stderr=subprocess.STDOUT, env=cli_env(), cwd=ROOT
    )


def _worker(tmp_path: Path, address: str, name: str) -> subprocess.Popen:
    return _dask_proc(
        tmp_path,
        name,
        "worker",
        address,
        "--nthreads",
        "1",
        "--no-nanny",
        "--host",
        "127.0.0.1",
        "--no-dashboard",
        "--name",
        name,
        "--local-directory",
        str(tmp_path / name),
        "--death-timeout",
        "30",
    )


@pytest.fixture
def scheduler(tmp_path):
    """A ``dask scheduler`` on 127.0.0.1 without workers; yields its address."""
    pytest.importorskip("distributed")
    from test_study_dask import _free_port

    port = _free_port()
    proc = _dask_proc(
        tmp_path,
        "scheduler",
        "scheduler",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        "--no-dashboard",
    )
    address = f"tcp://127.0.0.1:{port}"
    try:
        import distributed

        with distributed.Client(address, timeout=60):
            pass
        yield address
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()


def _client(study: Path, out: Path, address: str, **env: str) -> subprocess.Popen:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gearsweep.study.cli",
            "run",
            str(study),
            "--output",
            str(out),
            "--dask",
            address,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env=cli_env(GEARSWEEP_LOG_INTERVAL="0", **env),
    )


def _wait_for(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.2)
    return False


def _stderr_until(proc: subprocess.Popen, text: str, timeout: float) -> str:
    """Read the client's stderr (raw, unbuffered) until it holds ``text``."""
    import selectors

    fd = proc.stderr.fileno()
    sel = selectors.DefaultSelector()
    sel.register(fd, selectors.EVENT_READ)
    seen, end = b"", time.monotonic() + timeout
    while time.monotonic() < end and text.encode() not in seen:
        if sel.select(timeout=0.5):
            chunk = os.read(fd, 65536)
            if not chunk:
                break
            seen += chunk
    return seen.decode(errors="replace")


def test_dask_without_workers_waits_then_stops(tmp_path, scheduler):
    study = write_study(tmp_path)
    out = tmp_path / "d"
    proc = _client(study, out, scheduler, GEARSWEEP_DASK_WORKER_TIMEOUT="3")
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 2, stderr
    assert "no Dask worker for 3 s" in _one_line(stderr)
    assert "waiting for Dask workers" in stderr
    proc = _client(study, out, scheduler)
    seen = _stderr_until(proc, "waiting for Dask workers", 60)
    assert "waiting for Dask workers" in seen
    proc.send_signal(signal.SIGINT)
    _, rest = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signal.SIGINT, seen + rest
    assert "Traceback" not in rest and "interrupted by signal 2" in rest
    assert part_files(out) == []


def test_dask_worker_killed_mid_run(tmp_path, scheduler):
    study = write_study(tmp_path, warmup=20, record=240, part_size=3)  # 16 parts, ~1 s each
    out = tmp_path / "d"
    worker = _worker(tmp_path, scheduler, "w0")
    proc = _client(study, out, scheduler)
    try:
        assert _wait_for(lambda: len(part_files(out)) >= 1, 150), "no part was written"
        worker.kill()
        worker.wait(timeout=20)
        seen = _stderr_until(proc, "waiting for Dask workers", 60)
        assert "waiting for Dask workers" in seen
        proc.send_signal(signal.SIGTERM)
        _, rest = proc.communicate(timeout=30)
        assert proc.returncode == 128 + signal.SIGTERM, seen + rest
        assert "Traceback" not in rest
        before = {p.name: p.stat().st_mtime_ns for p in part_files(out)}
        assert len(before) < 16
        worker = _worker(tmp_path, scheduler, "w1")  # a new worker must not write any part
        time.sleep(8)
        after = {p.name: p.stat().st_mtime_ns for p in part_files(out)}
        assert after == before
        assert list((out / "_histories").glob("*.pq")) == sorted((out / "_histories").glob("*.pq"))
    finally:
        for p in (proc, worker):
            if p.poll() is None:
                p.kill()
                p.wait(timeout=20)


def test_dask_task_writes_nothing_without_a_live_lock(tmp_path):
    from gearsweep.study.config import studyfile
    from gearsweep.study.run import cluster
    from gearsweep.study.run.plan import make_plan

    plan = make_plan(studyfile.load(str(write_study(tmp_path))))
    root = tmp_path / "d"
    (root / layout.LOCKS).mkdir(parents=True)
    lock = locks.acquire(root, "all", lambda other: True)
    try:
        stale = _task(plan, root, "stale-token")
        assert cluster.dask_compute(stale, {}) == []  # another holding: nothing computed
        live = _task(plan, root, lock.token)
        assert locks.lock_live(root, "all", lock.token)
        lock.mark_stopping()
        assert not locks.lock_live(root, "all", lock.token)
        assert cluster.dask_compute(live, {}) == []
    finally:
        lock.release()
    assert not locks.lock_live(root, "all", lock.token)
    assert not (root / "instances").exists()


def _task(plan, root: Path, token: str):
    from gearsweep.study.run.parts import part_task

    return part_task(plan, root, "all", [0], "cpu", token)


# --- 3 I/O faults ------------------------------------------------------------------------------


def test_read_only_dataset_and_output(tiny, tmp_path, capsys):
    study, src = tiny
    root = _copy(src, tmp_path / "ro" / "d")
    with _mount("ro", tmp_path / "ro"):
        code, out, err = _main(capsys, "run", str(study), "--output", str(root))
        assert code == 0 and "complete, 6 of 6 parts" in out, err
        code, out, _ = _main(capsys, "status", str(root), "--verify")
        assert code == 0 and "6 complete" in out
        code, _, err = _main(capsys, "run", str(study), "--output", str(tmp_path / "ro" / "new"))
        assert code == 3 and "Read-only file system" in _one_line(err)
    (root / "instances" / "part-00003.parquet").unlink()
    with _mount("ro", tmp_path / "ro"):
        code, _, err = _main(capsys, "run", str(study), "--output", str(root))
        line = _one_line(err)
        assert code == 3 and "Read-only file system" in line and str(root) in line
    assert len(part_files(root)) == 5  # nothing lost


def test_disk_full(tiny, tmp_path, capsys):
    study, src = tiny
    full = tmp_path / "full"
    with _mount("tmpfs", full, "200k"):
        root = full / "d"
        code, _, err = _main(capsys, "run", str(study), "--output", str(root))
        line = _one_line(err)
        assert code == 3 and "No space left on device" in line and "run the same" in line
        written = part_files(root)
        assert 0 < len(written) < 6
        rep = json.loads(_main(capsys, "status", str(root), "--verify", "--json")[1])
        assert rep["parts_broken"] == 0 and rep["parts_complete"] == len(written)
        assert not [p for p in root.rglob("*.tmp") if p.is_file()]  # none half-written
        saved = _copy(root, tmp_path / "saved")
        (full / "filler").write_bytes(b"\0" * 1)
        shutil.rmtree(root)
        with open(full / "filler", "wb") as fh, contextlib.suppress(OSError):
            fh.write(b"\0" * 400_000)  # fill the disk: the next run fails at the start
        code, _, err = _main(capsys, "run", str(study), "--output", str(full / "e"))
        assert code == 3 and "No space left on device" in _one_line(err)
    code, out, _ = _main(capsys, "run", str(study), "--output", str(saved))  # resumes elsewhere
    assert code == 0 and "complete, 6 of 6 parts" in out


def test_report_faults(tiny, tmp_path, capsys):
    _, src = tiny
    root = _copy(src, tmp_path / "d")
    part = root / "instances" / "part-00001.parquet"
    part.write_bytes(part.read_bytes()[: part.stat().st_size // 2])
    code, _, err = _main(capsys, "report", str(root), "--out", str(tmp_path / "r"))
    line = _one_line(err)
    assert code == 2 and "part 1" in line and "broken" in line and "gearsweep run" in line
    (tmp_path / "afile").write_text("x")
    code, _, err = _main(capsys, "report", str(src), "--out", str(tmp_path / "afile"))
    assert code == 2 and "is a file" in _one_line(err)
    (tmp_path / "ro").mkdir()
    with _mount("ro", tmp_path / "ro"):
        code, _, err = _main(capsys, "report", str(src), "--out", str(tmp_path / "ro" / "r"))
        assert code == 3 and "Read-only file system" in _one_line(err)


def test_simulate_series_path_checked_first(tmp_path, capsys):
    code, out, err = _main(capsys, "simulate", "--series", str(tmp_path / "no" / "x.parquet"))
    assert code == 2 and "does not exist" in _one_line(err) and out == ""
    code, out, err = _main(capsys, "simulate", "--series", str(tmp_path))
    assert code == 2 and "is a folder" in _one_line(err) and out == ""


@pytest.mark.parametrize("content", ["[]", "{}", "null", '{"hash": 3}'])
def test_damaged_layout_is_one_line_and_overwrite_recovers(tiny, tmp_path, capsys, content):
    study, src = tiny
    root = _copy(src, tmp_path / "d")
    (root / "_study.json").write_text(content)
    code, _, err = _main(capsys, "status", str(root))
    assert code == 2 and "not a gearsweep study record" in _one_line(err)
    code, _, err = _main(capsys, "run", str(study), "--output", str(root))
    assert code == 2 and "--overwrite" in _one_line(err)
    (root / "_study.json").unlink()  # removing it is no dead end either
    code, _, err = _main(capsys, "run", str(study), "--output", str(root))
    assert code == 2 and "--overwrite" in _one_line(err)
    if content != "[]":
        return  # the rest once: .locks and instances as files, then --overwrite
    shutil.rmtree(root / ".locks", ignore_errors=True)
    (root / ".locks").write_text("x")
    code, _, err = _main(capsys, "run", str(study), "--output", str(root))
    assert code == 2 and ".locks" in _one_line(err)
    shutil.rmtree(root / "instances")
    (root / "instances").write_text("junk")
    code, out, err = _main(capsys, "run", str(study), "--output", str(root), "--overwrite")
    assert code == 0 and "complete, 6 of 6 parts" in out, err
    assert len(api.open_table(root)) == 16


@pytest.mark.parametrize(
    "name,value",
    [
        ("GEARSWEEP_DASK_TIMEOUT", "abc"),
        ("GEARSWEEP_LOG_INTERVAL", "-1"),
        ("GEARSWEEP_DASK_WORKER_TIMEOUT", "0"),
        ("GEARSWEEP_LOG_INTERVAL", "nan"),
    ],
)
def test_bad_environment_variables(tmp_path, capsys, monkeypatch, name, value):
    monkeypatch.setenv(name, value)
    monkeypatch.setattr(context, "LOG_INTERVAL", None)
    study = write_study(tmp_path)
    code, _, err = _main(capsys, "run", str(study), "--output", str(tmp_path / "d"))
    line = _one_line(err)
    assert code == 2 and f"{name}={value!r}" in line and "seconds" in line
    assert not (tmp_path / "d").exists()


def test_ctrl_c_during_validation(tmp_path, capsys, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(engine, "build_checked", interrupted)
    code, _, err = _main(capsys, "run", str(write_study(tmp_path)), "--output", str(tmp_path / "d"))
    assert code == 130 and "interrupted" in err and "Traceback" not in err
    assert len(error_lines(err)) == 1 and not (tmp_path / "d").exists()


def test_unexpected_error_is_one_line(tmp_path, capsys, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("injected")

    monkeypatch.delenv("GEARSWEEP_TRACEBACK", raising=False)
    monkeypatch.setattr(engine, "build_checked", broken)
    code, _, err = _main(capsys, "run", str(write_study(tmp_path)), "--output", str(tmp_path / "d"))
    assert code == 1 and "unexpected RuntimeError: injected" in _one_line(err)


# --- 4 simulate and study checks ---------------------------------------------------------------


@pytest.mark.parametrize(
    "args,needle",
    [
        (["simulate", "--set", "speed_rph=1e-6"], "raise speed_rph"),
        (["simulate", "--set", "gamma=10", "--set", "n_max=60"], "gamma = 10, n_max = 60"),
        (["simulate", "--set", "speed_rph=1", "--set", "record_periods=10000000"], "'auto'"),
        (["simulate", "--instance", str(10**20)], "0 <= id < 2**63"),
        (["simulate", "--instance", "-1"], "0 <= id < 2**63"),
        (["report", "data/none", "--bootstrap", str(10**9)], "--bootstrap 1000000000"),
    ],
)
def test_simulate_extremes(capsys, args, needle):
    code, out, err = _main(capsys, *args)
    assert code == 2 and needle in _one_line(err) and out == ""


BIG = """\
name = "big"
replicates = 70000

[model]
n_max = 6

[integration]
warmup_periods = 1
record_periods = 1
"""

AUTO_DT = """\
name = "slow"
replicates = 2

[grid]
speed_rph = [12000, 2]

[integration]
record_periods = 1000000
"""


def test_study_validation_progress_and_causes(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(context, "LOG_INTERVAL", 0.0)
    (tmp_path / "file").write_text("x")
    big = write_study(tmp_path, "big", text=BIG)
    code, _, err = _main(capsys, "run", str(big), "--output", str(tmp_path / "file"))
    assert "validating: 65536 of 70000 instances checked" in err
    assert code == 2 and "is not a directory" in _one_line(err)
    slow = write_study(tmp_path, "slow", text=AUTO_DT)
    code, _, err = _main(capsys, "run", str(slow), "--output", str(tmp_path / "s"))
    line = _one_line(err)
    assert code == 2 and "instance 1 (cell 1, replicate 0)" in line and "dt = 'auto'" in line


# --- 5 the Python API validates like the CLI ---------------------------------------------------


def _cols(**edit) -> dict:
    cols = keys.resolve({"warmup_periods": 1, "record_periods": 1}, 3)
    for name, value in edit.items():
        cols[name] = value
    return cols


@pytest.mark.parametrize(
    "call,needle",
    [
        (lambda: api.resolve("D=1.3"), "settings must be a mapping"),
        (lambda: api.resolve({"D": 1.3}, n=0), "n = 0 instances"),
        (lambda: api.resolve({"D": 1.3}, n=1.5), "n = 1.5 is not an integer"),
        (lambda: api.resolve({"D": 1.3}, n=True), "not an integer"),
        (lambda: api.resolve({"D": 1.3}, n=10**12), "allowed 1 <= n <="),
        (lambda: api.resolve({1: 2.0}), "key 1 is not a string"),
        (lambda: api.resolve({"D": [1.1, 1.2]}, n=3), "key 'D' has 2 values for 3"),
        (lambda: api.resolve({"record_periods": 0}), "key 'record_periods' = 0"),
        (lambda: api.run_ensemble({**_cols(), "Dx": np.ones(3)}, [0, 1, 2]), "'Dx'"),
        (
            lambda: api.run_ensemble({k: v for k, v in _cols().items() if k != "load"}, [0, 1, 2]),
            "column 'load' is missing",
        ),
        (
            lambda: api.run_ensemble(_cols(D_pinion=np.array([1.5, 2.5, 1.5])), [0, 1, 2]),
            "key 'D_pinion' = 2.5 is out of range: allowed 1 < D < 2 (instance 1)",
        ),
        (
            lambda: api.run_ensemble(_cols(load=np.array([1.0, 2.0])), [0, 1, 2]),
            "column 'load' has shape (2,)",
        ),
        (
            lambda: api.run_ensemble(_cols(load=np.array(["a", "b", "c"])), [0, 1, 2]),
            "key 'load' = 'a' is not a number",
        ),
        (
            lambda: api.run_ensemble(_cols(record_periods=np.zeros(3, np.int64)), [0, 1, 2]),
            "key 'record_periods' = 0 is out of range",
        ),
        (
            lambda: api.run_ensemble(
                _cols(contact=np.array(["linear", "x", "hertz"], object)), [0, 1, 2]
            ),
            "key 'contact' = 'x' is not allowed",
        ),
        (lambda: api.run_ensemble(_cols(), [0, 1.5, 2]), "instance id 1.5"),
        (lambda: api.run_ensemble(_cols(), [[0, 1, 2]]), "instance ids have shape (1, 3)"),
        (lambda: api.run_ensemble(_cols(), [0, 1, 2**70]), "instance id 1180591620717411303424"),
        (lambda: api.run_ensemble(_cols(), [0, -1, 2]), "instance id -1"),
        (lambda: api.run_ensemble(_cols(), [0, 1]), "has shape (3,): allowed (2,)"),
        (lambda: api.run_ensemble(_cols(), [0, 1, 2], threads=0), "threads = 0"),
        (lambda: api.run_ensemble(_cols(), [0, 1, 2], history_ids=["a"]), "'a'"),
        (lambda: api.run_ensemble("cols", [0]), "cols must be the mapping"),
    ],
)
def test_api_validation(call, needle):
    with pytest.raises(api.InputError) as info:
        call()
    assert needle in str(info.value) and "\n" not in str(info.value)
