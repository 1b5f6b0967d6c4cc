"""The build backend's precompiled wheel (``build_backend/mesoloop_build.py``), for real.

A plain wheel of this checkout (setuptools's), the backend's step that runs first calls on
the unpacked wheel and adds numba's cache to it (here with a small script that calls one
kernel, in place of ``precompile.py``, with the build environment's PYTHONPATH, as pip
sets it), then the wheel installed with pip into a new environment elsewhere: the kernel
loads from the shipped cache, with no compilation.
"""

import base64
import csv
import hashlib
import importlib.util
import io
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

FIRST_CALL = """
import sys
import numpy as np
from mesoloop.image import _kernels as K

out = np.zeros(4, np.int64)
K.histogram(np.array([[0, 1], [1, 3]], np.uint8), out)
assert out.tolist() == [1, 2, 0, 1], out
"""


def _backend():
    spec = importlib.util.spec_from_file_location(
        "mesoloop_build", ROOT / "build_backend" / "mesoloop_build.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    # setuptools's wheel, through pip (its isolated build environment, as an install has)
    out = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w",
                          str(tmp), "--config-settings", "precompile=0", str(ROOT)],
                         capture_output=True, text=True)
    if out.returncode != 0:
        pytest.fail(f"the plain wheel was not built: {out.stderr[-2000:]}")
    (path,) = tmp.glob("mesoloop-*.whl")
    with zipfile.ZipFile(path) as zf:
        assert not [n for n in zf.namelist() if n.endswith((".nbi", ".nbc"))]
    # pip's isolated build environment reaches its packages through PYTHONPATH: the first
    # calls must see it (here a module only that path holds) beside the wheel's files
    build_env = tmp / "build-env"
    build_env.mkdir()
    (build_env / "_mesoloop_build_env_marker.py").write_text("")
    script = tmp / "first_call.py"
    script.write_text("import _mesoloop_build_env_marker\n" + FIRST_CALL)
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = str(build_env)
    try:
        _backend()._add_cache(path, script)
    finally:
        if old is None:
            del os.environ["PYTHONPATH"]
        else:
            os.environ["PYTHONPATH"] = old
    return path


def test_the_cache_is_in_the_wheel_and_in_its_record(wheel):
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
        cache = [n for n in names if n.endswith((".nbi", ".nbc"))]
        record = next(n for n in names if n.endswith(".dist-info/RECORD"))
        rows = {r[0]: r[1:] for r in csv.reader(io.StringIO(zf.read(record).decode()))}
        assert any(n.startswith("mesoloop/image/__pycache__/_kernels.histogram-")
                   for n in cache), cache
        # no bytecode of the precompiling run came along (pip compiles its own)
        assert not [n for n in names if n.endswith(".pyc")]
        for n in cache:
            data = zf.read(n)
            digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=")
            assert rows[n] == [f"sha256={digest.decode()}", str(len(data))]
        assert set(rows) == set(names)


def test_an_install_elsewhere_loads_the_kernel_without_compiling(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True)
    python = env_dir / "bin" / "python"
    site = subprocess.run([str(python), "-c", "import sysconfig; "
                           "print(sysconfig.get_path('purelib'))"],
                          check=True, capture_output=True, text=True).stdout.strip()
    # the dependencies: this interpreter's (numba, numpy), by a plain path line
    numba_home = Path(importlib.util.find_spec("numba").origin).resolve().parents[1]
    (Path(site) / "_deps.pth").write_text(f"{numba_home}\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q",
                    "--no-deps", "--no-index", str(wheel)], check=True)
    check = FIRST_CALL + textwrap.dedent("""
        import mesoloop
        assert mesoloop.__file__.startswith(sys.argv[1]), mesoloop.__file__
        stats = K.histogram.stats
        print(dict(stats.cache_hits), dict(stats.cache_misses))
        assert sum(stats.cache_hits.values()) == 1 and not sum(stats.cache_misses.values())
        """)
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    out = subprocess.run([str(python), "-c", check, site], cwd=tmp_path, env=env,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
