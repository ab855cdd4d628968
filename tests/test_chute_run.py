"""Whole-run properties of the chute model: conservation, h(t), time accuracy, the main case.

The main-case tests are marked ``mpi``: under ``mpiexec -n 2`` the same run is made on two
ranks (helpers.run builds on COMM_WORLD) and must pass the same checks.
"""

import math

import numpy as np
import pytest
from helpers import BINARY, column, run

from feseg.params import DEFAULTS
from feseg.reference import analytic


@pytest.fixture(scope="module")
def main_case():
    base = {"mixture": {**BINARY}, "output": {"progress_every_s": 0.0}}
    return run(base, output__xdmf_every=1e5, prefix="main_")


@pytest.mark.mpi
def test_species_volume_is_conserved(main_case):
    """The solved species' volume is conserved through the h(t) rescalings and 105 steps.

    Only f_light is an unknown (f_heavy = 1 - f_light, so its inventory follows by
    construction); what else can fail is that the derived species stays a volume fraction:
    the final state, gathered from every rank, has 0 <= f_i <= 1 for both species at every node.
    """
    m = np.array(column(main_case.rows, "mean_f_light"))
    assert np.max(np.abs(m - 0.5)) < 1e-10
    model = main_case.model
    prof = model.profiles(model.w.x.array)  # collective; the gathered profile on rank 0
    prof = model.comm.bcast(prof, root=0)  # so that every rank checks (and fails) alike
    f = np.array([prof["f_light"], prof["f_heavy"]])
    assert f.shape[1] == model.cfg["numerics.cells"] + 1  # every vertex gathered
    assert f.min() > -1e-6 and f.max() < 1.0 + 1e-6
    # the final state is segregated: light on top, heavy at the base
    assert prof["f_light"][-1] > 0.99 and prof["f_heavy"][0] > 0.9


@pytest.mark.mpi
def test_layer_height_follows_dilatancy(main_case):
    """h(0) = h_min; the flowing layer dilates to h_min phi_max / phi(I_theta)."""
    h = np.array(column(main_case.rows, "h"))
    rh = DEFAULTS["rheology"]
    I = analytic.steady_inertial_number(math.radians(25.0), rh["mu_s"], rh["mu_m"], rh["I0"])
    h_steady = 24.0 * rh["phi_max"] / (rh["phi_max"] - rh["beta"] * I)
    assert h[0] == pytest.approx(24.0)
    assert h[-1] == pytest.approx(h_steady, rel=1e-3)
    assert np.all(h >= 24.0 - 1e-12) and np.all(h <= h_steady * 1.01)


@pytest.mark.mpi
def test_main_case_segregates_as_the_paper(main_case):
    """Light rises, heavy sinks; v_avg peaks early then decays (paper §4)."""
    rows = main_case.rows
    t = np.array(column(rows, "t"))
    yl, yh = np.array(column(rows, "ycom_light")), np.array(column(rows, "ycom_heavy"))
    v = np.array(column(rows, "v_avg"))
    # phi(I) at rest differs from phi_max only through the eps-regularised shear rate
    assert yl[0] == pytest.approx(12.0, abs=1e-4) and yh[0] == pytest.approx(12.0, abs=1e-4)
    assert yl[-1] > 17.5 and yh[-1] < 7.6
    assert np.all(np.diff(yl[t > 200]) > -1e-6) and np.all(np.diff(yh[t > 200]) < 1e-6)
    t_peak = t[np.argmax(v)]
    assert 100 < t_peak < 1000 and v[-1] < 0.9 * v.max()
    assert main_case.stats.steps < 200  # adaptive: O(100) steps for 6000 time units


@pytest.mark.parametrize("integrator,expected", [("bdf1", 1.0), ("bdf2", 2.0)])
def test_temporal_order(binary, integrator, expected):
    """Fixed-step errors against a fine BDF2 reference on a smooth transient.

    Start: the steady Bagnold velocity with a well-mixed binary, so that segregation and its
    feedback on the flow evolve smoothly (a start from rest has a kink at t = 0+ at the scale
    of the shear-rate regularisation, which no fixed-step multistep method resolves).
    """
    def final(dt, integ):
        res = run(binary, numerics__integrator=integ, numerics__adaptive=False, numerics__dt=dt,
                  numerics__t_end=40.0, numerics__cells=30, output__every=40.0,
                  mixture__initial_velocity="bagnold", output__profile_times=[],
                  output__xdmf_every=100.0, prefix=f"order_{integ}_{int(1e4 * dt)}_")
        a, m = res.model.w.x.array, res.model
        return np.concatenate([a[m.idx_u] / 10.0, a[m.idx_f]])

    ref = final(0.05, "bdf2")
    errs = [np.max(np.abs(final(dt, integrator) - ref)) for dt in (4.0, 2.0, 1.0)]
    rates = np.log2(np.array(errs[:-1]) / errs[1:])
    print(integrator, errs, rates)
    assert abs(rates[-1] - expected) < 0.3
