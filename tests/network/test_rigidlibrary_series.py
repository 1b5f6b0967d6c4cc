"""A RigidLibrary simulation folder of several frames is a series: one frame only on request.

RigidLibrary's ``DataSimSeries`` (11 frames of a sheared periodic packing, ``PosVel5000.dat``
to ``PosVel5010.dat``) in ``../shared/data/rigidlibrary``; skipped where that is absent.
"""

import shutil

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from mesoloop import InputError
from mesoloop.cli import main
from mesoloop.network import find_loops, read_network, read_rigidlibrary
from mesoloop.network.formats import list_frames, read_frame

pytestmark = pytest.mark.shared

STEPS = list(range(5000, 5011))


@pytest.fixture(scope="module")
def series(shared_dir):
    folder = shared_dir / "data/rigidlibrary/DataSimSeries"
    if not folder.is_dir():
        pytest.skip(f"{folder} is absent")
    return folder


def _one_frame_folder(series, step, tmp_path):
    """The frame ``step`` alone in a folder of its own, the single-frame layout."""
    folder = tmp_path / f"only{step}"
    folder.mkdir()
    for name in (f"PosVel{step}.dat", f"Contact{step}.dat", "Parameters_final.dat"):
        shutil.copy(series / name, folder / name)
    return folder


def _same(a, b):
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.radii, b.radii)
    np.testing.assert_array_equal(a.contacts, b.contacts)
    np.testing.assert_array_equal(a.normal_force, b.normal_force)
    assert a.shear_shift == b.shear_shift


def test_the_frames_are_the_posvel_files(series):
    frames = list_frames("rigidlibrary", [series])
    assert [f.step for f in frames] == STEPS
    assert [f.index for f in frames] == list(range(11))
    assert [f.files[0][0].name for f in frames] == [f"PosVel{s}.dat" for s in STEPS]
    assert [f.files[1][0].name for f in frames] == [f"Contact{s}.dat" for s in STEPS]


def test_no_frame_is_guessed(series):
    for read in (lambda: read_rigidlibrary(series),
                 lambda: read_frame("rigidlibrary", [series], frame=None),
                 lambda: read_network(rigidlibrary=series)):
        with pytest.raises(InputError, match=r"DataSimSeries: holds 11 frames \(steps 5000 "
                                             r"to 5010\); choose one with frame= \(0 to 10\) "
                                             r"or step="):
            read()


def test_one_frame_on_request_is_that_frame(series, tmp_path):
    alone = read_rigidlibrary(_one_frame_folder(series, 5003, tmp_path))
    by_step = read_rigidlibrary(series, step=5003)
    _same(by_step, alone)
    _same(read_rigidlibrary(series, frame=3), alone)
    net = read_frame("rigidlibrary", [series], step=5003)
    _same(net, alone)
    assert net.meta["step"] == 5003 and net.meta["frame"] == 3
    # the frames differ (the packing is sheared between them)
    assert not np.array_equal(read_rigidlibrary(series, frame=0).positions, alone.positions)
    with pytest.raises(InputError, match=r"no frame at step 4999 \(steps present: 5000, "):
        read_rigidlibrary(series, step=4999)


def test_network_command_asks_which_frame(series, tmp_path):
    out = tmp_path / "out"
    for args in (["--rigidlibrary", str(series)], ["--format", "rigidlibrary", str(series)]):
        res = CliRunner().invoke(main, ["network", *args, "-o", str(out)])
        assert res.exit_code == 2, res.output
        line, = res.output.strip().splitlines()
        assert "holds 11 frames" in line and "--frame (0 to 10) or --step" in line, line
        assert "analyse --format rigidlibrary" in line
        assert not out.exists()
    res = CliRunner().invoke(main, ["network", "--rigidlibrary", str(series), "--step",
                                    "5003", "-o", str(out)])
    assert res.exit_code == 0, res.output
    loops = pd.read_csv(out / "loops.csv")
    assert len(loops) == len(find_loops(read_rigidlibrary(series, step=5003)))


def test_analyse_reads_every_frame(series, tmp_path):
    out = tmp_path / "study"
    res = CliRunner().invoke(main, ["analyse", "--format", "rigidlibrary", str(series),
                                    "-o", str(out), "--no-images", "-j", "1",
                                    "--no-progress"])
    assert res.exit_code == 0, res.output
    table = pd.read_csv(out / "indexes.csv")
    assert sorted(table["step"].unique()) == STEPS
    assert res.output.startswith("11 frames")
