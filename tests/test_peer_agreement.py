"""feseg against the independent method-of-lines peer (benchmarks/baselines/mol_chute.py).

The main case (binary R = 2, 25 deg, 50/50 mixed, from rest) to t = 500, which covers the
spin-up (v_avg peaks near t = 500), the dilation of the layer and the first third of the
segregation. feseg: P2, adaptive BDF2 at its default tolerances; the peer: finite volumes with
exponential fitting, solve_ivp BDF (rtol 1e-4), h updated every 1.0, and the same |gdot|
regularisation eps = 1e-5 as feseg. Both on 50 and 100 cells (about 6 s in total).

Tolerances (measured differences in brackets, 100 cells):
the converged reference (feseg P2, 1600 cells, tolerances 1e-6; benchmarks/work_precision.py)
puts each solver's own error over 0 <= t <= 500 at
* feseg, 100 cells: h 2.6e-3 d (the first-order surface error of phi, docs/numerics-1d.md),
  y_com 2.9e-3 d, v_avg 1.0e-3 relative;
* peer, 100 cells: h 4.8e-4 d, y_com 8.3e-4 d, v_avg 5.2e-4 relative. Its h-update lag (h
  frozen over each interval of 1.0, column masses extrapolated) moves v_avg by ~1e-4 (its
  docstring); its second-order finite volumes carry the rest.
So the two may differ by about the sum: the bounds below are ~1.5-2x the sums
[h 3.1e-3 d, y_com 2.5e-3 d, v_avg 1.4e-3, max |f_L difference| at t = 500 1.5e-3]. Because both
errors are discretisation errors, the disagreement must also shrink from 50 to 100 cells
[h x1.6, y_com x2.3, v_avg x1.8, f_L x7.7].
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # the benchmarks package lives next to tests/
    sys.path.insert(0, str(ROOT))

from benchmarks.baselines.mol_chute import solve as peer_solve  # noqa: E402
from benchmarks.instrument import recorded_run  # noqa: E402

T_END = 500.0
TIMES = np.arange(0.0, T_END + 1.0, 10.0)


def _pair(cells: int) -> dict[str, float]:
    fe = recorded_run({"numerics.cells": cells, "numerics.t_end": T_END, "output.every": 10.0},
                      scalars=False, prefix=f"peer_agree_{cells}_")
    assert fe.completed, fe.error
    pe = peer_solve(cells=cells, t_end=T_END, rtol=1e-4, atol=1e-6, eps=1e-5,
                    h_update_interval=1.0, output_times=TIMES)
    rows = fe.result.rows
    t = np.array([r["t"] for r in rows])
    np.testing.assert_allclose(t, pe["t"], atol=1e-9)
    col = {k: np.array([r[k] for r in rows]) for k in ("v_avg", "h", "ycom_light",
                                                       "ycom_heavy")}
    model = fe.result.model
    prof = model.profiles(model.w.x.array)  # the final state is exactly at t_end
    xi = (np.arange(cells) + 0.5) / cells  # the peer's cell centres, in y/h
    f_light = np.interp(xi, prof["y"] / model.h, prof["f_light"])
    return {
        "v_avg": float(np.max(np.abs(col["v_avg"] - pe["v_avg"])) / pe["v_avg"].max()),
        "h": float(np.max(np.abs(col["h"] - pe["h"]))),
        "ycom": float(max(np.max(np.abs(col["ycom_light"] - pe["ycom"][:, 0])),
                          np.max(np.abs(col["ycom_heavy"] - pe["ycom"][:, 1])))),
        "f_light": float(np.max(np.abs(f_light - pe["f"][0]))),
        "v_peak": float(pe["v_avg"].max()),
    }


@pytest.fixture(scope="module")
def differences() -> dict[int, dict[str, float]]:
    return {cells: _pair(cells) for cells in (50, 100)}


def test_feseg_and_peer_agree_over_the_spin_up(differences):
    d = differences[100]
    print("feseg - peer, 100 cells:", d)
    assert d["v_peak"] > 6.0  # the layer is flowing fast (v_avg ~ 6.4 sqrt(gd) at t = 500)
    assert d["v_avg"] < 3e-3
    assert d["h"] < 6e-3
    assert d["ycom"] < 5e-3
    assert d["f_light"] < 3e-3  # measured 1.5e-3: 2x


def test_disagreement_shrinks_under_refinement(differences):
    coarse, fine = differences[50], differences[100]
    print("feseg - peer, 50 cells:", coarse)
    for key in ("v_avg", "h", "ycom"):
        assert fine[key] < coarse[key] / 1.3, key
    assert fine["f_light"] < coarse["f_light"] / 3.0
