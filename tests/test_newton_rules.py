"""The two Newton rules of issue 22 (feseg.fem.newton): the Jacobian rebuilt on a slow
contraction instead of on a count (numerics.jacobian_contraction), and Newton stopped at the
time step's tolerance instead of a residual reduction (ModelBase.stop_at_time_tolerance, an
experiment and not a config key: docs/work-precision-2d.md section 6).

Each rule is checked on its own decisions (a stand-in SNES feeds it iteration numbers, norms
and iterates) and on a run: the same solution to a small fraction of the time-step tolerance,
fewer Jacobians or iterations, and every species' inventory to round-off."""

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import pytest
from helpers import BINARY

from feseg.fem.newton import JacobianOnContraction, StopOnTimeTolerance
from feseg.models.column import ChuteModel
from feseg.models.section import CrossSectionModel
from feseg.params import ConfigError, load_config
from feseg.run import simulate

R = PETSc.SNES.ConvergedReason


class _Snes:
    """What the rules read from a SNES: the iteration number and the residual norm."""

    def __init__(self):
        self.k, self.r = 0, 1.0

    def getIterationNumber(self) -> int:
        return self.k

    def getFunctionNorm(self) -> float:
        return self.r


def test_jacobian_on_contraction_rebuilds_on_need():
    """First call: build. A chord step that contracts by 0.1 < rho = 0.3 keeps it; one that
    contracts by 0.5 rebuilds; the next solve keeps it; forced (a retry) always builds; reset
    forgets."""
    pol = JacobianOnContraction(0.3)
    s = _Snes()
    decisions = []
    for k, r in [(0, 1.0), (1, 0.1), (2, 0.05), (3, 0.01), (0, 1e-3), (1, 2e-4)]:
        s.k, s.r = k, r
        decisions.append(pol(s))
    assert decisions == [True, False, True, False, False, False]
    pol.force = True
    s.k, s.r = 1, 1e-5
    assert pol(s)
    pol.force = False
    pol.reset()
    s.k = 2
    assert pol(s)
    assert pol.builds == 4
    assert dict(pol.why) == {"first": 2, "contraction": 1, "forced": 1}


def test_stop_on_time_tolerance_stops_at_a_tenth_of_the_step_tolerance():
    """Iterates whose steps (in the scaled norm) are 2, 0.5, 0.05: after the second the rate
    is max(0.3 * 1, 0.25) = 0.3 and 0.5 * 0.3 = 0.15 > 0.1 goes on; after the third, 0.05 *
    0.1 <= 0.1 stops (CONVERGED_SNORM_RELATIVE). A first step, however small, does not stop
    (no rate measured yet), nor any step while the rule is disabled (a height re-solve). A
    residual below snes_atol stops first; a non-finite one diverges; at snes_max_it without
    convergence it diverges."""
    nu = {"snes_atol": 1e-10, "snes_rtol": 1e-9, "snes_max_it": 4}
    x = np.zeros(3)
    stop = StopOnTimeTolerance(lambda d, new: float(np.abs(d).max()), lambda: x, nu)
    s = _Snes()
    reasons = []
    for it, step in enumerate([0.0, 2.0, 0.5, 0.05]):
        x = x + step
        reasons.append(stop(s, it, (0.0, 0.0, 1.0)))
    assert reasons == [R.ITERATING, R.ITERATING, R.ITERATING, R.CONVERGED_SNORM_RELATIVE]
    x = np.zeros(3)
    assert stop(s, 0, (0.0, 0.0, 1.0)) == R.ITERATING
    x = x + 1e-3
    assert stop(s, 1, (0.0, 0.0, 1.0)) == R.ITERATING
    stop.enabled = False
    x = x + 1e-6
    assert stop(s, 2, (0.0, 0.0, 1.0)) == R.ITERATING
    stop.enabled = True
    x = np.zeros(3)
    assert stop(s, 0, (0.0, 0.0, 1.0)) == R.ITERATING
    x = x + 5.0
    assert stop(s, 1, (0.0, 0.0, 1e-11)) == R.CONVERGED_FNORM_ABS
    assert stop(s, 1, (0.0, 0.0, np.nan)) == R.DIVERGED_FUNCTION_NANORINF
    x = np.zeros(3)
    stop(s, 0, (0.0, 0.0, 1.0))
    for it in range(1, 5):
        x = x + 1.0  # no contraction
        reason = stop(s, it, (0.0, 0.0, 1.0))
    assert reason == R.DIVERGED_MAX_IT


class _StoppedColumn(ChuteModel):
    stop_at_time_tolerance = True


class _StoppedSection(CrossSectionModel):
    stop_at_time_tolerance = True


def _column(prefix: str, model_class=None, **numerics):
    cfg = {"mixture": {**BINARY},
           "numerics": {"cells": 25, "t_end": 600.0, **numerics},
           "output": {"every": 50.0, "progress_every_s": 0.0, "profile_times": [],
                      "checkpoint_every": 1e9}}
    return simulate(load_config(cfg), None, comm=MPI.COMM_SELF, progress=False, prefix=prefix,
                    model_class=model_class)


def test_column_with_both_rules_is_the_column():
    """The binary column from rest to t = 600 with the Jacobian rebuilt on contraction (rho =
    0.1) and Newton stopped at a tenth of the step tolerance: the same steps, h, v_avg and
    y_com within 1e-5 relative of the default Newton (the time tolerance is 1e-3), with fewer
    Jacobians than iterations, and each species' inventory kept to 1e-13. (In 1D the rules do
    not pay: Newton converges quadratically, 353 iterations against 275.)"""
    ref = _column("rules_ref_")
    new = _column("rules_new_", _StoppedColumn, jacobian_contraction=0.1)
    assert new.stats.steps == ref.stats.steps
    assert new.model.jacobian_policy.builds < new.stats.newton_its
    for a, b in zip(ref.rows, new.rows, strict=True):
        for key in ("h", "v_avg", "ycom_light", "ycom_heavy"):
            assert b[key] == pytest.approx(a[key], rel=1e-5), (a["t"], key)
    m = np.array([r["mean_f_light"] for r in new.rows])
    np.testing.assert_allclose(m, m[0], rtol=0, atol=1e-13)


def _section(prefix: str, model_class=None, **numerics):
    """The light-near-base cross-section on 8 x 10 cells to t = 60, seeded by its mode 1,
    with the demo's Newton (lag 10 persisting, snes_rtol 1e-6) unless ``numerics`` says."""
    cfg = {"mixture": {**BINARY, "initial": "light-near-base", "interface_width": 3.0,
                       "perturbation": {"amplitude": 0.5, "mode": 1}},
           "domain": {"kind": "cross-section"},
           "numerics": {"cells": 8, "cells_z": 10, "t_end": 60.0, "quadrature_degree": 4,
                        "jacobian_lag": 10, "jacobian_lag_persists": True,
                        "snes_rtol": 1e-6, **numerics},
           "output": {"every": 10.0, "progress_every_s": 0.0, "profile_times": [],
                      "xdmf_every": 1e9, "checkpoint_every": 1e9}}
    return simulate(load_config(cfg), None, comm=MPI.COMM_SELF, progress=False, prefix=prefix,
                    model_class=model_class)


def test_section_with_both_rules_is_the_section():
    """The overturning section (8 x 10 cells, t = 0..60) with both rules against the demo's
    lagged Newton: the same steps, v_avg, y_com and the mode-1 amplitude within 1e-4 relative
    (measured 1.6e-5, 1.5e-7 and 1.8e-6; the time tolerance is 1e-3), in fewer Newton
    iterations (measured 722 -> 435, 59 Jacobians), and every species' inventory kept to
    1e-12."""
    ref = _section("srules_ref_")
    new = _section("srules_new_", _StoppedSection, jacobian_contraction=0.3)
    assert new.stats.steps == ref.stats.steps
    assert new.stats.newton_its < ref.stats.newton_its
    for a, b in zip(ref.rows, new.rows, strict=True):
        for key in ("v_avg", "ycom_light", "amp_light_1"):
            assert b[key] == pytest.approx(a[key], rel=1e-4), (a["t"], key)
    m = np.array([r["mean_f_light"] for r in new.rows])
    np.testing.assert_allclose(m, m[0], rtol=0, atol=1e-12)
    print(f"\nNewton {ref.stats.newton_its} -> {new.stats.newton_its}, Jacobians "
          f"{new.model.jacobian_policy.builds}, steps {ref.stats.steps} -> {new.stats.steps}")


def test_the_contraction_key_refuses_bad_values():
    """Out of range: one error naming the key and its range."""
    with pytest.raises(ConfigError, match=r"numerics\.jacobian_contraction.*\[0\.0, 0\.99\]"):
        load_config({"mixture": {**BINARY}, "numerics": {"jacobian_contraction": 1.5}})
