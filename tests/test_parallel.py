"""Analysis in processes and on a dask.distributed cluster: the same bytes as serially."""

import numpy as np
import pytest

from mesoloop import rundir
from mesoloop.network.examples import example_network
from mesoloop.pipeline import analyse_run


def _make_run(folder, n=4):
    """A run folder of hand-made snapshots: the example packing losing contacts."""
    net = example_network()
    order = np.random.default_rng(1).permutation(net.n_contacts)
    for k in range(n):
        keep = np.sort(order[: net.n_contacts - 60 * k])
        rundir.write_snapshot(rundir.snapshot_path(folder, k), dict(
            position=net.positions, radius=net.radii, contacts=net.contacts[keep],
            normal_force=net.normal_force[keep], shear_force=net.shear_force[keep],
            walls=np.zeros(4), axial_strain=np.float64(0.001 * k),
            volumetric_strain=np.float64(-1e-4 * k), q=np.float64(100.0 * k)))
    return folder


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    run = _make_run(tmp_path_factory.mktemp("serial"))
    analyse_run(run, jobs=1)
    return run


def _same_outputs(a, b):
    assert (a / rundir.INDEXES).read_bytes() == (b / rundir.INDEXES).read_bytes()
    for p in sorted((a / rundir.IMAGES_DIR).glob("*.png")):
        assert (b / rundir.IMAGES_DIR / p.name).read_bytes() == p.read_bytes()
    for p in sorted((a / rundir.LOOPS_DIR).glob("*.csv")):
        assert (b / rundir.LOOPS_DIR / p.name).read_bytes() == p.read_bytes()


def test_processes_give_the_serial_bytes(serial, tmp_path):
    run = _make_run(tmp_path)
    table = analyse_run(run, jobs=2)
    assert len(table) == 4 * len(rundir.METHODS)
    _same_outputs(serial, run)


def test_dask_local_cluster_gives_the_serial_bytes(serial, tmp_path):
    distributed = pytest.importorskip("distributed", reason="the extra mesoloop[dask]")
    run = _make_run(tmp_path)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        analyse_run(run, dask=cluster.scheduler_address)
    _same_outputs(serial, run)


def test_dask_images(tmp_path):
    distributed = pytest.importorskip("distributed", reason="the extra mesoloop[dask]")
    import pandas as pd

    from mesoloop.image.output import process_images
    from mesoloop.network import render_network
    from mesoloop.testing import synthetic_network

    for k in range(3):
        render_network(synthetic_network(6, 6, merge=0.3, seed=k)).save(tmp_path / f"i{k}.png")
    serial, _ = process_images([str(tmp_path / "*.png")], tmp_path / "a", progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            table, failures = process_images([str(tmp_path / "i*.png")], tmp_path / "b",
                                             progress=False, dask=client)
    assert not failures
    pd.testing.assert_frame_equal(serial, table)
    assert (tmp_path / "a" / "indexes.csv").read_bytes() == \
        (tmp_path / "b" / "indexes.csv").read_bytes()


def test_unreachable_scheduler_is_one_error(serial):
    pytest.importorskip("distributed", reason="the extra mesoloop[dask]")
    from mesoloop.errors import InputError

    with pytest.raises(InputError, match="cannot reach the dask scheduler"):
        analyse_run(serial, dask="tcp://127.0.0.1:9")


def _numba_threads():
    import numba

    return numba.get_num_threads(), numba.threading_layer()


def test_each_worker_gets_its_share_of_the_cores():
    from mesoloop._parallel import default_jobs, map_tasks
    from mesoloop._threads import PRIORITY

    got = {}
    map_tasks(_numba_threads, [()] * 2, got.__setitem__, jobs=2)
    # 2 workers: half the cores each (at least one), and the threads on mesoloop's layer
    # (where OpenMP loads, it; TBB else), not numba's default TBB first
    assert sorted(got) == [0, 1]
    for threads, layer in got.values():
        assert threads == max(1, default_jobs() // 2)
        assert layer in PRIORITY
    try:
        from numba.np.ufunc import omppool  # noqa: F401
    except ImportError:
        return
    assert {layer for _, layer in got.values()} == {"omp"}


def test_first_task_runs_here_before_the_workers():
    # what lets the workers load the kernels that the first task compiled
    import os

    from mesoloop._parallel import map_tasks

    pids = {}
    map_tasks(os.getpid, [()] * 3, pids.__setitem__, jobs=2, first_here=True)
    assert pids[0] == os.getpid()
    assert os.getpid() not in (pids[1], pids[2])
    assert sorted(pids) == [0, 1, 2]
