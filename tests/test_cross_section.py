"""The 2D (y-z) cross-section: the z-invariant section is the 1D column, species are
conserved, a light-near-base layer overturns (in-plane energy grows exponentially) while a
heavy-near-base one does not, and 2 ranks give the serial result."""

from mpi4py import MPI

import numpy as np
import pytest
from helpers import BINARY

from feseg.params import ConfigError, load_config
from feseg.run import simulate


def _case(kind: str = "cross-section", **over) -> dict:
    cfg = {"mixture": {**BINARY},
           "domain": {"kind": kind},
           # the column's step control (plane_rtol 0) unless a test sets it: these are
           # equivalence and symmetry runs from rest, where the default's in-plane criterion
           # only adds steps (the demo runs with it, tests/test_demos.py; docs/work-precision-2d.md)
           "numerics": {"cells": 12, "cells_z": 2, "t_end": 25.0, "plane_rtol": 0.0},
           "output": {"every": 5.0, "progress_every_s": 0.0, "profile_times": [],
                      "xdmf_every": 1e9, "checkpoint_every": 1e9}}
    for key, v in over.items():
        sec, k = key.split("__")
        cfg[sec][k] = v
    return cfg


def test_z_invariant_section_is_the_column():
    """Same closures, same mesh in y: over t = 0..25 (the flow starts from rest) h, v_avg and
    y_com agree to 1e-4 relative (measured 1.2e-5, 4.5e-5, 2e-6). The difference is that of two
    discretisations of the same equations (p in Q1 from the saddle point against sigma_yy in P2
    by least squares): at t = 100 it is 1.5e-3 in v_avg on 12 cells and 6e-4 on 48. Both
    with the column's step control (``plane_rtol = 0``): the section's default also follows
    its in-plane flow, here the spurious u_y below, and its steps then differ (v_avg by 3e-4
    at t = 15, the time error of the column's tolerance)."""
    col = simulate(load_config(_case("column")), None, comm=MPI.COMM_SELF, progress=False,
                   prefix="zinv_col_")
    sec = simulate(load_config(_case()), None, comm=MPI.COMM_SELF, progress=False,
                   prefix="zinv_sec_")
    for a, b in zip(col.rows, sec.rows, strict=True):
        for key in ("h", "v_avg", "ycom_light", "ycom_heavy"):
            assert b[key] == pytest.approx(a[key], rel=1e-4, abs=1e-12), (a["t"], key)
    # the state stays z-invariant: every field (u_x, u_y, u_z, p, f) is the same at every node
    # of a y level, and u_z vanishes. (u_y does not: Taylor-Hood keeps div u = 0 only weakly, and
    # the y momentum left over by the Q1 pressure drives a z-invariant u_y of 3.4e-6 at t = 25,
    # against segregation velocities of ~1e-2.)
    m = sec.model
    arr = m.w.x.array
    for sub in (0, 1, 2):
        V, idx = m.W.sub(sub).collapse()
        y = np.round(V.tabulate_dof_coordinates()[:, 0], 9)
        vals = arr[np.asarray(idx)].reshape(y.size, -1)
        for level in np.unique(y):
            assert np.ptp(vals[y == level], axis=0).max() < 1e-10, (sub, level)
    u = arr[m.idx_u].reshape(-1, 3)
    assert np.abs(u[:, 2]).max() < 1e-12 and np.abs(u[:, 1]).max() < 1e-5


def _overturn(initial: str, prefix: str, comm=MPI.COMM_WORLD, t_end: float = 100.0):
    cfg = _case(numerics__cells=12, numerics__cells_z=10, numerics__t_end=t_end,
                output__every=10.0)
    cfg["mixture"]["initial"] = initial
    cfg["mixture"]["interface_width"] = 2.0  # resolved by the 2 d cells (0.5 d is not)
    cfg["mixture"]["perturbation"] = {"amplitude": 0.5, "mode": 1}
    return simulate(load_config(cfg), None, comm=comm, progress=False, prefix=prefix)


@pytest.mark.slow
def test_light_near_base_overturns_and_heavy_near_base_does_not():
    """A mode-1 displacement of the interface: for heavy over light the in-plane kinetic energy
    and the mode amplitude grow exponentially once the flow has developed; for light over heavy
    they decay. Species inventories stay constant to round-off in both."""
    lnb = _overturn("light-near-base", "ovt_lnb_")
    hnb = _overturn("heavy-near-base", "ovt_hnb_")
    t = np.array([r["t"] for r in lnb.rows])
    ke = np.array([r["ke_plane"] for r in lnb.rows])
    amp = np.array([r["amp_light_1"] for r in lnb.rows])
    late = t >= 50
    rate = np.polyfit(t[late], np.log(ke[late]), 1)[0]
    assert rate > 0.02  # measured 0.044: the energy e-folds in ~23 time units
    assert np.all(np.diff(np.log(ke[late])) > 0)
    assert amp[-1] > 2 * amp[0]
    assert np.all(np.diff(amp[t >= 10]) > 0)
    # light over heavy: the displaced interface relaxes (measured amplitude 0.0207 -> 0.0051 by
    # t = 100) and the in-plane energy, once the flow has developed, decays
    ke_h = np.array([r["ke_plane"] for r in hnb.rows])
    amp_h = np.array([r["amp_light_1"] for r in hnb.rows])
    assert np.all(np.diff(amp_h[t >= 10]) < 0) and amp_h[-1] < 0.5 * amp_h[0]
    assert np.all(np.diff(ke_h[t >= 50]) < 0)
    for res in (lnb, hnb):
        for name in ("light", "heavy"):
            m = np.array([r[f"mean_f_{name}"] for r in res.rows])
            np.testing.assert_allclose(m, m[0], rtol=1e-10, atol=0)


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size == 1, reason="compares 2 ranks with 1")
def test_two_ranks_give_the_serial_result():
    world = MPI.COMM_WORLD
    ref = _overturn("light-near-base", "ovt_ser_", MPI.COMM_SELF, 60.0).rows \
        if world.rank == 0 else None
    par = _overturn("light-near-base", "ovt_par_", world, 60.0).rows
    if world.rank == 0:
        assert len(par) == len(ref)
        for a, b in zip(ref, par, strict=True):
            for key in ("h", "v_avg", "ycom_light", "ke_plane", "amp_light_1", "steps"):
                assert b[key] == pytest.approx(a[key], rel=1e-8, abs=1e-14), (a["t"], key)


@pytest.mark.parametrize("key,value", [
    ("domain.kind", "slab"), ("domain.sides", "open"), ("domain.width", 0.0),
    ("numerics.cells_z", 1), ("mixture.perturbation.mode", -1),
    ("mixture.perturbation.amplitude", 10.0), ("mixture.perturbation.colour", 1),
])
def test_bad_cross_section_input_names_the_key(key, value):
    cfg = _case()
    sec, rest = key.split(".", 1)
    if "." in rest:
        cfg[sec].setdefault("perturbation", {})[rest.split(".")[1]] = value
    else:
        cfg[sec][rest] = value
    with pytest.raises(ConfigError) as e:
        load_config(cfg)
    assert e.value.key == key


@pytest.mark.mpi
def test_outputs_of_a_cross_section_run(outdir):
    """diagnostics.csv with the in-plane columns, width-averaged profiles, f(y, z) snapshots at
    the profile times, XDMF, and feseg plot's snapshot figure (on every rank count)."""
    import h5py

    from feseg.io.output import read_csv
    from feseg.io.plotting import plot_run

    cfg = _case(numerics__cells=6, numerics__cells_z=4, numerics__t_end=10.0,
                output__profile_times=[10.0], output__xdmf_every=5.0)
    cfg["mixture"]["initial"] = "light-near-base"
    cfg["mixture"]["interface_width"] = 2.0
    cfg["mixture"]["perturbation"] = {"amplitude": 0.5, "mode": 1}
    simulate(load_config(cfg), outdir, progress=False, prefix="xs_out_")
    if MPI.COMM_WORLD.rank == 0:
        cols = read_csv(outdir / "diagnostics.csv")
        for key in ("ke_plane", "v_rms_plane", "umax_plane", "f_min", "f_max",
                    "amp_light_1", "amp_heavy_2", "illposed_fraction"):
            assert key in cols and np.all(np.isfinite(cols[key])), key
        assert cols["ke_plane"][-1] > 0
        with h5py.File(outdir / "profiles.h5", "r") as fh:
            snap = fh["snapshots/000"]
            assert snap.attrs["t"] == 10.0
            n = (6 + 1) * (4 + 1)  # the Q1 nodes
            assert snap["f_light"].shape == snap["z"].shape == (n,)
            np.testing.assert_allclose(snap["f_light"][:] + snap["f_heavy"][:], 1.0, atol=1e-12)
            prof = fh["raw/000"]
            assert prof["y"].shape == (6 + 1,)  # one width average per node level
        assert (outdir / "fields.xdmf").exists() and (outdir / "fields.h5").exists()
        written = {p.name for p in plot_run(outdir)}
        assert {"snapshots.png", "profiles.png", "centre_of_mass.png"} <= written
    MPI.COMM_WORLD.Barrier()


def _fields(model) -> dict:
    """Nodal values of u (3), p and f keyed by sub-space, with their (y, z) coordinates."""
    out = {}
    for sub in range(model.W.num_sub_spaces):
        V, idx = model.W.sub(sub).collapse()
        X = V.tabulate_dof_coordinates()[:, :2]
        bs = V.dofmap.index_map_bs
        out[sub] = (X, model.w.x.array[np.asarray(idx).ravel()].reshape(X.shape[0], bs))
    return out


def _short_lnb(prefix: str, **over):
    cfg = _case(numerics__cells=8, numerics__cells_z=10, numerics__t_end=30.0,
                output__every=10.0)
    cfg["mixture"].update(initial="light-near-base", interface_width=3.0)
    cfg["mixture"]["perturbation"] = {"amplitude": 0.5, "mode": 1}
    for key, v in over.items():
        sec, k = key.split("__")
        (cfg["mixture"]["perturbation"] if sec == "pert" else cfg[sec])[k] = v
    return simulate(load_config(cfg), None, comm=MPI.COMM_SELF, progress=False, prefix=prefix)


def test_a_shifted_start_gives_the_shifted_solution():
    """Periodic in z: the perturbation shifted by 3 cells (6 d) gives, at t = 30, the solution
    shifted by 6 d, node by node (translation invariance of the periodic constraint)."""
    a = _fields(_short_lnb("shift_a_").model)
    b = _fields(_short_lnb("shift_b_", pert__shift=6.0).model)
    for sub, (Xa, va) in a.items():
        Xb, vb = b[sub]
        key = lambda X, s: np.round(X[:, 0], 6) * 1e3 + np.round((X[:, 1] - s) % 20.0, 6) % 20.0
        ia, ib = np.argsort(key(Xa, 0.0)), np.argsort(key(Xb, 6.0))
        ka, kb = key(Xa, 0.0)[ia], key(Xb, 6.0)[ib]
        # nodes at z = 0 and z = W are the same periodic node: compare the unique ones
        _, ua = np.unique(ka, return_index=True)
        _, ub = np.unique(kb, return_index=True)
        np.testing.assert_allclose(vb[ib][ub], va[ia][ua], rtol=1e-7, atol=1e-9,
                                   err_msg=f"sub-space {sub}")


def test_free_slip_half_box_is_the_mirror_symmetric_periodic_box():
    """A cos mode of the periodic box of width 20 is mirror-symmetric about z = 0 and z = 10,
    so free-slip walls at those planes (width 10, wall mode 1) must give the same flow on
    [0, 10], node by node: the periodic constraint and the wall conditions against each other."""
    per = _fields(_short_lnb("mirror_p_").model)
    cfg = _case(numerics__cells=8, numerics__cells_z=5, numerics__t_end=30.0,
                output__every=10.0)
    cfg["domain"].update(sides="free-slip", width=10.0)
    cfg["mixture"].update(initial="light-near-base", interface_width=3.0)
    cfg["mixture"]["perturbation"] = {"amplitude": 0.5, "mode": 1}
    res = simulate(load_config(cfg), None, comm=MPI.COMM_SELF, progress=False,
                   prefix="mirror_w_")
    wall = _fields(res.model)
    assert res.rows[-1]["ke_plane"] > 0
    for sub, (Xw, vw) in wall.items():
        Xp, vp = per[sub]
        keep = Xp[:, 1] <= 10.0 + 1e-9
        key = lambda X: np.round(X[:, 0], 8) * 1e3 + np.round(X[:, 1], 8)
        iw, ip = np.argsort(key(Xw)), np.argsort(key(Xp[keep]))
        np.testing.assert_allclose(vw[iw], vp[keep][ip], rtol=1e-6, atol=1e-8,
                                   err_msg=f"sub-space {sub}")
    # the half box has half the section: the same depth-averaged profiles and y_com
    row_p = _short_lnb("mirror_p_").rows[-1]
    assert res.rows[-1]["ycom_light"] == pytest.approx(row_p["ycom_light"], rel=1e-8)


def test_hand_off_from_the_column_through_a_profile_csv(tmp_path):
    """`feseg profile DIR --time T --csv F` writes a run's profile; a cross-section started from
    it at numerics.t_start = T begins with the column's concentrations on its own initial
    height (the CSV's y is rescaled to the new surface, and the flow restarts from
    mixture.initial_velocity, as the paper restarts from DEM profiles): y_com / h agrees to the
    interpolation error between the meshes, and the inventory is kept."""
    from feseg.cli import main

    col = _case("column", numerics__cells=24, numerics__t_end=50.0, output__every=10.0)
    col["mixture"]["initial"] = "light-near-base"
    col["output"]["profile_times"] = [50.0]
    res = simulate(load_config(col), tmp_path / "col", comm=MPI.COMM_SELF, progress=False,
                   prefix="handoff_col_")
    csv = tmp_path / "at50.csv"
    assert main(["profile", str(tmp_path / "col"), "--time", "50", "--csv", str(csv)]) == 0
    assert main(["profile", str(tmp_path / "col"), "--time", "60", "--csv", str(csv)]) == 2
    sec = _case(numerics__cells=24, numerics__cells_z=2, numerics__t_end=60.0,
                output__every=10.0)
    sec["mixture"]["initial"] = str(csv)
    sec["numerics"]["t_start"] = 50.0
    out = simulate(load_config(sec), None, comm=MPI.COMM_SELF, progress=False,
                   prefix="handoff_sec_")
    first, end = out.rows[0], res.rows[-1]
    assert first["t"] == 50.0
    for name in ("light", "heavy"):
        assert first[f"ycom_{name}"] / first["h"] == pytest.approx(
            end[f"ycom_{name}"] / end["h"], abs=1e-3)
        assert first[f"mean_f_{name}"] == pytest.approx(end[f"mean_f_{name}"], abs=1e-3)
        m = [r[f"mean_f_{name}"] for r in out.rows]
        np.testing.assert_allclose(m, m[0], rtol=1e-10)


def test_a_lagged_jacobian_gives_the_same_solution():
    """numerics.jacobian_lag = 3 with jacobian_lag_persists (the Jacobian and its factorisation
    reused over Newton iterations and time steps) solves the same equations: the stale Jacobian
    makes some early steps fail and be retried, so the step sequence differs, but the outputs
    agree to the time-error tolerances (v_rtol = f_atol = 1e-3). On the demo mesh the steps
    are the same and the diagnostics equal in every printed digit
    (benchmarks/results/section_lnb_demo.md)."""
    ref = _short_lnb("lag_ref_")
    lag = _short_lnb("lag_3_", numerics__jacobian_lag=3, numerics__jacobian_lag_persists=True)
    assert lag.stats.newton_its > ref.stats.newton_its  # a chord method needs more iterations
    for a, b in zip(ref.rows, lag.rows, strict=True):
        for key in ("v_avg", "ycom_light", "amp_light_1"):
            assert b[key] == pytest.approx(a[key], rel=1e-3, abs=1e-6), (a["t"], key)
    with pytest.raises(ConfigError, match=r"numerics\.jacobian_lag_persists"):
        load_config(_case(), ["numerics.jacobian_lag_persists=3"])


def _flume(sides: str, prefix: str, wall_friction: float = 0.3, kind: str = "cross-section"):
    """A monodisperse layer from rest between side walls 10 d apart, t = 0..20 (``kind =
    "column"``: the same layer in 1D)."""
    cfg = {"mixture": {"names": ["grain"], "density_ratios": [1.0], "composition": [1.0]},
           "domain": {"kind": kind, "sides": sides, "wall_friction": wall_friction,
                      "width": 10.0},
           # the column's step control (plane_rtol 0) for all: the regression values below were
           # measured with it, and the free-slip flume is compared with the column to 1e-4
           "numerics": {"cells": 8, "cells_z": 6, "t_end": 20.0, "quadrature_degree": 4,
                        "plane_rtol": 0.0},
           "output": {"every": 5.0, "progress_every_s": 0.0, "profile_times": [],
                      "xdmf_every": 1e9, "checkpoint_every": 1e9}}
    return simulate(load_config(cfg), None, comm=MPI.COMM_SELF, progress=False, prefix=prefix)


@pytest.mark.slow
def test_side_walls_slow_the_flow_in_order_and_keep_it_symmetric():
    """Walls 10 d apart on a 24 d layer (a Janssen-like channel): free-slip walls leave the
    z-invariant column (v_avg 1.50 at t = 20: the 1D column's to 1e-4, as in
    test_z_invariant_section_is_the_column), Coulomb friction walls slow it the more the
    larger mu_w (0.4753 at mu_w = 0.05, 0.03661 at 0.3) and no-slip walls most (0.01881, u = 0
    on the walls); those three are pinned to 1e-3 (regression values of this mesh, 8 x 6 cells,
    not converged ones); the flow stays mirror-symmetric about z = W/2, and a friction wall
    slips."""
    runs = {"free-slip": _flume("free-slip", "fl_fs_"),
            "friction 0.05": _flume("friction", "fl_f05_", 0.05),
            "friction 0.3": _flume("friction", "fl_f3_", 0.3),
            "no-slip": _flume("no-slip", "fl_ns_")}
    v = {k: r.rows[-1]["v_avg"] for k, r in runs.items()}
    assert v["free-slip"] > v["friction 0.05"] > v["friction 0.3"] > v["no-slip"] > 0, v
    column = _flume("periodic", "fl_col_", kind="column")
    for a, b in zip(column.rows, runs["free-slip"].rows, strict=True):
        assert b["v_avg"] == pytest.approx(a["v_avg"], rel=1e-4), a["t"]
    for key, pinned in (("friction 0.05", 0.4753), ("friction 0.3", 0.03661),
                        ("no-slip", 0.01881)):
        assert v[key] == pytest.approx(pinned, rel=1e-3), (key, v[key])
    for key, r in runs.items():
        m = r.model
        V, idx = m.W.sub(0).collapse()
        X = np.round(V.tabulate_dof_coordinates()[:, :2], 9)
        u = m.w.x.array[np.asarray(idx).ravel()].reshape(-1, 3)
        mirror = {tuple(x): i for i, x in enumerate(X)}
        j = np.array([mirror[(x[0], round(10.0 - x[1], 9))] for x in X])
        np.testing.assert_allclose(u[j, 0], u[:, 0], rtol=0, atol=1e-9, err_msg=key)
        np.testing.assert_allclose(u[j, 2], -u[:, 2], rtol=0, atol=1e-9, err_msg=key)
        wall = (X[:, 1] == 0.0) | (X[:, 1] == 10.0)
        if key == "no-slip":
            assert np.abs(u[wall]).max() == 0.0
        else:
            assert np.abs(u[wall, 2]).max() == 0.0 and u[wall, 0].max() > 0.1  # slips


def test_a_resumed_cross_section_run_ends_on_the_uninterrupted_one(tmp_path):
    """Checkpoint and --resume in 2D (the section's lid multiplier, pressure and periodic
    constraint in the stored history): a light-near-base section stopped two steps before its
    end, past its last checkpoint, and resumed, ends at t = 20 on the uninterrupted run's steps
    and to 1e-9 in h, v_avg, y_com and the in-plane energy (the 1D resume: 1e-9 to 1e-12).
    With the default step control, which follows the in-plane flow."""
    cfg = _case(numerics__cells=6, numerics__cells_z=4, numerics__t_end=20.0,
                numerics__plane_rtol="auto",
                output__checkpoint_every=2.0, output__checkpoint_wall_s=0.0)
    cfg["mixture"].update(initial="light-near-base", interface_width=2.0,
                          perturbation={"amplitude": 0.5, "mode": 1})
    full = simulate(load_config(cfg), None, comm=MPI.COMM_SELF, progress=False,
                    prefix="secres_")
    cut = tmp_path / "cut"
    simulate(load_config(cfg), cut, comm=MPI.COMM_SELF, progress=False,
             stop_after_steps=full.stats.steps - 2, prefix="secres_")
    res = simulate(load_config(cfg), cut, comm=MPI.COMM_SELF, progress=False, resume=True,
                   prefix="secres_")
    assert res.rows[0]["t"] > 0.0  # from the checkpoint, not from the start
    a, b = full.rows[-1], res.rows[-1]
    assert b["t"] == a["t"] == pytest.approx(20.0) and b["steps"] == a["steps"]
    for key in ("h", "v_avg", "ycom_light", "ycom_heavy", "ke_plane"):
        assert b[key] == pytest.approx(a[key], rel=1e-9, abs=1e-30), key
