"""Under mpiexec the ranks leave together: a script in which rank 0 alone solves an
eigenproblem (as `feseg stability` and a demo with its runs reused do) exits on both ranks.
Before feseg imported SLEPc on every rank, rank 0's SLEPc finalisation waited for ever in a
collective MPI_Comm_dup on COMM_WORLD (feseg/__init__.py)."""

import subprocess
import sys
import time
from pathlib import Path

import pytest

SCRIPT = """
import feseg  # noqa: F401
from mpi4py import MPI
if MPI.COMM_WORLD.rank == 0:  # rank 0 alone, on COMM_SELF
    from slepc4py import SLEPc
    eps = SLEPc.EPS().create(MPI.COMM_SELF)
    eps.destroy()
print("done", MPI.COMM_WORLD.rank, flush=True)
"""


@pytest.mark.serial
def test_rank_zero_alone_with_slepc_exits_on_every_rank(tmp_path):
    mpiexec = Path(sys.executable).parent / "mpiexec"
    if not mpiexec.exists():
        pytest.skip("no mpiexec next to the interpreter")
    script = tmp_path / "rank0_eps.py"
    script.write_text(SCRIPT)
    tic = time.perf_counter()
    r = subprocess.run([str(mpiexec), "-n", "2", sys.executable, str(script)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    assert sorted(r.stdout.split()) == sorted(["done", "0", "done", "1"])
    assert time.perf_counter() - tic < 60.0  # it used to hang until killed (the timeout)
