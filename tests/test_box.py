"""The 3D periodic box (:mod:`feseg.models.box`): the x- and z-invariant box is the 1D column, the
x-invariant box is the cross-section, species are conserved, the k_x energy split is exact, and
2 ranks give the serial result.

Every box test runs with ``numerics.quadrature_degree = 4`` (one compiled form for all of them:
the Q2 hexahedral Jacobian with the full mu(I) tensor costs 12 ms a cell at the default degree 8
and 2.8 ms at 4) on a few cells."""

import copy

from mpi4py import MPI

import numpy as np
import pytest
from helpers import BINARY

from feseg.params import ConfigError, load_config
from feseg.run import simulate

Q = 4  # the quadrature degree of every run here


def _case(kind: str, **over) -> dict:
    cfg = {"mixture": {**BINARY},
           "domain": {"kind": kind, "length": 10.0, "width": 10.0},
           # the column's step control (plane_rtol 0): these runs start from rest, where the
           # default follows the rolls' spin-up from zero in small steps (its error measure is
           # tested directly, and demos/demo_box.py runs with it, in tests/test_demos.py)
           "numerics": {"cells": 8, "cells_z": 2, "cells_x": 2, "t_end": 10.0,
                        "quadrature_degree": Q, "plane_rtol": 0.0},
           "output": {"every": 2.0, "progress_every_s": 0.0, "profile_times": [],
                      "xdmf_every": 1e9, "checkpoint_every": 1e9}}
    for key, v in over.items():
        sec, k = key.split("__")
        cfg.setdefault(sec, {})[k] = v
    return cfg


def _run(cfg: dict, prefix: str, comm: MPI.Comm = MPI.COMM_SELF, outdir=None):
    return simulate(load_config(copy.deepcopy(cfg)), outdir, comm=comm, progress=False,
                    prefix=prefix)


def test_x_and_z_invariant_box_is_the_column():
    """The same closures on the same y mesh: over t = 0..10 (the flow starts from rest) h,
    v_avg and y_com agree with the column's to 1e-4 relative (the issue's tolerance; the
    difference is that of the pressure discretisations, Q1 saddle point against sigma_yy in
    P2, as for the cross-section), and the state stays invariant in x and z. Both with the
    column's step control (plane_rtol 0, as every run here: the box's default would follow
    the spurious u_y below, and its steps would differ)."""
    col = _run(_case("column"), "boxinv_col_")
    box = _run(_case("box"), "boxinv_box_")
    assert len(col.rows) == len(box.rows) == 6
    worst = {}
    for a, b in zip(col.rows, box.rows, strict=True):
        for key in ("h", "v_avg", "ycom_light", "ycom_heavy"):
            assert b[key] == pytest.approx(a[key], rel=1e-4, abs=1e-12), (a["t"], key)
            worst[key] = max(worst.get(key, 0.0), abs(b[key] / a[key] - 1) if a[key] else 0.0)
    print("\nbox vs column, worst relative differences:", worst)
    m = box.model
    arr = m.w.x.array
    for sub in (0, 1, 2):
        V, idx = m.W.sub(sub).collapse()
        y = np.round(V.tabulate_dof_coordinates()[:, 1], 9)
        vals = arr[np.asarray(idx)].reshape(y.size, -1)
        for level in np.unique(y):
            assert np.ptp(vals[y == level], axis=0).max() < 1e-10, (sub, level)
    # u_z and u_x's variation vanish; u_y does not quite: Taylor-Hood keeps div u = 0 only
    # weakly and the y momentum left over by the Q1 pressure drives a z-invariant u_y of ~1e-6
    # (as in the section, tests/test_cross_section.py), against segregation velocities of 1e-2
    u = arr[m.idx_u].reshape(-1, 3)
    assert np.abs(u[:, 2]).max() < 1e-12 and np.abs(u[:, 1]).max() < 1e-5
    # no motion varies along x: the k_x != 0 energy is round-off
    last = box.rows[-1]
    assert last["ke_kx_nonzero"] <= 1e-20 + 1e-12 * last["ke_kx0"]


def _overturn(kind: str, prefix: str, comm: MPI.Comm = MPI.COMM_SELF, t_end: float = 40.0,
              **over):
    over = {"numerics__cells": 6, "numerics__cells_z": 4, "output__every": 10.0, **over}
    cfg = _case(kind, numerics__t_end=t_end, **over)
    cfg["mixture"]["initial"] = "light-near-base"
    cfg["mixture"]["interface_width"] = 2.0
    cfg["rheology"] = {"pressure_min": 0.5}  # the lid carries tension in the overturn
    cfg["mixture"].setdefault("perturbation", {"amplitude": 0.5, "mode": 1})
    return _run(cfg, prefix, comm)


@pytest.mark.slow
def test_x_invariant_box_is_the_cross_section():
    """A z-mode of the light-near-base start in a box 2 cells long: the box keeps it
    x-invariant and reproduces the cross-section on the same y-z mesh (the x-derivatives of an
    x-invariant field vanish exactly, so the discrete problems are the same) to the Newton
    tolerance: in-plane energy, mode amplitude and y_com to 1e-8 relative (measured 2.8e-10
    in ke_plane, 1e-12 and less in the others). Without SUPG: its
    tau sees the downslope velocity u_x, which advects along x in the box and not in the
    section, so the stabilised problems differ (measured with SUPG: 5.7e-5 in f_min, 1.2e-6
    in the mode amplitude)."""
    tight = {"numerics__stabilisation": "none"}
    sec = _overturn("cross-section", "boxsec_sec_", **tight)
    box = _overturn("box", "boxsec_box_", **tight)
    assert len(sec.rows) == len(box.rows)
    L = 10.0  # the box's ke_plane integrates over its length, the section's per unit length
    worst = {}
    for a, b in zip(sec.rows, box.rows, strict=True):
        b = {**b, "ke_plane": b["ke_plane"] / L}
        for key in ("h", "v_avg", "ycom_light", "amp_light_1", "f_min", "ke_plane"):
            worst[key] = max(worst.get(key, 0.0), abs(b[key] - a[key]) / abs(a[key]))
    print("\nbox vs cross-section, worst relative differences:", worst)
    for a, b in zip(sec.rows, box.rows, strict=True):
        for key in ("h", "v_avg", "ycom_light", "amp_light_1", "f_min"):
            assert b[key] == pytest.approx(a[key], rel=1e-8, abs=1e-14), (a["t"], key)
        assert b["ke_plane"] / L == pytest.approx(a["ke_plane"], rel=1e-8), a["t"]
        assert b["ke_kx_nonzero"] <= 1e-12 * b["ke_kx0"]
    assert box.rows[-1]["ke_plane"] > 10 * box.rows[1]["ke_plane"]  # it is overturning


#: a seeded random interface of oblique modes on 4 x 4 x 4 cells, with the Jacobian (and its
#: LU) reused over 3 Newton iterations and across steps (to t = 4: 28 s instead of 61 s; the
#: tests run to t = 1, 13 s)
OBLIQUE = {"numerics__cells_x": 4, "numerics__cells": 4, "output__every": 0.5,
           "numerics__jacobian_lag": 3, "numerics__jacobian_lag_persists": True,
           "mixture__perturbation": {"amplitude": 0.5, "mode": 0, "seed": 3}}


@pytest.mark.slow
def test_oblique_start_conserves_species_and_splits_its_energy():
    """A seeded random interface with downslope and cross-slope modes: both k_x = 0 and
    k_x != 0 motions appear, the split is exact (ke_kx0 + ke_kx_nonzero = the lumped-mass
    energy: the line grouping checked against a per-line loop, the weights against the volume),
    and the inventories stay constant."""
    res = _overturn("box", "boxobl_", t_end=1.0, **OBLIQUE)
    rows = res.rows
    # measured at t = 1: 9.9e-9 and 1.9e-9 (at t = 4: 6.8e-8 and 8.3e-8)
    assert rows[-1]["ke_kx_nonzero"] > 0.1 * rows[-1]["ke_kx0"] > 0
    for name in ("light", "heavy"):
        m = np.array([r[f"mean_f_{name}"] for r in rows])
        np.testing.assert_allclose(m, m[0], rtol=1e-10, atol=0)
    # the split against a direct evaluation: x-average per (y, z) line of the nodal values
    m = res.model
    m.w_tmp.x.array[:] = m.w.x.array
    V, idx = m.W.sub(0).collapse()
    X = V.tabulate_dof_coordinates()
    u = m.w.x.array[np.asarray(idx)].reshape(-1, 3)[:, 1:]
    e0, e1 = m.kx_energies(1.0)
    lines = {}
    for i, key in enumerate(map(tuple, np.round(X[:, 1:], 9))):
        lines.setdefault(key, []).append(i)
    Mi = m._M
    # the lumped weights are a partition of unity: they sum to the box's volume L h W
    assert Mi.sum() * m.h / m.h_ref == pytest.approx(m.length * m.h * m.width, rel=1e-12)
    tot = 0.5 * m.h / m.h_ref * float(Mi @ (u**2).sum(axis=1))
    ref0 = 0.5 * m.h / m.h_ref * sum(
        float(((Mi[ix, None] * u[ix]).sum(axis=0) ** 2).sum() / Mi[ix].sum())
        for ix in map(np.array, lines.values()))
    assert e0 == pytest.approx(ref0, rel=1e-12)
    assert e0 + e1 == pytest.approx(tot, rel=1e-12)
    # the step controller's in-plane error sees the rolls (k_x = 0) only: an error that is the
    # state itself counts 1, its k_x != 0 part (the state less its line means) counts nothing
    new = m.w.x.array
    assert m.plane_error(new, new) == pytest.approx(1.0, rel=1e-12)
    dev = new.copy()
    vel = dev[np.asarray(idx)].reshape(-1, 3)
    mean = np.zeros((len(lines), 2))
    for j, ix in enumerate(map(np.array, lines.values())):
        mean[j] = (Mi[ix, None] * u[ix]).sum(axis=0) / Mi[ix].sum()
        vel[ix, 1:] -= mean[j]
    dev[np.asarray(idx)] = vel.ravel()
    assert np.abs(vel[:, 1:]).max() > 0.1 * np.abs(u).max()  # a real k_x != 0 part
    assert m.plane_error(dev, new) < 1e-10


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size == 1, reason="compares 2 ranks with 1")
def test_two_ranks_give_the_serial_box():
    world = MPI.COMM_WORLD
    # to t = 1 (13 steps, 2 rejected): the start from rest, where the solves are hardest
    ref = _overturn("box", "boxmpi_ser_", MPI.COMM_SELF, t_end=1.0, **OBLIQUE).rows \
        if world.rank == 0 else None
    par = _overturn("box", "boxmpi_par_", world, t_end=1.0, **OBLIQUE).rows
    if world.rank == 0:
        assert len(par) == len(ref)
        for a, b in zip(ref, par, strict=True):
            for key in ("h", "v_avg", "ycom_light", "ke_plane", "ke_kx0", "ke_kx_nonzero",
                        "steps"):
                assert b[key] == pytest.approx(a[key], rel=1e-8, abs=1e-14), (a["t"], key)


@pytest.mark.parametrize("key,value", [
    ("domain.length", 0.0), ("domain.length", "long"), ("numerics.cells_x", 1),
    ("numerics.cells_x", 2.5), ("domain.wall_friction", 0.0), ("domain.wall_friction", 3.0),
    ("domain.sides", "sticky"),
])
def test_bad_box_input_names_the_key(key, value):
    cfg = _case("box")
    sec, k = key.split(".")
    cfg[sec][k] = value
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(cfg)


def test_random_oblique_start_needs_periodic_sides():
    cfg = _case("box", domain__sides="free-slip",
                mixture__perturbation={"amplitude": 0.5, "mode": 0})
    with pytest.raises(ConfigError, match=r"mixture\.perturbation\.mode"):
        load_config(cfg)


@pytest.mark.parametrize("solver", ["schur-lu"])
def test_the_block_preconditioner_gives_the_direct_solution(solver):
    """The box through FGMRES with the fieldsplit Schur preconditioner (selfp; the
    velocity-transport block by LU) reproduces the LU run over the first steps of the
    light-near-base start: the same steps, y_com and in-plane energy to 1e-6 relative (Krylov
    rtol 1e-8 inside Newton converged to 1e-9), with its Krylov iterations reported (measured:
    1024 for 83 Newton iterations). ``schur-gamg`` (one GAMG V-cycle on that block) does not
    converge in 3D yet: DIVERGED_LINEAR_SOLVE at t = 0.002 (docs/box-3d.md)."""
    over = {"numerics__cells": 4, "output__every": 0.5}
    ref = _overturn("box", "boxlu_", t_end=1.0, **over)
    it = _overturn("box", f"box{solver}_", t_end=1.0, numerics__linear_solver=solver, **over)
    assert len(ref.rows) == len(it.rows) == 3
    for a, b in zip(ref.rows, it.rows, strict=True):
        assert b["steps"] == a["steps"]
        for key in ("h", "v_avg", "ycom_light", "ke_plane"):
            assert b[key] == pytest.approx(a[key], rel=1e-6, abs=1e-14), (a["t"], key)
    last = it.rows[-1]
    assert last["linear_its"] > 2 * last["newton_its"]
    print(f"\n{solver}: {last['newton_its']} Newton, {last['linear_its']} Krylov iterations")


@pytest.mark.mpi
def test_outputs_of_a_box_run(outdir):
    """diagnostics.csv with the k_x split, plane-averaged profiles, the y-z (x = 0) and x-y
    (z = 0) snapshot slices, XDMF on the 3D geometry, a checkpoint that resumes, and feseg
    plot's two snapshot figures (on every rank count)."""
    import h5py

    from feseg.io.output import read_csv
    from feseg.io.plotting import plot_run

    cfg = _case("box", numerics__cells=4, numerics__cells_z=3, numerics__cells_x=5,
                numerics__t_end=1.0, output__every=0.5, output__profile_times=[1.0],
                output__xdmf_every=0.5, output__checkpoint_every=0.5,
                output__checkpoint_wall_s=0.0)
    cfg["mixture"].update(initial="light-near-base", interface_width=2.0,
                          perturbation={"amplitude": 0.5, "mode": 0, "seed": 3})
    comm = MPI.COMM_WORLD
    first = _run(cfg, "boxout_", comm, outdir)
    if comm.rank == 0:
        cols = read_csv(outdir / "diagnostics.csv")
        for key in ("ke_plane", "ke_kx0", "ke_kx_nonzero", "ycom_light", "amp_light_1"):
            assert key in cols and np.all(np.isfinite(cols[key])), key
        assert cols["ke_kx_nonzero"][-1] > 0
        with h5py.File(outdir / "profiles.h5", "r") as fh:
            snap = fh["snapshots/000"]
            # the Q1 nodes of the y-z slice (5 x 4) and of the x-y slice (6 x 5)
            assert snap["f_light"].shape == snap["z"].shape == (5 * 4,)
            assert snap["xy_f_light"].shape == snap["xy_x"].shape == (6 * 5,)
            assert np.ptp(snap["z"][:]) == pytest.approx(10.0)
            assert np.ptp(snap["xy_x"][:]) == pytest.approx(10.0)
            np.testing.assert_allclose(snap["y"][:].max(), first.model.h, rtol=1e-12)
            assert fh["raw/000"]["y"].shape == (4 + 1,)  # one plane average per node level
        xdmf = (outdir / "fields.xdmf").read_text()
        assert 'TopologyType="Hexahedron"' in xdmf and 'GeometryType="XYZ"' in xdmf
        written = {p.name for p in plot_run(outdir)}
        assert {"snapshots.png", "snapshots_xy.png", "profiles.png"} <= written
    comm.Barrier()
    # the finished run's checkpoint is at t_end; a run cut short a step before the end (the
    # tests' stand-in for a kill) leaves its last one past t = 0.5, and resumed to the same
    # t_end = 1 it continues from there (not from t = 0) on the first run's steps to its last row
    if comm.rank == 0:
        with h5py.File(outdir / "checkpoint.h5") as fh:
            assert fh.attrs["t"] == pytest.approx(1.0)
    cut = outdir / "cut"
    simulate(load_config(copy.deepcopy(cfg)), cut, comm=comm, progress=False,
             prefix="boxcut_", stop_after_steps=first.stats.steps - 1)
    resumed = simulate(load_config(copy.deepcopy(cfg)), cut, comm=comm, progress=False,
                       prefix="boxres_", resume=True)
    assert 0.5 <= resumed.rows[0]["t"] and resumed.rows[-1]["t"] == pytest.approx(1.0)
    a, b = first.rows[-1], resumed.rows[-1]
    assert b["steps"] == a["steps"]
    for key in ("h", "v_avg", "ycom_light", "ycom_heavy", "ke_kx0", "ke_kx_nonzero",
                "mean_f_light"):
        assert b[key] == pytest.approx(a[key], rel=1e-8, abs=1e-30), key


def test_random_oblique_interface_is_periodic_seeded_and_bounded():
    """eta(x, z) of the box's random start: periodic in x and z, the same for the same seed
    (and different for another), max |eta| = A on a fine grid (to 1 %), and with downslope
    (k_x != 0) as well as cross-slope content."""
    from feseg.models.initial import interface_displacement_xz

    base = _case("box", mixture__perturbation={"amplitude": 0.5, "mode": 0, "seed": 7})
    cfg = load_config(base)
    x, z = np.meshgrid(np.linspace(0, 10, 401), np.linspace(0, 10, 401), indexing="ij")
    eta = interface_displacement_xz(cfg, x, z)
    np.testing.assert_allclose(eta[0], eta[-1], atol=1e-12)  # x = 0 and x = L
    np.testing.assert_allclose(eta[:, 0], eta[:, -1], atol=1e-12)  # z = 0 and z = W
    assert np.abs(eta).max() == pytest.approx(0.5, rel=0.01)
    np.testing.assert_array_equal(eta, interface_displacement_xz(cfg, x, z))
    other = load_config(_case("box", mixture__perturbation={"amplitude": 0.5, "mode": 0,
                                                            "seed": 8}))
    assert np.abs(interface_displacement_xz(other, x, z) - eta).max() > 0.1
    along_x = eta - eta.mean(axis=0, keepdims=True)  # what the x-average leaves: k_x != 0
    assert np.abs(along_x).max() > 0.1 and np.abs(eta.mean(axis=0)).max() > 0.05
    # a wall mode n > 0 is the section's x-invariant cos(2 pi n z / W)
    one = load_config(_case("box", mixture__perturbation={"amplitude": 0.5, "mode": 1}))
    np.testing.assert_allclose(interface_displacement_xz(one, x, z),
                               0.5 * np.cos(2 * np.pi * z / 10.0), atol=1e-12)


@pytest.mark.parametrize("kind", ["box", "cross-section"])
def test_min_wavelength_drops_the_short_modes_of_the_same_draw(kind):
    """``mixture.perturbation.min_wavelength`` = 4 d on a 10 d period: the discrete Fourier
    transform of eta on a 40-point periodic grid (exact for these trigonometric sums) has no
    mode shorter than 4 d (m or |n| > 2) left, and every mode kept equals the full draw's
    (the same amplitudes and phases, the same scale); below 2 d the key is refused."""
    from feseg.models.initial import interface_displacement, interface_displacement_xz

    def eta(lam: float) -> np.ndarray:
        cfg = load_config(_case(kind, mixture__perturbation={"amplitude": 0.5, "mode": 0,
                                                             "seed": 7,
                                                             "min_wavelength": lam}))
        s = np.arange(40) * 10.0 / 40
        if kind == "cross-section":
            return interface_displacement(cfg, s)
        x, z = np.meshgrid(s, s, indexing="ij")
        return interface_displacement_xz(cfg, x, z)

    full, cut = np.fft.fftn(eta(2.0)), np.fft.fftn(eta(4.0))
    k = np.abs(np.fft.fftfreq(40, d=1.0 / 40))  # mode numbers 0..20 on the 10 d period
    long = np.ones(full.shape, dtype=bool)
    for ax in range(full.ndim):
        shape = [1] * full.ndim
        shape[ax] = 40
        long &= (k <= 2).reshape(shape)
    scale = np.abs(full).max()
    assert np.abs(full[~long]).max() > 0.1 * scale  # the full draw has short modes
    assert np.abs(cut[~long]).max() < 1e-12 * scale
    np.testing.assert_allclose(cut[long], full[long], rtol=0, atol=1e-12 * scale)
    with pytest.raises(ConfigError, match="min_wavelength"):
        load_config(_case(kind, mixture__perturbation={"amplitude": 0.5, "mode": 0,
                                                       "min_wavelength": 1.5}))


def test_min_wavelength_with_side_walls_keeps_the_long_wall_modes():
    """Between side walls the random start is a sum of cos(pi m z / W), wavelength 2 W / m, on
    W = 10: m = 1..5 (20 d down to 4 d). min_wavelength = 5 d keeps m <= 4 (5 d exactly is
    kept) with the full draw's coefficients (the cosine transform on the 41-point grid with
    halved end weights, exact for these sums) and drops m = 5; 20 d is allowed (the longest
    wall mode), 21 d is refused."""
    from feseg.models.initial import interface_displacement

    def cfg(lam: float) -> dict:
        return _case("cross-section", domain__sides="free-slip",
                     mixture__perturbation={"amplitude": 0.5, "mode": 0, "seed": 7,
                                            "min_wavelength": lam})

    z = np.linspace(0.0, 10.0, 41)
    w = np.full(z.size, 1.0)
    w[[0, -1]] = 0.5

    def coeffs(lam: float) -> np.ndarray:
        eta = interface_displacement(load_config(cfg(lam)), z)
        return np.array([(w * eta * np.cos(np.pi * m * z / 10.0)).sum() for m in range(8)])

    full, cut = coeffs(2.0), coeffs(5.0)
    scale = np.abs(full).max()
    assert np.abs(full[5]) > 0.05 * scale and np.abs(full[6:]).max() < 1e-12 * scale
    np.testing.assert_allclose(cut[:5], full[:5], rtol=0, atol=1e-12 * scale)
    assert np.abs(cut[5:]).max() < 1e-12 * scale
    assert np.abs(coeffs(20.0)[2:]).max() < 1e-12 * scale  # only m = 1 left
    with pytest.raises(ConfigError, match="min_wavelength"):
        load_config(cfg(21.0))
