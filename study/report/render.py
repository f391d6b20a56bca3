"""The report's output directory and HTML: figures (PNG + SVG, the page links the PNG beside
it), CSV tables, and the page, rendered from the Jinja2 templates in ``templates/``."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np
import pandas as pd
from markupsafe import Markup

from gearsweep.study.dataset.layout import write_csv
from gearsweep.study.figures import style


@cache
def _env():
    import jinja2

    return jinja2.Environment(
        loader=jinja2.PackageLoader("gearsweep.study.report", "templates"),
        autoescape=True,
        trim_blocks=True,
        lstrip_blocks=True,
        undefined=jinja2.StrictUndefined,
    )


def render(template: str, **context) -> Markup:
    """A template of ``templates/`` rendered with ``context``."""
    return Markup(_env().get_template(template).render(**context).strip())


@dataclass
class Figure:
    """A saved figure: its stem and its two files (PNG, SVG) beside the page."""

    stem: str
    files: tuple[str, str]


@dataclass
class Table:
    """A table as the page shows it: header and formatted cells (css class, text)."""

    head: list[str]
    rows: list[list[tuple[str, str]]]
    classes: str = ""


def table(frame: pd.DataFrame, *, digits: int = 4, classes: str = "") -> Table:
    """Floats to ``digits`` significant digits (non-finite: an en dash); verdicts coloured."""

    def fmt(v) -> str:
        if isinstance(v, (float, np.floating)):
            return "–" if not math.isfinite(v) else f"{v:.{digits}g}"
        return str(v)

    rows = []
    for row in frame.itertuples(index=False):
        cells = []
        for c, v in zip(frame.columns, row, strict=True):
            cls = f"v-{str(v).replace(' ', '-')}" if c == "verdict" else ""
            cells.append((cls, fmt(v)))
        rows.append(cells)
    return Table([str(c) for c in frame.columns], rows, classes)


@dataclass
class Section:
    title: str
    html: list[Markup] = field(default_factory=list)


class Report:
    """Collects figures, tables and sections for one output directory."""

    def __init__(self, out: Path, *, flag: str = ""):
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.sections: list[Section] = []
        self.files: list[Path] = []
        #: Put in front of every figure title and at the top of the page (incomplete data).
        self.flag = flag
        #: Called with a step name as each figure is saved (progress).
        self.on_figure = None

    def section(self, title: str) -> Section:
        s = Section(title)
        self.sections.append(s)
        return s

    def figure(self, fig, stem: str) -> Figure:
        """Save ``fig`` as ``stem.png`` / ``stem.svg``; the record the templates link."""
        if self.flag:
            style.flag_title(fig, self.flag)
        if self.on_figure is not None:
            self.on_figure(stem)
        paths = style.save(fig, self.out, stem)
        self.files.extend(paths)
        return Figure(stem, (paths[0].name, paths[1].name))

    def csv(self, frame: pd.DataFrame, stem: str) -> str:
        """Write ``stem.csv``; its file name (for a link)."""
        path = self.out / f"{stem}.csv"
        write_csv(frame, path)
        self.files.append(path)
        return path.name

    def add(self, sec: Section, template: str, **context) -> None:
        """Append a rendered template to a section."""
        sec.html.append(render(template, **context))

    def page(self, title: str, header: Markup) -> str:
        return render(
            "page.html", title=title, header=header, sections=self.sections, flag=self.flag
        )
