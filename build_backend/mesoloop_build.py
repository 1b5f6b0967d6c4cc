"""The build backend of mesoloop: setuptools's, plus numba's cache compiled into the wheel.

numba compiles each kernel at its first call and keeps the result in a cache next to the
source (``__pycache__/*.nbi``, ``*.nbc``), checked against the source file's contents, the
numba version and the CPU. A wheel built here (``pip install .`` builds one) runs the
first calls of the commands a user starts with (:mod:`precompile`) against the wheel's own
files and ships the cache they wrote, so that an installation's first call loads the
kernels instead of compiling them. The cache fits the CPU and the numba version of the
machine that built the wheel: a wheel taken to another machine compiles at its first call
there, as without it.

Editable installs (``pip install -e``) and sdists are setuptools's own. ``MESOLOOP_PRECOMPILE=0``
in the environment (or the config setting ``precompile=0``) builds the plain wheel; a
failure of the precompilation is said on stderr and leaves the plain wheel, never a failed
build.
"""

import base64
import hashlib
import os
import subprocess
import sys
import tempfile
import tomllib
import zipfile
from pathlib import Path

from setuptools import build_meta as _orig
from setuptools.build_meta import *  # noqa: F401,F403  (the hooks not changed here)

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def _enabled(config_settings):
    value = (config_settings or {}).get("precompile",
                                        os.environ.get("MESOLOOP_PRECOMPILE", "1"))
    return str(value).strip().lower() not in ("0", "no", "false", "off")


def _runtime_dependencies():
    with open(ROOT / "pyproject.toml", "rb") as fh:
        return list(tomllib.load(fh)["project"]["dependencies"])


def get_requires_for_build_wheel(config_settings=None):
    """setuptools's requirements and, to compile the kernels, mesoloop's own dependencies."""
    extra = _runtime_dependencies() if _enabled(config_settings) else []
    return _orig.get_requires_for_build_wheel(config_settings) + extra


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    """setuptools's wheel, with numba's cache of the kernels added (see the module notes)."""
    name = _orig.build_wheel(wheel_directory, config_settings, metadata_directory)
    if _enabled(config_settings):
        try:
            _add_cache(Path(wheel_directory) / name)
        except Exception as exc:  # the plain wheel works: it compiles at its first call
            print(f"mesoloop: the kernels were not precompiled ({exc}); they compile at "
                  "the first call instead", file=sys.stderr)
    return name


def _record_hash(data):
    digest = hashlib.sha256(data).digest()
    return "sha256=" + base64.urlsafe_b64encode(digest).rstrip(b"=").decode()


def _add_cache(wheel, script=HERE / "precompile.py"):
    """Run ``script WORKDIR`` on the unpacked ``wheel`` and add the numba cache it wrote."""
    with tempfile.TemporaryDirectory(prefix="mesoloop-precompile-") as tmp:
        tree = Path(tmp) / "wheel"
        with zipfile.ZipFile(wheel) as zf:
            zf.extractall(tree)
            names = zf.namelist()
        env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
        # the wheel's files first, then what the build environment set: pip's isolated
        # environment reaches its packages (numba, numpy, ...) through PYTHONPATH
        env["PYTHONPATH"] = os.pathsep.join([str(tree)] + [
            p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])
        env["PYTHONDONTWRITEBYTECODE"] = "1"
        out = subprocess.run([sys.executable, str(script), str(Path(tmp) / "work")],
                             env=env, cwd=tmp, capture_output=True, text=True)
        if out.returncode != 0:
            raise RuntimeError(f"{Path(script).name} exited with {out.returncode}: "
                               f"{out.stderr.strip().splitlines()[-1:]}")
        cache = sorted(p for p in (tree / "mesoloop").rglob("__pycache__/*")
                       if p.suffix in (".nbi", ".nbc"))
        if not cache:
            raise RuntimeError("no cache file was written")
        record = next(n for n in names if n.endswith(".dist-info/RECORD"))
        lines = (tree / record).read_text().splitlines()
        new = wheel.with_suffix(".tmp")
        with zipfile.ZipFile(new, "w", zipfile.ZIP_DEFLATED) as zf:
            for n in names:
                if n != record:
                    zf.write(tree / n, n)
            for p in cache:
                arc = p.relative_to(tree).as_posix()
                data = p.read_bytes()
                zf.writestr(arc, data)
                lines.append(f"{arc},{_record_hash(data)},{len(data)}")
            zf.writestr(record, "\n".join(lines) + "\n")
        os.replace(new, wheel)
        print(f"mesoloop: {len(cache)} numba cache files added to {wheel.name}",
              file=sys.stderr)
