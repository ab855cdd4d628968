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


# ----------------------------------------------------------------- 4. the lid floor p_min
@pytest.mark.slow
def test_default_pressure_floor_fails_in_the_overturn_and_says_so():
    """The free-slip lid with int_lid p = 0 carries tension from the first step (p < 0 on the
    lid row), where p_eff = smooth_max(p, p_min) ~ p_min^2 / (4 |p|) leaves mu(I) without
    strength. With the 1D default p_min = 1e-3 the 12 x 10 light-near-base run therefore fails
    once the overturn drives the lid (measured: the first SNES failure at t = 144.5, then dt
    cut to 3e-6 by t = 151.8), and fails *explicitly*: a SimulationError naming t, dt and the
    last reason, after the steps before it were accepted. (p_min = 0.5, the demo's value,
    goes through: benchmarks/results/stability_2d_pmin.csv and the section demo test.) The
    configuration warns about the low floor."""
    with pytest.warns(UserWarning, match="rheology.pressure_min = 0.001"):
        # three rejections in a row end the run (the study's run went on cutting dt to 3e-6)
        run = recorded_section_run({"rheology.pressure_min": 1e-3, "numerics.t_end": 170.0,
                                    "numerics.max_rejections": 3}, prefix="t2d_pmin_")
    assert not run.completed
    # the message names t, dt, the limit and the last reason (here SNES or the layer height)
    assert "t = 1" in run.error and "numerics.max_rejections" in run.error, run.error
    acc = run.accepted
    assert acc[0].p_lid_min < 0 < acc[0].p_lid_max  # tension at the lid from the start
    t_fail = acc[-1].t_n + acc[-1].dt
    assert 120.0 < t_fail < 170.0, t_fail  # in the overturn, not at the start
    snes_fail = [a for a in run.attempts if not a.accepted and "SNES DIVERGED" in a.why]
    assert snes_fail, [a.why for a in run.attempts if not a.accepted]
    assert min(a.t_n for a in snes_fail) > 120.0  # no Newton failure before the overturn


# ------------------------------------------------------ 2. Galerkin against SUPG, Peclet
@pytest.mark.slow
def test_underresolved_front_overshoots_alike_with_and_without_supg_and_fails_explicitly():
    """The paper's 0.5 d interface on 2 d cells with b = 0.0041 (cell Peclet 8.4, 10x the
    default): the raw schemes leave [0, 1] alike (measured to t = 50: f_min = -5.23e-3 SUPG,
    -5.18e-3 Galerkin; at t = 20 both below -1e-3), so the excursion is the unresolved front,
    not an advective instability that SUPG would damp. With the default bounds tolerance
    (1e-3) the run stops explicitly at t ~ 24.6 and names the fix (refine, widen the interface,
    or raise the tolerance)."""
    over = {"mixture.interface_width": 0.5, "segregation.b": 0.0041, "numerics.t_end": 30.0}
    raw = {st: recorded_section_run({**over, **RAW, "numerics.stabilisation": st},
                                    prefix=f"t2d_pe_{st}_") for st in ("supg", "none")}
    lo = {st: min(a.fmin for a in r.accepted if a.t_n + a.dt <= 30.0 + 1e-9)
          for st, r in raw.items()}
    for st, r in raw.items():
        assert r.completed, r.error
        assert lo[st] < -1e-3, (st, lo[st])
    assert lo["supg"] == pytest.approx(lo["none"], rel=0.1)
    checked = recorded_section_run({**over, "numerics.stabilisation": "supg",
                                    "numerics.max_rejections": 4}, prefix="t2d_pe_chk_")
    assert not checked.completed
    assert "outside [0, 1]" in checked.error and "numerics.bounds_tolerance" in checked.error
    t_fail = checked.accepted[-1].t_n + checked.accepted[-1].dt
    assert 15.0 < t_fail < 30.0, t_fail


# ------------------------------------------------------------ 3. time steps in the overturn
@pytest.mark.slow
def test_large_fixed_steps_are_stable_through_the_overturn_and_bdf2_is_closer(tmp_path):
    """From the adaptive state at t = 200, BDF1 and BDF2 with dt = 20 (4-8x the controller's
    step in the overturn) run to t = 300 with no rejection: the limit is accuracy, not
    stability, and BDF2 is the more accurate (docs/stability-2d.md section 3, measured on
    12 x 10: y_com,light errors 0.49 d against 0.78 d). On 6 x 5 cells, raw bounds."""
    from benchmarks.stability_2d import study_dt

    rows = study_dt(200.0, 300.0, [20.0], tmp_path,
                    extra={"numerics.cells": 6, "numerics.cells_z": 5,
                           "numerics.bounds_tolerance": 0.5})
    ref = rows[0]
    assert ref["mode"] == "adaptive" and ref["status"] == "ok", ref
    assert ref["dt_max@200-300"] < 20.0  # the controller takes smaller steps there
    err = {}
    for r in rows[1:]:
        assert r["status"] == "ok" and r["rejected"] == 0, r
        err[r["integrator"]] = abs(r["ycom_light"] - ref["ycom_light"])
    assert 0 < err["bdf2"] < err["bdf1"], err
