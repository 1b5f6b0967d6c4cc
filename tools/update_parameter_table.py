"""Write the tables of every parameter into the docs from the parameter specs.

The DEM parameters sit in docs/dem.md between ``<!-- parameters: begin -->`` and
``<!-- parameters: end -->``, the analysis' in docs/pipeline.md between ``<!-- analysis
parameters: begin -->`` and ``<!-- analysis parameters: end -->``; ``tests/dem/test_config.py``
checks that they are current. Run from the repository root after changing a parameter:

    python tools/update_parameter_table.py
"""

from pathlib import Path

from mesoloop.config import parameter_table

DOCS = Path(__file__).resolve().parents[1] / "docs"
#: (file, marker name, which parameters)
TABLES = (("dem.md", "parameters", "dem"), ("pipeline.md", "analysis parameters", "analysis"))


def main():
    for name, marker, which in TABLES:
        doc = DOCS / name
        begin, end = f"<!-- {marker}: begin -->", f"<!-- {marker}: end -->"
        head, rest = doc.read_text().split(begin)
        _, tail = rest.split(end)
        doc.write_text(f"{head}{begin}\n{parameter_table(which)}{end}{tail}")


if __name__ == "__main__":
    main()
