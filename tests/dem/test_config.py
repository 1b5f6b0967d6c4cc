"""Parameter sets: presets, TOML round trip, refusal of bad values."""

import dataclasses
import tomllib

import pytest

from mesoloop.config import (
    DEMConfig,
    load_config,
    preset,
    replace_values,
    save_config,
    to_dict,
    to_toml,
)
from mesoloop.errors import InputError


def test_paper_preset_is_section_3_1():
    c = preset("paper")
    assert c.sample.n_particles == 10_000
    assert (c.sample.d_min, c.sample.d_max) == (0.8e-3, 1.2e-3)
    assert c.sample.aspect_ratio == 2.0
    assert c.contact.friction == 0.5 and c.contact.wall_friction == 0.0
    assert c.contact.effective_modulus == 1e8
    assert c.contact.stiffness_ratio == pytest.approx(4 / 3)
    assert c.damping.alpha == 0.7
    assert c.protocol.confining_stress == 20e3
    assert c.protocol.equilibrium_ratio == 1e-5
    assert c.protocol.loading_velocity == 0.05
    assert c.protocol.max_axial_strain == 0.2
    # the values the paper leaves out, as the design notes fix them
    assert c.sample.density == 2650.0
    assert c.contact.prep_friction == 0.0
    assert preset("demo").sample.n_particles < 1000


@pytest.mark.parametrize("name", ["paper", "demo"])
def test_toml_round_trip_is_exact(tmp_path, name):
    c = preset(name)
    path = tmp_path / "c.toml"
    save_config(c, path, header="a header\nsecond line")
    assert load_config(path) == c
    text = path.read_text()
    assert text.startswith("# a header\n# second line\n")
    parsed = tomllib.loads(text)
    assert parsed == to_dict(c)


def test_partial_file_overrides_the_named_preset(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text('preset = "demo"\n[sample]\nn_particles = 123\n[contact]\nfriction = 0.3\n')
    c = load_config(path)
    assert c.sample.n_particles == 123 and c.contact.friction == 0.3
    assert c.protocol == preset("demo").protocol


def test_toml_writer_handles_awkward_floats():
    c = replace_values(DEMConfig(), {"contact": {"effective_modulus": 1e300, "kn": 5e-324}})
    assert tomllib.loads(to_toml(c))["contact"]["effective_modulus"] == 1e300
    assert tomllib.loads(to_toml(c))["contact"]["kn"] == 5e-324


@pytest.mark.parametrize(
    "values, words",
    [
        ({"sample": {"d_min": -1e-3}}, "d_min"),
        ({"sample": {"d_max": 1e-4}}, "d_max"),
        ({"contact": {"friction": -0.1}}, "friction must not be below 0"),
        ({"contact": {"wall_friction": -1.0}}, "wall_friction"),
        ({"sample": {"n_particles": 9}}, "at least 10"),
        ({"protocol": {"max_axial_strain": 1.0}}, "max_axial_strain"),
        ({"protocol": {"max_axial_strain": 1.5}}, "max_axial_strain"),
        ({"integration": {"safety_factor": 0.9}}, "unstable"),
        ({"damping": {"alpha": 1.0}}, "alpha"),
        ({"sample": {"density": float("nan")}}, "finite"),
        ({"contact": {"stiffness_mode": "hertz"}}, "stiffness_mode"),
        ({"sample": {"n_particles": "many"}}, "integer"),
        ({"sample": {"colour": 3}}, "unknown key 'colour'"),
        ({"walls": {}}, "unknown section"),
    ],
)
def test_bad_values_are_refused_with_the_field_named(values, words):
    with pytest.raises(InputError, match=words):
        replace_values(preset("paper"), values)


def test_bad_files_are_refused(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[sample\n")
    with pytest.raises(InputError, match="not a valid TOML") as info:
        load_config(bad)
    assert str(bad) in str(info.value)
    bad.write_text('preset = "huge"\n')
    with pytest.raises(InputError, match="unknown preset"):
        load_config(bad)
    with pytest.raises(InputError, match="unknown preset"):
        preset("huge")


def test_configs_are_frozen():
    c = preset("paper")
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.sample.n_particles = 5


def test_parameter_table_in_the_docs_is_current():
    from pathlib import Path

    from mesoloop.config import parameter_table

    doc = Path(__file__).resolve().parents[2] / "docs" / "dem.md"
    if not doc.is_file():
        pytest.skip("docs/dem.md is not beside the tests")
    text = doc.read_text()
    inner = text.split("<!-- parameters: begin -->\n")[1].split("<!-- parameters: end -->")[0]
    assert inner == parameter_table(), "run python tools/update_parameter_table.py"
    text = (doc.parent / "pipeline.md").read_text()
    inner = text.split("<!-- analysis parameters: begin -->\n")[1].split(
        "<!-- analysis parameters: end -->")[0]
    assert inner == parameter_table("analysis"), "run python tools/update_parameter_table.py"


def test_every_field_has_a_spec_and_types_come_from_annotations():
    import typing

    from mesoloop.config import SECTIONS, spec_of

    for section, cls in SECTIONS.items():
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            spec, kind = spec_of(f"{section}.{f.name}")
            assert spec.doc and kind is hints[f.name]
    # a float field whose default looks integral stays a float, an int field an int
    c = replace_values(preset("paper"), {"servo": {"integral_steps": 20},
                                         "protocol": {"growth_steps": 3.0}})
    assert isinstance(c.servo.integral_steps, float) and c.servo.integral_steps == 20.0
    assert isinstance(c.protocol.growth_steps, int) and c.protocol.growth_steps == 3


def test_set_overrides(tmp_path):
    from mesoloop.config import parse_set, resolve_config

    c = resolve_config("demo", sets=["sample.n_particles=200", "contact.friction=0.3",
                                     "contact.stiffness_mode=constant",
                                     'integration.threads="no"'])
    assert c.sample.n_particles == 200 and c.contact.friction == 0.3
    assert c.contact.stiffness_mode == "constant" and c.integration.threads == "no"
    assert parse_set(["records.history_every=1e-3"]) == {"records": {"history_every": 1e-3}}
    for bad, words in (("contact.friction=-1", "contact.friction must not be below 0"),
                       ("contact.frction=1", "unknown key 'frction'"),
                       ("nothing", "expected section.key=value"),
                       ("sample.n_particles=2.5", "must be an integer"),
                       ("servo.integral_steps=5", "0 \\(off\\) or at least 10")):
        with pytest.raises(InputError, match=words):
            resolve_config("demo", sets=[bad])
    # the file's values come first, --set last
    path = tmp_path / "p.toml"
    path.write_text('preset = "demo"\n[contact]\nfriction = 0.2\n')
    c = resolve_config(config_file=path, overrides={"sample": {"seed": 4}},
                       sets=["contact.friction=0.4"])
    assert c.contact.friction == 0.4 and c.sample.seed == 4 and c.sample.n_particles == 500


def test_set_on_the_command_line(tmp_path):
    from click.testing import CliRunner

    from mesoloop.cli import main

    run = tmp_path / "run"
    res = CliRunner().invoke(main, ["simulate", "--preset", "demo", "--set",
                                    "sample.n_particles=200", "--set",
                                    "protocol.max_axial_strain=0.002", "--no-progress", "-o",
                                    str(run)])
    assert res.exit_code == 0, res.output
    text = (run / "config.toml").read_text()
    assert "n_particles = 200\n" in text  # an integer stays an integer
    assert tomllib.loads(text)["protocol"]["max_axial_strain"] == 0.002
    res = CliRunner().invoke(main, ["simulate", "--set", "contact.friction=-1", "-o",
                                    str(tmp_path / "bad")])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and "contact.friction" in lines[0]
    assert not (tmp_path / "bad").exists()


def test_absurd_records_are_refused():
    with pytest.raises(InputError, match="at most 100000"):
        replace_values(preset("paper"), {"records": {"snapshot_every_coarse": 1e-9}})
