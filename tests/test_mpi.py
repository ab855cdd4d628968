"""Parallel runs give the serial diagnostics (run under mpiexec -n 2: see the Makefile)."""

from mpi4py import MPI

import numpy as np
import pytest
from helpers import run


@pytest.mark.mpi
def test_parallel_equals_serial(binary, outdir):
    comm = MPI.COMM_WORLD
    over = dict(numerics__t_end=300.0, numerics__cells=40, output__every=20.0,
                output__profile_times=[100.0], output__xdmf_every=100.0)
    par = run(binary, comm=comm, outdir=outdir / "par", prefix="mpi_par_", **over)
    ser = run(binary, comm=MPI.COMM_SELF, prefix=f"mpi_ser{comm.rank}_", **over)
    assert par.stats.steps == ser.stats.steps
    for rp, rs in zip(par.rows, ser.rows, strict=True):
        for key in ("t", "h", "v_avg", "v_surface", "ycom_light", "ycom_heavy"):
            assert rp[key] == pytest.approx(rs[key], rel=1e-9, abs=1e-12), key
    prof = par.model.profiles(par.model.w.x.array)  # collective
    ref = ser.model.profiles(ser.model.w.x.array)
    if comm.rank == 0:
        assert (outdir / "par" / "diagnostics.csv").exists()
        np.testing.assert_allclose(prof["f_heavy"], ref["f_heavy"], atol=1e-9)
    else:
        assert prof is None


@pytest.mark.mpi
def test_parallel_ternary_p1_equals_serial():
    comm = MPI.COMM_WORLD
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
def test_parallel_checkpoint_resume(binary, outdir):
    """Stop a 2-rank run after a checkpoint, resume on 2 ranks: same end as uninterrupted."""
    from feseg.params import load_config
    from feseg.run import simulate

    comm = MPI.COMM_WORLD
    raw = {**binary, "numerics": {"t_end": 600.0, "cells": 30},
           "output": {"every": 50.0, "checkpoint_every": 100.0, "profile_times": [],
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
