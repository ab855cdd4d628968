"""Conservative interface sharpening of the species transport: the conservative diffuse-interface
model (Olsson & Kreiss 2005 in conservative form; Chiu & Lin 2011; Mirjalili, Ivey & Mani 2020)
for a composition that is advected without diffusion and carries a sharp interface (the van
Keken et al. 1997 benchmark).

Each unknown species f_i gets the extra flux

    J_s = -Gamma (eps grad f - f (1 - f) n),    n = grad f / sqrt(|grad f|^2 + delta^2),

a diffusion eps Gamma grad f and a compressive counter-flux along the interface normal n. The
two balance on the profile f = 1 / (1 + exp(-d / eps)) (d the distance to the interface), which
is the sigmoid of ``mixture.interface_width``: eps = ``mixture.interface_width``, so the initial
interface is already the equilibrium one. The flux is a divergence, so the inventory of each
species is kept exactly; it moves material only across the interface, where f (1 - f) is not
small, and holds the interface at its width instead of letting the advection steepen it below
the mesh (the source of the unlimited transport's overshoots). The model's velocity scale is
Gamma = ``numerics.sharpening_speed`` x max |a| with a = u_plane + v_i e_n the species velocity
of the last accepted state (lagged, so it is a known coefficient in each Newton solve and the
forms are compiled once); the bounded regime of Mirjalili et al. needs Gamma >= max |u| and
eps >= the node spacing. delta = DELTA_REL / (4 eps), a fraction DELTA_REL (1e-3) of the gradient
at the interface's centre.

The sharpening is a numerical model: it makes a diffuse interface of fixed width out of a
sharp one. It is not a part of the granular model (whose diffusion D = b gdot d^2 is physical),
and it is meant for diffusion-free compositions.
"""

from __future__ import annotations

from typing import Any

from mpi4py import MPI
from petsc4py import PETSc

import basix
import numpy as np
import ufl
from dolfinx import fem

#: delta of the normal n = grad f / sqrt(|grad f|^2 + delta^2), relative to the gradient
#: 1 / (4 eps) at the centre of the equilibrium interface. It is an O(delta) error in the
#: equilibrium (|b(eps)| / |b(2 eps)| of tests/test_interface_sharpening.py stops falling at
#: 0.014, 0.026, 0.061 for 0.01, 0.02, 0.05 on 64 cells) and a stiffness of Newton's (the
#: derivative of n grows as 1 / delta where grad f is small): van Keken 1b on 32^2 to t = 30
#: took 638 Newton iterations and 12 rejected steps (9 of them DIVERGED_LINE_SEARCH) at 1e-3,
#: 157 and 2 at 0.05 (benchmarks/results/van_keken.md)
DELTA_REL = 1e-3


class InterfaceSharpening:
    """The sharpening flux of a model's species with its lagged speed Gamma (a Constant).

    Args:
        model: a model with ``msh``, ``W`` (species in sub-space 2), ``N``, ``k``, ``cfg``,
            ``physics.e_n`` and ``closures_of(u, p, fu)``.
    """

    def __init__(self, model: Any):
        self.model, self.comm = model, model.msh.comm
        self.eps = float(model.cfg["mixture.interface_width"])
        self.factor = float(model.cfg["numerics.sharpening_speed"])
        self.gamma = fem.Constant(model.msh, PETSc.ScalarType(0.0))
        self.w_n = fem.Function(model.W)
        n_cells = model.msh.topology.index_map(model.msh.topology.dim)
        self.cells = np.arange(n_cells.size_local, dtype=np.int32)
        parts = ufl.split(self.w_n)
        fu = [parts[2][i] for i in range(model.N - 1)]
        cl = model.closures_of(parts[0], parts[1], fu)
        pts, _ = basix.make_quadrature(model.msh.basix_cell(), 2 * model.k)
        self._speed = fem.Expression(ufl.as_vector([ufl.sqrt(ufl.dot(a, a))
                                                    for a in cl.species_velocity]), pts)

    def update(self, x_n: np.ndarray) -> None:
        """Gamma = factor max |a| over the quadrature points of the accepted state x_n.
        Collective."""
        self.w_n.x.array[:] = x_n
        local = float(self._speed.eval(self.model.msh, self.cells).max(initial=0.0))
        self.gamma.value = self.factor * self.comm.allreduce(local, op=MPI.MAX)

    def term(self, f: list, grad_f: list, grad_w: list, dx: Any) -> Any:
        """sum_i int Gamma (eps grad f_i - f_i (1 - f_i) n_i) . grad w_i dx (the residual of
        the flux J_s = -Gamma (eps grad f - f (1 - f) n), as a diffusion flux enters it)."""
        delta2 = (DELTA_REL / (4.0 * self.eps)) ** 2
        out = 0
        for fi, g, v in zip(f, grad_f, grad_w, strict=True):
            n = g / ufl.sqrt(ufl.dot(g, g) + delta2)
            out += self.gamma * ufl.inner(self.eps * g - fi * (1.0 - fi) * n, v) * dx
        return out
