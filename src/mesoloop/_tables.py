"""The one safe reader of text tables (CSV or whitespace separated) that users hand us.

Every table of contact data, parameters or indexes goes through :func:`read_table`, so
that one mechanism decides what a readable table is and every fault is one
:class:`~mesoloop.errors.InputError` naming the file:

1. *The bytes* (:func:`check_text`): the file exists, is not empty, holds no NUL byte, is
   UTF-8, has no line longer than :data:`MAX_LINE_BYTES` and ends with a line break. The
   scan reads the file in blocks, so a 200 MB line of garbage is refused after reading one
   megabyte, with bounded memory. A missing final line break is refused because it is what
   a file cut off in the middle of a line looks like: the cut number (``0.12`` of
   ``0.1234``) would otherwise be read as if it were the value.
2. *The shape*: the header is read by the ``csv`` module before pandas sees the file;
   required columns and duplicate names are checked on it, and the first data lines may not
   have more fields than the header. Pandas is called with ``index_col=False``, which makes
   it refuse any later row with surplus fields instead of turning them into an index.
3. *The values* (:func:`to_integers`, :func:`to_floats`): integer columns (particle ids,
   frames) are taken exactly from the text, never through a 64-bit float (which changes
   ids above 2**53 and reads ``1e20`` or ``nan`` as numbers); float columns must be finite
   numbers. The first bad value is named by column and data row.

Other modules call :func:`read_table` with the columns they need, e.g. the report on
``history.csv``::

    frame = read_table(path, required=HISTORY_COLUMNS, numeric=..., integer=...,
                       what="history table")
"""

import codecs
import csv
import io
import re
import warnings
from pathlib import Path

import numpy as np

from .errors import InputError


class _Pandas:
    """pandas, imported at its first use: the network readers (and through them the image
    command) import this module, mostly without reading a table with it, and pandas is
    about a tenth of a whole ``mesoloop image`` process."""

    def __getattr__(self, name):
        import pandas

        return getattr(pandas, name)


pd = _Pandas()

__all__ = ["MAX_LINE_BYTES", "check_text", "key_float", "parse_table", "read_key_values",
           "read_table", "to_floats", "to_integers"]

#: Longest line a table may have: far beyond any real table, small enough that refusing a
#: garbage file costs one block read.
MAX_LINE_BYTES = 1 << 20

_BLOCK = 1 << 22
#: Data lines whose field count is checked before pandas reads the file (pandas itself
#: refuses surplus fields on every line after the first).
_PROBE_LINES = 64
#: Integers written as such, optionally with a zero fraction (``12`` or ``12.0``, as tools
#: that wrote the column through a float print them); exponents are refused, since an id
#: printed as ``1.23457e+06`` has lost its digits.
_INTEGER_TEXT = re.compile(r"\s*([+-]?\d+)(?:\.0*)?\s*")
_INT64 = (-(2**63), 2**63 - 1)


def _plural(n, word):
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def check_text(path, what="table"):
    """Check that ``path`` is a complete UTF-8 text file with lines of sane length.

    Parameters
    ----------
    path : path
    what : str
        What the file should be (``"CSV table"``, ``"LAMMPS text dump"``), for the
        messages.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    InputError
        The file is missing, a folder, empty, binary (a NUL byte), not UTF-8, has a line
        longer than :data:`MAX_LINE_BYTES`, or its last line has no line break (cut off).
    """
    path = Path(path)
    if not path.exists():
        raise InputError("the file does not exist", path)
    if not path.is_file():
        raise InputError("is not a file", path)
    decoder = codecs.getincrementaldecoder("utf-8")()
    offset, line_start, line_no, last, blank = 0, 0, 1, b"", True
    with open(path, "rb") as fh:
        while True:
            block = fh.read(_BLOCK)
            if not block:
                break
            nul = block.find(b"\x00")
            if nul >= 0:
                raise InputError(f"is not a text {what} (it holds binary data: a NUL byte "
                                 f"at byte {offset + nul})", path)
            try:
                decoder.decode(block)
            except UnicodeDecodeError as exc:
                raise InputError(f"is not a {what}: it is not UTF-8 text (byte "
                                 f"0x{block[exc.start]:02x} at byte {offset + exc.start})",
                                 path) from None
            if blank and block.strip():
                blank = False
            breaks = np.flatnonzero(np.frombuffer(block, dtype=np.uint8) == 10) + offset
            if len(breaks):
                starts = np.concatenate([[line_start], breaks[:-1] + 1])
                longest = int(np.argmax(breaks - starts))
                if breaks[longest] - starts[longest] > MAX_LINE_BYTES:
                    raise InputError(f"is not a {what}: line {line_no + longest} is longer "
                                     f"than {MAX_LINE_BYTES} bytes", path)
                line_no += len(breaks)
                line_start = int(breaks[-1]) + 1
            offset += len(block)
            if offset - line_start > MAX_LINE_BYTES:
                raise InputError(f"is not a {what}: line {line_no} is longer than "
                                 f"{MAX_LINE_BYTES} bytes", path)
            last = block[-1:]
    try:
        decoder.decode(b"", final=True)
    except UnicodeDecodeError:
        raise InputError(f"is not a {what}: it is not UTF-8 text (it ends inside a "
                         "character)", path) from None
    if blank:
        raise InputError(f"the file is empty; expected a {what}", path)
    if last != b"\n":
        raise InputError(f"the last line (line {line_no}) does not end with a line break, "
                         "so the file looks cut off (if it is complete, end it with a line "
                         "break)", path)
    return path


def _records(fh, sep):
    """``(line number, fields)`` of the non-blank records of an open text file.

    With a separator the ``csv`` module splits them (a quoted field may hold the
    separator or a line break; it stops at ``csv.field_size_limit()``, 128 KiB unless
    changed, so an unclosed quote cannot make it read a whole large file).
    """
    if sep is None:
        for line_no, line in enumerate(fh, 1):
            if line.strip():
                yield line_no, line.split()
        return
    reader = csv.reader(fh, delimiter=sep, skipinitialspace=True)
    while True:
        try:
            fields = next(reader)
        except StopIteration:
            return
        if any(f.strip() for f in fields):
            yield reader.line_num, fields


def _header_and_probe(path, sep, header, source):
    """The header fields (or None) and the widest of the first data lines, in fields."""
    names, widest, where, rows = None, 0, 0, 0
    with open(path, encoding="utf-8", newline="") as fh:
        try:
            for line_no, fields in _records(fh, sep):
                if header and names is None:
                    names = [f.strip() for f in fields]
                    continue
                if len(fields) > widest:
                    widest, where = len(fields), line_no
                rows += 1
                if rows >= _PROBE_LINES:
                    break
        except csv.Error as exc:
            raise InputError(f"cannot be read as CSV ({exc}; an unclosed quote?)",
                             source) from None
    if header and names is not None and widest > len(names):
        raise InputError(f"line {where} has {widest} fields but the header has "
                         f"{len(names)}", source)
    return names, widest


def _pandas_reason(exc):
    text = str(exc).strip()
    m = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", text)
    if m:
        return f"line {m.group(2)} has {m.group(3)} fields where {m.group(1)} are expected"
    return text.splitlines()[-1] if text else type(exc).__name__


def _frame(open_text, source, sep, header, skipinitialspace, dtype=None, usecols=None,
           keep_default_na=True):
    kw = {"sep": r"\s+" if sep is None else sep, "header": 0 if header else None,
          "index_col": False, "engine": "c"}
    if sep is not None:
        kw["skipinitialspace"] = skipinitialspace
    try:
        with warnings.catch_warnings():
            # pandas warns (and drops data) where a row is longer than the header; the
            # probe has refused that for the first lines and pandas refuses the others
            warnings.simplefilter("error", pd.errors.ParserWarning)
            with open_text() as fh:
                return pd.read_csv(fh, dtype=dtype, usecols=usecols,
                                   keep_default_na=keep_default_na, **kw)
    except pd.errors.EmptyDataError:
        raise InputError("the file is empty", source) from None
    except (pd.errors.ParserError, pd.errors.ParserWarning, UnicodeDecodeError,
            ValueError) as exc:
        kind = "CSV" if sep == "," else "a table"
        raise InputError(f"cannot be read as {kind} ({_pandas_reason(exc)})",
                         source) from None


def _describe(columns, limit=8):
    shown = ", ".join(repr(str(c)) for c in columns[:limit])
    more = f" and {len(columns) - limit} more" if len(columns) > limit else ""
    return (shown + more) or "no columns"


def _missing(value):
    return value is None or (isinstance(value, float) and np.isnan(value)) or \
        (isinstance(value, str) and not value.strip())


def _not_integer(column, value, k):
    """The sentence for a value of an integer column that is not an integer."""
    try:
        number = not _missing(value) and np.isfinite(float(value))
    except (TypeError, ValueError):
        number = False
    if number:
        return (f"column {str(column)!r} must hold integer ids, found {value!r} in data row "
                f"{k + 1} (integers are read exactly, never through a float)")
    shown = "" if _missing(value) else f" ({value!r})"
    return f"column {str(column)!r} has a missing or non-numeric value{shown} in data row {k + 1}"


def to_integers(frame, column, source, reread=None):
    """Column ``column`` of ``frame`` as exact int64 values.

    Parameters
    ----------
    frame : pandas.DataFrame
    column : str or int
    source : str or path
        Named in the messages.
    reread : callable, optional
        ``reread(column)`` returns the column as text (pandas ``dtype=str``). Needed where
        pandas has already turned the column into floats (a missing value or a decimal
        point in it), so that the digits are taken from the file, not from a float.

    Returns
    -------
    numpy.ndarray of int64

    Raises
    ------
    InputError
        A value is missing, not an integer (text, ``1.5``, ``1e20``, ``nan``) or outside
        the 64-bit range; the message names the column and the data row.
    """
    col = frame[column]
    if pd.api.types.is_integer_dtype(col.dtype) and not pd.api.types.is_unsigned_integer_dtype(
            col.dtype):
        return col.to_numpy(dtype=np.int64)
    if pd.api.types.is_unsigned_integer_dtype(col.dtype):
        values = col.to_numpy()
        big = np.flatnonzero(values > np.uint64(_INT64[1]))
        if len(big):
            raise InputError(f"column {str(column)!r} has the integer {values[big[0]]} in "
                             f"data row {big[0] + 1}, beyond the 64-bit range", source)
        return values.astype(np.int64)
    if pd.api.types.is_float_dtype(col.dtype) and reread is not None:
        text = reread(column)
    else:
        text = col
    out = np.empty(len(text), dtype=np.int64)
    for k, value in enumerate(text.tolist()):
        if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
            n = int(value)
        else:
            m = _INTEGER_TEXT.fullmatch(value) if isinstance(value, str) else None
            if m is None:
                raise InputError(_not_integer(column, value, k), source)
            n = int(m.group(1))
        if not _INT64[0] <= n <= _INT64[1]:
            raise InputError(f"column {str(column)!r} has the integer {n} in data row "
                             f"{k + 1}, beyond the 64-bit range", source)
        out[k] = n
    return out


def to_floats(frame, column, source):
    """Column ``column`` of ``frame`` as finite float64 values.

    Raises
    ------
    InputError
        A value is missing, not a number or not finite; the message names the column and
        the data row.
    """
    col = frame[column]
    if pd.api.types.is_bool_dtype(col.dtype):
        values = np.full(len(col), np.nan)
    elif pd.api.types.is_numeric_dtype(col.dtype):
        values = col.to_numpy(dtype=np.float64)
    else:
        values = pd.to_numeric(col, errors="coerce").to_numpy(dtype=np.float64)
    bad = ~np.isfinite(values)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raw = col.iloc[k]
        shown = "" if _missing(raw) else f" ({raw!r})"
        raise InputError(f"column {str(column)!r} has a missing or non-numeric value{shown} "
                         f"in data row {k + 1} (finite numbers are needed)", source)
    return values


def _table(open_text, source, *, required, numeric, integer, header, sep, what,
           min_rows, skipinitialspace, names):
    frame = _frame(open_text, source, sep, header, skipinitialspace)
    if header:
        frame.columns = [str(c).strip() for c in frame.columns]
    if names is not None:
        if frame.shape[1] < len(required):
            raise InputError(f"has {_plural(frame.shape[1], 'column')}; a {what} needs "
                             f"{len(required)}: {', '.join(map(str, names[:len(required)]))}",
                             source)
        frame.columns = [names[k] if k < len(names) else f"extra{k - len(names)}"
                         for k in range(frame.shape[1])]
    missing = [c for c in required if c not in frame.columns]
    if missing:
        raise InputError(f"missing column{'s' if len(missing) > 1 else ''} "
                         f"{', '.join(repr(str(c)) for c in missing)} (found: "
                         f"{_describe(list(frame.columns))})", source)
    if len(frame) < min_rows:
        raise InputError("has a header but no rows" if header and min_rows == 1 else
                         f"has {_plural(len(frame), 'data row')}; a {what} needs at least "
                         f"{min_rows}", source)

    def reread(column):
        k = list(frame.columns).index(column)
        # the text as written: "nan" stays "nan", so the message can quote it
        text = _frame(open_text, source, sep, header, skipinitialspace, dtype=str,
                      usecols=[k], keep_default_na=False)
        return text.iloc[:, 0]

    out = frame.copy() if (numeric or integer) else frame
    for c in integer:
        if c in frame.columns:
            out[c] = to_integers(frame, c, source, reread)
    for c in numeric:
        if c in frame.columns and c not in integer:
            out[c] = to_floats(frame, c, source)
    return out


def read_table(path, *, required=(), numeric=(), integer=(), header=True, sep=",",
               what="table", min_rows=1, skipinitialspace=True, names=None):
    """Read a text table safely: every fault is one InputError naming the file.

    Parameters
    ----------
    path : path
    required : sequence of str (or int without a header)
        Columns that must be present.
    numeric : sequence
        Columns converted to finite float64 (those of them present).
    integer : sequence
        Columns converted to exact int64 (those of them present): ids, counts, frames.
    header : bool
        Whether the first line names the columns. Without one the columns are numbered
        0, 1, ... (or named by ``names``).
    sep : str or None
        Field separator; ``None`` for runs of whitespace.
    what : str
        What the file should be (``"particles table"``), for the messages.
    min_rows : int
        Fewest data rows accepted.
    skipinitialspace : bool
        Ignore spaces after a separator (``a, b``).
    names : sequence of str, optional
        Column names for a table without a header, in order; with it, ``required`` are
        names and the table must have at least ``len(required)`` columns.

    Returns
    -------
    pandas.DataFrame
        Column names stripped of spaces; the ``numeric`` and ``integer`` columns converted,
        the others as pandas read them.

    Raises
    ------
    InputError
        See :func:`check_text` for the bytes; besides: a required column missing or given
        twice, a row with more fields than the header, a quoting error, too few rows, or a
        bad value in a converted column.
    """
    path = check_text(path, what)
    header_names, _ = _header_and_probe(path, sep, header, path)
    if header:
        dup = sorted({c for c in header_names if header_names.count(c) > 1
                      and (c in required or c in numeric or c in integer)})
        if dup:
            raise InputError(f"column {dup[0]!r} is given more than once in the header",
                             path)
        missing = [c for c in required if c not in header_names]
        if missing:
            # checked on the header line alone, before pandas reads a possibly huge file
            raise InputError(f"missing column{'s' if len(missing) > 1 else ''} "
                             f"{', '.join(repr(str(c)) for c in missing)} (found: "
                             f"{_describe(header_names)})", path)

    def open_text():
        return open(path, encoding="utf-8", newline="")

    return _table(open_text, path, required=required, numeric=numeric, integer=integer,
                  header=header, sep=sep, what=what, min_rows=min_rows,
                  skipinitialspace=skipinitialspace, names=names)


def parse_table(text, source, *, required=(), numeric=(), integer=(), header=True,
                sep=None, what="table", min_rows=0, names=None):
    """:func:`read_table` for text already read and checked (a section of a dump).

    ``text`` must hold whole lines; ``source`` is named in the messages. The checks of
    :func:`check_text` are the caller's.
    """
    def open_text():
        return io.StringIO(text)

    if not text.strip():
        cols = list(names) if names is not None else []
        return pd.DataFrame({c: np.zeros(0) for c in cols})
    return _table(open_text, source, required=required, numeric=numeric, integer=integer,
                  header=header, sep=sep, what=what, min_rows=min_rows,
                  skipinitialspace=False, names=names)


def read_key_values(path, sep=",", what="parameter file"):
    """A parameter file of ``key<sep>value`` lines as a dict of stripped strings.

    Lines with fewer than two fields are skipped; anything after the value (a comment
    column) is ignored. ``sep=None`` splits on whitespace.

    Raises
    ------
    InputError
        See :func:`check_text` (missing, binary, not UTF-8, cut off).
    """
    path = check_text(path, what)
    out = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        parts = [p.strip() for p in (line.split() if sep is None else line.split(sep))]
        if len(parts) >= 2 and parts[0]:
            out[parts[0]] = parts[1]
    return out


def key_float(values, key, source, default=None, positive=False):
    """The number under ``key`` of a :func:`read_key_values` dict.

    Parameters
    ----------
    values : dict
    key : str
    source : path
        The parameter file, named in the messages.
    default : float, optional
        Returned when the key is absent; without one an absent key is an error.
    positive : bool
        Require a value > 0.

    Raises
    ------
    InputError
        The key is absent (without a default), or its value is not a finite number (or
        not positive when required).
    """
    if key not in values:
        if default is None:
            raise InputError(f"has no {key!r} entry", source)
        return float(default)
    text = values[key]
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not np.isfinite(value):
        raise InputError(f"{key!r} is {text!r}, not a finite number", source)
    if positive and value <= 0:
        raise InputError(f"{key!r} is {text}, but it must be positive", source)
    return value
