"""A study for a notebook or script: :class:`Study` wraps a validated study file (or a dict of
its tables) with its plan and cost, a run into a dataset folder, and the folder's status; the
same library as ``gearsweep run`` and ``gearsweep status``
(:func:`gearsweep.study.run.local.run_study`, :func:`gearsweep.study.dataset.status.status`).

Example::

    from gearsweep import Study, maps

    study = Study.from_file("study/studies/default.toml")
    study.plan()                      # instances, instance-steps, parts (nothing written)
    path = study.run(output="data/default", progress=True)
    maps(path, axes=["D", "load"])    # per-cell k, n, p and Wilson interval
"""

from __future__ import annotations

import io
import json
import sys
import time
from pathlib import Path

from gearsweep.errors import StudyError
from gearsweep.study.config import studyfile
from gearsweep.study.dataset.status import status as dataset_status
from gearsweep.study.run.context import RunOptions
from gearsweep.study.run.local import check_environment, prepare, run_study
from gearsweep.study.run.plan import load_study, summary


class Study:
    """A validated study (``Study(tables)`` from a dict of the study file's tables, or
    :meth:`from_file`); errors are :class:`gearsweep.StudyError` naming key, value and the
    allowed range, as for ``gearsweep run``."""

    def __init__(self, tables: dict, *, source: str = "<dict>"):
        self.study = studyfile.from_data(dict(tables), source)

    @classmethod
    def from_file(cls, path: str | Path, *, sets: dict[str, str] | None = None) -> Study:
        """The study file ``path``, with ``sets`` overriding it like ``--set KEY=VALUE``
        (:func:`gearsweep.study.run.plan.with_sets`)."""
        self = cls.__new__(cls)
        self.study = load_study(path, sets)
        return self

    @property
    def name(self) -> str:
        return self.study.name

    def default_output(self) -> Path:
        """Where :meth:`run` writes by default: ``data/<name>``."""
        return Path("data") / self.study.name

    def plan(self, output: str | Path | None = None) -> dict:
        """The cost of running the study into ``output`` (default ``data/<name>``), nothing
        written: ``instances``, ``cells``, ``replicates_min`` / ``replicates_max``,
        ``instance_steps``, ``parts``, ``part_size`` and of those the ``todo_*`` still to
        compute there (a dataset holding fewer replicates of this study: only the new ones)."""
        root = Path(output) if output is not None else self.default_output()
        plan, mode = prepare(self.study, root)
        return summary(plan, root if mode in ("resume", "grow") else None)

    def run(
        self,
        output: str | Path | None = None,
        *,
        progress: bool = False,
        device: str = "cpu",
        threads: int | None = None,
        overwrite: bool = False,
    ) -> Path:
        """Run (or resume, or grow) the study into ``output`` (default ``data/<name>``) and
        return that folder; ``progress`` prints the run's progress and summary on stderr
        (else they are kept quiet). A run that does not complete raises
        :class:`gearsweep.StudyError` with its messages."""
        root = Path(output) if output is not None else self.default_output()
        options = RunOptions(output=str(root), device=device, overwrite=overwrite, threads=threads)
        t0 = time.perf_counter()
        check_environment()
        out = sys.stderr if progress else io.StringIO()
        code = run_study(self.study, options, out, out, started=t0)
        if code != 0:
            said = "" if progress else f": {out.getvalue().strip()}"
            raise StudyError(f"study '{self.name}' into {root}: exit code {code}{said}")
        return root

    def status(self, output: str | Path | None = None, *, verify: bool = False) -> dict:
        """How far the dataset in ``output`` is (``gearsweep status --json``): instances and
        parts done, missing, broken, runs holding a lock, ``complete``; ``verify`` reads every
        part (else only the footers)."""
        root = Path(output) if output is not None else self.default_output()
        buf = io.StringIO()
        dataset_status(str(root), verify=verify, as_json=True, out=buf)
        return json.loads(buf.getvalue())
