"""`gearsweep examples` (the bundled study files: list, copy), `gearsweep init` (a starter
study) and the optional shell completion."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from gearsweep.study.cli import main
from gearsweep.study.config import examples
from gearsweep.study.config.studyfile import load

ROOT = Path(__file__).resolve().parents[1]
ON_DISK = sorted(ROOT.glob("study/studies/*.toml"))


def test_examples_lists_every_bundled_file_with_a_description(monkeypatch, tmp_path, capsys):
    monkeypatch.chdir(tmp_path)
    assert main.main(["examples", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in rows] == [p.stem for p in ON_DISK]
    assert {r["kind"] for r in rows} == {"study"}  # a continuation is a study too
    assert all(r["description"] and "\n" not in r["description"] for r in rows)
    default = next(r for r in rows if r["name"] == "default")
    assert (
        default["description"]
        == tomllib.loads((ROOT / "study/studies/default.toml").read_text())["description"]
    )
    assert main.main(["examples"]) == 0
    text = capsys.readouterr().out
    assert all(p.stem in text for p in ON_DISK) and "gearsweep examples NAME" in text
    assert not any(tmp_path.iterdir())  # listing writes nothing
    # the wheel ships them: package data of gearsweep.study
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    shipped = set(data["package-data"]["gearsweep.study"])
    assert "studies/*.toml" in shipped


def test_description_falls_back_to_the_first_sentence_of_the_comment():
    text = "# Sweep of D = 1.1 ... 1.9 at 150 N: more words. Second sentence.\nname = 'x'\n"
    assert examples.describe(text) == "Sweep of D = 1.1 ... 1.9 at 150 N"
    assert examples.describe("name = 'x'\n") == ""
    assert examples.describe('# c.\ndescription = "own line"\n') == "own line"


def test_examples_copies_one_and_never_overwrites(monkeypatch, tmp_path, capsys):
    monkeypatch.chdir(tmp_path)
    source = ROOT / "study/studies/paper_case1.toml"
    assert main.main(["examples", "paper_case1"]) == 0
    assert (tmp_path / "paper_case1.toml").read_bytes() == source.read_bytes()
    assert "gearsweep run paper_case1.toml" in capsys.readouterr().out
    (tmp_path / "paper_case1.toml").write_text("# mine\n")
    assert main.main(["examples", "paper_case1.toml"]) == 2
    err = capsys.readouterr().err
    assert "already exists" in err and "not overwritten" in err and len(err.splitlines()) == 1
    assert (tmp_path / "paper_case1.toml").read_text() == "# mine\n"
    assert main.main(["examples", "continuation_speed", "-o", "a/b"]) == 0  # the folder is made
    assert (tmp_path / "a/b/continuation_speed.toml").read_bytes() == (
        ROOT / "study/studies/continuation_speed.toml"
    ).read_bytes()
    assert "gearsweep run a/b/continuation_speed.toml" in capsys.readouterr().out
    assert main.main(["examples", "defualt"]) == 2
    assert "did you mean 'default'?" in capsys.readouterr().err
    (tmp_path / "f").write_text("")
    assert main.main(["examples", "default", "-o", "f"]) == 2
    assert "is not a folder" in capsys.readouterr().err


def test_init_writes_a_starter_that_passes_the_dry_run(monkeypatch, tmp_path, capsys):
    monkeypatch.chdir(tmp_path)
    assert main.main(["init", "mine"]) == 0
    assert "mine.toml" in capsys.readouterr().out
    study = load(tmp_path / "mine.toml")
    assert study.name == "mine" and study.n_instances == 32
    assert main.main(["run", "mine.toml", "--dry-run"]) == 0
    assert "32 instances" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.toml"]  # dry run: no data/
    before = (tmp_path / "mine.toml").read_text()
    assert main.main(["init", "mine"]) == 2
    assert "already exists" in capsys.readouterr().err
    assert (tmp_path / "mine.toml").read_text() == before
    assert main.main(["init"]) == 0 and (tmp_path / "mystudy.toml").is_file()
    assert main.main(["init", "bad name"]) == 2
    assert "'bad name' is not a valid study name" in capsys.readouterr().err


def test_shell_completion_with_argcomplete(tmp_path):
    pytest.importorskip("argcomplete")
    assert "# PYTHON_ARGCOMPLETE_OK" in Path(main.__file__).read_text()[:1024]
    answer = tmp_path / "completions"
    line = "gearsweep exa"
    env = os.environ | {
        "_ARGCOMPLETE": "1",
        "COMP_LINE": line,
        "COMP_POINT": str(len(line)),
        "_ARGCOMPLETE_STDOUT_FILENAME": str(answer),
    }
    subprocess.run(
        [sys.executable, "-m", "gearsweep.study.cli"], env=env, timeout=60, capture_output=True
    )
    assert answer.read_text().split() == ["examples"]
