"""Where the 2D (y-z) cross-section methods fail, and what protects the defaults.

See docs/stability-2d.md; the numbers quoted come from ``python -m benchmarks.stability_2d``
(and, for the start from rest on fine meshes, ``benchmarks/section_convergence.py``). Small
meshes only (6 x 5 and 12 x 10 cells of 4 d and 2 d), one rank. "Raw" runs switch off feseg's
bounds rejection (numerics.bounds_tolerance = 0.5) so that the scheme itself is seen.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # the benchmarks package lives next to tests/
    sys.path.insert(0, str(ROOT))

from benchmarks.stability_2d import recorded_section_run, rest_case  # noqa: E402

RAW = {"numerics.bounds_tolerance": 0.5}


def _col(run, key: str, t: float) -> float:
    """A diagnostics column at time t (the run must have reached it)."""
    row = run.row_at(t)
    assert row is not None, f"no row at t = {t}"
    return row[key]


# ------------------------------------------------------------------ 1. the start from rest
@pytest.mark.slow
def test_start_from_rest_is_flagged_illposed_but_no_grid_scale_growth():
    """Heavy-near-base (stable) with a random interface displacement (modes down to 2 d), from
    rest. The JFP law is flagged ill-posed on the whole layer at t = 0 (I ~ eps) and on the
    plug above the shear front later (measured 0.774 / 0.780 of the area at t = 5 on 6 x 5 /
    12 x 10); the Barker-Gray law on none of it. The in-plane energy nevertheless grows by the
    same factor on both meshes (ke(5)/ke(2) = 35 and 43): no grid-dependent growth."""
    jfp6 = recorded_section_run(rest_case(6, "none", 5.0), prefix="t2d_rest6_")
    jfp12 = recorded_section_run(rest_case(12, "none", 5.0), prefix="t2d_rest12_")
    bg6 = recorded_section_run(rest_case(6, "barker-gray-2017", 5.0), prefix="t2d_rest6bg_")
    for run in (jfp6, jfp12, bg6):
        assert run.completed, run.error
    for run in (jfp6, jfp12):
        assert _col(run, "illposed_fraction", 0.0) == pytest.approx(1.0)
        assert 0.7 < _col(run, "illposed_fraction", 5.0) < 0.85
    assert max(r["illposed_fraction"] for r in bg6.rows) == 0.0
    growth = [_col(r, "ke_plane", 5.0) / _col(r, "ke_plane", 2.0) for r in (jfp6, jfp12)]
    assert all(g > 1 for g in growth)  # the flow accelerates: more in-plane motion
    assert 0.5 < growth[1] / growth[0] < 2.0, growth
