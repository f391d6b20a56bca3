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
        [sys.executable, "-m", "gearsweep.study.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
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
def test_bad_input_one_line_exit_2(setting, expected, capsys):
    """In this process (the command's own error path; the process path is the test below)."""
    from gearsweep.study.cli import main

    assert main.main(["simulate", "--set", setting]) == 2
    out, err = capsys.readouterr()
    lines = _error_lines(err)
    assert len(lines) == 1, err
    assert lines[0].startswith("gearsweep: error: ")
    assert expected in lines[0]
    assert "Traceback" not in err and out == ""


def test_bad_input_in_a_process_is_one_line_exit_2():
    """The same through a real ``gearsweep`` process: nothing but the one line on stderr."""
    out = gearsweep("simulate", "--set", "D=2.3")
    assert out.returncode == 2
    lines = _error_lines(out.stderr)
    assert len(lines) == 1 and lines[0].startswith("gearsweep: error: "), out.stderr
    assert "key 'D' = 2.3 is out of range: allowed 1 < D < 2" in lines[0]
    assert "Traceback" not in out.stderr and out.stdout == ""


def test_keys_lists_every_key():
    from gearsweep.study.config.keys import KEYS

    out = gearsweep("keys")
    assert out.returncode == 0
    for name in KEYS:
        assert name in out.stdout


# --- conventions (issue 12) ---------------------------------------------------------------------


def _readme_simulate() -> list[str]:
    """The README's `simulate` example that shows contact (the one with --instance 17)."""
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    line = next(
        ln for ln in readme.splitlines() if "gearsweep simulate" in ln and "--instance 17" in ln
    )
    return line.split("#")[0].split()[2:]


def _strict(text: str):
    def refuse(name):
        raise AssertionError(f"not strict JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def test_version_and_strict_simulate_json():
    import warp

    import gearsweep as pkg

    out = gearsweep("--version")
    assert out.returncode == 0 and out.stdout.strip() == f"gearsweep {pkg.__version__}"
    args = _readme_simulate()
    runs = []
    for inst in ("17", "18"):
        sel = [a if a != "17" else inst for a in args]
        out = gearsweep("simulate", *sel, "--json", "-q")
        assert out.returncode == 0, out.stderr
        assert "CUDA" not in out.stderr or warp.is_cuda_available(), out.stderr
        runs.append(_strict(out.stdout))
    first = runs[0]
    assert first["gearsweep"] == pkg.__version__ and first["warp"] == warp.__version__
    assert first["device"] == "cpu" and first["instance"] == 17
    assert first["statistics"]["lle"] is None  # not computed: null, never NaN
    # the README example touches the flanks, and the instances differ
    assert first["statistics"]["frac_drive"] > 0 and first["statistics"]["frac_back"] > 0
    assert first["statistics"]["dte_rms"] != runs[1]["statistics"]["dte_rms"]


def test_simulate_table_has_engineering_units_and_series_units(tmp_path):
    import re

    import pyarrow.parquet as pq

    path = tmp_path / "s.parquet"
    out = gearsweep("simulate", "--set", "record_periods=5", "--series", str(path), "-v")
    assert out.returncode == 0, out.stderr
    rows = {ln.split()[0]: ln for ln in out.stdout.splitlines()[1:]}
    assert re.search(r"dte_rms\s+\d\.\d{3} µm\s", rows["dte_rms"]), rows["dte_rms"]
    assert "e-0" not in rows["dte_rms"] and re.search(r"dt = \d\.\d{3} µs", out.stdout)
    schema = pq.read_schema(path)
    assert schema.field("dte").metadata[b"unit"] == b"m"
    assert schema.field("t").metadata[b"unit"] == b"s"
    settings = _strict(schema.metadata[b"gearsweep.settings"].decode())
    assert settings["record_periods"] == 5 and isinstance(settings["D_pinion"], float)
    assert settings["contact"] == "linear" and settings["instance"] == 0


def test_missing_cuda_is_one_line_and_cpu_runs_say_nothing_about_it():
    import warp

    if warp.is_cuda_available():
        pytest.skip("a CUDA device exists here")
    out = gearsweep("simulate", "--device", "cuda", "--set", "record_periods=2")
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert "device 'cuda' is not available here (no NVIDIA CUDA driver found)" in out.stderr
    assert "Warp CUDA warning" not in out.stderr


def test_keys_grouped_filtered_wrapped_and_json():
    import os

    from gearsweep.study.config.keys import KEYS, SECTIONS

    env = dict(os.environ, COLUMNS="80")
    out = subprocess.run(
        [sys.executable, "-m", "gearsweep.study.cli", "keys"],
        capture_output=True,
        text=True,
        env=env,
    )
    assert out.returncode == 0
    lines = out.stdout.splitlines()
    assert max(len(ln) for ln in lines) <= 80
    heads = [ln[:-1] for ln in lines if ln and not ln.startswith(" ")]
    assert heads == list(SECTIONS)
    assert all(f"  {name} " in out.stdout for name in KEYS)
    out = gearsweep("keys", "hertz_*", "--json")
    data = _strict(out.stdout)
    assert list(data) == ["contact"]
    assert {r["name"] for r in data["contact"]} == {n for n in KEYS if n.startswith("hertz_")}
    out = gearsweep("keys", "nosuchkey")
    lines = _error_lines(out.stderr)
    assert out.returncode == 2 and len(lines) == 1 and "no key matches 'nosuchkey'" in lines[0]


def test_one_spelling_per_option():
    from gearsweep.study.cli import main

    parser = main.build_parser()
    subs = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name in ("run", "report", "bench", "plot"):
        opts = {o for a in subs.choices[name]._actions for o in a.option_strings}
        assert {"-o", "--output"} <= opts, name
    for name, p in subs.choices.items():
        for a in p._actions:
            if "--json" in a.option_strings and name != "bench":
                assert a.nargs == 0, name  # a switch
    bench_json = next(a for a in subs.choices["bench"]._actions if "--json" in a.option_strings)
    assert bench_json.const is True and bench_json.default is False


#: What the commands that only read or print must not import (issue 25: scipy alone cost
#: about 1.6 s of every start when refine's constants were imported by the parser).
HEAVY = ("scipy", "warp", "matplotlib", "pandas", "dask", "argcomplete")


@pytest.mark.parametrize(
    "argv",
    [["--help"], ["--version"], ["keys"], ["status", "no/such"], ["examples"], ["init", "--help"]],
)
def test_light_commands_import_nothing_heavy(argv, tmp_path):
    code = (
        "import sys\n"
        "from gearsweep.study.cli.main import main\n"
        "try:\n"
        f"    main({argv!r})\n"
        "except SystemExit:\n"
        "    pass\n"
        f"print(' '.join(m for m in {HEAVY!r} if m in sys.modules), file=sys.stderr)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=tmp_path
    )
    assert out.stderr.splitlines()[-1] == "", out.stderr


def test_import_check_sees_a_heavy_import():
    """The check above can fail: refine's constants (what the parser once imported) pull in
    pandas, which shows in sys.modules."""
    code = (
        "import sys, gearsweep.study.analysis.refine\n"
        f"print(any(m in sys.modules for m in {HEAVY!r}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "True"


def test_help_defaults_match_the_library_constants():
    from gearsweep.study.analysis.attractors import TOL
    from gearsweep.study.analysis.refine import DEFAULT_BUDGET_FACTOR

    refine_help = gearsweep("refine", "--help").stdout
    assert f"default {DEFAULT_BUDGET_FACTOR} x" in " ".join(refine_help.split())
    assert f"tolerance ({TOL:g})" in gearsweep("basins", "--help").stdout


def test_broken_pipe_is_quiet():
    """``gearsweep keys | head -1``: the reader closes the pipe (here before the first write,
    so that it surely breaks): no message, exit 141."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "gearsweep.study.cli", "keys"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**__import__("os").environ, "COLUMNS": "60"},
    )
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141 and err == "", err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["rn"], "unknown command 'rn' (did you mean 'run'?)"),
        (["-q", "sensitivty"], "(did you mean 'sensitivity'?)"),
        (["simulate", "--set", "speed=100"], "(did you mean 'speed_rph'"),
    ],
)
def test_did_you_mean(argv, needle, capsys):
    from gearsweep.study.cli import main

    code = main.main(argv)
    lines = _error_lines(capsys.readouterr().err)
    assert code == 2 and needle in lines[-1], lines


def test_did_you_mean_by_prefix_and_by_edits():
    from gearsweep.study.console import did_you_mean, edit_distance

    assert edit_distance("force_sd", "force_std") == 1 and edit_distance("", "abc") == 3
    assert did_you_mean("speed", ["seed", "speed_rph"]) == " (did you mean 'speed_rph' or 'seed'?)"
    assert did_you_mean("force_sd", ["force_std", "dte_rms"]) == " (did you mean 'force_std'?)"
    assert did_you_mean("zzz", ["force_std", "dte_rms"]) == ""


def test_quiet_silences_run_progress_off_a_terminal(monkeypatch):
    import io

    from gearsweep.study import console
    from gearsweep.study.run import context

    monkeypatch.setattr(context, "LOG_INTERVAL", 0.0)
    shown = {}
    for quiet in (False, True):
        monkeypatch.setattr(console, "VERBOSITY", -1 if quiet else 0)
        stream = io.StringIO()  # not a terminal: plain lines
        progress = context.Progress(10, 2, stream)
        progress.update(1)
        progress.close()
        shown[quiet] = stream.getvalue()
    assert "5/10 instances" in shown[False] and shown[True] == ""


def test_tables_in_engineering_units_without_nan():
    from gearsweep.study.console import column_unit, differences, table_text

    units = {"dte_rms": "m", "speed_rph": "r/h", "D": "-"}
    assert column_unit("dte_rms_median_a", units) == "m" and column_unit("dte_rms_n", units) == ""
    text = table_text(
        ["D", "speed_rph", "dte_rms_shift_low", "n", "excludes_0"],
        [[1.3, 12000.0, -6.776e-7, 4, False], [1.7, float("nan"), float("inf"), 3, True]],
        units,
    )
    lines = text.splitlines()
    assert lines[1].split() == ["1.300", "12000", "r/h", "-677.6", "nm", "4", "no"]
    assert "nan" not in text and "inf" not in text and lines[2].count("n/a") == 2
    assert differences({"grid": {"D": [1.1]}, "seed": 1}, {"grid": {"D": [1.1]}, "seed": 2}) == [
        ("seed", 1, 2)
    ]


def test_sensitivity_rows_show_their_cells_grid_values():
    from types import SimpleNamespace

    from gearsweep.study.run.notebook import with_cell_values

    frame = pd.DataFrame({"cell": [0, 0, 1], "D": [1.1, 1.1, 1.9], "load": [0.0, 0.0, 150.0]})
    data = SimpleNamespace(grid_axes=["D", "load"], frame=frame)
    table = pd.DataFrame({"output": ["irregular"] * 2, "cell": [1, 0], "value": [0.1, 0.2]})
    shown = with_cell_values(table, data)
    assert list(shown.columns) == ["output", "cell", "D", "load", "value"]
    assert shown["D"].tolist() == [1.9, 1.1] and shown["load"].tolist() == [150.0, 0.0]
    pooled = table.assign(cell="all")
    assert with_cell_values(pooled, data).equals(pooled)


def test_main_in_process_leaves_the_verbosity_as_it_was(capsys):
    from gearsweep.study import console
    from gearsweep.study.cli import main

    assert console.VERBOSITY == 0
    assert main.main(["-q", "keys", "hertz_*"]) == 0
    assert console.VERBOSITY == 0 and "hertz" in capsys.readouterr().out
