"""Atomic writes, npz files and provenance shared by every stage that writes files.

A killed run must never leave half a file: everything is written to a temporary name in
the destination's folder and renamed into place (``os.replace`` is atomic on POSIX and on
Windows within one file system). Files get the permissions that the user's umask gives a
new file (as ``open`` would), not the 0600 of a temporary file; writes that must survive a
power cut (checkpoints, final tables) are flushed to the disk with ``durable=True``.
"""

import contextlib
import errno
import json
import math
import os
import tempfile
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .errors import InputError, WriteError

__all__ = ["atomic_path", "write_error", "write_csv", "write_json", "write_bytes", "write_npz", "read_npz",
           "provenance", "PART_SUFFIX"]

#: Suffix of the temporary files that :func:`atomic_path` renames into place.
PART_SUFFIX = ".part"


def _umask():
    """The process's umask, read without changing it where the system allows."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    # elsewhere the only way is to set it and set it back
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _mkdir(folder):
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise InputError("cannot create the folder: a file is in the way (a part of the "
                         "path is a file, not a folder)", folder) from None
    except PermissionError:
        raise InputError("cannot create the folder: permission denied", folder) from None
    except OSError as exc:
        _raise_write_error(folder, exc)


def _fsync_dir(folder):
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return  # not every system opens folders; the rename itself is still atomic
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


#: The errors of a write that are the system's (room, limits, permissions), not mesoloop's.
_WRITE_ERRNOS = {errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EIO, errno.EROFS,
                 errno.EACCES, errno.EPERM}


def write_error(path, exc):
    """The :class:`WriteError` for ``exc`` (an ``OSError`` of a write of ``path``), or None
    when it is not a disk's, a limit's or a permission's (a bug then keeps its traceback)."""
    if not isinstance(exc, OSError) or exc.errno not in _WRITE_ERRNOS:
        return None
    reason = os.strerror(exc.errno)
    if exc.errno == errno.EFBIG:
        reason += " (beyond the file size limit of this process, as 'ulimit -f' sets)"
    return WriteError(path, reason)


def _raise_write_error(path, exc):
    """Raise :func:`write_error`'s error for ``exc`` from within its ``except`` block, or
    ``exc`` itself (with its traceback) when it is not a write's."""
    err = write_error(path, exc)
    if err is None:
        raise exc
    raise err from None


@contextlib.contextmanager
def atomic_path(path, durable=False):
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On any exception the temporary file is removed and ``path`` is left untouched. The file
    gets the mode 0666 less the umask. With ``durable`` the data and the rename are flushed
    to the disk (``fsync``) before returning. A write that the system refuses (a full disk,
    the file size limit, a read-only folder) raises :class:`WriteError` naming ``path``.
    """
    path = Path(path)
    _mkdir(path.parent)
    if path.is_dir():
        raise InputError("is a folder, not a file that can be written", path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=PART_SUFFIX,
                                   dir=path.parent)
        os.close(fd)
    except OSError as exc:
        _raise_write_error(path, exc)
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        if durable:
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
        if durable:
            _fsync_dir(path.parent)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        _raise_write_error(path, exc)


def write_bytes(path, data, durable=False):
    """Write ``data`` (bytes) to ``path`` atomically."""
    with atomic_path(path, durable) as tmp:
        tmp.write_bytes(data)


def write_npz(path, arrays, durable=False):
    """Write a dict of arrays as an uncompressed ``.npz`` (``numpy.savez``), atomically."""
    with atomic_path(path, durable) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)


def read_npz(path, what="npz file"):
    """Every array of a ``.npz`` file, read in full (so a corrupt member is found now).

    Parameters
    ----------
    path : path
    what : str
        What the file should be (``"snapshot"``, ``"checkpoint"``), for the messages.

    Returns
    -------
    dict of str to numpy.ndarray

    Raises
    ------
    InputError
        The file is missing, truncated, bit-flipped (a zip CRC fails), or holds objects
        (pickles are never loaded).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("no such file" if not path.exists() else "is not a file", path)
    try:
        # our own handle: np.load given a path leaves it open when the zip is broken
        with open(path, "rb") as fh:
            head = fh.read(6)
            fh.seek(0)
            if not head.startswith(b"PK"):
                # numpy would take any other file for a pickle and advise loading it
                # unsafely (allow_pickle): say what the file is not instead
                what_is = "it is empty" if not head else (
                    "it holds a single numpy array (.npy)" if head == b"\x93NUMPY"
                    else "it does not begin as a zip archive does")
                raise InputError(f"is not a {what} (an .npz file): {what_is}", path)
            data = np.load(fh, allow_pickle=False)
            with data:
                return {k: data[k] for k in data.files}
    except InputError:
        raise
    except (zipfile.BadZipFile, zlib.error, EOFError, KeyError) as exc:
        raise InputError(f"is not a readable {what}: the file is truncated or corrupt "
                         f"({exc or type(exc).__name__})", path) from None
    except (OSError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"is not a readable {what} ({reason})", path) from None


def _json_default(obj):
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot write {type(obj).__name__} to JSON")


def _finite(obj):
    """``obj`` with every non-finite float replaced by None (JSON has no NaN)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, np.floating):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, np.ndarray):
        return _finite(obj.tolist())
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def write_json(path, obj, durable=False):
    """Write ``obj`` as indented JSON to ``path`` atomically (numpy scalars allowed).

    The file is valid JSON: NaN and infinities (an undefined fraction, a network with no
    loops) are written as ``null``.
    """
    text = json.dumps(_finite(obj), indent=2, default=_json_default, allow_nan=False) + "\n"
    write_bytes(path, text.encode(), durable)


def write_csv(path, frame, durable=False):
    """Write a pandas DataFrame to ``path`` atomically, without the index.

    Tables stay plain CSV (header row, no comment lines) so that any reader takes them;
    their provenance goes in the JSON summary written beside them. Fields that hold the
    separator, a quote or a line break are quoted (pandas' minimal quoting).
    """
    with atomic_path(path, durable) as tmp:
        frame.to_csv(tmp, index=False, lineterminator="\n")


def provenance(**parameters):
    """A dict with the mesoloop version and the parameters that made a result."""
    from . import __version__

    return {"mesoloop_version": __version__, "parameters": parameters}
