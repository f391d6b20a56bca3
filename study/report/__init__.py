"""``gearsweep report DATASET``: stability maps, bifurcation diagram, time histories, spectra
and (with the three paper-case datasets) the paper-claim verdicts, as PNG/SVG figures, CSV
tables and one self-contained HTML page in ``reports/<name>/``. See ``docs/report.md``.

Modules: ``data`` (reading datasets, finding the paper datasets), ``stability`` (maps),
``bifurcation``, ``histories``, ``claims`` (the paper claims' statistics), ``paper_section``
(the paper reproduction), ``render`` (figures, CSV files, the Jinja2 templates in
``templates/``), ``build`` (the report and the subcommand).
"""

from gearsweep.study.report.build import main, report
from gearsweep.study.report.data import Data, load

__all__ = ["Data", "load", "main", "report"]
