"""The fast CSV writer against pandas' own writer and reader."""

import numpy as np
import pandas as pd
from hypothesis import given, settings
from hypothesis import strategies as st

from mesoloop._csv import IdLists, write_columns

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(-2**62, 2**62), floats, st.booleans(),
                          st.sampled_from(["L3", "L4", "L6+", "L<3"]),
                          st.lists(st.integers(-10**9, 10**9), max_size=6)),
                min_size=1, max_size=40))
def test_round_trip(tmp_path_factory, rows):
    path = tmp_path_factory.mktemp("csv") / "t.csv"
    ints, fl, flags, words, lists = map(list, zip(*rows))
    offsets = np.concatenate([[0], np.cumsum([len(x) for x in lists])])
    flat = np.array([v for x in lists for v in x], dtype=np.int64)
    write_columns(path, [("i", np.array(ints)), ("f", np.array(fl)), ("b", np.array(flags)),
                         ("t", np.array(words)), ("ids", IdLists(offsets, flat))])
    back = pd.read_csv(path, keep_default_na=False, dtype={"ids": str, "t": str, "f": str})
    assert back["i"].tolist() == ints
    assert back["b"].tolist() == flags
    assert back["t"].tolist() == words
    assert back["ids"].tolist() == [" ".join(map(str, x)) for x in lists]
    got = np.array([float(x) for x in back["f"].astype(str)])
    want = np.array(fl)
    with np.errstate(invalid="ignore"):  # inf - inf where both are infinite
        same = (np.isnan(got) & np.isnan(want)) | (got == want) | \
            (np.abs(got - want) <= 5e-10 * np.abs(want))
    assert same.all(), (got[~same], want[~same])


def test_matches_format_spec(tmp_path):
    rng = np.random.default_rng(0)
    v = rng.lognormal(0, 20, 2000) * rng.choice([-1, 1], 2000)
    write_columns(tmp_path / "f.csv", [("v", v)])
    lines = (tmp_path / "f.csv").read_text().splitlines()[1:]
    for text, x in zip(lines, v):
        assert float(text) == float(f"{x:.9e}") or abs(float(text) - x) <= 5e-10 * abs(x)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.text(alphabet=st.sampled_from(list('ab,"\n\r x;')), max_size=8),
                min_size=1, max_size=20))
def test_text_that_needs_quoting_round_trips(tmp_path_factory, words):
    # a text column with separators, quotes and line breaks, and such a column name
    path = tmp_path_factory.mktemp("csv") / "q.csv"
    write_columns(path, [('name, "quoted"', np.array(words, dtype=object)),
                         ("k", np.arange(len(words)))])
    back = pd.read_csv(path, keep_default_na=False, dtype=str)
    assert list(back.columns) == ['name, "quoted"', "k"]
    assert back['name, "quoted"'].tolist() == words
    assert back["k"].tolist() == [str(k) for k in range(len(words))]
