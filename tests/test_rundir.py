"""The run directory's contract: one owner for every name, and the snapshot schema."""

import ast
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mesoloop import rundir
from mesoloop.errors import InputError

SRC = Path(rundir.__file__).parent

FILE_NAMES = {rundir.CONFIG, rundir.HISTORY, rundir.SNAPSHOT_INDEX, "index.csv",
              rundir.CHECKPOINT, "state.npz", rundir.INDEXES, rundir.INDEXES_META,
              rundir.PCA_FILE, rundir.REGRESSION_FILE, rundir.PCA, rundir.REGRESSION,
              rundir.REPORT, rundir.LOCK, rundir.SNAPSHOTS_DIR, rundir.CHECKPOINT_DIR}
COLUMNS = set(rundir.HISTORY_COLUMNS) | set(rundir.INDEX_COLUMNS) | \
    set(rundir.SNAPSHOT_INDEX_COLUMNS)


def _constants(tree):
    """String constants of a module that are not docstrings, with their line numbers."""
    docstrings = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docstrings.add(id(body[0].value))
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) \
                and id(node) not in docstrings:
            yield node.lineno, node.value


def _modules():
    for path in sorted(SRC.rglob("*.py")):
        if path.name != "rundir.py":
            yield path, ast.parse(path.read_text())


def test_file_names_are_defined_only_in_rundir():
    found = [f"{p.relative_to(SRC)}:{line}: {value!r}" for p, tree in _modules()
             for line, value in _constants(tree) if value in FILE_NAMES]
    assert not found, "\n".join(found)


def test_method_and_index_names_are_defined_only_in_rundir():
    names = {rundir.GRAPH_JUNCTIONS, rundir.IMAGE_BENDS, *rundir.INDEX_COLUMNS}
    found = [f"{p.relative_to(SRC)}:{line}: {value!r}" for p, tree in _modules()
             for line, value in _constants(tree)
             if value in names or value.startswith(("omega_", "A_3", "A_4", "A_5", "A_6"))]
    assert not found, "\n".join(found)


def test_no_other_module_lists_the_columns():
    # a tuple or list of three or more contract columns is a second definition of them
    found = []
    for p, tree in _modules():
        for node in ast.walk(tree):
            if isinstance(node, (ast.Tuple, ast.List)):
                values = {e.value for e in node.elts if isinstance(e, ast.Constant)}
                if len(values & COLUMNS) >= 3:
                    found.append(f"{p.relative_to(SRC)}:{node.lineno}")
    assert not found, found


def test_snapshot_round_trip_and_schema(tmp_path):
    rng = np.random.default_rng(0)
    arrays = dict(position=rng.random((5, 2)), radius=np.full(5, 0.1),
                  contacts=np.array([[0, 1], [1, 2]]), normal_force=np.ones(2),
                  shear_force=np.zeros(2), walls=np.array([0.0, 1, 0, 2]),
                  axial_strain=np.float64(0.01), step=np.int64(7))
    path = rundir.snapshot_path(tmp_path, 3)
    assert path.name == "00003.npz"
    rundir.write_snapshot(path, arrays)
    back = rundir.read_snapshot_arrays(path)
    assert list(back) == [f.name for f in rundir.SNAPSHOT_FIELDS if f.name in arrays]
    for k, v in arrays.items():
        assert np.array_equal(back[k], v) and back[k].dtype == np.asarray(v).dtype
    with pytest.raises(ValueError, match="not snapshot fields"):
        rundir.write_snapshot(path, {**arrays, "colour": np.zeros(5)})


@pytest.mark.parametrize("change, words", [
    ({"position": np.zeros((5, 3))}, "'position' must have shape"),
    ({"radius": np.ones(4)}, "'radius' has 4 rows where the snapshot has 5"),
    ({"contacts": np.array([[0.0, 1.0]])}, "'contacts' must be integer"),
    ({"normal_force": np.ones(3)}, "'normal_force' has 3 rows"),
    ({"walls": np.zeros(3)}, "'walls' must have shape"),
    ({"q": np.zeros(2)}, "'q' must have 0 dimension"),
])
def test_snapshot_reader_refuses_what_breaks_the_schema(tmp_path, change, words):
    arrays = dict(position=np.zeros((5, 2)), radius=np.ones(5),
                  contacts=np.array([[0, 1]]), normal_force=np.ones(1))
    arrays.update(change)
    path = tmp_path / "s.npz"
    np.savez(path, **arrays)
    with pytest.raises(InputError, match=words) as info:
        rundir.read_snapshot_arrays(path)
    assert str(path) in str(info.value)


def test_snapshot_without_required_arrays(tmp_path):
    np.savez(tmp_path / "s.npz", position=np.zeros((2, 2)))
    with pytest.raises(InputError, match="lacks radius, contacts"):
        rundir.read_snapshot_arrays(tmp_path / "s.npz")


def test_files_honour_the_umask(tmp_path):
    # in a child, so that the umask of the test process stays as it was
    code = ("import os, sys; os.umask(0o027); from mesoloop import _io; "
            "_io.write_bytes(sys.argv[1], b'x'); _io.write_json(sys.argv[2], {'a': 1})")
    subprocess.run([sys.executable, "-c", code, str(tmp_path / "a.bin"),
                    str(tmp_path / "b.json")], check=True)
    for name in ("a.bin", "b.json"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o640
    code = "import os, sys; os.umask(0o002); from mesoloop import _io; " \
           "_io.write_bytes(sys.argv[1], b'x')"
    subprocess.run([sys.executable, "-c", code, str(tmp_path / "c.bin")], check=True)
    assert (tmp_path / "c.bin").stat().st_mode & 0o777 == 0o664
    assert os.umask(0o022) == os.umask(0o022)  # unchanged here


def test_json_is_valid_json(tmp_path):
    import json

    from mesoloop import _io

    _io.write_json(tmp_path / "n.json", {"a": float("nan"), "b": [np.inf, 1.5],
                                         "c": np.float64("nan")})
    text = (tmp_path / "n.json").read_text()
    assert json.loads(text, parse_constant=lambda c: pytest.fail(c)) == \
        {"a": None, "b": [None, 1.5], "c": None}
