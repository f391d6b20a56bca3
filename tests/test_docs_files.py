"""Every report file name that README.md and docs/report.md give for the default study is a
file that ``gearsweep report`` really writes for it: the default study's grid, shortened to 2
replicates and a few mesh periods, through the real report code (figures stubbed out, so only
the names are under test; test_report renders the real figures)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from gearsweep.study.cli import main
from gearsweep.study.figures import dynamics, style
from gearsweep.study.figures import maps as figures_maps
from gearsweep.study.figures import paper as figures_paper

ROOT = Path(__file__).resolve().parents[1]


def _short_default_study() -> str:
    text = (ROOT / "study/studies/default.toml").read_text()
    for old, new in (
        (r"^replicates = 32\b", "replicates = 2"),
        (r"^warmup_periods = 100\b", "warmup_periods = 2"),
        (r"^record_periods = 50\b", "record_periods = 8"),
        (r'^lyapunov = "on"', 'lyapunov = "off"'),
    ):
        text, n = re.subn(old, new, text, flags=re.M)
        assert n == 1, old
    return text


def _names_in_docs() -> set[str]:
    """File names of the default study's report in the README and docs/report.md."""
    readme = (ROOT / "README.md").read_text()
    names = set(re.findall(r"reports/default/([\w.+-]+\.(?:png|svg|csv|html))", readme))
    names |= set(re.findall(r"docs/figures/([\w.+-]+\.png)", readme))
    doc = (ROOT / "docs/report.md").read_text()
    table = doc[doc.index("For the default study") : doc.index("Names in general")]
    names |= set(re.findall(r"`([\w.+-]+\.(?:png|svg|csv|html))`", table))
    return names


@pytest.fixture
def stub_figures(monkeypatch):
    """Figure functions that return an empty figure (the names come from the report code)."""

    def empty(*args, **kwargs):
        return style.plt().figure(figsize=(1, 1))

    for module, names in (
        (
            figures_maps,
            ("probability_figure", "dominant_figure", "median_figure", "severity_figure"),
        ),
        (dynamics, ("bifurcation_figure", "history_figure", "spectrum_figure")),
        (figures_paper, ("claims_figure", "balance_figure")),
    ):
        for name in names:
            monkeypatch.setattr(module, name, empty)


def test_docs_name_the_files_the_default_study_writes(tmp_path, monkeypatch, stub_figures):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "default.toml").write_text(_short_default_study())
    assert main.main(["-q", "run", "default.toml", "--output", "data/default"]) == 0
    # --paper: the table names the claims files too (the default study is no paper study)
    assert main.main(["-q", "report", "data/default", "--bootstrap", "100", "--paper"]) == 0
    written = {p.name for p in (tmp_path / "reports/default").iterdir()}
    named = _names_in_docs()
    assert len(named) >= 20, named  # the parsing found the table
    assert named <= written, sorted(named - written)
    for name in re.findall(r"docs/figures/([\w.+-]+\.png)", (ROOT / "README.md").read_text()):
        assert (ROOT / "docs/figures" / name).exists(), name
