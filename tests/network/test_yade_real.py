"""``docs/yade_export.py`` run in real YADE, and what it writes read as format ``yade``.

The writer of ``test_formats.write_yade`` follows the script's documented layout; this test
checks the script itself in YADE (Debian's ``yade``, which ``.ci/run`` installs) and the
force convention it documents: at rest, the exported forces (``fn`` along the normal from
id1 to id2, compression positive; ``fs`` the force of id2 on id1 along t = (-n_y, n_x))
must balance each sphere's weight, which the opposite shear sign does not.
"""

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mesoloop.network import find_loops
from mesoloop.network.loops import euler_check
from mesoloop.network.formats import list_frames, read_frame

SCRIPT = Path(__file__).resolve().parents[2] / "docs" / "yade_export.py"
GRAVITY = 9.81
DENSITY = 2600.0  # the script's FrictMat

pytestmark = [
    pytest.mark.skipif(shutil.which("yade") is None,
                       reason="YADE is not installed (Debian package 'yade'; .ci/run installs it)"),
    pytest.mark.skipif(not SCRIPT.is_file(), reason="docs/yade_export.py is not in this checkout"),
]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("yade")
    r = subprocess.run(["yade", "-n", "-x", str(SCRIPT)], cwd=folder, capture_output=True,
                       text=True, timeout=600, stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stderr[-2000:]
    assert (folder / "yade_particles.csv").is_file(), r.stdout[-2000:] + r.stderr[-2000:]
    return folder


def _residuals(net, shear_sign):
    """|sum of contact forces + weight| / weight of every sphere off the walls."""
    pos, rad = net.positions, net.radii
    c = net.contacts
    n = pos[c[:, 1]] - pos[c[:, 0]]
    n /= np.linalg.norm(n, axis=1)[:, None]
    t = np.stack([-n[:, 1], n[:, 0]], axis=1)
    f = -net.normal_force[:, None] * n + shear_sign * net.shear_force[:, None] * t
    total = np.zeros_like(pos)
    np.add.at(total, c[:, 0], f)
    np.add.at(total, c[:, 1], -f)
    weight = DENSITY * 4.0 / 3.0 * np.pi * rad**3 * GRAVITY
    total[:, 1] -= weight
    return np.hypot(total[:, 0], total[:, 1]) / weight


def test_the_script_runs_in_yade_and_its_frames_read(exported):
    frames = list_frames("yade", [exported])
    steps = [f.step for f in frames]
    assert len(steps) >= 10 and steps == list(range(6000, 6000 * len(steps) + 1, 6000))
    net = read_frame("yade", [exported])
    assert net.meta["step"] == steps[-1]
    assert net.n_particles == 200
    assert net.n_wall_contacts > 10  # the pile stands on the floor and leans on the sides
    loops = find_loops(net)
    assert euler_check(net, loops)["holds"]
    assert 40 < len(loops) < 200 and set(loops.to_frame()["sides"]) >= {3, 4, 5}


def test_the_exported_forces_balance_each_sphere_at_rest(exported):
    net = read_frame("yade", [exported])
    # the spheres touching a wall carry a force whose direction the export does not give
    raw = pd.read_csv(exported / "yade_contacts.csv")
    walled = raw[(raw["iter"] == net.meta["step"]) & (raw["id2"] < 0)]["id1"]
    on_wall = np.isin(net.ids, walled.to_numpy())
    right = _residuals(net, +1.0)[~on_wall]
    wrong = _residuals(net, -1.0)[~on_wall]
    assert on_wall.sum() < 60 and right.size > 140
    assert np.median(right) < 1e-6 and right.max() < 1e-4
    assert np.median(wrong) > 0.1
    # the shear forces are not negligible: friction carries part of the load
    assert np.abs(net.shear_force).sum() > 0.05 * np.abs(net.normal_force).sum()
