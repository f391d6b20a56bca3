"""``gearsweep report`` never overwrites the wrong thing: the default folder follows the dataset
folder, a build replaces the old report whole (no stale files), an incomplete dataset is
refused unless ``--allow-incomplete`` and then flagged on stderr, in every figure title and at
the top of the page; the map axes keep the study's grid order; titles fit their figures;
``--facets`` chooses the combinations; ``gearsweep plot`` draws one instance."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import pytest
from test_report import TINY
from test_study_common import error_lines

from gearsweep.study.cli import main
from gearsweep.study.figures import maps as figures_maps
from gearsweep.study.figures import style
from gearsweep.study.report import output

#: The tiny study of test_report in 4 parts of 4 instances (so one can be taken away).
STUDY = (
    TINY.format(name="tiny", load=150.0, speed="12000", d="[1.3, 1.7]")
    .replace("speed_rph = 12000\n", "")
    .replace("D = [1.3, 1.7]\n", "D = [1.3, 1.7]\nspeed_rph = [12000, 18000]\n")
    .replace("[integration]\n", "[integration]\npart_size = 4\n")
)


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    """(work dir, complete dataset data/full, incomplete copy data/partial)."""
    tmp = tmp_path_factory.mktemp("safety")
    (tmp / "tiny.toml").write_text(STUDY)
    full = tmp / "data" / "full"
    assert main.main(["-q", "run", str(tmp / "tiny.toml"), "--output", str(full)]) == 0
    partial = tmp / "data" / "partial"
    shutil.copytree(full, partial)
    last = sorted((partial / "instances").glob("part-*.parquet"))[-1]
    last.unlink()
    return tmp, full, partial


@pytest.fixture
def in_dir(datasets, monkeypatch):
    tmp = datasets[0]
    monkeypatch.chdir(tmp)
    return tmp


@pytest.fixture
def titles(monkeypatch):
    """Every saved figure's title, and whether it fits inside the figure."""
    seen: list[tuple[str, str, bool]] = []
    save = style.save

    def spy(fig, out_dir, stem):
        fig.canvas.draw()
        st = fig._suptitle
        box = st.get_window_extent() if st is not None else None
        width, height = fig.canvas.get_width_height()
        fits = box is None or (box.x0 >= -1 and box.x1 <= width + 1 and box.y1 <= height + 1)
        seen.append((stem, st.get_text() if st is not None else "", fits))
        return save(fig, out_dir, stem)

    monkeypatch.setattr(style, "save", spy)
    return seen


def _report(*args: str) -> int:
    return main.main(["report", *args, "--bootstrap", "100"])


def test_incomplete_dataset_is_refused_then_flagged(in_dir, datasets, capsys, titles):
    _, _, partial = datasets
    assert _report("data/partial") == 2
    lines = error_lines(capsys.readouterr().err)
    assert len(lines) == 1 and "is incomplete: 12 of 16 instances" in lines[0], lines
    assert "--allow-incomplete" in lines[0] and not Path("reports/partial").exists()
    assert _report("data/partial", "--allow-incomplete") == 0
    err = capsys.readouterr().err
    assert "warning: INCOMPLETE DATASET: 12 of 16 instances" in err
    page = Path("reports/partial/index.html").read_text()
    assert page.index("INCOMPLETE DATASET: 12 of 16") < page.index("<h1>")
    assert titles and all(t.startswith("INCOMPLETE DATASET: 12 of 16") for _, t, _ in titles)
    # the axes follow the study's grid order, whatever rows are missing
    assert Path("reports/partial/map_irregular_D_speed_rph.png").exists()
    assert not list(Path("reports/partial").glob("*speed_rph_D*"))


def test_default_folder_follows_the_dataset_and_a_build_replaces_it_whole(
    in_dir, datasets, capsys, titles
):
    target = Path("reports/full")
    target.mkdir(parents=True, exist_ok=True)
    (target / output.MARKER).write_text("{}")
    (target / "map_irregular_speed_rph_D.png").write_bytes(b"stale")  # an older build's file
    assert _report("data/full") == 0
    out = capsys.readouterr().out
    assert "reports/full/index.html" in out
    assert not (target / "map_irregular_speed_rph_D.png").exists()
    assert (target / output.MARKER).exists() and (target / "index.html").exists()
    assert "INCOMPLETE" not in (target / "index.html").read_text()
    assert not [p for p in Path("reports").iterdir() if p.name.startswith(".")]  # no leftovers
    assert all(fits for _, _, fits in titles), [s for s, _, f in titles if not f]


def test_a_folder_that_is_not_a_report_is_never_replaced(in_dir, capsys):
    keep = Path("precious")
    keep.mkdir(exist_ok=True)
    (keep / "notes.txt").write_text("mine")
    assert _report("data/full", "--output", str(keep)) == 2
    lines = error_lines(capsys.readouterr().err)
    assert len(lines) == 1 and "is not a gearsweep report" in lines[0], lines
    assert (keep / "notes.txt").read_text() == "mine" and len(os.listdir(keep)) == 1


def test_facets_choose_the_combinations(in_dir, capsys):
    assert _report("data/full", "-o", "reports/facets", "--facets", "speed_rph=18000") == 0
    names = {p.name for p in Path("reports/facets").iterdir()}
    assert "history_speed_rph-18000.png" in names
    assert "history_speed_rph-12000.png" not in names
    capsys.readouterr()
    assert _report("data/full", "-o", "reports/f2", "--facets", "speed_rph=99") == 2
    lines = error_lines(capsys.readouterr().err)
    assert len(lines) == 1 and "--facets speed_rph=99: not a value of speed_rph" in lines[0]
    assert "allowed 12000" in lines[0]


def test_plot_one_kept_instance_and_a_fresh_simulation(in_dir, capsys):
    # replicate 0 of the 4 cells keeps histories: ids 0..3 (instance = replicate * n_cells + cell)
    assert main.main(["plot", "data/full", "--instance", "3"]) == 0
    png = Path(capsys.readouterr().out.strip())
    assert png.name == "plot_full_instance-3.png" and png.stat().st_size > 10_000
    assert main.main(["plot", "data/full", "--instance", "5"]) == 2
    lines = error_lines(capsys.readouterr().err)
    assert len(lines) == 1 and "keeps no history of it: allowed 0, 1, 2, 3" in lines[0]
    args = ["plot", "--set", "record_periods=12", "--set", "load=150", "-o", "sim.png"]
    assert main.main(args) == 0
    assert Path("sim.png").stat().st_size > 10_000 and Path("sim.svg").exists()


def test_dominant_regime_map_has_its_legend_outside_the_panels(datasets):
    from gearsweep.study.analysis import maps
    from gearsweep.study.dataset.read import load

    data = load(datasets[1])
    spec = maps.map_spec(
        data.frame, ["D"], grid_axes=data.grid_axes, drawn_axes=[], units=data.units
    )
    labels = maps.regime_labels(data.frame)
    table = maps.probability_map(data.frame, spec, labels)
    fig = figures_maps.dominant_figure(table, spec, labels, units=data.units, title="t " * 200)
    fig.canvas.draw()
    (legend,) = [a.get_legend() for a in fig.axes if a.get_legend() is not None]  # top right
    box = legend.get_window_extent()
    panels = [a for a in fig.axes if a.get_visible()]
    assert len(panels) == spec.n_facets == 2
    assert all(not box.overlaps(a.get_window_extent()) for a in panels)
    assert {t.get_text() for t in legend.get_texts()} <= set(labels)
    box = fig._suptitle.get_window_extent()
    assert box.x0 >= 0 and box.x1 <= fig.canvas.get_width_height()[0]
    assert re.search(r"\n", fig._suptitle.get_text())  # wrapped, not clipped
    style.plt().close(fig)


#: Run in the page once it has loaded: broken images and anything wider than the window.
_CHECK = """<script>
window.addEventListener('load', () => {
  const w = document.documentElement.clientWidth;
  const broken = [...document.images].filter(i => !i.complete || i.naturalWidth === 0)
    .map(i => i.alt);
  const wide = [...document.body.querySelectorAll('*')]
    .filter(e => e.getBoundingClientRect().right > w + 1).map(e => e.tagName + ' ' + e.className);
  const out = {images: document.images.length, broken, wide,
               scroll: document.documentElement.scrollWidth, width: w};
  document.body.setAttribute('data-check', JSON.stringify(out));
});
</script>"""


def _browser() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(_browser() is None, reason="no headless chromium (apt-get install chromium)")
def test_report_page_in_a_headless_browser(in_dir, capsys):
    import html
    import json
    import subprocess

    dest = Path("reports/browser")
    assert _report("data/partial", "--allow-incomplete", "-o", str(dest)) == 0
    page = (dest / "index.html").read_text()
    probe = dest / "probe.html"
    probe.write_text(page.replace("</body>", _CHECK + "</body>"))
    out = subprocess.run(
        [
            _browser(),
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--window-size=1200,2000",
            "--virtual-time-budget=5000",
            "--dump-dom",
            probe.resolve().as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    found = re.search(r'data-check="([^"]*)"', out.stdout)
    assert found, out.stderr[-2000:]
    check = json.loads(html.unescape(found.group(1)))
    assert check["images"] >= 8 and check["broken"] == [], check
    assert check["wide"] == [] and check["scroll"] <= check["width"], check
