"""A small study run once for the report's tests: 200 disks to 1.2 % axial strain."""

import pytest


@pytest.fixture(scope="session")
def small_run(tmp_path_factory):
    """The run directory of ``mesoloop run --preset demo --set sample.n_particles=200
    --max-axial-strain 0.012`` (the same API the command calls), one process."""
    from mesoloop.config import resolve_config
    from mesoloop.pipeline import run_study

    run = tmp_path_factory.mktemp("report") / "run"
    config = resolve_config("demo", sets=["sample.n_particles=200",
                                          "protocol.max_axial_strain=0.012"])
    result = run_study(config, run, jobs=1)
    assert result.report is not None
    return run
