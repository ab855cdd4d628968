"""Jacobian reuse (numerics.jacobian_lag, jacobian_lag_persists): a chord method on a stale
factorisation. A failed lagged solve is retried once with fresh Jacobians, so a stale
factorisation costs iterations, not rejected steps or failures (a persisted one once stalled the
ternary cross-section at t = 339 down to dt = 4e-6)."""

from mpi4py import MPI

import pytest

from feseg.models.column import ChuteModel
from feseg.params import load_config
from feseg.run import simulate

CONFIG = "demos/configs/binary_r2_25deg_mixed.toml"


class _NoRetry(ChuteModel):
    retry_with_fresh_jacobian = False


def _run(lag: int, persists: bool, model_class=None):
    cfg = load_config(CONFIG, {"numerics.t_end": 200.0, "numerics.jacobian_lag": lag,
                               "numerics.jacobian_lag_persists": persists,
                               "output.progress_every_s": 0.0})
    return simulate(cfg, None, comm=MPI.COMM_SELF, progress=False, model_class=model_class,
                    prefix=f"lag{lag}{int(persists)}{int(model_class is None)}_")


def test_stale_jacobian_is_refreshed_after_a_failed_solve():
    """Measured, t = 0..200 of the main case from rest: Newton (lag 1) 56 steps, 3 rejected,
    213 iterations; lag 50 persisting with the retry: the same 56 steps and 3 rejections, 952
    iterations, 4 retries, y_com and v_avg equal to 2e-11; without the retry 76 steps and 9
    rejections."""
    newton = _run(1, False)
    chord = _run(50, True)
    bare = _run(50, True, _NoRetry)
    assert chord.model.fresh_jacobian_retries >= 1
    assert chord.stats.steps == newton.stats.steps
    assert chord.stats.rejected == newton.stats.rejected
    for key in ("ycom_light", "ycom_heavy", "v_avg", "h"):
        assert chord.rows[-1][key] == pytest.approx(newton.rows[-1][key], rel=1e-8)
    assert bare.stats.rejected > chord.stats.rejected


def test_a_lag_does_not_leak_to_the_next_model_on_the_same_prefix():
    """PETSc options live in one process-wide database: a model without a lag built after one
    with a lag under the same options prefix must not inherit it. It did once (the stability
    CLI's column after a lagged scan on ``feseg_stability_base_`` gave sigma off by 4e-5 in
    the full suite), so every model sets the lag options, to PETSc's defaults when off."""
    from petsc4py import PETSc

    def build(lag: int, persists: bool) -> None:
        cfg = load_config(CONFIG, {"numerics.jacobian_lag": lag,
                                   "numerics.jacobian_lag_persists": persists})
        ChuteModel(cfg, MPI.COMM_SELF, prefix="lag_leak_")

    opts = PETSc.Options("lag_leak_")
    build(10, True)
    assert opts.getInt("snes_lag_jacobian") == 10 and opts.getBool("snes_lag_jacobian_persists")
    build(1, False)
    assert opts.getInt("snes_lag_jacobian") == 1
    assert not opts.getBool("snes_lag_jacobian_persists")
