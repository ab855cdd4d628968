"""A failed write on rank 0 stops every rank with a clear error (no rank left waiting)."""

from mpi4py import MPI

import pytest

from feseg.run import SimulationError, _on_root


@pytest.mark.mpi
def test_root_write_failure_raises_on_every_rank():
    def fails():
        raise OSError("No space left on device")

    with pytest.raises(SimulationError, match="No space left on device"):
        _on_root(MPI.COMM_WORLD, fails)
    done = []
    _on_root(MPI.COMM_WORLD, lambda: done.append(1))
    assert done == ([1] if MPI.COMM_WORLD.rank == 0 else [])
