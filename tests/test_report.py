"""``gearsweep report``: the report builds from a tiny dataset, the figures have the expected
axes, bad input is refused in one line, and the statistics (Wilson, bootstrap, Spearman
verdicts, the D = 1.5 balance) behave on synthetic data with known trends."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_study_common import error_lines

from gearsweep.study.analysis import maps
from gearsweep.study.cli import main
from gearsweep.study.dataset import read
from gearsweep.study.figures import dynamics, style
from gearsweep.study.figures import maps as figures_maps
from gearsweep.study.paper import verdicts as paper
from gearsweep.study.report import build

#: A tiny study with regimes, histories and Poincare points: 2 D x 2 speeds x 4 replicates.
TINY = """\
name = "{name}"
seed = 11
replicates = 4

[model]
load = {load}
speed_rph = {speed}
te_amplitude = 4e-6
roughness_rms = 2e-6
n_max = 6
lyapunov = "on"
poincare_points = 8
ramp_time = 0.01
drive_stiffness = 5e4
drive_damping = 20.0

[grid]
D = {d}

[integration]
warmup_periods = 0
record_periods = 10

[histories]
replicates = [0]
samples_per_period = 16
"""


def _run(tmp: Path, name: str, capsys, *, load=150.0, speed="12000", d="[1.3, 1.7]", grid=""):
    text = TINY.format(name=name, load=load, speed=speed, d=d)
    if grid:
        text = text.replace("speed_rph = 12000\n", "").replace(f"D = {d}\n", f"D = {d}\n{grid}\n")
    path = tmp / f"{name}.toml"
    path.write_text(text)
    out = tmp / "data" / name
    assert main.main(["run", str(path), "--output", str(out)]) == 0
    capsys.readouterr()
    return out


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    capsys = _NullCapsys()
    out = _run(tmp, "tiny", capsys, grid="speed_rph = [12000, 18000]")
    return tmp, out


class _NullCapsys:
    def readouterr(self):
        return None


def test_dataset_has_the_poincare_column(tiny):
    _, out = tiny
    frame = pd.read_parquet(out)
    pts = np.stack(frame["poincare_dte"].to_numpy())
    assert pts.shape == (16, 8) and np.isfinite(pts).all()
    assert (np.abs(pts) < 1e-3).all()  # metres
    # the last strobe point lies inside the recorded DTE range
    assert (pts.max(axis=1) <= frame["dte_max"] + 1e-12).all()
    assert (pts.min(axis=1) >= frame["dte_min"] - 1e-12).all()


def test_report_builds_from_a_tiny_dataset(tiny, capsys):
    tmp, out = tiny
    dest = tmp / "reports" / "tiny"
    assert (
        main.main(
            [
                "report",
                str(out),
                "--out",
                str(dest),
                "--bootstrap",
                "200",
                "--stat",
                "dte_rms,force_std",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "map_irregular_D_speed_rph.png" in printed
    for stem in (
        "map_irregular_D_speed_rph",
        "map_severity_D_speed_rph",
        "map_regimes_D_speed_rph",
        "map_dte_rms_D_speed_rph",
        "map_force_std_D_speed_rph",
        "bifurcation_D",
        "history_speed_rph-12000",
        "history_speed_rph-18000",
        "spectrum_speed_rph-12000",
    ):
        for ext in ("png", "svg"):
            assert (dest / f"{stem}.{ext}").stat().st_size > 1000, f"{stem}.{ext}"
    regimes = pd.read_csv(dest / "map_regimes_D_speed_rph.csv")
    assert {"facet", "D", "speed_rph", "label", "k", "n", "p", "lo", "hi", "wide"} <= set(regimes)
    assert {"n_all", "n_unsettled", "n_diverged"} <= set(regimes)
    irr = regimes[regimes["label"] == "irregular"]
    assert (
        len(irr) == 4 and (irr["n"] == irr["n_all"] - irr["n_unsettled"] - irr["n_diverged"]).all()
    )
    assert (irr["n_all"] == 4).all() and "unstable" not in set(regimes["label"])
    assert ((irr["lo"] <= irr["p"]) & (irr["p"] <= irr["hi"])).all()
    sev = pd.read_csv(dest / "map_severity_D_speed_rph.csv")
    assert set(sev["stat"]) == {q.name for q in maps.SEVERITY} and len(sev) == 4 * 5
    factor = sev[sev["stat"] == "dynamic_factor"]
    assert (factor["reference"] == "static").all() and (factor["median"] > 1).all()
    med = pd.read_csv(dest / "map_dte_rms_D_speed_rph.csv")
    assert len(med) == 4 and ((med["lo"] <= med["median"]) & (med["median"] <= med["hi"])).all()
    page = (dest / "index.html").read_text()
    study_hash = (out / "_study.json").read_text().split('"hash": "')[1][:16]
    assert study_hash in page and "<title>gearsweep report: tiny (16 instances)</title>" in page
    srcs = re.findall(r'<img[^>]*src="([^"]*)"', page)
    assert len(srcs) >= 8 and all(s.endswith(".png") and (dest / s).exists() for s in srcs)
    assert "irregular = regime" in page and "warp" in page  # definition, versions
    assert "unstable = the old rule" in page and "dynamic factor K =" in page


def test_report_refuses_bad_input_in_one_line(tiny, capsys, tmp_path):
    _, out = tiny
    cases = [
        ([str(tmp_path / "nothing")], "does not exist"),
        ([str(tmp_path)], "is not a gearsweep dataset"),
        ([str(out), "--axes", "D,mass"], "'mass' is not a swept axis"),
        ([str(out), "--axes", "D,D"], "one or two different axes"),
        ([str(out), "--stat", "nonsense"], "'nonsense' is not a numeric statistic"),
        ([str(out), "--bifurcation", "load"], "'load' is not a swept axis"),
        ([str(out), "--paper", "a,b"], "give three datasets"),
    ]
    for args, text in cases:
        assert main.main(["report", *args, "--out", str(tmp_path / "r")]) == 2, args
        lines = error_lines(capsys.readouterr().err)
        assert len(lines) == 1 and lines[0].startswith("gearsweep: error: "), lines
        assert text in lines[0], lines[0]


def test_figures_have_the_expected_axes(tiny):
    _, out = tiny
    data = read.load(out)
    spec = maps.map_spec(
        data.frame,
        ["D", "speed_rph"],
        grid_axes=data.grid_axes,
        drawn_axes=data.drawn_axes,
        units=data.units,
    )
    table = maps.probability_map(data.frame, spec, maps.regime_labels(data.frame))
    fig = figures_maps.probability_figure(
        table, spec, ["irregular"], units=data.units, title="tiny: P(irregular) — 16 instances"
    )
    panels = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    bars = [a for a in fig.axes if a.get_label() == "<colorbar>"]
    assert panels[0].get_xlabel() == "fractal dimension D [-]"
    assert panels[0].get_ylabel() == "input speed [r/h]"
    assert [t.get_text() for t in panels[0].get_xticklabels()] == ["1.3", "1.7"]
    assert [t.get_text() for t in panels[0].get_yticklabels()] == ["12,000", "18,000"]
    assert len(bars) == 1 and bars[0].get_ylabel() == "probability"
    assert "16 instances" in fig._suptitle.get_text()
    style.plt().close(fig)
    mt = maps.median_map(data.frame, spec, "dte_rms", n_boot=200)
    fig = figures_maps.median_figure(mt, spec, "dte_rms", "m", units=data.units, title="t")
    bars = [a for a in fig.axes if a.get_label() == "<colorbar>"]
    assert bars[0].get_ylabel() == "median dte_rms [µm]"
    style.plt().close(fig)
    kept = data.hist[data.hist["instance"] == 0]
    fig = dynamics.history_figure([("D = 1.3", kept)], title="h", ramp_time=0.01)
    ylabels = [a.get_ylabel() for a in fig.axes]
    assert ylabels == [
        "gear angular velocity\n[rad/s]",
        "gear angular acceleration\n[rad/s²]",
        "mesh force F_m\n[N]",
        "driven-gear torque\n[N m]",
    ]
    assert fig.axes[-1].get_xlabel() == "time t [s]"
    style.plt().close(fig)
    fm = float(data.frame["mesh_frequency"].iloc[0])
    fig = dynamics.spectrum_figure([("D = 1.3", kept, fm)], title="s", t0=0.0)
    assert fig.axes[-1].get_xlabel() == "frequency / mesh frequency (mesh order)"
    assert fig.axes[0].get_yscale() == "log"
    style.plt().close(fig)


def test_spectrum_is_in_mesh_orders():
    fm = 293.0
    t = np.arange(0, 2.0, 1.0 / (64 * fm))
    y = 3.0 * np.sin(2 * np.pi * 2.0 * fm * t)  # order 2, amplitude 3
    order, amp = dynamics.amplitude_spectrum(t, y, fm, 0.0)
    k = int(np.argmax(amp))
    assert abs(order[k] - 2.0) < 0.07
    assert abs(amp[k] - 3.0 / math.sqrt(2.0)) < 0.05 * 3.0


def test_paper_section_with_three_tiny_cases(tmp_path, capsys):
    roots = [
        _run(tmp_path, f"paper_case{c}", capsys, load=load, speed=speed, d="[1.1, 1.5, 1.9]")
        for c, (load, speed) in enumerate([(0.0, 12000), (150.0, 12000), (0.0, 18000)], 1)
    ]
    dest = tmp_path / "rep"
    summary = build.report(str(roots[0]), out=str(dest), n_boot=200)
    assert [v["group"] for v in summary["verdicts"]] == ["1", "2", "3"]
    verdicts = pd.read_csv(dest / "paper_verdicts.csv")
    assert set(verdicts["verdict"]) <= {"reproduced", "not reproduced", "inconclusive"}
    claims = pd.read_csv(dest / "paper_claims.csv")
    assert {"1a", "2b", "3a"} <= set(claims["claim"]) and (claims["n"] == 12).all()
    for stem in ("paper_claims", "paper_balance", "paper_case1_history", "paper_case3_spectrum"):
        assert (dest / f"{stem}.png").exists(), stem
    assert len(pd.read_csv(dest / "seed_table.csv")) == 5
    page = (dest / "index.html").read_text()
    assert "Verdicts" in page and "D = 1.5 as a balance" in page and "323.86" in page
    tests = pd.read_csv(dest / "paper_tests.csv")  # distinct tests: A1 is 3c's
    assert "A1" not in set(tests["test"]) and "3c, A1" in set(tests["claims"])
    assert "Distinct tests" in page and "verdict at t = 5% / 10% / 20%" in page


# --- statistics on synthetic data --------------------------------------------------------------


def test_wilson_interval_known_values():
    p, lo, hi = maps.wilson(np.array([0, 5, 10]), np.array([10, 10, 10]))
    assert np.allclose(p, [0.0, 0.5, 1.0])
    assert np.allclose(lo, [0.0, 0.2366, 0.7225], atol=1e-4)
    assert np.allclose(hi, [0.2775, 0.7634, 1.0], atol=1e-4)
    p, lo, hi = maps.wilson(0, 0)
    assert np.isnan(p) and np.isnan(lo)


def test_bootstrap_median_interval_covers_the_median():
    rng = np.random.default_rng(1)
    x = rng.normal(5.0, 1.0, 400)
    med, lo, hi, n = maps.bootstrap_median(np.append(x, np.nan), rng=rng)
    assert n == 400 and lo < med < hi and lo < 5.0 < hi and hi - lo < 0.4


def test_wilson_equals_scipys_wilson_interval():
    # the vectorised formula (one call for every cell) against scipy's scalar one
    from scipy.stats import binomtest

    n = np.concatenate([np.repeat(np.arange(1, 41), np.arange(2, 42)), [200, 200, 1000, 1000]])
    k = np.concatenate([np.concatenate([np.arange(m + 1) for m in range(1, 41)]), [0, 37, 1, 999]])
    p, lo, hi = maps.wilson(k, n)
    for i in range(len(n)):
        ci = binomtest(int(k[i]), int(n[i])).proportion_ci(method="wilson")
        assert p[i] == k[i] / n[i]
        assert lo[i] == pytest.approx(ci.low, rel=1e-12, abs=1e-15)
        assert hi[i] == pytest.approx(ci.high, rel=1e-12, abs=1e-15)


def test_bootstrap_median_equals_scipys_percentile_interval():
    # the same generator draws the same resamples: the intervals agree to rounding
    from scipy.stats import bootstrap

    rng = np.random.default_rng(5)
    for trial in range(40):
        x = rng.normal(size=int(rng.integers(2, 40))) * 10.0 ** rng.integers(-6, 3)
        x = np.round(x, 1) if trial % 5 == 0 else x  # ties
        med, lo, hi, n = maps.bootstrap_median(x, n_boot=300, rng=np.random.default_rng(trial))
        ci = bootstrap(
            (x,),
            np.median,
            n_resamples=300,
            method="percentile",
            vectorized=True,
            rng=np.random.default_rng(trial),
        ).confidence_interval
        assert (med, n) == (np.median(x), len(x))
        assert lo == pytest.approx(ci.low, rel=1e-12, abs=1e-300)
        assert hi == pytest.approx(ci.high, rel=1e-12, abs=1e-300)


def test_spearman_equals_scipy_with_ties_and_nan_when_constant():
    from scipy.stats import spearmanr

    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.integers(0, 5, 30).astype(float)  # many ties
        y = x + rng.normal(0, 2, 30)
        assert paper.spearman(x, y) == pytest.approx(spearmanr(x, y).statistic, rel=1e-12)
    assert math.isnan(paper.spearman(np.ones(5), np.arange(5.0)))


def test_eng_agrees_with_matplotlibs_engformatter():
    # significant digits (eng) = EngFormatter's decimal places less the mantissa's extra digits
    from matplotlib.ticker import EngFormatter

    from gearsweep.study import console

    rng = np.random.default_rng(4)
    for v in np.concatenate([10.0 ** rng.uniform(-14, 11, 300), [1.0, 999.96, 2.8696e-06]]):
        for sign in (1.0, -1.0):
            for digits in (3, 4, 5):
                r = sign * float(f"{v:.{digits}g}")
                exp10 = math.floor(math.log10(abs(r)))
                places = digits - 1 - (exp10 - exp10 // 3 * 3)
                want = EngFormatter(unit="N", places=places, sep=" ")(r).replace("\u2212", "-")
                assert console.eng(sign * v, "N", digits) == want
    assert console.eng(12000.0, "r/h") == "12000 r/h"  # no prefix for a unit outside SI


def _frames(trend, *, n=64, noise=1.0, seed=0, d=paper.PAPER_D):
    rng = np.random.default_rng(seed)
    out = {}
    for case in (1, 2, 3):
        rows = []
        for dv in d:
            for r in range(n):
                row = {"D": dv, "replicate": r}
                for claim in (c for c in paper.CLAIMS if c.case == case):
                    row[claim.stat] = trend(dv, claim) + noise * rng.normal()
                rows.append(row)
        out[case] = pd.DataFrame(rows)
    return out


def test_verdicts_follow_known_trends():
    # every statistic follows its claimed sign: all reproduced
    tab = paper.evaluate_claims(_frames(lambda d, c: 10 + 5 * c.sign * d), n_boot=300)
    assert (tab["verdict"] == "reproduced").all()
    assert (np.sign(tab["rho"]) == tab["sign"]).all()
    assert ((tab["rho_lo"] <= tab["rho"]) & (tab["rho"] <= tab["rho_hi"])).all()
    assert set(paper.group_verdicts(tab)["verdict"]) == {"reproduced"}
    # the opposite trend: opposite, with the reason; its groups are not reproduced
    tab = paper.evaluate_claims(_frames(lambda d, c: 10 - 5 * c.sign * d), n_boot=300)
    assert (tab["verdict"] == "opposite").all()
    assert set(paper.group_verdicts(tab)["verdict"]) == {"not reproduced"}
    assert tab["reason"].str.contains("opposite").all()
    # no trend, many replicates: the interval lies inside the band -> no effect (n = 1000 per D:
    # all 30 claims "no effect" for seeds 3-8; at n = 500 one claim of seed 4 was not)
    tab = paper.evaluate_claims(_frames(lambda d, c: 10.0, n=1000, seed=3), n_boot=200)
    assert (tab["verdict"] == "no effect").all()
    assert tab["reason"].str.contains("no trend").all()
    # no trend, few replicates: inconclusive (a false positive is a 5 % event per claim)
    tab = paper.evaluate_claims(_frames(lambda d, c: 10.0, n=8, seed=4), n_boot=300)
    assert (tab["verdict"] == "inconclusive").mean() >= 0.75
    assert ((tab["rho_hi"] - tab["rho_lo"]) > 2 * paper.NULL_BAND).all()


def test_verdict_rule_directly():
    assert paper.verdict(0.2, 0.5, +1)[0] == "reproduced"
    assert paper.verdict(-0.5, -0.2, +1)[0] == "opposite"
    assert paper.verdict(-0.05, 0.08, -1) == (
        "no effect",
        "no trend: the 95 % interval lies inside |rho| < 0.1",
    )
    assert paper.verdict(-0.3, 0.2, -1)[0] == "inconclusive"
    assert paper.verdict(0.02, 0.07, +1)[0] == "no effect"  # significant but negligible
    assert paper.verdict(math.nan, math.nan, 1)[0] == "inconclusive"


def test_spearman_matches_scipy():
    from scipy.stats import spearmanr

    rng = np.random.default_rng(2)
    d = np.repeat(paper.PAPER_D, 20)
    s = d + rng.normal(0, 0.3, len(d))
    rho, lo, hi = paper.spearman_ci(d, s, n_boot=300)
    assert math.isclose(rho, spearmanr(d, s).statistic, rel_tol=1e-12)
    assert lo < rho < hi
    flo, fhi = paper.fisher_ci(rho, len(d))
    assert flo < rho < fhi


def test_balance_criterion():
    # U-shaped in D with the minimum at 1.5: reproduced
    bal = paper.balance(_frames(lambda d, c: 10 + 20 * (d - 1.5) ** 2, noise=0.2), n_boot=200)
    assert bal["verdict"] == "reproduced" and bal["best_D"] == 1.5 and bal["rank_of_target"] == 1
    # monotone: D = 1.5 is the middle one, never among the best two -> not reproduced
    bal = paper.balance(_frames(lambda d, c: 10 + 5 * d, noise=0.2), n_boot=200)
    assert bal["verdict"] == "not reproduced" and bal["best_D"] == 1.1
    # a missing case: inconclusive
    frames = _frames(lambda d, c: 1.0)
    del frames[3]
    assert paper.balance(frames, n_boot=50)["verdict"] == "inconclusive"


def test_unstable_definition():
    frame = pd.DataFrame(
        {
            "regime": [
                "chaotic",
                "diverged",
                "aperiodic",
                "aperiodic",
                "periodic-DSI",
                "subharmonic",
            ],
            "impact_class": ["DSI", "diverged", "DSI", "SSI", "DSI", "DSI"],
        }
    )
    assert list(maps.unstable(frame)) == [True, True, True, False, False, False]


def test_history_windows_follow_the_study_settings():
    """The shaded windows of a history figure: start-up from t = 0 through the ramp and
    startup_periods, steady after the warm-up; none where the history is the recorded window."""
    from gearsweep.study.dataset.read import Data
    from gearsweep.study.report.histories import windows

    model = {"warmup_periods": 75, "record_periods": 100, "startup_periods": 30, "ramp_time": 0.1}
    d = Data(
        Path("s"),
        {"study": {"name": "s", "resolved_model": model}},
        pd.DataFrame(),
        None,
        {},
        {},
        "",
        ["D"],
        [],
    )
    fm = 200.0
    got = windows(d, fm, 0.0)
    assert got["start-up window"] == pytest.approx((0.0, 0.1 + 30 / fm))
    assert got["steady window"] == pytest.approx((75 / fm, 175 / fm))
    assert windows(d, fm, 75 / fm) == {}  # a history of the recorded window only
    model["startup_periods"] = 0
    assert list(windows(d, fm, 0.0)) == ["steady window"]
    fig = dynamics.history_figure(
        [
            (
                "D = 1.1",
                pd.DataFrame(
                    {c: np.zeros(8) for c in ("t", *(r[0] for r in dynamics.HISTORY_ROWS))}
                ),
            )
        ],
        title="t",
        windows=windows(d, fm, 0.0),
    )
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert labels == ["steady window"]
    style.plt().close(fig)


def test_paper_section_only_for_paper_studies_or_with_paper(tmp_path, capsys):
    """A user's study at the paper's operating point gets no paper section unless --paper;
    a paper study gets it unless --no-paper; progress lines give each step's duration."""
    out = _run(tmp_path, "mine", capsys, d="[1.1, 1.5, 1.9]")
    plain, with_paper = tmp_path / "plain", tmp_path / "with"
    assert main.main(["report", str(out), "-o", str(plain), "--bootstrap", "100"]) == 0
    err = capsys.readouterr().err
    assert "claims on this dataset" not in (plain / "index.html").read_text()
    assert not (plain / "claims.csv").exists()
    steps = re.findall(r"gearsweep report: (\d)/4 .* \((\d+\.\d) s\)", err)
    assert [s[0] for s in steps] == ["1", "2", "3", "4"], err
    assert (
        main.main(["report", str(out), "-o", str(with_paper), "--paper", "--bootstrap", "100"]) == 0
    )
    assert "claim " in capsys.readouterr().out
    assert "claims on this dataset" in (with_paper / "index.html").read_text()
    assert (with_paper / "claims.csv").exists()
    assert main.main(["report", str(out), "--paper", "--no-paper"]) == 2
    assert "give one of them" in capsys.readouterr().err
    assert build.paper_wanted("paper_case1", None) and build.paper_wanted("readings_rms", None)
    assert not build.paper_wanted("paper_case1", False) and build.paper_wanted("mine", True)
    assert not build.paper_wanted("default", None)


def test_figures_drawn_in_processes_equal_those_drawn_here(tiny, tmp_path):
    """The report draws its figures in parallel processes where it has enough of them (the
    history and spectrum figures built there, the others pickled there): the same files,
    byte for byte, as drawn in this process."""
    from gearsweep.study.report import bifurcation, histories
    from gearsweep.study.report.render import Report, default_workers

    data = read.load(tiny[1])
    stems, files = {}, {}
    for workers in (1, 2):
        rep = Report(tmp_path / f"w{workers}", workers=workers)
        stems[workers] = histories.history_sections(rep, data)
        bifurcation.bifurcation_section(rep, data, None)
        rep.wait()
        rep.close()
        files[workers] = sorted(p.name for p in rep.files)
    assert stems[1] == stems[2] and len(stems[1]) == 2
    assert files[1] == files[2] and len(files[1]) == 5 * 2 + 1  # 5 figures (PNG, SVG), a CSV
    for name in files[1]:
        if name.endswith(".png"):
            assert (tmp_path / "w1" / name).read_bytes() == (tmp_path / "w2" / name).read_bytes()
    assert default_workers(5) == 1 and default_workers(60) >= 1


def test_report_built_with_drawing_processes_links_every_figure(tiny, tmp_path, monkeypatch):
    monkeypatch.setattr(build, "default_workers", lambda n_figures: 2)
    out = tmp_path / "r"
    summary = build.report(str(tiny[1]), out=str(out), n_boot=100)
    page = (out / "index.html").read_text()
    linked = set(re.findall(r'<img [^>]*src="([^"]+)"', page))
    assert linked == {p.name for p in out.glob("*.png")} and len(linked) >= 5
    assert summary["files"] == len([p for p in out.iterdir() if p.name != ".gearsweep-report"])
