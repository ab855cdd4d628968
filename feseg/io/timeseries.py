"""Reading a run's diagnostics over time (``diagnostics.csv`` columns, :func:`feseg.io.output.
read_csv`): when two series cross, and at what rate a series grows or decays.

One definition of each for the demos and the benchmarks that compare runs."""

from __future__ import annotations

import math

import numpy as np


def crossing(t: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """The first t where a - b changes sign from negative to non-negative (linear
    interpolation between the outputs), e.g. y_com,light = y_com,heavy; inf if it never does."""
    d = np.asarray(a) - np.asarray(b)
    idx = np.flatnonzero((d[:-1] < 0) & (d[1:] >= 0))
    if idx.size == 0:
        return math.inf
    i = idx[0]
    return float(t[i] - d[i] * (t[i + 1] - t[i]) / (d[i + 1] - d[i]))


def first_reaching(t: np.ndarray, v: np.ndarray, level: float) -> float:
    """The first t where v reaches ``level`` (v(t) >= level, linear interpolation between the
    outputs), e.g. the lid mean of a species reaching its mean fraction; t[0] if v starts
    there, inf if it never does."""
    v = np.asarray(v)
    idx = np.flatnonzero(v >= level)
    if idx.size == 0:
        return math.inf
    i = idx[0]
    if i == 0:
        return float(t[0])
    return float(t[i - 1] + (level - v[i - 1]) * (t[i] - t[i - 1]) / (v[i] - v[i - 1]))


def e_folding_rate(t: np.ndarray, e: np.ndarray, t0: float, t1: float) -> float:
    """The least-squares slope of ln e over t0 <= t <= t1 (the positive outputs there): the
    e-folding rate of e, 2 sigma for an energy growing as e^{2 sigma t}; nan with fewer than
    two points."""
    m = (t >= t0) & (t <= t1) & (e > 0)
    return float(np.polyfit(t[m], np.log(e[m]), 1)[0]) if m.sum() >= 2 else math.nan
