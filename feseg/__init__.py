"""feseg: finite-element models of density segregation in flowing granular mixtures.

The binary wheel ``dolfinx-solver-real`` ships its own MPI; ``dolfinx_solver`` must be
imported before ``dolfinx`` or ``petsc4py`` so that ``libmpi.so.12`` is found.

Importing feseg imports DOLFINx (NumPy, UFL, FFCx, PETSc): ~60 000 Python objects (modules,
classes, functions) that live as long as the process. The cyclic garbage collector is paused
while they are made (its collections during these imports are wasted work). The command line
(:func:`feseg.cli.entry`) then freezes them (:func:`gc.freeze`), so that no later collection walks
them again: together ~0.1 s of the ~2 s of `feseg run` (benchmarks/results/whole_process_1d.md).
A library import does not freeze: in a notebook that would also freeze the user's objects.
"""

import gc

_gc_enabled = gc.isenabled()
gc.disable()
try:
    import dolfinx_solver  # noqa: F401  (must come first: loads the bundled MPI/PETSc)

    import dolfinx

    # SLEPc is initialised by its first import and finalised at exit on the ranks that
    # imported it. Imported on rank 0 alone (feseg stability, a demo whose runs are all reused:
    # rank 0 alone does the eigenproblems, on COMM_SELF), its finalisation waited in a
    # collective MPI_Comm_dup on COMM_WORLD that the other ranks, already in MPI_Finalize,
    # never joined: the exit hang. Imported here on every rank (22 ms), all finalise alike.
    import slepc4py.SLEPc  # noqa: F401
finally:
    if _gc_enabled:
        gc.enable()
    del _gc_enabled

__version__ = "0.1.0"

if not dolfinx.__version__.startswith("0.11"):
    raise ImportError(
        f"feseg needs DOLFINx 0.11 (PyPI wheel dolfinx-solver-real), found {dolfinx.__version__}"
    )
