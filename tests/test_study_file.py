"""Study files: every mistake gives one clear line and exit code 2 with nothing written; the
design (ids, grid, draws) is deterministic and independent of how it is cut into parts."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from test_study_common import ROOT, TINY, error_lines, write_study

from gearsweep.errors import InputError
from gearsweep.kernels import inputs
from gearsweep.study.cli import main
from gearsweep.study.config import continuation as config_continuation
from gearsweep.study.config import keys
from gearsweep.study.config.design import build_design
from gearsweep.study.config.studyfile import load, loads
from gearsweep.study.run import continuation
from gearsweep.study.run.context import Progress
from gearsweep.study.run.plan import Shard, make_plan, parse_shard

BASE = TINY.format(name="tiny", seed=7, warmup=3, record=3, part_size=3)
UNIFORM = '[random.bearing_damping]\ndist = "uniform"\nlow = 2e4\nhigh = 3e4\n'


def _edit(old: str, new: str) -> str:
    assert old in BASE
    return BASE.replace(old, new, 1)


MISTAKES = [
    (
        "top-level typo",
        _edit("replicates = 4", "replicate = 4"),
        "unknown name 'replicate' (did you mean 'replicates'?)",
    ),
    (
        "model key typo",
        _edit("load = 150.0", "lod = 150.0"),
        "[model]: unknown key 'lod' (did you mean 'load'?)",
    ),
    (
        "grid value out of range",
        _edit("D = [1.3, 1.7]", "D = [1.3, 2.3]"),
        "[grid] D: key 'D' = 2.3 is out of range: allowed 1 < D < 2",
    ),
    (
        "model value out of range",
        _edit("load = 150.0", "backlash = -1e-6"),
        "[model]: key 'backlash' = -1e-06 is out of range: allowed 0 <= backlash <= 0.001",
    ),
    (
        "unknown distribution",
        _edit('dist = "uniform"', 'dist = "unifrom"'),
        "dist = 'unifrom' is not a distribution (did you mean 'uniform'?)",
    ),
    (
        "distribution parameter typo",
        _edit("high = 3000.0", "hihg = 3000.0"),
        "unknown parameter 'hihg' of uniform (did you mean 'high'?)",
    ),
    (
        "low above high",
        _edit("low = 2000.0", "low = 4000.0"),
        "[random.mesh_damping]: low = 4000 must be below high = 3000",
    ),
    (
        "support outside the key's range",
        BASE + '[random.D_gear]\ndist = "normal"\nmean = 1.5\nstd = 0.1\n',
        "[random.D_gear]: normal(mean=1.5, std=0.1) has support [-inf, inf], "
        "outside the allowed 1 < D < 2",
    ),
    (
        "parameter both on the grid and drawn",
        BASE + '[random.D]\ndist = "uniform"\nlow = 1.2\nhigh = 1.8\n',
        "[random.D]: sets 'D_pinion', which [grid] D sets already",
    ),
    (
        "sobol with a non-power-of-two",
        _edit("replicates = 4", "replicates = 6"),
        "method 'sobol' needs a power-of-two number of points per grid cell, but replicates = 6",
    ),
    (
        "impossible LHS",
        _edit('method = "sobol"', 'method = "lhs"\nstrength = 2').replace(
            "replicates = 4", "replicates = 8"
        ),
        "method 'lhs' with strength = 2 needs replicates = p^2 for a prime p and at most p + 1",
    ),
    ("empty grid axis", _edit("D = [1.3, 1.7]", "D = []"), "[grid] D: empty axis"),
    (
        "history id out of range",
        _edit("replicates = [0]", "instances = [16]"),
        "[histories] instances: 16 is out of range: allowed 0 <= value <= 15",
    ),
    (
        "history from_start not a boolean",
        _edit("replicates = [0]", 'replicates = [0]\nfrom_start = "yes"'),
        "[histories] from_start: 'yes' is not true or false",
    ),
    (
        "integer key drawn",
        BASE + '[random.teeth]\ndist = "uniform"\nlow = 80\nhigh = 90\n',
        "'teeth' is an integer key: random draws are for real-valued keys",
    ),
    (
        "integration key in [model]",
        _edit("load = 150.0", "dt = 1e-6"),
        "[model] dt: 'dt' is an integration setting: put it in [integration]",
    ),
    ("invalid TOML", _edit("seed = 7", "seed = "), "not valid TOML: Invalid value (at line 2"),
    (
        "bad name",
        _edit('name = "tiny"', 'name = "my study"'),
        "name: 'my study' is not a valid study name",
    ),
    (
        "ramp without drive coupling",
        _edit("load = 150.0", "ramp_time = 0.1"),
        "instance 0 (cell 0, replicate 0): ramp_time = 0.1 s needs drive coupling",
    ),
    (
        "time step too coarse",
        _edit("part_size = 3", "part_size = 3\ndt = 5e-5"),
        "dt = 5e-05 s is too coarse for the W-M term n_max = 6",
    ),
    (
        "zero phases without draws",
        _edit("load = 150.0", 'wm_phases = "zero"').split("[random.mesh_damping]")[0]
        + "[integration]\nrecord_periods = 3\n",
        "[model] wm_phases: 'zero' with replicates > 1 and no [random] draws",
    ),
]


@pytest.mark.parametrize(
    ("text", "expected"), [m[1:] for m in MISTAKES], ids=[m[0] for m in MISTAKES]
)
def test_study_mistake_one_line_exit_2_nothing_written(tmp_path, capsys, text, expected):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main.main(["run", str(path), "--output", str(out)]) == 2
    captured = capsys.readouterr()
    lines = error_lines(captured.err)
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"gearsweep: error: {path}: ")
    assert expected in lines[0], lines[0]
    assert captured.out == ""
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--shard", "3/2"], "--shard '3/2' is not I/N with 1 <= I <= N"),
        (["--device", "tpu:0"], "device 'tpu:0' is not available here"),
    ],
)
def test_bad_run_options_exit_2(tmp_path, capsys, args, expected):
    path = write_study(tmp_path)
    out = tmp_path / "out"
    assert main.main(["run", str(path), "--output", str(out), *args]) == 2
    lines = error_lines(capsys.readouterr().err)
    assert len(lines) == 1 and expected in lines[0], lines
    assert not out.exists()


def test_missing_study_file(capsys, tmp_path):
    assert main.main(["run", str(tmp_path / "nope.toml")]) == 2
    assert "study file" in capsys.readouterr().err


@pytest.mark.parametrize(
    "path", sorted((ROOT / "study" / "studies").glob("*.toml")), ids=lambda p: p.stem
)
def test_shipped_studies_validate(path):
    study = load(path)
    assert study.name == path.stem
    if study.continuation:  # one part per step of the chain
        plan = continuation.make_chain_plan(study)
        assert plan.n_parts == len(config_continuation.path(study.continuation))
    else:
        plan = make_plan(study)
    assert plan.n == study.n_instances * (plan.n_parts if study.continuation else 1)
    assert plan.n_parts >= 1
    # Monte Carlo studies draw the W-M phases; the bifurcation sweep and the basin-stability
    # study keep one fixed surface (there only the initial state differs), and so does the
    # Saltelli study (its output must be a function of the drawn inputs alone)
    fixed = ("bifurcation_speed", "basins", "sensitivity_saltelli")
    expected = "zero" if path.stem in fixed else "random"
    assert study.constant_settings()["wm_phases"] == expected


def test_shipped_studies_cover_default_and_paper_cases():
    names = {p.stem for p in (ROOT / "study" / "studies").glob("*.toml")}
    assert {"default", "paper_case1", "paper_case2", "paper_case3"} <= names
    for case, (load_n, speed) in {1: (0.0, 12000), 2: (150.0, 12000), 3: (0.0, 18000)}.items():
        study = load(ROOT / "study" / "studies" / f"paper_case{case}.toml")
        assert study.grid == {"D": [1.1, 1.3, 1.5, 1.7, 1.9]}
        assert study.model["load"] == load_n and study.model["speed_rph"] == speed
        assert study.model["ramp_time"] > 0 and study.model["drive_stiffness"] > 0
        # replicate 0 of every cell: ids replicate * n_cells + cell
        assert study.histories.select(study.n_cells, study.replicates) == [
            0 * study.n_cells + c for c in range(5)
        ]
        # two disjoint windows: the start-up window (ramp + startup_periods) ends before the
        # steady window starts; the kept histories start at t = 0, as the paper's figures
        assert study.histories.from_start
        cols = build_design(study).columns(0, study.n_instances)
        p = inputs.build(cols, np.arange(study.n_instances), precision="float64").params
        assert np.all(p["startup_end"] > 0) and np.all(p["startup_end"] <= p["warmup"])


def test_instance_order_and_grid():
    study = loads(BASE)
    design = build_design(study)
    inst, cell, rep = design.ids(0, 16)
    assert list(inst) == list(range(16))
    # replicate-major: instance = replicate * n_cells + cell (4 cells here)
    assert list(cell) == [i % 4 for i in range(16)] and list(rep) == [i // 4 for i in range(16)]
    params = design.parameters(0, 16)
    # C order over the axes as written: the last axis (speed_rph) varies fastest
    assert list(params["D"][:4]) == [1.3, 1.3, 1.7, 1.7]
    assert list(params["speed_rph"][:4]) == [12000.0, 18000.0, 12000.0, 18000.0]
    assert list(params["D"]) == list(params["D"][:4]) * 4
    assert list(design.history_ids) == [0, 1, 2, 3]


def test_design_columns_equal_keys_resolve():
    study = loads(BASE)
    design = build_design(study)
    params = design.parameters(0, study.n_instances)
    settings = dict(study.constant_settings(), **params)
    assert study.pairing == "replicate"  # the study's default: rng_key is the replicate number
    settings["rng_key"] = design.ids(0, study.n_instances)[2]
    ref = keys.resolve(settings, study.n_instances)
    cols = design.columns(0, study.n_instances)
    assert set(cols) == set(ref)
    for name in ref:
        assert cols[name].dtype == ref[name].dtype, name
        if ref[name].dtype == object:
            assert list(cols[name]) == list(ref[name]), name
        else:
            assert cols[name].tobytes() == ref[name].tobytes(), name


def test_draws_reproducible_and_independent_of_ranges():
    study = loads(BASE)
    a, b = build_design(study), build_design(loads(BASE))
    full = a.columns(0, 16)
    for lo, hi in [(0, 3), (3, 11), (11, 16)]:
        part = b.columns(lo, hi)
        for name in full:
            want = full[name][lo:hi]
            same = (
                list(part[name]) == list(want)
                if want.dtype == object
                else (part[name].tobytes() == want.tobytes())
            )
            assert same, name
    other = build_design(loads(BASE.replace("seed = 7", "seed = 8")))
    assert not np.array_equal(other.draws["mesh_damping"], a.draws["mesh_damping"])


@pytest.mark.parametrize("method", ["random", "sobol", "halton", "lhs"])
def test_draws_inside_bounds_and_stratified(method):
    text = BASE.replace('method = "sobol"', f'method = "{method}"').replace(
        "replicates = 4", "replicates = 16"
    )
    design = build_design(loads(text))
    damping = design.draws["mesh_damping"]
    te = design.draws["te_amplitude"]
    assert ((damping > 2000) & (damping < 3000)).all()
    assert ((te >= 0.5e-6) & (te <= 4e-6)).all()
    if method in ("sobol", "lhs"):
        # 16 points per cell: exactly one in each sixteenth of the uniform parameter's range
        for cell in range(4):
            u = (damping[cell] - 2000) / 1000  # draws: [n_cells, replicates]
            assert sorted(np.floor(u * 16).astype(int)) == list(range(16))


def test_distributions():
    from gearsweep.study.config.sampling import make_distribution

    u = np.linspace(0.001, 0.999, 999)
    ln = make_distribution({"dist": "lognormal", "median": 2e-6, "sigma": 0.5, "high": 1e-5})
    x = ln.ppf(u)
    assert abs(np.median(x) / 2e-6 - 1) < 0.05 and x.max() <= 1e-5
    lu = make_distribution({"dist": "loguniform", "low": 1e-7, "high": 1e-5})
    assert np.allclose(np.log10(lu.ppf(np.array([0.0, 0.5, 1.0]))), [-7, -6, -5])
    tn = make_distribution({"dist": "truncnormal", "mean": 0, "std": 1, "low": 0, "high": 1})
    assert tn.support() == (0.0, 1.0) and tn.ppf(u).min() >= 0 and tn.ppf(u).max() <= 1
    with pytest.raises(Exception, match="needs 'mean' and 'std'"):
        make_distribution({"dist": "normal", "mean": 1.0})


def test_study_hash_ignores_description_only():
    a = make_plan(loads(BASE))
    b = make_plan(loads('description = "words"\n' + BASE))
    c = make_plan(loads(BASE.replace("high = 3000.0", "high = 3001.0")))
    d = make_plan(
        loads(
            BASE.replace("load = 150.0", "load = 150").replace("[12000, 18000]", "[12000.0, 18000]")
        )
    )
    assert a.hash == b.hash == d.hash != c.hash
    # an option left at its default is not written: older studies keep their hash
    e = make_plan(loads(BASE.replace("replicates = [0]", "replicates = [0]\nfrom_start = false")))
    f = make_plan(loads(BASE.replace("replicates = [0]", "replicates = [0]\nfrom_start = true")))
    assert e.hash == a.hash != f.hash
    assert a.content["study"]["resolved_model"]["load"] == 150.0
    assert a.content["study"]["varied"]["D_gear"] == "grid D"


def test_auto_part_size_depends_on_the_study_only():
    plan = make_plan(loads(BASE.replace("part_size = 3", 'part_size = "auto"')))
    assert plan.part_size == 16  # tiny: one part
    big = BASE.replace("part_size = 3", 'part_size = "auto"').replace(
        "record_periods = 3", "record_periods = 3000"
    )
    plan = make_plan(loads(big))
    assert plan.n_parts > 1 and plan.part_size * plan.n_parts >= 16


def test_shard_parsing_and_slurm_defaults():
    assert parse_shard("2/8", env={}) == Shard(2, 8)
    assert parse_shard(None, env={}) == Shard(1, 1)
    env = {"SLURM_ARRAY_TASK_ID": "3", "SLURM_ARRAY_TASK_COUNT": "4", "SLURM_ARRAY_TASK_MIN": "0"}
    assert parse_shard(None, env=env) == Shard(4, 4)
    env = {
        "SLURM_ARRAY_TASK_ID": "5",
        "SLURM_ARRAY_TASK_COUNT": "3",
        "SLURM_ARRAY_TASK_MIN": "1",
        "SLURM_ARRAY_TASK_STEP": "2",
    }
    assert parse_shard(None, env=env) == Shard(3, 3)
    assert parse_shard("1/2", env=env) == Shard(1, 2)  # --shard wins
    parts = [Shard(i, 3).parts(10) for i in (1, 2, 3)]
    assert sorted(sum(parts, [])) == list(range(10))
    with pytest.raises(InputError, match="not I/N"):
        parse_shard("0/3", env={})


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_on_a_terminal_and_lines_otherwise(monkeypatch):
    tty = _Tty()
    bar = Progress(100, 1000, tty)
    bar.update(500)
    bar.update(1000)
    bar.close()
    assert "100/100 instances" in tty.getvalue() and "inst/s" in tty.getvalue()
    from gearsweep.study.run import context

    monkeypatch.setattr(context, "LOG_INTERVAL", 0.0)
    plain = io.StringIO()
    log = Progress(100, 1000, plain)
    log.update(500)
    assert "50/100 instances (50.0 %)" in plain.getvalue() and "ETA" in plain.getvalue()


def test_studies_directory_exists():
    assert Path(ROOT / "study" / "studies" / "default.toml").exists()
