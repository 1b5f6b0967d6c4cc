"""The report: one self-contained HTML page with the paper's figures and tables for a run.

It reads the result files of the other stages (``config.toml``, ``history.csv``, the
snapshots with their loop tables and images, ``indexes.csv``, ``stats/*.json``) and redoes
none of their work: :mod:`.summary` picks and words what those files hold, :mod:`.figures`
draws them, :mod:`.html` lays the page out with its figures and CSV tables embedded.
"""

from .html import write_report

__all__ = ["write_report"]
