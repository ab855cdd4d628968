"""What every model is and shares.

:class:`Model` is the one interface of the column, the cross-section and the box: the union of
what the stepper (:class:`feseg.stepping.stepper.SteppedModel`), the recorder
(:class:`feseg.stepping.recorder.RecordedModel`), :func:`feseg.run.simulate` and the hand-off
use, each consumer stating its own part where it lives. :class:`ModelBase` implements what is
common (error norm, bounds, layer height, the Newton solve with its fresh-Jacobian retry,
gathers) and the defaults of what a model may lack (no lagged coefficients, no overturning, no
pictures, no fluctuations); :func:`grade_towards_surface` grades every model's mesh."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any, Protocol

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
from dolfinx import fem, mesh

from feseg.fem.newton import JacobianOnContraction, StopOnTimeTolerance
from feseg.params import Config
from feseg.physics.closures import illposed_indicator
from feseg.stepping.recorder import RecordedModel
from feseg.stepping.stepper import SteppedModel


class Model(SteppedModel, RecordedModel, Protocol):
    """Every model: what the stepper and the recorder need, and what the run and the hand-off
    use besides (the spaces, the initial state, the grains' noise, the width average)."""

    cfg: Config
    comm: MPI.Comm
    N: int
    W: fem.FunctionSpace
    fluctuations: Any  # :class:`feseg.physics.fluctuations.Fluctuations`, or None

    def set_initial_state(self, cfg: Config, profile: Any = None) -> float: ...
    def nodal_width_average(self, state: np.ndarray | None = None) -> dict | None: ...


class ModelBase:
    """What every model shares (the module docstring), on top of ``comm``, ``cfg``, ``N``,
    ``idx_u``, ``idx_f``, ``I_window`` and a ``mean_packing_fraction(state)``."""

    #: does the model resolve the light-near-base overturn (no stratification warning)?
    captures_overturning = False

    #: ParaView's (X, Y, Z) in the XDMF frames (:class:`feseg.stepping.recorder.RecordedModel`);
    #: None: the mesh's own coordinates and the velocity as it is
    paraview_frame = None

    #: the grains' stochastic species flux (:mod:`feseg.physics.fluctuations`); None: deterministic
    fluctuations = None

    #: retry a failed lagged-Jacobian solve with fresh Jacobians (see :meth:`solve`)
    retry_with_fresh_jacobian = True

    #: how many solves were retried so far
    fresh_jacobian_retries = 0

    #: the Jacobian's rebuild rule (:meth:`install_newton_rules`); None: the lag options
    jacobian_policy = None

    #: stop Newton at the time step's tolerance (:class:`feseg.fem.newton.StopOnTimeTolerance`)?
    #: An experiment, not a config key: it halves the time of a 24 x 20 section, but on the
    #: demo's mesh it did not pay, and on Q3 16 x 14 it moved y_com(1000) by 0.11 d
    #: (docs/work-precision-2d.md section 6). ``benchmarks.solver_levers --newton-stop step``
    stop_at_time_tolerance = False

    #: the installed :class:`feseg.fem.newton.StopOnTimeTolerance` (None: the residual test)
    newton_stop = None

    @contextlib.contextmanager
    def state_at(self, state: np.ndarray, h: float) -> Iterator[None]:
        """The evaluation state ``w_tmp`` = ``state`` on the grid at height h, for the outputs
        evaluated within (scalars, profiles, frames); the grid's own height after."""
        h_save = self.h
        self.set_height(h)
        self.w_tmp.x.array[:] = state
        try:
            yield
        finally:
            self.set_height(h_save)

    @contextlib.contextmanager
    def true_geometry(self) -> Iterator[None]:
        """The mesh on the layer's true geometry while the frames are written (a free surface
        moves its nodes to y = Y + (Y / h) eta); the mesh as it is for the others."""
        yield

    def begin_attempt(self, hist: Any) -> None:
        """Before each step attempt: coefficients lagged on the accepted history; none."""

    def snapshot(self, state: np.ndarray | None = None) -> dict[str, np.ndarray] | None:
        """The 2D snapshot pictures' data (rank 0); a model without them: None."""
        return None

    def nodal_width_average(self, state: np.ndarray | None = None) -> dict | None:
        """The width average of the state at its node levels (the hand-off's column state)."""
        raise NotImplementedError(f"{type(self).__name__} has no width to average over")

    def illposed_indicator(self, I: object) -> object:
        """:func:`illposed_indicator` of this model's law."""
        return illposed_indicator(I, self.I_window, self.cfg["rheology.regularisation"])

    def gather_owned(self, values: np.ndarray) -> list[np.ndarray] | None:
        """[copy of ``values`` of each rank] on rank 0, None elsewhere (collective); on one
        rank no MPI call (a pickled ``comm.gather`` costs ~50 us even there)."""
        if self.comm.size == 1:
            return [values.copy()]
        return self.comm.gather(values.copy(), root=0)

    def implied_height(self, state: np.ndarray) -> float:
        """h = h_min phi_max / mean(phi) of ``state`` on the current grid (collective)."""
        phi = self.mean_packing_fraction(state)
        return self.cfg["chute.h_min"] * self.cfg["rheology.phi_max"] / phi

    def is_finite(self, state: np.ndarray) -> bool:
        """Every dof finite on every rank (collective)."""
        return self.comm.allreduce(bool(np.all(np.isfinite(state))), op=MPI.LAND)

    def bounds(self, state: np.ndarray) -> tuple[float, float] | None:
        """(min, max) over all ranks of every f_i (f_N = 1 - sum included); None for N = 1."""
        if self.N == 1:
            return None
        fu = state[self.idx_f].reshape(-1, self.N - 1)
        last = 1.0 - fu.sum(axis=1)
        lo = min(fu.min(initial=np.inf), last.min(initial=np.inf))
        hi = max(fu.max(initial=-np.inf), last.max(initial=-np.inf))
        if self.comm.size > 1:  # (a pickled allreduce costs ~50 us even on one rank)
            lo = self.comm.allreduce(lo, op=MPI.MIN)
            hi = self.comm.allreduce(hi, op=MPI.MAX)
        return float(lo), float(hi)

    def error_norm(self, e: np.ndarray, new: np.ndarray) -> float:
        """max(|e_v|_inf / (v_rtol max(|v|_inf, 1e-2)), |e_f|_inf / f_atol) over all ranks."""
        nu = self.cfg.sections["numerics"]
        ev = np.abs(e[self.idx_u]).max(initial=0.0)
        vmax = np.abs(new[self.idx_u]).max(initial=0.0)
        ef = np.abs(e[self.idx_f]).max(initial=0.0) if self.idx_f is not None else 0.0
        loc, glob = np.array([ev, vmax, ef], dtype=float), np.empty(3)
        self.comm.Allreduce(loc, glob, op=MPI.MAX)
        ev, vmax, ef = glob
        return float(max(ev / (nu["v_rtol"] * max(vmax, 1e-2)), ef / nu["f_atol"]))

    def install_newton_rules(self) -> None:
        """This model's Newton rules on its SNES (docs/work-precision-2d.md section 6):

        * ``numerics.jacobian_contraction`` > 0: :attr:`jacobian_policy`, a
          :class:`feseg.fem.newton.JacobianOnContraction` (else None: the lag options rule);
        * :attr:`stop_at_time_tolerance` (a class attribute, an experiment): :attr:`newton_stop`,
          the convergence test :class:`feseg.fem.newton.StopOnTimeTolerance` in the norm
          :meth:`iterate_error`."""
        nu = self.cfg.sections["numerics"]
        self.jacobian_policy = None
        if nu["jacobian_contraction"] > 0:
            self.jacobian_policy = JacobianOnContraction(nu["jacobian_contraction"])
            self.jacobian_policy.install(self.snes)
        self.newton_stop = None
        if self.stop_at_time_tolerance:
            self.newton_stop = StopOnTimeTolerance(self.iterate_error, lambda: self.w.x.array,
                                                   nu)
            self.newton_stop.install(self.snes)

    def iterate_error(self, d: np.ndarray, new: np.ndarray) -> float:
        """A Newton step ``d`` at the iterate ``new`` in the stepper's scaled error norm
        (:meth:`error_norm`; 1 = the time step's tolerance)."""
        return ModelBase.error_norm(self, d, new)

    def solve(self, reuse_jacobian: bool = False) -> tuple[int, int, int]:
        """One Newton solve from the current ``w``; (reason, Newton its, linear its).

        A Newton that keeps its Jacobian (``numerics.jacobian_lag`` > 1, or a
        ``numerics.jacobian_contraction``) retries a failed solve once from the same start
        with a fresh Jacobian at every iteration: the stale factorisation a chord method keeps
        (across steps, with ``jacobian_lag_persists``) can fail where Newton converges, and it
        would fail again at every smaller dt (seen in the ternary cross-section at t = 339,
        docs/model-2d.md). The iteration counts include both solves.

        ``reuse_jacobian`` (a re-solve at the next iterate of the layer height, a relative
        change below 1e-5): with a Jacobian of every iteration (lag 1) the solve iterates on
        the last factorisation instead (a chord step; it converges to the same tolerances in
        one or two iterations, :meth:`_newton_on_last_jacobian`), retried with fresh
        Jacobians if it fails. A kept Jacobian is reused by its own rule already."""
        lag, policy = self.cfg["numerics.jacobian_lag"], self.jacobian_policy
        chord = reuse_jacobian and lag == 1 and policy is None
        retry = ((lag > 1 or policy is not None) and self.retry_with_fresh_jacobian) or chord
        x0 = self.w.x.array.copy() if retry else None
        if self.newton_stop is not None:  # a height re-solve: to the residual tolerances
            self.newton_stop.enabled = not reuse_jacobian
        reason, its, lits = self._newton_on_last_jacobian() if chord else self._newton()
        if reason < 0 and x0 is not None:
            self.w.x.array[:] = x0
            r2, i2, l2 = self._newton() if chord else self._newton_with_fresh_jacobians(lag)
            self.fresh_jacobian_retries += 1
            reason, its, lits = r2, its + i2, lits + l2
        return reason, its, lits

    def _newton(self) -> tuple[int, int, int]:
        """One SNES solve from ``w``: (reason, Newton its, linear its)."""
        self.problem.solve()
        s = self.snes
        return s.getConvergedReason(), s.getIterationNumber(), s.getLinearSolveIterations()

    def _newton_on_last_jacobian(self) -> tuple[int, int, int]:
        """:meth:`_newton` on the matrix and factorisation as they are: the Jacobian callback
        leaves the matrix untouched for it (an unchanged matrix state is not refactorised by
        the PC), then the callback is restored. PETSc's ``snes_lag_jacobian`` -1 cannot be
        set from options (nor through petsc4py)."""
        s = self.snes
        A, P, (jac, args, kargs) = s.getJacobian()
        s.setJacobian(_keep_matrix, A, P)
        try:
            return self._newton()
        finally:
            s.setJacobian(jac, A, P, args=args, kargs=kargs)

    def _newton_with_fresh_jacobians(self, lag: int) -> tuple[int, int, int]:
        """:meth:`_newton` with a fresh Jacobian at every iteration: ``snes_lag_jacobian`` 1
        for it (then ``lag`` again), or the contraction policy forced."""
        if self.jacobian_policy is not None:
            self.jacobian_policy.force = True
            try:
                return self._newton()
            finally:
                self.jacobian_policy.force = False
        s = self.snes
        opts, key = PETSc.Options(), f"{s.getOptionsPrefix() or ''}snes_lag_jacobian"
        opts[key] = 1
        s.setFromOptions()
        try:
            return self._newton()
        finally:
            opts[key] = lag
            s.setFromOptions()

    def species_values(self, arr: np.ndarray) -> np.ndarray:
        """Nodal values of all N species, shape (n_nodes, N), from a state array."""
        if self.N == 1:
            return np.ones((1, 1))
        fu = arr[self.idx_f].reshape(-1, self.N - 1)
        return np.column_stack([fu, 1.0 - fu.sum(axis=1)])


def _keep_matrix(_snes: PETSc.SNES, _x: PETSc.Vec, _A: PETSc.Mat, _P: PETSc.Mat) -> None:
    """A SNES Jacobian callback that keeps the last Jacobian (and so its factorisation)."""


def core_integrands(cl: Any, y: Any, illposed: Any, names: list[str]) -> dict[str, Any]:
    """The integrands of the diagnostics every model reports (:func:`core_scalars`), in order:
    the measure, u_x, phi, the ill-posedness indicator, and for each species phi f_i,
    y phi f_i and f_i (``cl``: the :class:`feseg.physics.closures.Closures` of the evaluation
    state, ``y`` its height coordinate)."""
    out = {"area": 1.0, "ux": cl.u[0], "phi": cl.phi, "illposed": illposed}
    for name, fi in zip(names, cl.f, strict=True):
        out[f"m0_{name}"] = cl.phi * fi
        out[f"m1_{name}"] = y * cl.phi * fi
        out[f"f_{name}"] = fi
    return out


def core_scalars(v: dict[str, float], h: float, names: list[str]) -> dict[str, float]:
    """The diagnostics every model reports, from the integrals ``v`` of
    :func:`core_integrands` (summed over the ranks) at the layer height h:

        v_avg = int u_x / |A|,  phi_avg = int phi / |A|,  illposed_fraction,
        ycom_i = int y phi f_i / int phi f_i,  mean_f_i = int f_i / |A|."""
    area = v["area"]
    out = {"h": h, "v_avg": v["ux"] / area, "phi_avg": v["phi"] / area,
           "illposed_fraction": v["illposed"] / area}
    for name in names:
        m0, m1 = v[f"m0_{name}"], v[f"m1_{name}"]
        out[f"ycom_{name}"] = m1 / m0 if m0 > 0 else float("nan")
        out[f"mean_f_{name}"] = v[f"f_{name}"] / area
    return out


def core_columns(names: list[str]) -> list[str]:
    """The diagnostics.csv columns of :func:`core_scalars` and v_surface, in the file's order."""
    return (["h", "v_avg", "v_surface", "phi_avg", "illposed_fraction"]
            + [f"ycom_{n}" for n in names] + [f"mean_f_{n}" for n in names])


def grade_towards_surface(msh: mesh.Mesh, axis: int, h: float, grading: float) -> None:
    """Move the nodes of a mesh on 0 <= x[axis] <= h by y = h [(1 - g) xi + g (1 - (1 - xi)^2)],
    xi = x[axis] / h (nothing for g = 0): the grading of every model's mesh."""
    if grading > 0:
        xi = msh.geometry.x[:, axis] / h
        msh.geometry.x[:, axis] = h * ((1 - grading) * xi + grading * (1 - (1 - xi) ** 2))
