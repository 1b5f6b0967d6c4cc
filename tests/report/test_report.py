"""The report on the paper's own Table 2: its tables appear with the paper's numbers."""

import re

import numpy as np
import pandas as pd
import pytest

from mesoloop import InputError
from mesoloop.report import write_report
from mesoloop.stats import analyse_table, read_index_table, write_analysis

from ..stats.paper_data import TABLE2

COLS = ["omega_3", "omega_4", "omega_5", "omega_6+", "A_3", "A_4", "A_5", "A_6+"]


def test_report_from_table2(tmp_path):
    df = pd.DataFrame(TABLE2[:, 1:] / 100, columns=COLS)
    df.insert(0, "axial_strain", TABLE2[:, 0] / 100)
    df.insert(0, "method", "image")
    df.to_csv(tmp_path / "indexes.csv", index=False)
    res = analyse_table(read_index_table(tmp_path / "indexes.csv"), n_components=3,
                        strain_scale=100.0)
    write_analysis(res, tmp_path / "stats", method="image")
    page = write_report(tmp_path).read_text()
    # Table 3's first eigenvalues and the cumulative share, as the paper prints them
    for value in ("6.122", "1.245", "0.622", "99.868"):
        assert value in page
    # Table 4: loadings under 0.4 are blank; omega_3 loads 0.994 on F1 only
    row = re.search(r"<tr><td>omega_3</td>(.*?)</tr>", page.split("Table 4")[1]).group(1)
    cells = re.findall(r"<td>(.*?)</td>", row)
    assert cells[0] == "0.994" and cells[1:] == ["", ""]
    # eq. 13
    assert "axial_strain = -0.5051 F1 -0.3105 F2 -0.1029 F3 +1" in page
    assert (tmp_path / "figures" / "fig18.png").is_file()


def test_empty_folder_is_refused(tmp_path):
    with pytest.raises(InputError, match="has none of history.csv"):
        write_report(tmp_path)
    assert not list(tmp_path.iterdir())


def test_history_only(tmp_path):
    e = np.linspace(0, 0.2, 201)
    pd.DataFrame({"axial_strain": e, "volumetric_strain": -0.01 * e + 0.2 * e**2,
                  "q": 4e4 * e / (0.01 + e), "stage": "biaxial", "sigma1": 2e4 + 4e4 * e,
                  "sigma3": 2e4 * (1 + 0.001 * np.sin(e * 50)),
                  "sigma1_bottom": 2e4 + 3e4 * e}).to_csv(tmp_path / "history.csv",
                                                          index=False)
    (tmp_path / "config.toml").write_text("[servo]\nconfining_stress = 20000.0\n")
    # a study's report needs the loops: without indexes.csv it is refused, not half drawn
    with pytest.raises(InputError, match="has no indexes.csv"):
        write_report(tmp_path)
    assert not (tmp_path / "report.html").exists()
    page = write_report(tmp_path, partial=True).read_text()
    assert "fig12.png" in page and "quasi_static.png" in page


def _history_with(tmp_path, column, values):
    e = np.linspace(0, 0.02, 5)
    frame = pd.DataFrame({"axial_strain": e, "volumetric_strain": 0.1 * e, "q": 4e5 * e,
                          "stage": "biaxial", "sigma1": 2e4 + 4e5 * e, "sigma3": 2e4,
                          "sigma1_bottom": 2e4 + 3e5 * e})
    frame[column] = values
    frame.to_csv(tmp_path / "history.csv", index=False)


def test_later_history_columns_may_be_nan_not_text(tmp_path):
    # a fabric with no contact is NaN: drawn as a gap, not refused
    _history_with(tmp_path, "fabric_anisotropy", [0.1, np.nan, 0.2, 0.3, 0.25])
    page = write_report(tmp_path, partial=True).read_text()
    assert "field.png" in page
    _history_with(tmp_path, "fabric_anisotropy", ["0.1", "abc", "0.2", "0.3", "0.25"])
    with pytest.raises(InputError, match="'fabric_anisotropy' has the non-numeric value") \
            as info:
        write_report(tmp_path, partial=True)
    assert "history.csv" in str(info.value)
