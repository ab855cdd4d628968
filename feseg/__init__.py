"""feseg: finite-element models of density segregation in flowing granular mixtures.

The binary wheel ``dolfinx-solver-real`` ships its own MPI; ``dolfinx_solver`` must be
imported before ``dolfinx`` or ``petsc4py`` so that ``libmpi.so.12`` is found.
"""

import dolfinx_solver  # noqa: F401  (must come first: loads the bundled MPI/PETSc)

import dolfinx

__version__ = "0.1.0"

if not dolfinx.__version__.startswith("0.11"):
    raise ImportError(
        f"feseg needs DOLFINx 0.11 (PyPI wheel dolfinx-solver-real), found {dolfinx.__version__}"
    )
