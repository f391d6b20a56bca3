"""Faults, round two (issue 26; the table is in docs/study.md, "Faults and what happens").

Each case is built from the adversarial round's report: a user's folder given as ``report -o``
or ``run -o`` (never deleted), hand-edited dataset records (detected), exact integer keys,
duplicate grid values spelled differently, FIFOs where files belong (refused, never opened),
and inputs that used to end in a traceback. ``FAULTS`` lists the classes and the test of each.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from test_study_common import error_lines, gearsweep, write_study

from gearsweep.errors import InputError
from gearsweep.study.cli import main
from gearsweep.study.config import continuation, studyfile

#: fault class -> [(fault, test that injects it)]
FAULTS: dict[str, list[tuple[str, str]]] = {
    "1 data loss": [
        (
            "report -o onto a user's folder of .html/.png/.csv files",
            "test_report_replaces_only_reports",
        ),
        (
            "run -o onto a folder holding instances/thesis_data.csv, with and without --overwrite",
            "test_overwrite_deletes_only_the_datasets_own_files",
        ),
        ("continuation name '../../victim', '/abs', 'tiny\\n'", "test_names_are_checked_whole"),
    ],
}


def test_every_listed_fault_has_its_test():
    names = {t for cases in FAULTS.values() for _, t in cases}
    assert all(callable(globals().get(n)) for n in names), sorted(names - set(globals()))


def _one_line(stderr: str) -> str:
    """The single error line; fails on a traceback or several lines."""
    assert "Traceback" not in stderr, stderr
    errors = [ln for ln in error_lines(stderr) if ln.startswith("gearsweep: error:")]
    assert len(errors) == 1, stderr
    return errors[0]


def _main(capsys, *args: str) -> tuple[int, str, str]:
    code = main.main(list(args))
    got = capsys.readouterr()
    return code, got.out, got.err


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny study (16 instances, 6 parts) run once; tests copy its dataset."""
    tmp = tmp_path_factory.mktemp("faults2")
    study = write_study(tmp)
    out = tmp / "tiny"
    proc = gearsweep("run", str(study), "--output", str(out))
    assert proc.returncode == 0, proc.stderr
    return study, out


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".locks", ".tmp"))
    return dst


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


# --- 1 data loss -------------------------------------------------------------------------------


def test_report_replaces_only_reports(tiny, tmp_path, capsys):
    _, src = tiny
    user = tmp_path / "site"
    user.mkdir()
    for name in ("index.html", "talk.html", "fig.png", "fig.svg", "data.csv", "meta.json"):
        (user / name).write_text(f"my {name}")
    before = _snapshot(user)
    code, _, err = _main(capsys, "report", str(src), "-o", str(user))
    assert code == 2 and "not a gearsweep report" in _one_line(err)
    assert _snapshot(user) == before and not list(tmp_path.glob(".site.building-*"))
    report = tmp_path / "r"
    code, _, err = _main(capsys, "report", str(src), "-o", str(report))
    assert code == 0, err
    assert (report / ".gearsweep-report").is_file()
    (report / "mine.txt").write_text("a report folder is the report's: replaced whole")
    code, _, err = _main(capsys, "report", str(src), "-o", str(report))
    assert code == 0 and not (report / "mine.txt").exists() and (report / "index.html").is_file()


def test_overwrite_deletes_only_the_datasets_own_files(tiny, tmp_path, capsys):
    study, src = tiny
    results = tmp_path / "results"
    (results / "instances").mkdir(parents=True)
    (results / "instances" / "thesis_data.csv").write_text("a,b\n1,2\n")
    for extra in ([], ["--overwrite"]):
        code, _, err = _main(capsys, "run", str(study), "--output", str(results), *extra)
        line = _one_line(err)
        assert code == 2 and "not a gearsweep dataset" in line and "--output" in line
        assert (results / "instances" / "thesis_data.csv").read_text() == "a,b\n1,2\n"
    # a real dataset with a user's files beside its own: --overwrite deletes only its own
    root = _copy(src, tmp_path / "d")
    (root / "_study.json").unlink()
    (root / "instances" / "thesis_data.csv").write_text("mine")
    (root / "_histories" / "notes.txt").write_text("mine too")
    code, _, err = _main(capsys, "run", str(study), "--output", str(root))
    assert code == 2 and "no _study.json (damaged)" in _one_line(err)
    code, out, err = _main(capsys, "run", str(study), "--output", str(root), "--overwrite")
    assert code == 0 and "complete, 6 of 6 parts" in out, err
    assert "left 2 entries that are not its own" in err and "thesis_data.csv" in err
    kept = sorted(p.name for p in (root / ".stray").rglob("*") if p.is_file())
    assert kept == ["notes.txt.stray", "thesis_data.csv.stray"]
    moved = next((root / ".stray").rglob("thesis_data.csv.stray"))
    assert moved.read_text() == "mine"


NAMED = """\
name = {name}
replicates = 1

[model]
n_max = 6

[integration]
warmup_periods = 1
record_periods = 1

[continuation]
axis = "speed_rph"
values = [12000, 18000]
"""


@pytest.mark.parametrize("name", ['"../../../victim"', '"/tmp/victim"', '"tiny\\n"', '"a/b"'])
def test_names_are_checked_whole(tmp_path, name):
    path = tmp_path / "c.toml"
    path.write_text(NAMED.format(name=name))
    with pytest.raises(InputError) as info:
        continuation.load(path)
    assert "is not a valid study name" in str(info.value)
    body = NAMED.format(name=name).split("[continuation]")[0]
    with pytest.raises(InputError) as info:
        studyfile.loads(body)
    assert "is not a valid study name" in str(info.value)
    assert json.dumps(str(info.value))  # one line, JSON-safe
