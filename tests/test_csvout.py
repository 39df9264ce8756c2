"""The fast CSV writer against pandas' to_csv, byte for byte."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hexaid.io.csvout import frame_to_csv


def _frame(n: int = 2000, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    df = pd.DataFrame({f"d_{k}@tau=0.{k}": rng.normal(0.0, 10.0 ** rng.integers(-9, 9), n)
                       for k in range(6)})
    df.iloc[3, 0], df.iloc[4, 1], df.iloc[5, 2] = -0.0, np.inf, -np.inf
    df.iloc[6, 3], df.iloc[7, 4], df.iloc[8, 5] = 1e-300, 123456789.0, 5e-7
    return df


@pytest.mark.parametrize("fmt", ["%.6g", "%.3f", "%.9e"])
def test_equals_pandas(fmt):
    df = _frame()
    assert frame_to_csv(df, fmt) == df.to_csv(index=False, float_format=fmt)


@pytest.mark.parametrize("case", ["nan", "int", "quoted", "empty"])
def test_other_frames_as_pandas(case):
    df = _frame(50)
    if case == "nan":
        df.iloc[2, 2] = np.nan
    elif case == "int":
        df["n"] = np.arange(len(df))
    elif case == "quoted":
        df = df.rename(columns={df.columns[0]: 'a,"b"'})
    else:
        df = df.iloc[:0]
    assert frame_to_csv(df) == df.to_csv(index=False, float_format="%.6g")


def test_equals_pandas_over_several_blocks():
    """Rows are formatted in blocks: a table of a few blocks and a ragged last one."""
    from hexaid.io import csvout

    df = _frame(2 * csvout._BLOCK_ROWS + 123, seed=1)
    assert frame_to_csv(df) == df.to_csv(index=False, float_format="%.6g")


def test_two_processes_write_the_same_text(monkeypatch):
    """Long tables are formatted in two halves on two processes: the same bytes."""
    from hexaid.io import csvout

    monkeypatch.setattr(csvout, "_PARALLEL_ROWS", 1000)
    df = _frame(2 * csvout._BLOCK_ROWS + 1001, seed=2)
    df.iloc[30_000, 2] = np.nan
    cols = [df[c].to_numpy() for c in df.columns]
    names = list(df.columns)
    two = csvout.columns_to_csv(names, cols, jobs=2)
    assert two == csvout.columns_to_csv(names, cols, jobs=1)
    assert two == df.to_csv(index=False, float_format="%.6g")
