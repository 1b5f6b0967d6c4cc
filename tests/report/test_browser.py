"""The demo report in a real browser: every image decodes, the console stays clean, every
table downloads as CSV, and the page prints to PDF."""

import os
import shutil
from pathlib import Path

import pytest

from mesoloop import rundir

from .browser import Browser, assert_whole_page, downloads, embedded_images, find_chromium

#: Where the screenshot and the PDF are also copied, when set (e.g. to refresh docs/).
KEEP = os.environ.get("MESOLOOP_BROWSER_OUT")


@pytest.fixture(scope="module")
def browser():
    if find_chromium() is None:
        pytest.skip("no Chromium on this machine (.ci/run installs Debian's chromium)")
    with Browser(width=1280, height=1000) as b:
        yield b


def test_report_in_chromium(small_run, browser, tmp_path):
    page = small_run / rundir.REPORT
    browser.open(page.resolve().as_uri())
    names = embedded_images(browser)
    # Figure 11 for the first, the peak and the last snapshot, the image check, the field's
    # curves, and the paper's figures
    assert sum(n.startswith("fig11_") for n in names) >= 2
    for name in ("fig12", "fig13", "fig14", "fig15", "fig16", "fig18", "field",
                 "quasi_static"):
        assert name in names, names
    assert any(n.startswith("image_") for n in names)
    # every table has its CSV, and each one downloads from the page itself
    csvs = downloads(browser)
    tables = browser.evaluate("document.querySelectorAll('table').length")
    assert len(csvs) == tables and tables >= 10
    for name, head, lines in csvs:
        assert name.endswith(".csv") and "," in head and lines >= 2, name
    assert "table2_indexes.csv" in [c[0] for c in csvs]
    # nothing outside the page is asked for: it is the whole report
    assert_whole_page(browser)
    shot = browser.screenshot(tmp_path / "report.png")
    assert shot.stat().st_size > 50_000
    with open(shot, "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    pdf = browser.print_pdf(tmp_path / "report.pdf")
    data = Path(pdf).read_bytes()
    assert data.startswith(b"%PDF") and data.count(b"/Type /Page") >= 3
    if KEEP:
        for p in (shot, pdf):
            shutil.copy(p, Path(KEEP) / Path(p).name)
