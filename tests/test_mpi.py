"""Parallel runs: the serial diagnostics and files, and complete outputs (mpiexec -n 2: Makefile).

Two kinds of test:

* ``*_equals_serial`` / the resume test compare a run on COMM_WORLD with serial runs (or with
  another parallel run); on one rank they would compare two identical serial runs, so they are
  skipped there (``needs_ranks``);
* ``test_outputs_of_a_parallel_run`` checks what a run on COMM_WORLD writes (rank 0's files,
  the collective XDMF, the checkpoint, the figures) on any number of ranks.

Other tests marked ``mpi`` (the main case of test_chute_run.py, test_kinematics.py) run the
model and the forms on COMM_WORLD too.
"""

import csv
import json

from mpi4py import MPI

import h5py
import numpy as np
import pytest
from helpers import on_root, run

from feseg.io.output import read_csv, read_profiles

comm_world = MPI.COMM_WORLD
needs_ranks = pytest.mark.skipif(
    comm_world.size < 2,
    reason="compares a parallel run with serial ones: needs mpiexec -n 2 (make test-mpi)")
PHYSICS = ("t", "h", "v_avg", "v_surface", "phi_avg")
GRADIENT_FIELDS = ("I", "tau", "phi", "P")


@pytest.mark.mpi
@needs_ranks
def test_parallel_equals_serial(binary, outdir):
    """Diagnostics, gathered profiles and the files rank 0 writes equal a serial run's."""
    comm = comm_world
    over = dict(numerics__t_end=300.0, numerics__cells=40, output__every=20.0,
                output__profile_times=[100.0], output__xdmf_every=100.0)
    par = run(binary, comm=comm, outdir=outdir / "par", prefix="mpi_par_", **over)
    ser = run(binary, comm=MPI.COMM_SELF, outdir=outdir / f"ser{comm.rank}",
              prefix=f"mpi_ser{comm.rank}_", **over)
    assert par.stats.steps == ser.stats.steps
    for rp, rs in zip(par.rows, ser.rows, strict=True):
        for key in (*PHYSICS, "ycom_light", "ycom_heavy"):
            assert rp[key] == pytest.approx(rs[key], rel=1e-9, abs=1e-12), key
    prof = par.model.profiles(par.model.w.x.array)  # collective
    ref = ser.model.profiles(ser.model.w.x.array)
    comm.Barrier()  # every serial run has written its files
    assert (prof is None) == (comm.rank != 0)

    def files_equal() -> None:
        np.testing.assert_allclose(prof["f_heavy"], ref["f_heavy"], atol=1e-9)
        par_dir, ser_dir = outdir / "par", outdir / "ser0"
        a, b = read_csv(par_dir / "diagnostics.csv"), read_csv(ser_dir / "diagnostics.csv")
        assert list(a) == list(b) and a["t"].size == len(par.rows)
        for key in (*PHYSICS, "ycom_light", "ycom_heavy", "mean_f_light", "steps"):
            np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-12, err_msg=key)
        with h5py.File(par_dir / "profiles.h5") as fp, h5py.File(ser_dir / "profiles.h5") as fs:
            np.testing.assert_array_equal(fp["spacetime/xi"][()], fs["spacetime/xi"][()])
            for key in ("t", "h", "f_light", "f_heavy"):
                np.testing.assert_allclose(fp["spacetime"][key][()], fs["spacetime"][key][()],
                                           atol=1e-9, err_msg=key)
        for kind in ("raw", "avg"):
            pp = read_profiles(par_dir / "profiles.h5", kind)
            ps = read_profiles(ser_dir / "profiles.h5", kind)
            assert [t for t, _ in pp] == [t for t, _ in ps] == [100.0]
            for key, v in ps[0][1].items():
                # I, tau, and phi, P through I, depend on v'(y), which jumps at a vertex; a
                # vertex value is taken from one of its two cells, and at the vertex shared by
                # the two ranks that is another cell than in serial (measured: 3e-7 in I)
                rtol = 1e-5 if key in GRADIENT_FIELDS else 1e-9
                np.testing.assert_allclose(pp[0][1][key], v, rtol=rtol, atol=1e-9, err_msg=key)

    on_root(comm, files_equal)


@pytest.mark.mpi
@needs_ranks
def test_parallel_ternary_p1_equals_serial():
    comm = comm_world
    base = {"mixture": {"names": ["a", "b", "c"], "density_ratios": [1.0, 2.0, 3.0],
                        "composition": [0.3, 0.3, 0.4], "initial": "heavy-near-base"},
            "output": {"progress_every_s": 0.0}}
    over = dict(numerics__t_end=200.0, numerics__cells=30, numerics__degree=1,
                output__every=50.0, output__profile_times=[], output__xdmf_every=1e3)
    par = run(base, comm=comm, prefix="mpi_tern_par_", **over)
    ser = run(base, comm=MPI.COMM_SELF, prefix=f"mpi_tern_ser{comm.rank}_", **over)
    assert par.stats.steps == ser.stats.steps
    for rp, rs in zip(par.rows, ser.rows, strict=True):
        for key in ("v_avg", "ycom_a", "ycom_b", "ycom_c", "mean_f_c"):
            assert rp[key] == pytest.approx(rs[key], rel=1e-9, abs=1e-12), key


@pytest.mark.mpi
@needs_ranks
def test_parallel_checkpoint_resume(binary, outdir):
    """Stop a 2-rank run after a checkpoint, resume on 2 ranks: same end as uninterrupted."""
    from feseg.params import load_config
    from feseg.run import simulate

    comm = comm_world
    raw = {**binary, "numerics": {"t_end": 600.0, "cells": 30},
           "output": {"every": 50.0, "checkpoint_every": 100.0, "checkpoint_wall_s": 0.0,
                      "profile_times": [],
                      "progress_every_s": 0.0}}
    full = simulate(load_config(raw), outdir / "full", comm=comm, progress=False,
                    prefix="mpi_ck_full_")
    simulate(load_config(raw), outdir / "cut", comm=comm, progress=False,
             stop_after_steps=full.stats.steps - 2, prefix="mpi_ck_cut_")
    res = simulate(load_config(raw), outdir / "cut", comm=comm, progress=False, resume=True,
                   prefix="mpi_ck_res_")
    assert res.stats.steps == full.stats.steps
    for key in ("h", "v_avg", "ycom_light", "ycom_heavy"):
        assert res.rows[-1][key] == pytest.approx(full.rows[-1][key], rel=1e-12), key


@pytest.mark.mpi
def test_outputs_of_a_parallel_run(binary, outdir):
    """A run on COMM_WORLD: the rows on every rank, rank 0's diagnostics.csv and profiles.h5
    (profiles gathered from all ranks, depth-sorted), the collective XDMF, the checkpoint and
    the figures of ``feseg plot``."""
    from feseg.io.plotting import plot_run

    comm = comm_world
    cells, k = 40, 2
    res = run(binary, outdir=outdir, numerics__t_end=200.0, numerics__cells=cells,
              output__every=20.0, output__profile_times=[100.0], output__xdmf_every=100.0,
              output__checkpoint_every=150.0, prefix="mpi_outputs_")
    t = [r["t"] for r in res.rows]
    assert comm.allgather(t) == [t] * comm.size  # the same rows on every rank
    np.testing.assert_allclose(t, np.arange(0.0, 201.0, 20.0), atol=1e-9)
    n_dofs = res.model.W.dofmap.index_map.size_global * res.model.W.dofmap.index_map_bs
    assert n_dofs == 3 * (k * cells + 1)  # v_x, f_light, sigma

    def files() -> None:
        diag = read_csv(outdir / "diagnostics.csv")
        np.testing.assert_allclose(diag["t"], t, atol=1e-9)
        for key in ("h", "v_avg", "ycom_light", "ycom_heavy"):  # written with 10 digits
            np.testing.assert_allclose(diag[key], [r[key] for r in res.rows], rtol=1e-9)
        with h5py.File(outdir / "profiles.h5") as fh:
            st = fh["spacetime"]
            np.testing.assert_allclose(st["xi"][()], np.linspace(0.0, 1.0, cells + 1),
                                       atol=1e-12)  # every rank's vertices, sorted
            np.testing.assert_allclose(st["t"][()], t, atol=1e-9)
            np.testing.assert_allclose(st["h"][()], [r["h"] for r in res.rows], rtol=1e-12)
            f_l, f_h = st["f_light"][()], st["f_heavy"][()]
            assert f_l.shape == f_h.shape == (len(t), cells + 1)
            np.testing.assert_allclose(f_l + f_h, 1.0, atol=1e-12)
            np.testing.assert_allclose(f_l[0], 0.5, atol=1e-12)
            assert f_l[-1, -1] > f_l[-1, 0]  # light already enriched at the surface
            # gathered in depth order: the trapezoid y_com of the last row (no phi weight)
            # agrees with the diagnostic (a mis-ordered gather would not)
            y = st["xi"][()] * st["h"][-1]
            ycom = np.trapezoid(y * f_l[-1], y) / np.trapezoid(f_l[-1], y)
            assert ycom == pytest.approx(res.rows[-1]["ycom_light"], abs=0.02)
        for kind, n_snap in (("raw", 1), ("avg", 20)):
            (tp, prof), = read_profiles(outdir / "profiles.h5", kind)
            assert tp == 100.0
            assert set(prof) >= {"y", "f_light", "f_heavy", "v_x", "P", "tau", "I", "phi"}
            assert np.all(np.diff(prof["y"]) > 0) and prof["y"].size == cells + 1
            assert prof["v_x"][0] == pytest.approx(0.0, abs=1e-12)  # no slip at the base
            assert prof["P"][-1] == pytest.approx(0.0, abs=1e-9)  # free surface
            with h5py.File(outdir / "profiles.h5") as fh:
                assert [g.attrs["snapshots"] for g in fh[kind].values()] == [n_snap]
        # XDMF (written by all ranks): frames at t = 0, 100, 200 on the global mesh
        xdmf = (outdir / "fields.xdmf").read_text()
        assert xdmf.count('<Attribute Name="f_light"') == 3
        with h5py.File(outdir / "fields.h5") as fh:
            shapes = []
            fh.visititems(lambda name, obj: shapes.append((name, obj.shape))
                          if isinstance(obj, h5py.Dataset) else None)
        geometry = [s for n, s in shapes if n.endswith("geometry")]
        assert geometry and geometry[0][0] == cells + 1
        values = [s for n, s in shapes if "f_light" in n]
        assert len(values) == 3 and all(s[0] == cells + 1 for s in values)
        # the checkpoint (the last one at t_end = 200, after the one past t = 150): the state
        # history, who wrote it
        with h5py.File(outdir / "checkpoint.h5") as fh:
            assert int(fh.attrs["ranks"]) == comm.size
            t_ck = float(fh.attrs["t"])
            assert t_ck == pytest.approx(200.0)
            hist_t = fh["hist_t"][()]
            assert 1 <= hist_t.size <= 3 and hist_t[0] == t_ck
            assert fh["hist_h"].shape == hist_t.shape
            for j in range(hist_t.size):
                s = fh[f"state_{j}"][()]
                # one value per global dof, or (partition-independent layout) per cell's dofs
                assert s.size in (n_dofs, cells * 3 * (k + 1)), s.shape
                assert np.all(np.isfinite(s))
        summary = json.loads((outdir / "run_summary.json").read_text())
        assert summary["ranks"] == comm.size and summary["steps"] == res.stats.steps
        paths = plot_run(outdir, dpi=40)
        assert {p.name for p in paths} == {"profiles.png", "spacetime_light.png",
                                           "spacetime_heavy.png", "centre_of_mass.png",
                                           "velocity.png"}
        with (outdir / "diagnostics.csv").open() as fh:
            assert len(list(csv.reader(fh))) == len(t) + 1

    on_root(comm, files)
