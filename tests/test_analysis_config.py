"""The analysis' parameters: one declaration, read from [analysis], set with --set, recorded
in the run's config.toml."""

import json
import tomllib

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from mesoloop import InputError, rundir
from mesoloop.cli import main
from mesoloop.config import (AnalysisConfig, load_analysis, load_config, parse_set, preset,
                             read_analysis, resolve_analysis, resolve_config, save_analysis,
                             save_config, to_toml)
from mesoloop.network.examples import example_network


def _run_folder(path, n=2):
    """A run directory of ``n`` hand-made snapshots of the example packing."""
    net = example_network()
    (path / "snapshots").mkdir(parents=True)
    keep = np.arange(net.n_contacts)
    for k in range(n):
        sel = keep[: net.n_contacts - 60 * k]
        np.savez(path / "snapshots" / f"{k:05d}.npz", position=net.positions,
                 radius=net.radii, contacts=net.contacts[sel],
                 normal_force=net.normal_force[sel], shear_force=net.shear_force[sel],
                 walls=np.zeros(4), axial_strain=0.001 * k, volumetric_strain=0.0,
                 q=100.0 * k)
    return path


def _size(path):
    with Image.open(path) as im:
        return im.size


def _cli(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_analyse_set_px_per_diameter_changes_the_images_and_is_recorded(tmp_path):
    run = _run_folder(tmp_path / "run")
    res = _cli("analyse", run, "--no-progress", "-j", 1)
    assert res.exit_code == 0, res.output
    recorded = tomllib.loads((run / rundir.CONFIG).read_text())["analysis"]
    assert recorded["px_per_diameter"] == 20.0 and recorded["measures"] == ["loops", "chains", "transitions"]
    shape20 = _size(run / "images" / "00000.png")
    rows20 = (run / "loops" / "00000_image.csv").read_text()

    res = _cli("analyse", run, "--set", "analysis.px_per_diameter=16", "--no-progress",
               "-j", 1)
    assert res.exit_code == 0, res.output
    shape16 = _size(run / "images" / "00000.png")
    # the same network at 16 instead of 20 px per diameter, with the same 10 px margins
    for a, b in zip(shape20, shape16):
        assert (b - 20) == pytest.approx((a - 20) * 16 / 20, abs=2)
    assert (run / "loops" / "00000_image.csv").read_text() != rows20
    assert read_analysis(run).px_per_diameter == 16.0
    text = (run / rundir.CONFIG).read_text()
    assert text.count("[analysis]") == 1 and "px_per_diameter = 16.0" in text
    meta = json.loads((run / rundir.INDEXES_META).read_text())
    assert meta["parameters"]["px_per_diameter"] == 16.0

    # a later analyse goes on with the run's own parameters: nothing to redo
    before = (run / "images" / "00000.png").stat().st_mtime_ns
    res = _cli("analyse", run, "--no-progress", "-j", 1)
    assert res.exit_code == 0, res.output
    assert read_analysis(run).px_per_diameter == 16.0
    assert (run / "images" / "00000.png").stat().st_mtime_ns == before


@pytest.mark.parametrize("args, words", [
    (["--px-per-diameter", "-1"], ["--px-per-diameter:", "must be positive"]),
    (["--px-per-diameter", "16", "--set", "analysis.px_per_diameter=12"],
     ["--px-per-diameter:", "also given with --set"]),
    (["--set", "analysis.n_components=4"], ["stats stage", "report"]),
    (["--set", "contact.friction=0.3"], ["simulation parameter"]),
    (["--set", "analysis.pixels=3"], ["unknown key 'pixels'"]),
    (["--set", "analysis.measures=loops,loops"], ["distinct names"]),
    (["--set", "analysis.min_area=2.5"], ["must be an integer"]),
])
def test_analyse_refuses_bad_analysis_parameters_before_any_work(tmp_path, args, words):
    run = _run_folder(tmp_path / "run", n=1)
    res = _cli("analyse", run, *args)
    assert res.exit_code == 2, res.output
    for word in words:
        assert word in res.output
    assert not (run / rundir.CONFIG).exists() and not (run / rundir.IMAGES_DIR).exists()


def test_report_and_simulate_take_only_their_parameters(tmp_path):
    run = _run_folder(tmp_path / "run", n=1)
    res = _cli("report", run, "--set", "analysis.px_per_diameter=16")
    assert res.exit_code == 2 and "analyse stage" in res.output
    res = _cli("report", run, "--no-stats", "--components", "2")
    assert res.exit_code == 2 and "--no-stats" in res.output
    res = _cli("simulate", "--preset", "demo", "--set", "analysis.line_width=3", "-o",
               tmp_path / "sim")
    assert res.exit_code == 2 and "not on simulate" in res.output
    assert not (tmp_path / "sim").exists()


def test_the_toml_file_holds_both_and_each_reader_takes_its_own(tmp_path):
    path = tmp_path / "params.toml"
    path.write_text('preset = "demo"\n[sample]\nn_particles = 300\n'
                    '[analysis]\nline_width = 3\nmethod = "graph"\nmeasures = ["loops"]\n')
    assert load_config(path).sample.n_particles == 300
    a = load_analysis(path)
    assert (a.line_width, a.method, a.px_per_diameter) == (3.0, "graph", 20.0)
    # --set analysis.* goes to the analysis, not to the simulation; options then --set
    sets = ["sample.seed=4", "analysis.n_components=2"]
    assert resolve_config(config_file=path, sets=sets).sample.seed == 4
    b = resolve_analysis(config_file=path, sets=sets,
                         options={"--line-width": ("line_width", 5.0),
                                  "--method": ("method", None)})
    assert (b.n_components, b.line_width, b.method) == (2, 5.0, "graph")
    assert parse_set(["analysis.images=false"]) == {"analysis": {"images": False}}
    with pytest.raises(InputError, match="params.toml: analysis.method must be"):
        path.write_text('[analysis]\nmethod = "pixels"\n')
        load_analysis(path)


def test_save_analysis_keeps_the_simulation_tables(tmp_path):
    config = preset("demo")
    save_config(config, tmp_path / rundir.CONFIG, header="engine: builtin")
    a = resolve_analysis(sets=["analysis.px_per_diameter=12.5", "analysis.images=false"])
    save_analysis(a, tmp_path)
    save_analysis(a, tmp_path)  # replaced, not appended
    text = (tmp_path / rundir.CONFIG).read_text()
    assert text.startswith("# engine: builtin") and text.count("[analysis]") == 1
    assert to_toml(load_config(tmp_path / rundir.CONFIG)) == to_toml(config)
    assert read_analysis(tmp_path) == a
    # a folder without a simulation gets the [analysis] table alone
    (tmp_path / "other").mkdir()
    save_analysis(AnalysisConfig(), tmp_path / "other")
    assert read_analysis(tmp_path / "other") == AnalysisConfig()
    assert set(tomllib.loads((tmp_path / "other" / rundir.CONFIG).read_text())) == \
        {"analysis"}


def test_one_default_method_for_the_statistics_and_the_report():
    assert rundir.default_method(["graph", "graph_junctions", "image", "image_bends"]) == \
        "image"
    # a run analysed without images: the report plotted "graph" (the first), the
    # statistics used "graph_junctions"; both now take graph_junctions
    assert rundir.default_method(["graph", "graph_junctions"]) == "graph_junctions"
    assert rundir.default_method(["image_bends", "graph"]) == "image_bends"
    assert rundir.default_method([]) is None


def test_report_without_images_plots_the_default_method(tmp_path):
    from mesoloop.pipeline import analyse_run
    from mesoloop.report import write_report

    run = _run_folder(tmp_path / "run")
    analyse_run(run, images=False, jobs=1)
    assert read_analysis(run).images is False
    page = write_report(run).read_text()
    assert "loop number (graph_junctions)" in page and "loop number (graph)" not in page
