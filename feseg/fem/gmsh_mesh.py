"""gmsh meshes of the cross-section and the box as DOLFINx meshes with physical-group tags.

The meshes are those of the builders in ``meshes/section.py`` and ``meshes/box.py`` (the repo's
gmsh scripts): the layouts of :func:`feseg.models.section.section_mesh` and
:func:`feseg.models.box.box_mesh` (same nodes, same cells, in another order), plus facet tags of the
physical groups and, for the section, an optional grading toward both side walls (a walled
flume). The gmsh model is built on rank 0 only and distributed by
:func:`dolfinx.io.gmsh.model_to_mesh` with ghost mode ``shared_facet`` (as the built-in meshes:
the models' interior-facet terms need it). gmsh is imported only when a mesh is built.

A model uses them through :meth:`feseg.models.section.CrossSectionModel.make_mesh`, e.g.::

    def make_mesh(self, nu):
        msh, _, _ = gmsh_mesh.section(self.comm, nu["cells"], self.nz, self.h_ref,
                                      self.width, nu["surface_grading"])
        return msh
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

from mpi4py import MPI

from dolfinx import mesh

__all__ = ["MESHES_DIR", "box", "builders", "section"]

MESHES_DIR = Path(__file__).resolve().parents[2] / "meshes"
_loaded: dict[str, ModuleType] = {}


def builders(name: str) -> ModuleType:
    """The gmsh builder script ``meshes/<name>.py`` as a module (loaded once by its path: the
    scripts are not part of the installed package, so this needs the repository's checkout,
    as the editable install of ``make setup`` has)."""
    if name not in _loaded:
        path = MESHES_DIR / f"{name}.py"
        if not path.is_file():
            raise FileNotFoundError(f"gmsh builder {path} not found (feseg.fem.gmsh_mesh needs the "
                                    "repository checkout: pip install -e .)")
        spec = importlib.util.spec_from_file_location(f"feseg._gmsh_builders_{name}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _loaded[name] = module
    return _loaded[name]


def _to_dolfinx(comm: MPI.Comm, build: Callable[[], dict[str, int]], gdim: int,
                ) -> tuple[mesh.Mesh, mesh.MeshTags, dict[str, int]]:
    """Run ``build()`` (adds and meshes the current gmsh model) on rank 0, distribute the mesh
    over ``comm`` with shared-facet ghosts, and clean gmsh up: the model is removed, gmsh
    finalised if this call initialised it (a session the caller opened is left open, with its
    previous current model and terminal option restored)."""
    from dolfinx.io import gmsh as dgmsh

    root = 0
    partitioner = mesh.create_cell_partitioner(mesh.GhostMode.shared_facet, 2)
    if comm.rank != root:
        err = comm.bcast(None, root=root)
        if err is not None:
            raise RuntimeError(f"gmsh mesh on rank {root} failed: {err}")
        data = dgmsh.model_to_mesh(None, comm, root, gdim=gdim, partitioner=partitioner)
    else:
        try:
            import gmsh
        except ImportError as e:  # every rank raises, instead of waiting in model_to_mesh
            comm.bcast(f"{type(e).__name__}: {e}", root=root)
            raise
        own = not gmsh.isInitialized()
        if own:
            gmsh.initialize(readConfigFiles=False, interruptible=False)
        previous = None if own else gmsh.model.getCurrent()
        terminal = gmsh.option.getNumber("General.Terminal")
        gmsh.option.setNumber("General.Terminal", 0)
        try:
            try:
                build()
            except Exception as e:  # as above
                comm.bcast(f"{type(e).__name__}: {e}", root=root)
                raise
            comm.bcast(None, root=root)
            data = dgmsh.model_to_mesh(gmsh.model, comm, root, gdim=gdim,
                                       partitioner=partitioner)
        finally:
            if own:
                gmsh.finalize()
            else:
                if gmsh.model.getCurrent() != previous:  # build() got to add its model
                    gmsh.model.remove()
                if previous:
                    gmsh.model.setCurrent(previous)
                gmsh.option.setNumber("General.Terminal", terminal)
    groups = {name: int(g.tag) for name, g in data.physical_groups.items()}
    return data.mesh, data.facet_tags, groups


def section(comm: MPI.Comm, ny: int, nz: int, h: float, width: float, grading: float,
            wall_grading: float = 0.0) -> tuple[mesh.Mesh, mesh.MeshTags, dict[str, int]]:
    """The cross-section [0, h] x [0, W] (coordinates x[0] = y, x[1] = z) in ny x nz
    quadrilaterals, built with gmsh (``meshes/section.py``), on ``comm``.

    The nodes are those of :func:`feseg.models.section.section_mesh`: uniform in
    (xi, s) in [0, 1]^2, mapped to

        y = h [(1 - g) xi + g (1 - (1 - xi)^2)]                            (g = grading),
        z = W/2 [1 + sign(t) (|t| + g_w |t| (1 - |t|))],  t = 2 s - 1      (g_w = wall_grading),

    i.e. graded toward the surface y = h and, with ``wall_grading`` > 0 (a walled flume, in
    [0, 0.9]), symmetrically toward both side walls; ``wall_grading = 0`` is the periodic
    section (z = W declared a periodic copy of z = 0; the nodes there match).

    Returns (mesh, facet tags, {physical name: id}): the facets are tagged "base" (y = 0),
    "top" (y = h), "side_lo" (z = 0), "side_hi" (z = W); the dict also holds the cell group
    "section". Collective."""
    mod = builders("section")
    return _to_dolfinx(comm, lambda: mod.build_section(
        ny, nz, h, width, grading, wall_grading, periodic=wall_grading == 0.0,
        name="feseg_section"), gdim=2)


def box(comm: MPI.Comm, nx: int, ny: int, nz: int, length: float, h: float, width: float,
        grading: float) -> tuple[mesh.Mesh, mesh.MeshTags, dict[str, int]]:
    """The box [0, L] x [0, h] x [0, W] (coordinates (x, y, z)) in nx x ny x nz hexahedra,
    built with gmsh (``meshes/box.py``), on ``comm``.

    The nodes are those of :func:`feseg.models.box.box_mesh`: uniform in x and z, and in y

        y = h [(1 - g) xi + g (1 - (1 - xi)^2)],   xi in [0, 1] uniform   (g = grading),

    with x = L and z = W declared periodic copies of x = 0 and z = 0 (the nodes there match).

    Returns (mesh, facet tags, {physical name: id}): the facets are tagged "base" (y = 0),
    "top" (y = h), "x_lo" (x = 0), "x_hi" (x = L), "z_lo" (z = 0), "z_hi" (z = W); the dict
    also holds the cell group "box". Collective."""
    mod = builders("box")
    return _to_dolfinx(comm, lambda: mod.build_box(nx, ny, nz, length, h, width, grading,
                                                     name="feseg_box"),
                       gdim=3)
