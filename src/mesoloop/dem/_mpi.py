"""Loading LAMMPS and MPI for :mod:`mesoloop.dem.lammps` (private).

The ``lammps`` wheel's shared library is linked against ``libmpi.so.12``, which the
``mpich`` wheel puts in the environment's ``lib`` folder, outside the dynamic loader's
search path. So when that library cannot be loaded as it is, the wheel's MPI is loaded
first, globally (``RTLD_GLOBAL``); ``mpi4py``'s wheel then finds the same MPICH already
loaded and uses it. Nothing happens at import: :func:`load` runs when the first LAMMPS
engine is made. A LAMMPS built on a cluster against its own MPI loads without help, and
then nothing is preloaded.
"""

import ctypes
import os
import sys

from ..errors import InputError

__all__ = ["INSTALL_HINT", "load", "mpich_file"]

INSTALL_HINT = 'pip install "mesoloop[lammps]"'

# what load() found, kept so that the library is loaded and the modules imported only once
_loaded = {}


def mpich_file(kind, name):
    """Path of a file of the ``mpich`` wheel (``kind`` "lib" or "bin"), or None.

    The wheel's record lists its files relative to site-packages (``../../libmpi.so.12``,
    ``../../../bin/mpiexec``); the environment's own folder is tried as well.
    """
    candidates = []
    try:
        from importlib import metadata
        dist = metadata.distribution("mpich")
        for f in dist.files or ():
            if f.name == name:
                candidates.append(os.path.normpath(str(f.locate())))
    except Exception:  # not installed, or a record we cannot read
        pass
    candidates.append(os.path.join(sys.prefix, kind, name))
    for path in candidates:
        if os.path.isfile(path):
            return path
    return None


def _preload_liblammps():
    """Load the ``lammps`` package's shared library, with the mpich wheel's MPI if it needs it.

    The wheel's MPI is loaded only when the library cannot be loaded without it: a LAMMPS
    built on a cluster against the site's MPI finds that one and must not get a second.
    """
    import glob
    import importlib.util

    spec = importlib.util.find_spec("lammps")
    if spec is None or spec.origin is None:
        return
    libs = sorted(glob.glob(os.path.join(os.path.dirname(spec.origin), "liblammps*.so*")))
    if not libs:
        return
    try:
        ctypes.CDLL(libs[0], mode=ctypes.RTLD_GLOBAL)
        return
    except OSError as exc:
        mpi = mpich_file("lib", "libmpi.so.12")
        if "libmpi" not in str(exc) or mpi is None:
            return  # the import below reports it
    ctypes.CDLL(mpi, mode=ctypes.RTLD_GLOBAL)
    try:
        ctypes.CDLL(libs[0], mode=ctypes.RTLD_GLOBAL)
    except OSError:
        pass


def load():
    """``(lammps, MPI)``: the ``lammps`` module and ``mpi4py.MPI`` (None if not installed).

    Raises
    ------
    InputError
        If ``lammps`` cannot be imported, with the line that installs it.
    """
    if "lammps" in _loaded:
        return _loaded["lammps"], _loaded["MPI"]
    try:
        _preload_liblammps()
        import lammps
    except (ImportError, OSError, ValueError) as exc:
        raise InputError(f"the LAMMPS Python module cannot be loaded ({exc}); install it "
                         f"with `{INSTALL_HINT}`", "engine 'lammps'") from None
    try:
        from mpi4py import MPI
    except ImportError:
        MPI = None
    _loaded["lammps"], _loaded["MPI"] = lammps, MPI
    return lammps, MPI


def world_size_from_environment():
    """Number of ranks mpiexec started (MPICH's or Open MPI's variable), else 1."""
    for var in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE"):
        value = os.environ.get(var)
        if value and value.isdigit():
            return int(value)
    return 1


def world_rank_from_environment():
    """This process's rank as mpiexec (MPICH, Open MPI, PMIx, Slurm) set it, else 0.

    Read before MPI is started, so that the protocol knows whether this process writes the
    run's files without loading LAMMPS.
    """
    for var in ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK", "SLURM_PROCID"):
        value = os.environ.get(var)
        if value and value.isdigit():
            return int(value)
    return 0
