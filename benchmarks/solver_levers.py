"""Issue 22's solver levers, one run each: the section demo's case (binary light-near-base,
``demos/configs/section_binary_r2_25deg_light_near_base.toml``) with one setting changed, and
its cost and observables on one line (steps, rejections, Newton iterations, the y_com crossing
and y_com at the end). PETSc's own breakdown comes from ``PETSC_OPTIONS=-log_view``; MUMPS
options go the same way, under the model's prefix ``feseg_chute_``:

    .venv/bin/python -m benchmarks.solver_levers --cells 24 --cells-z 20 --t-end 600
    .venv/bin/python -m benchmarks.solver_levers --cells 24 --cells-z 20 --t-end 600 --lag 20
    .venv/bin/python -m benchmarks.solver_levers --cells 24 --cells-z 20 --t-end 600 \
        --contraction 0.3
    .venv/bin/python -m benchmarks.solver_levers --cells 24 --cells-z 20 --t-end 20 \\
        --jacobian-quadrature 4
    PETSC_OPTIONS="-feseg_chute_mat_mumps_icntl_35 1 -feseg_chute_mat_mumps_cntl_7 1e-8 \\
        -log_view" .venv/bin/python -m benchmarks.solver_levers --t-end 40

``--newton-krylov L`` is Newton-Krylov on a kept factorisation (issue 22's "Newton-Krylov on the
stale factorisation"): the Jacobian's action by finite differences of the residual
(``snes_mf_operator``), GMRES to ``--ksp-rtol`` preconditioned by the LU of a kept Jacobian, which
is rebuilt when the last GMRES solve needed more than L iterations (:class:`RebuildOnKrylov`):

    .venv/bin/python -m benchmarks.solver_levers --t-end 200 --newton-krylov 8 --ksp-rtol 1e-4

``--jacobian-quadrature q`` assembles the Jacobian from the residual integrated at quadrature
degree q (the residual itself keeps its degree), a lever that is not a config key: the
measurements are in docs/work-precision-2d.md, "Issue 22: the levers measured".
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import ufl

from benchmarks.onset_fluctuations import CONFIGS
from feseg.fem.linear_solvers import attach_splits
from feseg.fem.newton import newton_options
from feseg.fem.periodic import PeriodicMap, PeriodicNonlinearProblem
from feseg.io.timeseries import crossing
from feseg.models.section import CrossSectionModel
from feseg.params import load_config
from feseg.run import simulate


def lower_quadrature(F: ufl.Form, degree: int) -> ufl.Form:
    """F with its cell integrals at quadrature ``degree`` (facet integrals unchanged)."""
    out = []
    for itg in F.integrals():
        md = dict(itg.metadata())
        if itg.integral_type() == "cell":
            md["quadrature_degree"] = degree
        out.append(itg.reconstruct(metadata=md))
    return ufl.Form(out)


def model_with_jacobian_quadrature(degree: int) -> type[CrossSectionModel]:
    """The section whose Newton Jacobian is d/dw of the residual at quadrature ``degree``."""

    class Lowered(CrossSectionModel):
        """:class:`CrossSectionModel` with the Jacobian of :func:`lower_quadrature`."""

        def _build_solver(self, nu: dict) -> None:
            """As the section's, with J = derivative of the lowered residual."""
            self.pm = PeriodicMap(self.W, self.periodic_directions())
            q = ufl.TestFunctions(self.W)[1]
            self.problem = PeriodicNonlinearProblem(
                self.F, self.w, self.bcs, self.pm, petsc_options_prefix=self.prefix,
                petsc_options=newton_options(nu, self.comm, saddle_point=True),
                multiplier=q * self.ds_top,
                J=ufl.derivative(lower_quadrature(self.F, degree), self.w))
            self.snes = self.problem.solver
            self.install_newton_rules()
            attach_splits(self.snes, self.W, self.pm, multiplier=True)

    return Lowered


class RebuildOnKrylov:
    """Rebuild the kept preconditioner Jacobian (and its LU) when the last GMRES solve took
    more than ``lmax`` iterations, or when forced (a retry of a failed solve, as
    :class:`feseg.fem.newton.JacobianOnContraction`); it is kept across time steps otherwise."""

    def __init__(self, lmax: int):
        self.lmax, self.force, self.builds, self.why = lmax, False, 0, Counter()
        self._built = False

    def __call__(self, snes: PETSc.SNES) -> bool:
        """Rebuild at this iteration of ``snes``?"""
        why = "forced" if self.force else None if self._built else "first"
        if why is None and snes.getKSP().getIterationNumber() > self.lmax:
            why = "krylov"
        if why is not None:
            self.builds += 1
            self.why[why] += 1
            self._built = True
        return why is not None


def model_with_newton_krylov(lmax: int, ksp_rtol: float) -> type[CrossSectionModel]:
    """The section solved by Newton-Krylov: J v by differences (``snes_mf_operator``), GMRES
    (restart 30, at most lmax + 4 iterations, a failed linear solve not fatal) preconditioned
    by the LU of the Jacobian :class:`RebuildOnKrylov` keeps."""

    class NewtonKrylov(CrossSectionModel):
        """:class:`CrossSectionModel` with a matrix-free Newton operator."""

        def install_newton_rules(self) -> None:
            """The options above on this model's SNES, and the rebuild rule."""
            super().install_newton_rules()
            s, p, o = self.snes, self.prefix, PETSc.Options()
            for k, v in {"snes_lag_jacobian": 1, "snes_lag_jacobian_persists": False,
                         "snes_mf_operator": True, "ksp_type": "gmres", "ksp_rtol": ksp_rtol,
                         "ksp_gmres_restart": 30, "ksp_max_it": lmax + 4,
                         "snes_max_linear_solve_fail": 10000}.items():
                o[p + k] = v
            s.setFromOptions()
            pol = self.jacobian_policy = RebuildOnKrylov(lmax)
            A, P, (jac, args, kargs) = s.getJacobian()

            def jacobian(sn: PETSc.SNES, x: PETSc.Vec, J: PETSc.Mat, Pm: PETSc.Mat) -> None:
                if pol(sn):
                    jac(sn, x, J, Pm, *args, **kargs)
                J.assemble()  # the finite-difference operator's new base point

            s.setJacobian(jacobian, A, P)

    return NewtonKrylov


def main() -> None:
    """One run, one line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=0, help="0: the config's (48)")
    ap.add_argument("--cells-z", type=int, default=0, help="0: the config's (40)")
    ap.add_argument("--t-end", type=float, default=1000.0)
    ap.add_argument("--lag", type=int, default=0, help="numerics.jacobian_lag (0: the config's)")
    ap.add_argument("--jacobian-quadrature", type=int, default=0,
                    help="the Jacobian's quadrature degree (0: the residual's)")
    ap.add_argument("--contraction", type=float, default=0.0,
                    help="numerics.jacobian_contraction (0: the config's lag)")
    ap.add_argument("--newton-krylov", type=int, default=0, metavar="L",
                    help="Newton-Krylov on a kept LU, rebuilt after L GMRES iterations")
    ap.add_argument("--ksp-rtol", type=float, default=1e-4, help="its GMRES tolerance")
    ap.add_argument("--newton-stop", choices=("residual", "step"), default="residual",
                    help="step: StopOnTimeTolerance (ModelBase.stop_at_time_tolerance)")
    a = ap.parse_args()
    over = {"output.progress_every_s": 0.0, "output.xdmf_every": 1e9,
            "output.checkpoint_every": 1e9, "output.profile_times": [],
            "numerics.t_end": a.t_end}
    for key, v in (("numerics.cells", a.cells), ("numerics.cells_z", a.cells_z),
                   ("numerics.jacobian_lag", a.lag),
                   ("numerics.jacobian_contraction", a.contraction)):
        if v:
            over[key] = v
    cfg = load_config(CONFIGS["binary"], over)
    cls = (model_with_jacobian_quadrature(a.jacobian_quadrature) if a.jacobian_quadrature
           else CrossSectionModel)
    if a.newton_krylov:
        cls = model_with_newton_krylov(a.newton_krylov, a.ksp_rtol)
    if a.newton_stop == "step":
        cls = type(f"{cls.__name__}StoppedAtTimeTolerance", (cls,),
                   {"stop_at_time_tolerance": True})
    tic = time.perf_counter()
    res = simulate(cfg, None, comm=MPI.COMM_WORLD, progress=False, model_class=cls)
    if MPI.COMM_WORLD.rank == 0:
        s, rows = res.stats, res.rows
        t = np.array([r["t"] for r in rows])
        yl, yh = (np.array([r[f"ycom_{n}"] for r in rows]) for n in ("light", "heavy"))
        print(f"wall {time.perf_counter() - tic:.1f} s (solve {s.solve_s:.1f}), steps {s.steps} "
              f"({s.rejected} rejected), Newton {s.newton_its}, t_cross "
              f"{crossing(t, yl, yh):.3f}, linear {s.linear_its}, "
              f"y_com at {t[-1]:g}: {yl[-1]:.4f} / {yh[-1]:.4f}, "
              f"Jacobians {_jacobians(res.model)}, inventory drift "
              f"{np.ptp([r['mean_f_light'] for r in rows]):.2e}")


def _jacobians(model: CrossSectionModel) -> str:
    """The Jacobian builds of the contraction rule (PETSc's -log_view counts the lag's)."""
    pol = model.jacobian_policy
    return "see -log_view" if pol is None else f"{pol.builds} {dict(pol.why)}"


if __name__ == "__main__":
    main()
