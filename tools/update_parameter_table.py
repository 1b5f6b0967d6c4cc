"""Write the table of every DEM parameter into docs/dem.md from the parameter specs.

The table sits between the markers ``<!-- parameters: begin -->`` and
``<!-- parameters: end -->``; ``tests/dem/test_config.py`` checks that it is current. Run
from the repository root after changing a parameter:

    python tools/update_parameter_table.py
"""

from pathlib import Path

from mesoloop.config import parameter_table

BEGIN, END = "<!-- parameters: begin -->", "<!-- parameters: end -->"
DOC = Path(__file__).resolve().parents[1] / "docs" / "dem.md"


def main():
    text = DOC.read_text()
    head, rest = text.split(BEGIN)
    _, tail = rest.split(END)
    DOC.write_text(f"{head}{BEGIN}\n{parameter_table()}{END}{tail}")


if __name__ == "__main__":
    main()
