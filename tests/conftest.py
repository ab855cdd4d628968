"""Shared fixtures. ``dolfinx_solver`` must be imported before dolfinx/petsc4py."""

import gc

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
from mpi4py import MPI

import pytest
from helpers import BINARY

#: the files that take longest on the serial pass (pytest --durations, 2026-12-24: 163, 93, 72,
#: 72, 57, 54 and 47 s), collected first: pytest-xdist's loadfile scheduling hands out files in
#: collection order, so the longest start first and the two workers finish close together
LONGEST_FIRST = ("test_demos.py", "test_box.py", "test_free_surface.py", "test_cross_section.py",
                 "test_fluctuation_dissipation.py", "test_stability_2d.py", "test_fluctuations.py")


def pytest_collection_modifyitems(config, items):
    """The files of :data:`LONGEST_FIRST` first, in that order; the rest keep theirs (the sort
    is stable, and the same on every rank and worker)."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(LONGEST_FIRST)))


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
