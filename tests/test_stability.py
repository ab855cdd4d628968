"""Where the 1D methods fail, and the feseg defaults that protect against it.

See docs/stability-1d.md (the numbers quoted here come from ``python -m benchmarks.stability``).
Each protection is tested twice: the default configuration stays good, and the failure it
guards against is reproduced with the protection removed, so that a change of default (or a
change that makes the failure go away for another reason) shows up here. "Raw" runs switch off
feseg's bounds rejection (numerics.bounds_tolerance = 0.5) so that the scheme itself is seen.
About 15 s with a warm JIT cache.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # the benchmarks package lives next to tests/
    sys.path.insert(0, str(ROOT))

from benchmarks.instrument import recorded_run  # noqa: E402
from feseg.params import DEFAULTS  # noqa: E402
from feseg.reference import analytic  # noqa: E402

RAW = {"numerics.bounds_tolerance": 0.5}


def _fmin(run) -> float:
    return min(a.fmin for a in run.accepted)


def _excursion(run) -> float:
    return max(max(0.0, -a.fmin, a.fmax - 1.0) for a in run.accepted)


# ------------------------------------------------------------------- the free surface
def test_pressure_floor_keeps_the_top_node_in_bounds():
    """Without segregation.pressure_floor the Galerkin top node runs to f = -0.27 while the
    light surface layer forms (t ~ 40-200, at every resolution, with or without grading);
    with the default ``auto`` floor it stays >= 0 (25 cells: min f = 3e-6)."""
    base = {**RAW, "numerics.cells": 25, "numerics.t_end": 300.0, "output.every": 50.0}
    protected = recorded_run(base, scalars=False, prefix="stab_floor_auto_")
    assert protected.completed
    assert _fmin(protected) > -1e-4
    bare = recorded_run({**base, "segregation.pressure_floor": 0.0}, scalars=False,
                        prefix="stab_floor_0_")
    assert _fmin(bare) < -0.1
    # and feseg's own bounds check stops the unprotected run rather than continuing
    stopped = recorded_run({"numerics.cells": 25, "numerics.t_end": 300.0,
                            "output.every": 50.0, "segregation.pressure_floor": 0.0},
                           scalars=False, prefix="stab_floor_0_checked_")
    assert not stopped.completed and "outside [0, 1]" in stopped.error


# --------------------------------------------------------------------- sharp interfaces
def test_sharp_interface_undershoot_and_the_bounds_check():
    """Heavy-near-base with a step interface (width 0): the Galerkin schemes undershoot by
    ~0.8 % (P1) to ~1.6 % (P2) once the flow starts, whatever the integrator; the default
    sigmoid width 0.5 keeps f in bounds; with the step, the bounds check stops the run
    (SimulationError naming the bounds) instead of letting it continue out of [0, 1]."""
    base = {"mixture.initial": "heavy-near-base", "numerics.cells": 50,
            "numerics.t_end": 40.0, "output.every": 10.0}
    smooth = recorded_run({**base, **RAW}, scalars=False, prefix="stab_if_smooth_")
    assert DEFAULTS["mixture"]["interface_width"] >= 0.5
    assert smooth.completed and _excursion(smooth) < 1e-6
    step = recorded_run({**base, **RAW, "mixture.interface_width": 0.0}, scalars=False,
                        prefix="stab_if_step_")
    assert step.completed and _excursion(step) > 5e-3
    checked = recorded_run({**base, "mixture.interface_width": 0.0}, scalars=False,
                           prefix="stab_if_checked_")
    assert not checked.completed
    assert "outside [0, 1]" in checked.error
    # every step it accepted was inside the tolerance
    assert min(a.fmin for a in checked.accepted) >= -1e-3


# ------------------------------------------------------------------------ fixed dt
def test_adaptive_dt_stays_below_the_fixed_dt_limit():
    """Raw fixed-dt BDF2 from rest (50 cells): dt = 50 stays in bounds, dt = 100 runs below
    f = 0 by 3e-3 at t = 400 (the surface layer forming); BDF1 is bounded to dt = 200. Restarted
    from the solution at t >= 250 any dt up to 1600 is safe. The adaptive controller (default
    tolerances) stays far below the from-rest limit while t < 250 (max dt there ~ 20)."""
    base = {**RAW, "numerics.cells": 50, "numerics.t_end": 800.0, "output.every": 50.0,
            "numerics.adaptive": False, "numerics.max_rejections": 1}
    ok = recorded_run({**base, "numerics.dt": 50.0}, scalars=False, prefix="stab_fx50_")
    assert ok.completed and _fmin(ok) > -1e-3
    bad = recorded_run({**base, "numerics.dt": 100.0}, scalars=False, prefix="stab_fx100_")
    assert bad.completed and _fmin(bad) < -2e-3

    ad = recorded_run({"numerics.cells": 50, "numerics.t_end": 800.0, "output.every": 50.0},
                      scalars=False, prefix="stab_adaptive_")
    assert ad.completed
    early = [a.dt for a in ad.accepted if a.t_n < 250.0]
    assert max(early) < 50.0
    assert _fmin(ad) > -1e-3


# ------------------------------------------------------------------ start from rest
def test_shear_rate_regularisation_at_the_start_from_rest():
    """gdot = sqrt(v'^2 + eps^2): at rest the stress is mu P v'/gdot < mu P, so the plug runs
    ahead of the exact g (sin - mu_s cos (1 - a(0) tan)) t by a factor ~ 1 + O(eps) early on
    (eps = 1e-3: +14 % at t = 5; default 1e-5: < 0.5 %). Smaller eps costs Newton iterations
    (22 on the first step at the default; 1e-6 hits snes_max_it = 25 and is rejected;
    1e-10 never converges)."""
    rh = DEFAULTS["rheology"]
    a_plug = analytic.plug_acceleration(math.radians(25.0), rh["mu_s"], 0.35 / 3.0)
    base = {"numerics.cells": 50, "numerics.t_end": 6.0, "output.every": 0.5}

    def ratio_at_5(run) -> float:
        row = next(r for r in run.result.rows if abs(r["t"] - 5.0) < 1e-9)
        return row["v_surface"] / (a_plug * 5.0)

    default = recorded_run(base, scalars=False, prefix="stab_rest_default_")
    assert default.completed
    assert ratio_at_5(default) == pytest.approx(1.0, abs=5e-3)
    assert all(a.reason > 0 for a in default.attempts)  # Newton never failed
    assert max(a.max_its for a in default.attempts) < 25  # per Newton solve
    loose = recorded_run({**base, "rheology.shear_rate_eps": 1e-3}, scalars=False,
                         prefix="stab_rest_1e-3_")
    assert ratio_at_5(loose) > 1.08
    tight = recorded_run({**base, "rheology.shear_rate_eps": 1e-10}, scalars=False,
                         prefix="stab_rest_1e-10_")
    assert not tight.completed and "SNES" in tight.error


def test_p1_fine_grid_passes_the_surface_layer_formation():
    run = recorded_run({"numerics.cells": 400, "numerics.degree": 1, "numerics.t_end": 100.0,
                        "output.every": 50.0}, scalars=False, prefix="stab_p1_400_")
    assert run.completed, run.error
