"""The Newton solve every model uses: PETSc SNES options, the names of its converged reasons,
and two optional rules of the stiff-ODE codes (docs/work-precision-2d.md section 6): a Jacobian
rebuilt on a slow contraction (:class:`JacobianOnContraction`) and a stop at the time step's
tolerance (:class:`StopOnTimeTolerance`)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np

from feseg.fem.linear_solvers import ksp_options


def newton_options(nu: dict, comm: MPI.Comm, saddle_point: bool) -> dict:
    """PETSc options of every model's Newton solve: newtonls with a backtracking line search,
    the ``numerics.snes_*`` tolerances, at least one iteration, and the linear solver of
    ``numerics.linear_solver`` (:func:`feseg.fem.linear_solvers.ksp_options`; ``saddle_point``: the
    cross-section's velocity-pressure system); with ``numerics.jacobian_lag`` = k > 1 the
    Jacobian (and its factorisation) is rebuilt only every k Newton iterations
    (``snes_lag_jacobian``), and with ``numerics.jacobian_lag_persists`` also across solves,
    i.e. time steps (a chord method on a stale factorisation). With
    ``numerics.jacobian_contraction`` > 0 the SNES asks for a Jacobian at every iteration and
    :class:`JacobianOnContraction` decides (the lag options do not apply)."""
    opts = {"snes_type": "newtonls", "snes_linesearch_type": "bt",
            "snes_atol": nu["snes_atol"], "snes_rtol": nu["snes_rtol"], "snes_stol": 1e-12,
            "snes_max_it": nu["snes_max_it"], "snes_force_iteration": True,
            "snes_divergence_tolerance": -1,
            **ksp_options(nu["linear_solver"], comm, saddle_point)}
    # the lag options are always set (to PETSc's defaults when off): options live in one
    # process-wide database, and a prefix's lag left there by an earlier model with a lag would
    # otherwise carry over to a later one without
    opts["snes_lag_jacobian"] = 1
    opts["snes_lag_jacobian_persists"] = False
    if nu["jacobian_contraction"] > 0:
        return opts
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


class JacobianOnContraction:
    """Rebuild the Newton Jacobian (and so its factorisation) when the chord iteration on the
    kept one stops contracting, not on a count: a modified Newton method, as stiff ODE codes
    run theirs (CVODE rebuilds on a slow convergence rate).

    At Newton iteration k of a solve, with r_k = ||F(x_k)||, the Jacobian is rebuilt if none
    was built yet, if :attr:`force` is set (a retry), or if k >= 1 and r_k > rho r_{k-1} (the
    last step on the kept Jacobian contracted by less than rho). Otherwise the matrix is left
    as it is, and the preconditioner's factorisation is reused (PETSc re-factorises only a
    changed matrix), across time steps too. A new BDF weight alpha_0 (a new dt) is not a reason
    by itself: rebuilding on every change of alpha_0 cost 1.21x the time on the demo's case
    (docs/work-precision-2d.md section 6). Called from the SNES Jacobian callback
    (:meth:`install`); the state lives here, across solves, until :meth:`reset`."""

    def __init__(self, rho: float):
        self.rho = float(rho)
        self.force = False
        self.builds = 0
        self.why: Counter[str] = Counter()  # builds by reason
        self.reset()

    def reset(self) -> None:
        """Forget the kept Jacobian: the next call rebuilds (a new run, a re-targeted model)."""
        self._built = False
        self._r_prev = 0.0

    def __call__(self, snes: PETSc.SNES) -> bool:
        """Rebuild at this iteration of ``snes``? (The norm is the SNES's global one.)"""
        k, r = snes.getIterationNumber(), snes.getFunctionNorm()
        why = "forced" if self.force else None if self._built else "first"
        if why is None and k >= 1 and r > self.rho * self._r_prev:
            why = "contraction"
        self._r_prev = r
        if why is not None:
            self.builds += 1
            self.why[why] += 1
            self._built = True
        return why is not None

    def install(self, snes: PETSc.SNES) -> None:
        """Wrap the Jacobian callback of ``snes``: it assembles only when :meth:`__call__`
        says so."""
        A, P, (jac, args, kargs) = snes.getJacobian()

        def jacobian(s: PETSc.SNES, x: PETSc.Vec, J: PETSc.Mat, Pm: PETSc.Mat) -> None:
            if self(s):
                jac(s, x, J, Pm, *args, **kargs)

        snes.setJacobian(jacobian, A, P)


class StopOnTimeTolerance:
    """Newton's convergence test of a time step: stop when the iterate is as accurate as the
    step needs, not when the residual has fallen by ``snes_rtol`` (the test CVODE uses).

    With d_k = x_k - x_{k-1} measured in the stepper's scaled error norm ``norm(d, x)``
    (1 = the time step's tolerance) and the convergence rate c_k = max(0.3 c_{k-1},
    |d_k| / |d_{k-1}|), iteration k >= 2 (a rate measured, not assumed) has converged when

        |d_k| min(1, c_k) <= ``coef``          (the remaining error, at most coef of the step's)

    or when the residual test of ``snes_atol`` / ``snes_rtol`` is met first; at least one
    iteration is made; a non-finite residual, or ``snes_max_it`` iterations, diverge. The
    iterate is read from ``state()`` (the array the residual was last assembled at)."""

    def __init__(self, norm: Callable[[np.ndarray, np.ndarray], float],
                 state: Callable[[], np.ndarray], nu: dict, coef: float = 0.1):
        self.norm, self.state, self.coef = norm, state, float(coef)
        self.atol, self.rtol, self.max_it = nu["snes_atol"], nu["snes_rtol"], nu["snes_max_it"]
        #: False: the residual test alone (the layer height's re-solves, which must meet its
        #: h_rtol, far below the step's tolerance)
        self.enabled = True

    def __call__(self, snes: PETSc.SNES, it: int, norms: tuple[float, float, float]) -> int:
        """The SNES converged reason after iteration ``it`` (0: go on)."""
        R = PETSc.SNES.ConvergedReason
        fnorm = norms[2]
        x = self.state()
        if not np.isfinite(fnorm):
            return R.DIVERGED_FUNCTION_NANORINF
        if it == 0:
            self.f0, self.prev, self.d_prev, self.rate = fnorm, x.copy(), 0.0, 1.0
            return R.ITERATING
        d = self.norm(x - self.prev, x)
        self.prev[:] = x
        if self.d_prev > 0.0:
            self.rate = max(0.3 * self.rate, d / self.d_prev)
        self.d_prev = d
        if fnorm <= self.atol:
            return R.CONVERGED_FNORM_ABS
        if fnorm <= self.rtol * self.f0:
            return R.CONVERGED_FNORM_RELATIVE
        if self.enabled and it >= 2 and d * min(1.0, self.rate) <= self.coef:
            return R.CONVERGED_SNORM_RELATIVE
        if it >= self.max_it:
            return R.DIVERGED_MAX_IT
        return R.ITERATING

    def install(self, snes: PETSc.SNES) -> None:
        """Make this the convergence test of ``snes``."""
        snes.setConvergenceTest(self)
