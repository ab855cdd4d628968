"""The layer height h(t) = h_min phi_max / <phi> belongs to the state it is stored with, and is
second-order in time with BDF2 (issue: it used to be the h of the predicted state on the old
grid, first order)."""

from mpi4py import MPI

import numpy as np
import pytest
from helpers import BINARY

from feseg.models.column import ChuteModel
from feseg.params import load_config
from feseg.run import simulate


def _case(**numerics):
    return {"mixture": {**BINARY},
            "numerics": {"cells": 25, **numerics},
            "output": {"progress_every_s": 0.0, "xdmf_every": 1e9, "checkpoint_every": 1e9,
                       "profile_times": [], "every": 1e9}}


def test_every_stored_height_is_the_height_of_its_state():
    """From rest with the default adaptive BDF2: at every accepted step (the first included),
    |h_min phi_max / <phi(u_{n+1})> - h_{n+1}| <= h_rtol h_{n+1} on the state's own grid."""
    models, gaps = [], []

    class Model(ChuteModel):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            models.append(self)

    def check(t, dt, a):
        if a.why is None:
            m = models[0]  # the grid is at a.state.h after an accepted attempt
            assert m.h == a.state.h
            gaps.append(abs(m.implied_height(a.state.x) - a.state.h) / a.state.h)

    cfg = load_config(_case(t_end=300.0))
    res = simulate(cfg, None, comm=MPI.COMM_WORLD, progress=False, prefix="hcons_",
                   model_class=Model, on_attempt=check)
    assert len(gaps) == res.stats.steps > 20
    assert max(gaps) <= cfg["numerics.h_rtol"] * (1 + 1e-9)
    h0 = cfg["chute.h_min"]
    assert res.rows[-1]["h"] > h0 * 1.04  # the layer dilates (h is not frozen)


def _final(integrator: str, dt: float) -> tuple[float, float]:
    over = dict(t_end=200.0, adaptive=False, dt=dt, integrator=integrator, h_rtol=1e-10)
    cfg = _case(**over)
    cfg["mixture"]["initial_velocity"] = "bagnold"
    row = simulate(load_config(cfg), None, comm=MPI.COMM_WORLD, progress=False,
                   prefix=f"horder_{integrator}_").rows[-1]
    return row["h"], row["ycom_heavy"]


@pytest.mark.slow
@pytest.mark.parametrize("integrator,order", [("bdf2", 2.0), ("bdf1", 1.0)])
def test_height_and_centre_of_mass_converge_at_the_integrator_order(integrator, order):
    """Fixed steps dt = 16, 8, 4 from steady monodisperse-profile flow of a mixed binary (h and
    y_com then change through segregation and the coupled rheology) against dt = 0.5.
    Measured: BDF2 rates 2.12, 2.03 (h) and 2.05, 2.03 (y_com,H); the old scheme gave
    -1.2, 0.7, 1.0 for h."""
    dts = (16.0, 8.0, 4.0)
    ref = np.array(_final(integrator, 0.5))
    err = np.array([np.abs(np.array(_final(integrator, dt)) - ref) for dt in dts])
    rates = np.log2(err[:-1] / err[1:])
    assert np.all(np.abs(rates - order) < 0.2), rates


def test_a_tight_tolerance_tightens_the_height_fixed_point():
    """numerics.h_rtol = "auto" is min(1e-6, 0.1 min(v_rtol, f_atol)): at v_rtol = f_atol =
    1e-7 it is 1e-8, and the mixed binary runs past t = 0.08, where with h_rtol = 1e-6 the
    fixed point's residue filled the error estimate and the steps fell to dt_min."""
    from feseg.parallel import SimulationError

    assert load_config(_case())["numerics.h_rtol"] == 1e-6
    assert load_config(_case(v_rtol=1e-4, f_atol=1e-5))["numerics.h_rtol"] == 1e-6
    tight = _case(t_end=0.2, v_rtol=1e-7, f_atol=1e-7)
    assert load_config(tight)["numerics.h_rtol"] == pytest.approx(1e-8, rel=1e-12)
    res = simulate(load_config(tight), None, comm=MPI.COMM_WORLD, progress=False,
                   prefix="htight_")
    assert res.t == pytest.approx(0.2)
    with pytest.raises(SimulationError, match="dt_min"):
        simulate(load_config({**tight, "numerics": {**tight["numerics"], "h_rtol": 1e-6}}),
                 None, comm=MPI.COMM_WORLD, progress=False, prefix="htight_")
