"""The 3D periodic box of the chute: x downslope (periodic, length L), y normal to the base
(0 <= y <= h(t)), z cross-slope (periodic, width W, or free-slip walls): the paper's DEM box.

This is :class:`feseg.models.section.CrossSectionModel` on a hexahedral mesh spanning
(x, y, z): the same mixed space (u Q2 with its three components, p Q1, f_1..f_{N-1} Q2), the
same closures and weak form (:mod:`feseg.physics.mixture`, now with x-derivatives), the same
boundary conditions (no slip at the base, a free-slip lid whose mean pressure is the gauge) and
the same stepper. Only the mesh, the periodic directions (x always, z with periodic sides; the
edges where both meet map straight to the (lo, lo) corner line, :mod:`feseg.fem.periodic`), the
initial interface displacement eta(x, z) and two diagnostics are new:

    ke_kx0 = rho/2 int |<u_p>_x|^2 dV,   ke_kx_nonzero = rho/2 int |u_p - <u_p>_x|^2 dV,

the energy of the in-plane motion u_p = (u_y, u_z) in the downslope-invariant (k_x = 0) modes
and in all others, with <.>_x the average along x and rho the mean bulk density. Evaluated with
the lumped mass M_i = int v_i of the velocity nodes (for Q2 the tensor-product Simpson rule;
positive and separable, so the x-average of each (y, z) line of nodes is exact in the discrete
sense): ke_kx0 + ke_kx_nonzero = rho/2 sum_i M_i |u_p,i|^2, both >= 0. This is not a partition
of ``ke_plane`` (which weights by the local rho_b with the full quadrature). ``amp_<name>_<n>``
(the z-modes of f) see only the k_x = 0 part: the x-integral averages the oblique modes out.
"""

from __future__ import annotations

from collections.abc import Callable

from mpi4py import MPI

import numpy as np
import ufl
from dolfinx import fem, la, mesh

from feseg.models import initial
from feseg.models.base import grade_towards_surface
from feseg.models.section import PLANE_FLOOR, CrossSectionModel, cells_along
from feseg.params import Config
from feseg.physics.closures import Closures
from feseg.physics.mixture import GranularMixture, Mixture

MESH_AXES = ("x", "y", "z")

__all__ = ["BoxModel", "box_mesh"]


def box_mesh(comm: MPI.Comm, n: tuple[int, int, int], length: float, h: float, width: float,
             grading: float) -> mesh.Mesh:
    """Hexahedra on [0, L] x [0, h] x [0, W] (coordinates (x, y, z)), graded toward the surface
    in y with the map of :func:`feseg.models.column.interval_mesh`."""
    msh = mesh.create_box(comm, [np.zeros(3), np.array([length, h, width])], list(n),
                          mesh.CellType.hexahedron, ghost_mode=mesh.GhostMode.shared_facet)
    grade_towards_surface(msh, 1, h, grading)
    return msh


class BoxModel(CrossSectionModel):
    """The cross-section's model on the 3D periodic box (module docstring)."""

    MESH_AXES = MESH_AXES
    paraview_frame = None  # (x, y, z) as they are: Y = y up, the base at the bottom

    def __init__(self, cfg: Config, comm: MPI.Comm = MPI.COMM_WORLD,
                 prefix: str = "feseg_box_", source=None,
                 physics: Callable[..., Mixture] = GranularMixture):
        """As :class:`~feseg.models.section.CrossSectionModel`, on ``domain.length`` x h x
        ``domain.width`` with ``numerics.cells_x`` x ``cells`` x ``cells_z`` hexahedra."""
        self.length = cfg["domain.length"]
        self.nx = cells_along(cfg, "x")
        super().__init__(cfg, comm, prefix=prefix, source=source, physics=physics)
        self._build_line_sums()
        if self.fluctuations is not None:
            self._build_species_lines()

    # ------------------------------------------------------------------ geometry
    def make_mesh(self, nu: dict) -> mesh.Mesh:
        """The hexahedral box of :func:`box_mesh`, or (``numerics.mesh = "gmsh"``) the same
        built by gmsh (:func:`feseg.fem.gmsh_mesh.box`)."""
        if nu["mesh"] == "gmsh":
            from feseg.fem import gmsh_mesh

            return gmsh_mesh.box(self.comm, self.nx, nu["cells"], self.nz, self.length,
                                 self.h_ref, self.width, nu["surface_grading"])[0]
        return box_mesh(self.comm, (self.nx, nu["cells"], self.nz), self.length,
                        self.h_ref, self.width, nu["surface_grading"])

    @property
    def lid_area(self) -> float:
        """The measure of the lid, L W."""
        return self.length * self.width

    def periodic_directions(self) -> list[tuple[int, float, float]]:
        """x always; z with periodic sides."""
        return [(0, 0.0, self.length), *super().periodic_directions()]

    def horizontal_extent(self) -> dict[int, tuple[float, float]]:
        """{coordinate: (lo, hi)} of x and z."""
        return {0: (0.0, self.length), self.iz: (0.0, self.width)}

    def interface_displacement(self, x: np.ndarray) -> np.ndarray:
        """eta(x, z) (:func:`feseg.models.initial.interface_displacement_xz`)."""
        return initial.interface_displacement_xz(self.cfg, x[0], x[self.iz])

    def snapshot_planes(self, X: np.ndarray) -> list[tuple[str, np.ndarray, tuple[str, str]]]:
        """The two planes of the paper's DEM snapshots: the y-z slice at x = 0 (keys y, z, u_y,
        u_z, f_i) and the x-y slice at z = 0 (keys xy_x, xy_y, xy_u_x, xy_u_y, xy_f_i)."""
        return [("", np.isclose(X[:, 0], 0.0), ("y", "z")),
                ("xy_", np.isclose(X[:, self.iz], 0.0), ("x", "y"))]

    # ------------------------------------------------------------------ diagnostics
    def scalar_integrals(self, cl: Closures) -> dict[str, ufl.Form]:
        """The section's integrals plus the bulk density's (for the k_x split)."""
        return {**super().scalar_integrals(cl), "rho_b": cl.rho_b * self.dx_phys}

    def _build_species_lines(self) -> None:
        """The downslope line of every species node and the lumped mass of its owned nodes and
        of each line, for :meth:`controlled_species_error` (with fluctuations only)."""
        fl = self.fluctuations
        n = fl.Vf.dofmap.index_map.size_local
        self._f_line, self._f_lines = self._line_index(fl.Vf.tabulate_dof_coordinates(), n)
        self._f_mass = fl.node_mass[:n]
        self._f_line_mass = self._summed_lines(self._f_mass[None, :], self._f_line[:n],
                                               self._f_lines)[0]

    def _build_line_sums(self) -> None:
        """The lumped Q2 mass M_i of the owned velocity nodes and the global index of their
        downslope line (y, z), for the x-averages of :meth:`kx_energies`."""
        V0, _ = self.W.sub(0).collapse()
        n = V0.dofmap.index_map.size_local
        ones = ufl.as_vector([1.0, 0.0, 0.0])
        M = fem.assemble_vector(fem.form(ufl.dot(ones, ufl.TestFunction(V0)) * ufl.dx))
        M.scatter_reverse(la.InsertMode.add)  # the ghosts' contributions to the owned nodes
        self._M = M.array.reshape(-1, 3)[:n, 0].copy()
        self._line, self._n_lines = self._line_index(V0.tabulate_dof_coordinates(), n)
        self._line = self._line[:n]
        self._n_u = n
        self._line_mass = self._summed_lines(self._M[None, :], self._line, self._n_lines)[0]

    def _line_index(self, X: np.ndarray, n_owned: int) -> tuple[np.ndarray, int]:
        """The global index of the downslope line (y, z) of every node in ``X`` (owned nodes
        first, then ghosts, whose lines some rank owns), and the number of lines. Collective."""
        key = np.round(X[:, [self.iy, self.iz]] / self.h_ref, 9)
        keys = self.comm.allgather(np.unique(key[:n_owned], axis=0))
        lines = np.unique(np.concatenate(keys), axis=0)
        _, inv = np.unique(np.concatenate([lines, key]), axis=0, return_inverse=True)
        return inv.ravel()[lines.shape[0]:], lines.shape[0]

    def _summed_lines(self, weighted: np.ndarray, line: np.ndarray,
                      n_lines: int) -> np.ndarray:
        """sum_{a in line l} w_a over the owned nodes a (line index ``line``) and all ranks, for
        each row w of ``weighted`` (rows, owned nodes): shape (rows, n_lines). Collective."""
        loc = np.array([np.bincount(line, w, n_lines) for w in weighted]).reshape(-1, n_lines)
        glob = np.empty_like(loc)
        self.comm.Allreduce(loc, glob, op=MPI.SUM)
        return glob

    def _line_means(self, arrays: list[np.ndarray]) -> np.ndarray:
        """<u_p>_x per downslope line of each vector in ``arrays`` (in-plane components u_y, u_z
        of its velocity dofs, weighted by the lumped mass): shape (len(arrays), n_lines, 2);
        collective."""
        rows = [self._M * arr[self.idx_u].reshape(-1, 3)[: self._n_u, 1 + c]
                for arr in arrays for c in (0, 1)]
        glob = self._summed_lines(np.array(rows), self._line, self._n_lines)
        return (glob / self._line_mass).reshape(len(arrays), 2, -1).transpose(0, 2, 1)

    def controlled_species_error(self, e_f: np.ndarray) -> np.ndarray:
        """With ``fluctuations.species_error = "x-mean"``: <e_f>_x, the species error's average
        along each downslope line (the lumped mass m_a of the species nodes as weights), on
        every node of its line; "full": e_f. The downslope flow (u_x up to ~10) sweeps the
        x-varying part of every kick through the box in ~2 time units, and following it held
        the steps at dt ~ 0.1 (a member ~ 6000 steps); the rolls, which grow, are the k_x = 0
        part (docs/instability-2d.md section 9). Collective."""
        if self.cfg["fluctuations.species_error"] == "full":
            return e_f
        fl = self.fluctuations
        bs = fl.Vf.dofmap.index_map_bs
        n = self._f_mass.size
        ef = e_f.reshape(-1, bs)
        sums = self._summed_lines(self._f_mass * ef[:n].T, self._f_line[:n], self._f_lines)
        mean = (sums / self._f_line_mass).T  # (lines, bs)
        return mean[self._f_line].ravel()

    def plane_error(self, e: np.ndarray, new: np.ndarray) -> float:
        """The rolls' in-plane error, |<e_p>_x|_inf / max(|<u_p>_x|_inf, PLANE_FLOOR), with
        <.>_x the average along each downslope line: the k_x = 0 motion, which is what grows
        (docs/box-3d.md section 4). The k_x != 0 part is swept downslope through the box in
        about 2 time units and torn apart by the shear; following it to 1e-3 of its own size
        took dt ~ 0.04 from the seeded start (the velocity's own tolerance still bounds it).
        Collective."""
        me, mu = self._line_means([e, new])
        return float(np.abs(me).max(initial=0.0) / max(np.abs(mu).max(initial=0.0),
                                                       PLANE_FLOOR))

    def kx_energies(self, rho: float) -> tuple[float, float]:
        """(ke_kx0, ke_kx_nonzero) of ``w_tmp`` (module docstring): the x-average per line from
        the summed line integrals, then both parts as sums of squares (no difference of the
        two, so a tiny k_x != 0 energy keeps its digits); collective."""
        up = self.w_tmp.x.array[self.idx_u].reshape(-1, 3)[: self._n_u, 1:]
        mean = self._line_means([self.w_tmp.x.array])[0]  # <u_p>_x of each line, (n_lines, 2)
        dev = np.array([float(self._M @ ((up - mean[self._line]) ** 2).sum(axis=1))])
        gdev = np.empty_like(dev)
        self.comm.Allreduce(dev, gdev, op=MPI.SUM)
        scale = 0.5 * rho * self.h / self.h_ref
        e0 = scale * float((self._line_mass * (mean**2).sum(axis=1)).sum())
        return e0, scale * float(gdev[0])

    def diagnostic_columns(self) -> list[str]:
        """The section's columns plus ke_kx0 and ke_kx_nonzero."""
        cols = super().diagnostic_columns()
        i = cols.index("ke_plane") + 1
        return [*cols[:i], "ke_kx0", "ke_kx_nonzero", *cols[i:]]

    def scalars_of(self, v: dict[str, float]) -> dict[str, float]:
        """The section's scalars (plane averages over x and z) plus the k_x split of ke."""
        out = super().scalars_of(v)
        out["ke_kx0"], out["ke_kx_nonzero"] = self.kx_energies(v["rho_b"] / v["area"])
        return out

