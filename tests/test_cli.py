"""The ``gearsweep`` command line: statistics out, and one clear line with exit code 2 for bad
input (the key, the value and the allowed range)."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd
import pytest

from gearsweep.kernels.outputs import HISTORY_CHANNELS, STATISTICS


def gearsweep(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "study.cli", *args], capture_output=True, text=True, timeout=300
    )


def _error_lines(stderr: str) -> list[str]:
    # Warp prints its own CUDA-driver notice on machines without a GPU; ours are the rest.
    return [ln for ln in stderr.splitlines() if ln and not ln.startswith("Warp CUDA warning")]


def test_simulate_json_and_series(tmp_path):
    path = tmp_path / "s.parquet"
    out = gearsweep(
        "simulate",
        "--json",
        "--set",
        "load=150",
        "--set",
        "record_periods=20",
        "--series",
        str(path),
    )
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert set(data["statistics"]) == set(STATISTICS)
    assert data["statistics"]["frac_drive"] > 0.0
    assert data["derived"]["steps_per_period"] >= 64
    series = pd.read_parquet(path)
    assert list(series.columns) == list(HISTORY_CHANNELS)
    assert len(series) > 100 and series["t"].is_monotonic_increasing


def test_simulate_table():
    out = gearsweep("simulate", "--set", "record_periods=5", "--set", "warmup_periods=5")
    assert out.returncode == 0, out.stderr
    assert "frac_gap" in out.stdout and "dt =" in out.stdout


@pytest.mark.parametrize(
    ("setting", "expected"),
    [
        ("helix_angle=20", "unknown key 'helix_angle' (did you mean 'helix_angle_deg'?)"),
        ("D=2.3", "key 'D' = 2.3 is out of range: allowed 1 < D < 2"),
        ("D_gear=1", "key 'D_gear' = 1.0 is out of range: allowed 1 < D < 2"),
        ("gamma=1", "key 'gamma' = 1.0 is out of range: allowed 1 < gamma <= 10"),
        ("mass_pinion=-25", "key 'mass_pinion' = -25.0 is out of range: allowed 0 < mass"),
        ("speed_rph=fast", "key 'speed_rph' = 'fast' is not a number"),
        ("teeth=88.5", "key 'teeth' = '88.5' is not an integer"),
        ("contact=soft", "key 'contact' = 'soft' is not allowed: one of 'linear', 'hertz'"),
        ("mu=0.1", "mu = 0.1 needs drive coupling"),
        ("ramp_time=0.1", "ramp_time = 0.1 s needs drive coupling"),
        ("dt=5e-5", "dt = 5e-05 s is too coarse for the W-M term n_max = 10"),
        ("dt=1e-3", "too coarse"),
        ("n_max=-1", "keys n_min = 0, n_max = -1: allowed n_min <= n_max"),
        ("load", "--set 'load' is not KEY=VALUE"),
    ],
)
def test_bad_input_one_line_exit_2(setting, expected):
    out = gearsweep("simulate", "--set", setting)
    assert out.returncode == 2
    lines = _error_lines(out.stderr)
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith("gearsweep: error: ")
    assert expected in lines[0]
    assert "Traceback" not in out.stderr and out.stdout == ""


def test_keys_lists_every_key():
    from gearsweep.study.keys import KEYS

    out = gearsweep("keys")
    assert out.returncode == 0
    for name in KEYS:
        assert name in out.stdout
