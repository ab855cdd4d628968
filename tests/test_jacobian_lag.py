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
