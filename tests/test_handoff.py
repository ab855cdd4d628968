"""The hybrid run (feseg.handoff): the cross-section hands off to the column when the in-plane
motion has died out, the state is stably stratified and nearly uniform across the slope; the
column continues from the width-averaged state without a jump, and a decaying (heavy-near-base)
perturbation ends where the column alone ends."""

from mpi4py import MPI

import numpy as np
import pytest
from helpers import BINARY

from feseg.handoff import simulate_hybrid
from feseg.io.output import read_csv
from feseg.models.column import ChuteModel
from feseg.params import ConfigError, load_config
from feseg.run import simulate


def _case(kind: str = "cross-section", handoff: bool = True) -> dict:
    return {"mixture": {**BINARY, "initial": "heavy-near-base",
                        "interface_width": 2.0, "perturbation": {"amplitude": 0.5, "mode": 1}},
            "domain": {"kind": kind},
            # the column's step control in both (plane_rtol 0): the hybrid is compared with the
            # column alone; with the section's default the relaxation is stepped otherwise and
            # v_avg at t = 150 differs by 3.7e-3 instead of 1.5e-3
            "numerics": {"cells": 12, "cells_z": 10, "t_end": 150.0, "plane_rtol": 0.0},
            "output": {"every": 5.0, "progress_every_s": 0.0, "profile_times": [],
                       "xdmf_every": 1e9, "checkpoint_every": 1e9},
            "handoff": {"to_column": handoff, "check_every": 10.0, "ke_fraction": 0.05}}


def test_hybrid_hands_off_without_a_jump_and_ends_where_the_column_ends(tmp_path):
    """Heavy over light with a mode-1 displacement: the in-plane energy peaks as the interface
    relaxes, then decays; at the first check with ke_plane <= 5 % of its peak the column takes
    over. Measured (12 x 10 cells): switch at t = 144.6. At the switch h, v_avg and the
    inventory agree to 3e-11, 2e-10 and 1e-12 (the exact width average at the Q2 node levels is
    the column's P2 state); y_com by 3.7e-3 / 8.8e-3 d (the column's first row weights by phi of
    its initial, unsolved normal stress). At t = 150 y_com_light / y_com_heavy / v_avg / h differ
    from the column alone by -1.1e-4 / -4e-5 / -1.5e-3 / -1e-4 relative (the two
    discretisations of the same equations: tests/test_cross_section.py). An earlier transfer of
    the Q1-node width average lost 1.6e-4 of the inventory and ended 0.45 % off."""
    out = tmp_path / "hyb"
    res = simulate_hybrid(load_config(_case()), out, comm=MPI.COMM_SELF, progress=False)
    assert res.t_switch is not None and 50.0 < res.t_switch < 150.0, res.reason
    assert "ke_plane" in res.reason and (out / "handoff.json").exists()
    first = res.column.rows[0]
    sec = res.at_switch
    assert first["t"] == pytest.approx(res.t_switch, abs=1e-12)
    assert first["h"] == pytest.approx(sec["h"], rel=1e-9)
    for n in ("light", "heavy"):
        assert abs(first[f"ycom_{n}"] - sec[f"ycom_{n}"]) < 1e-2
        assert abs(first[f"mean_f_{n}"] - sec[f"mean_f_{n}"]) < 1e-10
    assert first["v_avg"] == pytest.approx(sec["v_avg"], rel=1e-8)
    assert sec["ke_plane"] > 0 and max(sec["amp_light_1"], sec["amp_heavy_1"]) < 0.05
    # the section's run ended at the switch (no exception: its Result is returned); the column
    # started in memory from the state its config.toml names in the CSV files, which give the
    # same start to their 12 digits
    assert res.section.t < res.t_switch and res.section.rows[-1]["t"] <= res.t_switch
    cfg_col = load_config(out / "column" / "config.toml")
    assert cfg_col["mixture.initial"].endswith("handoff_profile.csv")
    m = ChuteModel(cfg_col, MPI.COMM_SELF, prefix="hyb_csv_")
    m.set_height(m.set_initial_state(cfg_col))
    from_csv = m.scalars(m.w.x.array)
    for key in ("h", "v_avg", "ycom_light", "ycom_heavy", "mean_f_light"):
        assert from_csv[key] == pytest.approx(first[key], rel=1e-10, abs=1e-12), key
    hyb = read_csv(out / "hybrid.csv")
    assert np.all(np.diff(hyb["t"]) > 0) and set(hyb["dimension"]) == {1.0, 2.0}
    assert np.all(hyb["dimension"][hyb["t"] > res.t_switch] == 1.0)
    col = simulate(load_config(_case("column", handoff=False)), None, comm=MPI.COMM_SELF,
                   progress=False, prefix="hyb_col_")
    end, ref = res.column.rows[-1], col.rows[-1]
    assert end["t"] == pytest.approx(ref["t"])
    for key in ("ycom_light", "ycom_heavy", "v_avg", "h"):
        assert end[key] == pytest.approx(ref[key], rel=3e-3), key


def test_handoff_needs_a_cross_section():
    with pytest.raises(ConfigError, match=r"handoff\.to_column"):
        load_config(_case("column"))
    with pytest.raises(ConfigError, match=r"handoff\.ke_fraction"):
        load_config({**_case(), "handoff": {"ke_fraction": 0.0}})


def test_column_starts_from_a_velocity_profile(tmp_path):
    """mixture.initial_velocity = CSV (y, v_x): the column starts with that velocity and with
    the CSV's largest y as its layer height; a missing file is a one-line config error."""
    y = np.linspace(0.0, 25.0, 51)
    v = 0.2 * y
    csv = tmp_path / "v.csv"
    np.savetxt(csv, np.column_stack([y, v]), delimiter=",", header="y,v_x", comments="")
    cfg = load_config({**_case("column", handoff=False),
                       "mixture": {**BINARY,
                                   "initial_velocity": str(csv)},
                       "numerics": {"cells": 12, "t_end": 1.0}})
    run = simulate(cfg, None, comm=MPI.COMM_SELF, progress=False, prefix="vcsv_")
    first = run.rows[0]
    assert first["h"] == pytest.approx(25.0)
    assert first["v_avg"] == pytest.approx(0.2 * 25.0 / 2, rel=1e-10)  # linear: exact in P2
    with pytest.raises(ConfigError, match=r"mixture\.initial_velocity"):
        load_config({**_case("column", handoff=False),
                     "mixture": {"names": ["a"], "density_ratios": [1.0], "composition": [1.0],
                                 "initial_velocity": str(tmp_path / "missing.csv")}})


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size == 1, reason="compares 2 ranks with 1")
def test_width_average_of_the_hand_off_is_the_same_on_two_ranks():
    """The exact Q2-node width average that starts the column (``nodal_width_average``) on 2
    ranks equals the serial one. It weights each node by M_i = int v_i, which needs the ghost
    cells' contributions summed onto the owned nodes: without that reverse scatter the weights
    of the nodes on the partition boundary were short (here the weights sum to less than the
    area; the averages themselves stay right when the partition cuts along a level)."""
    from feseg.models.section import CrossSectionModel

    cfg = load_config(_case())
    world = MPI.COMM_WORLD
    par = CrossSectionModel(cfg, world, prefix="wavg_par_")
    par.set_initial_state(cfg)
    got = par.nodal_width_average(par.w.x.array)
    # the gathered weights are a partition of unity: they sum to the section's area h W
    weights = par._level_weights(2, 0)[2]
    if world.rank == 0:
        assert weights.sum() == pytest.approx(par.h * par.width, rel=1e-12)
    if world.rank == 0:
        ser = CrossSectionModel(cfg, MPI.COMM_SELF, prefix="wavg_ser_")
        ser.set_initial_state(cfg)
        ref = ser.nodal_width_average(ser.w.x.array)
        assert set(got) == set(ref)
        for key, val in ref.items():
            np.testing.assert_allclose(got[key], val, rtol=1e-12, atol=1e-14, err_msg=key)
        # the perturbed start is not z-invariant, so the weights matter: f at the Q2 nodes of
        # one y level differs from its level average by up to 0.1 and more
        V, idx = ser.W.sub(2).collapse()
        y = np.round(V.tabulate_dof_coordinates()[:, 0] / ser.h, 9)
        f = ser.w.x.array[np.asarray(idx).ravel()]
        spread = max(np.ptp(f[y == lev]) for lev in np.unique(y))
        assert spread > 0.1, spread
