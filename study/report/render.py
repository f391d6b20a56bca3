"""The report's output directory and HTML: figures (PNG + SVG, the page links the PNG beside
it), CSV tables, and the page, rendered from the Jinja2 templates in ``templates/``."""

from __future__ import annotations

import math
import multiprocessing
import os
import pickle
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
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


#: Figures each drawing process must have at least to pay for its start (about 2 s of CPU).
FIGURES_PER_WORKER = 6


def default_workers(n_figures: int) -> int:
    """Drawing processes for a report of about ``n_figures`` figures: the usable cores, at
    most one per :data:`FIGURES_PER_WORKER` figures (1: draw in this process)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(cores or 1, n_figures // FIGURES_PER_WORKER))


def _warm() -> None:
    """A drawing process's start: matplotlib imported, on Agg."""
    style.plt()


def _save(figure: bytes | tuple, out: Path, stem: str, flag: str) -> list[Path]:
    """In a drawing process: the figure (a pickled one, or ``(build, args, kwargs)`` that
    builds it) saved as ``stem.png`` / ``stem.svg``; the paths."""
    if isinstance(figure, bytes):
        fig = pickle.loads(figure)
    else:
        build, args, kwargs = figure
        fig = build(*args, **kwargs)
    if flag:
        style.flag_title(fig, flag)
    return style.save(fig, out, stem)


def _by_name(build: Callable) -> bool:
    """Whether ``build`` can be sent to a drawing process (pickled by its name: a module-level
    function; a local one, e.g. a test's stand-in, is built in this process instead)."""
    try:
        pickle.dumps(build)
    except (pickle.PicklingError, AttributeError, TypeError):
        return False
    return True


class Report:
    """Collects figures, tables and sections for one output directory. With ``workers`` > 1
    the figures are saved (drawn) by that many spawned processes while the sections go on
    (Agg drawing is most of a report's time and is not thread-safe); :meth:`wait` collects
    them, :meth:`close` ends the processes."""

    def __init__(self, out: Path, *, flag: str = "", workers: int = 1):
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.sections: list[Section] = []
        self.files: list[Path] = []
        #: Put in front of every figure title and at the top of the page (incomplete data).
        self.flag = flag
        #: Called with a step name as each figure is saved (progress).
        self.on_figure = None
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None
        self._pending: list[Future] = []
        if workers > 1:  # start the processes now: they import while the sections compute
            context = multiprocessing.get_context("spawn")  # no fork of a process with threads
            self._pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_warm)
            self._pending += [self._pool.submit(_warm) for _ in range(workers)]

    def section(self, title: str) -> Section:
        s = Section(title)
        self.sections.append(s)
        return s

    def figure(self, fig, stem: str) -> Figure:
        """Save ``fig`` as ``stem.png`` / ``stem.svg`` (here, or pickled to a drawing
        process); the record the templates link."""
        if self._pool is not None:
            try:
                blob = pickle.dumps(fig)
            except (pickle.PicklingError, AttributeError, TypeError):
                blob = None  # e.g. a lambda tick formatter: drawn here
            if blob is not None:
                style.plt().close(fig)
                return self._submit(blob, stem)
        if self.flag:
            style.flag_title(fig, self.flag)
        paths = style.save(fig, self.out, stem)
        self._saved(paths)
        return Figure(stem, (paths[0].name, paths[1].name))

    def draw(self, stem: str, build: Callable, /, *args, **kwargs) -> Figure:
        """The figure ``build(*args, **kwargs)`` (a module-level function: it is sent to a
        drawing process by name) saved as by :meth:`figure`; built there too."""
        if self._pool is None or not _by_name(build):
            return self.figure(build(*args, **kwargs), stem)
        return self._submit((build, args, kwargs), stem)

    def _submit(self, figure: bytes | tuple, stem: str) -> Figure:
        job = self._pool.submit(_save, figure, self.out, stem, self.flag)
        job.add_done_callback(self._done)
        self._pending.append(job)
        return Figure(stem, (f"{stem}.png", f"{stem}.svg"))

    def _done(self, job: Future) -> None:
        if not job.cancelled() and job.exception() is None:
            self._saved(job.result())

    def _saved(self, paths: list[Path]) -> None:
        self.files.extend(paths)
        if self.on_figure is not None:
            self.on_figure(paths[0].stem)

    def wait(self) -> None:
        """Wait for the figures handed to drawing processes (their first error raised)."""
        pending, self._pending = self._pending, []
        for job in pending:
            job.result()

    def close(self) -> None:
        """End the drawing processes (figures not yet drawn are dropped)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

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
