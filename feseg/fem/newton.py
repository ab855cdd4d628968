"""The Newton solve every model uses: PETSc SNES options and the names of its converged
reasons."""

from __future__ import annotations

from mpi4py import MPI
from petsc4py import PETSc

from feseg.fem.linear_solvers import ksp_options


def newton_options(nu: dict, comm: MPI.Comm, saddle_point: bool) -> dict:
    """PETSc options of every model's Newton solve: newtonls with a backtracking line search,
    the ``numerics.snes_*`` tolerances, at least one iteration, and the linear solver of
    ``numerics.linear_solver`` (:func:`feseg.fem.linear_solvers.ksp_options`; ``saddle_point``: the
    cross-section's velocity-pressure system); with ``numerics.jacobian_lag`` = k > 1 the
    Jacobian (and its factorisation) is rebuilt only every k Newton iterations
    (``snes_lag_jacobian``), and with ``numerics.jacobian_lag_persists`` also across solves,
    i.e. time steps (a chord method on a stale factorisation)."""
    opts = {"snes_type": "newtonls", "snes_linesearch_type": "bt",
            "snes_atol": nu["snes_atol"], "snes_rtol": nu["snes_rtol"], "snes_stol": 1e-12,
            "snes_max_it": nu["snes_max_it"], "snes_force_iteration": True,
            "snes_divergence_tolerance": -1,
            **ksp_options(nu["linear_solver"], comm, saddle_point)}
    if nu["jacobian_lag"] > 1:
        opts["snes_lag_jacobian"] = nu["jacobian_lag"]
    if nu["jacobian_lag_persists"]:
        opts["snes_lag_jacobian_persists"] = True
    return opts


SNES_REASONS = {
    getattr(PETSc.SNES.ConvergedReason, n): n
    for n in dir(PETSc.SNES.ConvergedReason)
    if not n.startswith("_") and isinstance(getattr(PETSc.SNES.ConvergedReason, n), int)
}


def reason_name(reason: int) -> str:
    """PETSc's name for a SNES converged reason."""
    return SNES_REASONS.get(reason, str(reason))
