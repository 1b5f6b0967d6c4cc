"""Reading and selecting a table of meso-structural indexes for the statistics.

The table is a CSV file with a header row. It must hold the eight index columns of the
paper's Table 2 (:data:`INDEX_COLUMNS`) and may hold any of the macro columns
(:data:`MACRO_COLUMNS`); every other column is ignored, except ``method`` (which
recognition method made a row, e.g. ``graph`` or ``image``), which rows can be selected by.

Index values may be fractions (0.3422) or percentages (34.22, or the text ``34.22%``);
see :func:`read_index_table` for how the two are told apart. The principal component
analysis works on correlations, so the choice changes no statistic; it is recorded so that
tables written back are in fractions throughout.
"""

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .._tables import read_table
from ..errors import InputError
# the index, macro and strain column names belong to the run directory's contract
from ..rundir import INDEX_COLUMNS, MACRO_COLUMNS, STRAIN_COLUMNS

__all__ = [
    "INDEX_COLUMNS",
    "MACRO_COLUMNS",
    "STRAIN_COLUMNS",
    "IndexTable",
    "read_index_table",
    "index_table_from_frame",
    "select_rows",
]


# Fractions of a whole may exceed 1 by rounding only; anything above this is a percentage.
_FRACTION_MAX = 1.0 + 1e-6


@dataclass(frozen=True)
class IndexTable:
    """A validated table of meso-structural indexes and macro-mechanical values.

    Attributes
    ----------
    indexes : pandas.DataFrame, shape (n, p)
        The variables: the columns of :data:`INDEX_COLUMNS` as fractions (0 to 1), or the
        columns chosen (``columns=``), float64.
    macro : pandas.DataFrame, shape (n, k)
        The macro columns present (a subset of :data:`MACRO_COLUMNS`, in that order), as
        in the file, float64. ``k`` may be 0.
    labels : pandas.DataFrame, shape (n, j)
        Columns kept to label rows in written tables (``snapshot``, ``method``,
        ``axial_strain`` where present).
    source : str
        What the rows are, used in error messages: the file (or description) they came
        from and, after a selection, which of its rows, e.g.
        ``indexes.csv (12 rows of method 'graph')``, so that a message about the number of
        rows is not read as one about the file.
    index_unit : {"fraction", "percent"}
        How the index values were written in the source.
    notes : tuple of str
        What was done to the input on reading (e.g. a unit conversion), for the record.
    file : str
        The file (or description) alone.
    selection : tuple of str
        The selections applied, in order (e.g. ``"of method 'graph'"``).
    """

    indexes: pd.DataFrame
    macro: pd.DataFrame
    labels: pd.DataFrame
    source: str
    index_unit: str
    notes: tuple = field(default=())
    file: str = ""
    selection: tuple = field(default=())

    @property
    def n_rows(self):
        """Number of rows (samples)."""
        return len(self.indexes)


def _read_csv(path):
    """The table as text columns, read by the shared safe reader (one InputError a fault)."""
    return read_table(path, what="CSV file", min_rows=0, skipinitialspace=True)


def _described(file, n, selection):
    """``file (n rows of method 'graph' ...)``: what a selection of a file's rows is."""
    if not selection:
        return str(file)
    return f"{file} ({n} row{'s' if n != 1 else ''} {' '.join(selection)})"


def _numeric_column(frame, name, source, file_rows):
    """Column ``name`` as float64; text such as ``34.22%`` becomes 34.22 (percent).

    ``file_rows`` are the rows' data-row numbers in the file, for the messages.
    """
    col = frame[name]
    had_percent = False
    if not pd.api.types.is_numeric_dtype(col):
        text = col.astype("string").str.strip()
        had_percent = bool(text.str.endswith("%").fillna(False).any())
        text = text.str.rstrip("%")
        values = pd.to_numeric(text, errors="coerce")
        bad = values.isna() & text.notna() & (text != "")
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise InputError(
                f"column {name!r} has a non-numeric value {col.iloc[row]!r} in data row "
                f"{file_rows[row]}",
                source=source,
            )
        col = values
    return col.astype("float64"), had_percent


def index_table_from_frame(frame, source="<table>", method=None, columns=None):
    """Validate a DataFrame of indexes and build an :class:`IndexTable`.

    Parameters
    ----------
    frame : pandas.DataFrame
        One row per sample, with the columns of :data:`INDEX_COLUMNS` and optionally those
        of :data:`MACRO_COLUMNS`; other columns are ignored.
    source : str, optional
        Name used in error messages (normally the file name).
    method : str, optional
        Keep only rows whose ``method`` column equals this (e.g. ``"graph"``). Required
        when the table has a ``method`` column with more than one value, since rows from
        two recognition methods are not independent samples of one test.
    columns : sequence of str, optional
        The variables of the Pearson matrix and the PCA (default :data:`INDEX_COLUMNS`):
        any numeric columns of the table, e.g. the measures beside the loops. The
        fraction-or-percent reading applies to the columns of :data:`INDEX_COLUMNS`
        among them; the others are taken as they are.

    Returns
    -------
    IndexTable

    Raises
    ------
    InputError
        A column is missing, a value is not a number, NaN or negative, an index is above
        100 %, or the ``method`` selection is missing or matches no row.

    Notes
    -----
    Index values are read as percentages when any index value exceeds 1 (more than a
    rounding excess) or any is written with a ``%`` sign; otherwise as fractions. A table
    of fractions whose every value is at most 1 is thus never mistaken for percentages,
    but a table of percentages whose every value is at most 1 % would be; such a table
    (every loop type under 1 %) cannot occur when the four number fractions sum to 1.
    """
    frame = frame.copy()
    frame.columns = [str(c).strip() for c in frame.columns]
    variables = tuple(INDEX_COLUMNS) if columns is None else _variables(columns, source)
    indexes_in = tuple(c for c in variables if c in INDEX_COLUMNS)
    missing = [c for c in variables if c not in frame.columns]
    if missing:
        raise InputError(
            f"required column(s) {', '.join(repr(c) for c in missing)} missing "
            f"(found: {', '.join(map(repr, frame.columns)) or 'no columns'})",
            source=source,
        )
    file = str(source)
    frame, file_rows, selection, source = _select_method(frame, method, source)
    notes = []
    if columns is not None:
        frame, file_rows = _drop_empty(frame, [c for c in variables if c not in INDEX_COLUMNS],
                                       source, file_rows, notes)
    if len(frame) == 0:
        raise InputError("has a header but no data rows", source=source)
    cols, any_percent_sign = _finite_columns(frame, source, file_rows, variables, indexes_in)
    idx, percent, more = _as_fractions(pd.DataFrame({c: cols[c] for c in indexes_in}),
                                       any_percent_sign, source, file_rows)
    notes += more
    if columns is not None:
        idx = pd.DataFrame({c: (idx[c] if c in indexes_in else cols[c]) for c in variables})
    macro = pd.DataFrame({c: cols[c] for c in MACRO_COLUMNS if c in cols})
    label_names = [c for c in ("snapshot", "method") if c in frame.columns]
    labels = frame[label_names].reset_index(drop=True)
    _refuse_repeats(labels, idx, macro, file_rows, source)
    if "axial_strain" in macro.columns:
        labels = labels.assign(axial_strain=macro["axial_strain"].to_numpy())
    return IndexTable(
        indexes=idx,
        macro=macro,
        labels=labels,
        source=str(source),
        index_unit="percent" if percent else "fraction",
        notes=tuple(notes),
        file=file,
        selection=selection,
    )


def _select_method(frame, method, source):
    """The rows of one loop method: ``(frame, file_rows, selection, source)``.

    ``file_rows`` are the kept rows' data-row numbers in the file, so that a message names
    the row the user can find; ``source`` then describes the selection too.
    """
    file = str(source)
    selection = ()
    file_rows = np.arange(1, len(frame) + 1)
    if "method" in frame.columns:
        methods = frame["method"].astype("string").str.strip()
        present = sorted(set(methods.dropna()))
        if method is None:
            if len(present) > 1:
                raise InputError(
                    f"holds rows of several methods ({', '.join(present)}); choose one "
                    "(--method / method=)",
                    source=source,
                )
        else:
            keep = (methods == str(method)).fillna(False).to_numpy()
            if not keep.any():
                raise InputError(
                    f"no row has method {method!r} (methods present: "
                    f"{', '.join(present) or 'none'})",
                    source=source,
                )
            frame = frame.loc[keep].reset_index(drop=True)
            file_rows = file_rows[keep]
            selection = (f"of method {str(method)!r}",)
            source = _described(file, len(frame), selection)
    elif method is not None:
        raise InputError(
            f"has no 'method' column, so rows of method {method!r} cannot be chosen",
            source=source,
        )
    return frame, file_rows, selection, source

def _drop_empty(frame, names, source, file_rows, notes):
    """Leave out the rows where one of the chosen measure columns ``names`` has no value
    (the transitions on the first snapshot), saying so in ``notes``."""
    for name in names:
        values, _ = _numeric_column(frame, name, source, file_rows)
        empty = values.isna().to_numpy()
        if empty.any() and not empty.all():
            notes.append(f"{int(empty.sum())} row(s) without a value of {name!r} left out")
            frame = frame.loc[~empty].reset_index(drop=True)
            file_rows = file_rows[~empty]
    return frame, file_rows


def _finite_columns(frame, source, file_rows, variables=INDEX_COLUMNS,
                    indexes_in=INDEX_COLUMNS):
    """The variables (the index columns unless chosen) and the macro columns as finite
    numbers, and whether an index value was written with a ``%`` sign."""
    cols = {}
    any_percent_sign = False
    for name in tuple(variables) + tuple(c for c in MACRO_COLUMNS if c in frame.columns
                                         and c not in variables):
        values, had_percent = _numeric_column(frame, name, source, file_rows)
        if name in indexes_in:
            any_percent_sign |= had_percent
        nan = np.flatnonzero(~np.isfinite(values.to_numpy()))
        if nan.size:
            raise InputError(
                f"column {name!r} has a missing or non-finite value in data row "
                f"{file_rows[nan[0]]}",
                source=source,
            )
        cols[name] = values.reset_index(drop=True)
    return cols, any_percent_sign


def _as_fractions(idx, percent_sign, source, file_rows):
    """``(indexes as fractions, whether they were percentages, notes)``; see the Notes of
    :func:`index_table_from_frame`."""
    if idx.shape[1] == 0:
        return idx, False, []  # no index among the chosen columns
    if (idx.to_numpy() < 0).any():
        r, c = np.argwhere(idx.to_numpy() < 0)[0]
        raise InputError(
            f"column {idx.columns[c]!r} has a negative index {idx.iat[r, c]} in data row "
            f"{file_rows[r]}",
            source=source,
        )
    percent = percent_sign or float(idx.to_numpy().max()) > _FRACTION_MAX
    if not percent:
        return idx, False, []
    if float(idx.to_numpy().max()) > 100.0 + 1e-4:
        raise InputError(
            f"an index value is above 100 % ({idx.to_numpy().max():g})", source=source
        )
    return idx / 100.0, True, ["index values read as percentages and converted to fractions"]


def _refuse_repeats(labels, idx, macro, file_rows, source):
    """Refuse a table that holds a row twice: a (snapshot, method) pair given twice, or,
    without a snapshot column, a row whose every value repeats an earlier one. The
    statistics count each row as an observation: a table given twice would halve the
    p-values without a word."""
    if "snapshot" in labels.columns:
        keys = labels[[c for c in ("snapshot", "method") if c in labels.columns]].astype(str)
        what = "snapshot and method" if "method" in keys.columns else "snapshot"
    else:
        keys = pd.concat([idx, macro], axis=1)
        what = "values"
    dup = keys.duplicated(keep=False).to_numpy()
    if dup.any():
        first = int(np.flatnonzero(dup)[0])
        same = np.flatnonzero((keys == keys.iloc[first]).all(axis=1).to_numpy())
        n_rep = int(keys.duplicated().sum())
        shown = ", ".join(f"{c} {keys.iat[first, k]}" for k, c in enumerate(keys.columns)) \
            if what != "values" else "all values equal"
        raise InputError(f"data rows {file_rows[same[0]]} and {file_rows[same[1]]} are the "
                         f"same observation ({shown}; {n_rep} repeated row(s) in all): each "
                         "row counts once in the statistics, so a repeated one would make "
                         "them look surer than they are; remove the repeats", source=source)


def _variables(columns, source):
    """The chosen variables: names, each once, at least two."""
    names = columns.split(",") if isinstance(columns, str) else list(columns)
    names = [str(c).strip() for c in names if str(c).strip()]
    dup = sorted({c for c in names if names.count(c) > 1})
    if dup:
        raise InputError(f"column {dup[0]!r} is named twice in --columns", source=source)
    if len(names) < 2:
        raise InputError("--columns needs at least two columns for a correlation",
                         source=source)
    return tuple(names)


def read_index_table(path, method=None, columns=None):
    """Read a CSV table of meso-structural indexes.

    Parameters
    ----------
    path : str or os.PathLike
        A CSV file with a header row: the eight columns of :data:`INDEX_COLUMNS`
        (fractions or percentages), any of :data:`MACRO_COLUMNS`, and any other columns
        (ignored). The pipeline's ``indexes.csv`` is such a file.
    method : str, optional
        Keep only the rows of this recognition method (``method`` column).
    columns : sequence of str or str, optional
        The variables (default the eight indexes; see :func:`index_table_from_frame`).

    Returns
    -------
    IndexTable

    Raises
    ------
    InputError
        The file is missing, empty, not CSV, or its content fails
        :func:`index_table_from_frame`.
    """
    frame = _read_csv(path)
    return index_table_from_frame(frame, source=str(path), method=method, columns=columns)


def _strain_range(lo, hi):
    """A strain range in words: ``in [0.001, 0.02]``, ``at most 0.02``, ``at least 0.001``."""
    if lo is not None and hi is not None:
        return f"in [{float(lo):g}, {float(hi):g}]"
    return f"at most {float(hi):g}" if hi is not None else f"at least {float(lo):g}"


def select_rows(table, min_axial_strain=None, max_axial_strain=None):
    """Keep the rows whose axial strain lies in a closed range.

    Parameters
    ----------
    table : IndexTable
    min_axial_strain, max_axial_strain : float, optional
        Inclusive bounds, in the units of the table's ``axial_strain`` column (a fraction
        in the project's files: 0.02 is 2 %). A bound is widened by 1e-9 of its size so
        that 0.02 keeps a row written as 0.020000000001.

    Returns
    -------
    IndexTable
        The selected rows (the table itself when no bound is given).

    Raises
    ------
    InputError
        A bound is given but the table has no ``axial_strain`` column, or no row is left.
    """
    if min_axial_strain is None and max_axial_strain is None:
        return table
    if "axial_strain" not in table.macro.columns:
        raise InputError(
            "has no 'axial_strain' column, so rows cannot be selected by axial strain",
            source=table.source,
        )
    eps = table.macro["axial_strain"].to_numpy()
    keep = np.ones(eps.shape, bool)
    if min_axial_strain is not None:
        lo = float(min_axial_strain)
        keep &= eps >= lo - 1e-9 * max(abs(lo), 1e-12)
    if max_axial_strain is not None:
        hi = float(max_axial_strain)
        keep &= eps <= hi + 1e-9 * max(abs(hi), 1e-12)
    bounds = _strain_range(min_axial_strain, max_axial_strain)
    if not keep.any():
        raise InputError(
            f"no row has an axial strain {bounds} "
            f"(the column spans {eps.min():g} to {eps.max():g})",
            source=table.source,
        )

    def sub(frame):
        return frame.loc[keep].reset_index(drop=True)

    selection = table.selection + (f"with axial strain {bounds}",)
    file = table.file or table.source
    return IndexTable(
        indexes=sub(table.indexes),
        macro=sub(table.macro),
        labels=sub(table.labels),
        source=_described(file, int(keep.sum()), selection),
        index_unit=table.index_unit,
        notes=table.notes,
        file=file,
        selection=selection,
    )
