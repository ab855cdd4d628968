"""Shared fixtures. ``dolfinx_solver`` must be imported before dolfinx/petsc4py."""

import gc

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
from mpi4py import MPI

import pytest
from helpers import BINARY


def pytest_runtest_teardown(item):
    """Collective teardown as in dolfinx: free PETSc objects on every rank together."""
    gc.collect()
    MPI.COMM_WORLD.Barrier()


@pytest.fixture
def outdir(tmp_path):
    """A folder shared by all ranks (rank 0's tmp_path)."""
    return MPI.COMM_WORLD.bcast(tmp_path, root=0)


@pytest.fixture
def binary():
    """The paper's main case as a config dict (binary, ratio 2, 25 deg, 50/50 mixed)."""
    return {
        "mixture": {**BINARY},
        "output": {"progress_every_s": 0.0},
    }


@pytest.fixture
def mono():
    """A monodisperse layer."""
    return {"mixture": {"names": ["grain"], "density_ratios": [1.0], "composition": [1.0]},
            "output": {"progress_every_s": 0.0}}
