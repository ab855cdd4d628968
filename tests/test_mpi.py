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
