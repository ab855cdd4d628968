"""The gmsh meshes (:mod:`feseg.fem.gmsh_mesh`, ``meshes/section.py``, ``meshes/box.py``): the same
nodes and cells as the built-in section and box meshes, physical groups on exactly the boundary
facets, periodic-conforming (a master for every slave of a Q2 space), the cross-section model
gives the built-in mesh's result on them, the walled flume is graded symmetrically toward both
walls, and the scripts write .msh files that dolfinx reads back with their periodic node pairs.

The tests marked ``mpi`` build the mesh on rank 0 and distribute it over COMM_WORLD."""

from mpi4py import MPI

import numpy as np
import pytest
from dolfinx import fem, mesh
from helpers import BINARY
from scipy.spatial import cKDTree

from feseg.fem import gmsh_mesh
from feseg.fem.periodic import PeriodicMap
from feseg.models.box import box_mesh
from feseg.models.section import CrossSectionModel, section_mesh
from feseg.params import load_config
from feseg.run import simulate

comm = MPI.COMM_WORLD
H, W, L = 24.0, 20.0, 10.0
TOL = 1e-12 * H


def _nodes(msh: mesh.Mesh) -> np.ndarray | None:
    """The coordinates of every node (owned ones gathered on rank 0; None elsewhere)."""
    n = msh.geometry.index_map().size_local
    X = msh.comm.gather(msh.geometry.x[:n, : msh.geometry.dim].copy(), root=0)
    return np.concatenate(X) if msh.comm.rank == 0 else None


def _same_nodes(a: mesh.Mesh, b: mesh.Mesh) -> None:
    """The node sets of a and b are equal (to round-off), and so are the cell counts."""
    tdim = a.topology.dim
    assert (a.topology.index_map(tdim).size_global == b.topology.index_map(tdim).size_global)
    Xa, Xb = _nodes(a), _nodes(b)
    if comm.rank == 0:
        assert Xa.shape == Xb.shape
        # a KD-tree, not a lexicographic sort: equal coordinates differ in the last bits
        da, ia = cKDTree(Xb).query(Xa)
        db, ib = cKDTree(Xa).query(Xb)
        assert da.max() < TOL and db.max() < TOL
        assert np.unique(ia).size == Xa.shape[0] and np.unique(ib).size == Xb.shape[0]
    if comm.size > 1:  # ghost mode shared_facet: the ranks share ghost cells
        assert a.topology.index_map(tdim).num_ghosts > 0


def _check_tags(msh: mesh.Mesh, tags: mesh.MeshTags, groups: dict[str, int],
                planes: dict[str, tuple[int, float]], counts: dict[str, int]) -> None:
    """Each group tags exactly the owned boundary facets on its plane x[axis] = value (and the
    global count of facets there)."""
    fdim = msh.topology.dim - 1
    n_owned = msh.topology.index_map(fdim).size_local
    assert tags.dim == fdim
    assert set(np.unique(tags.values)) <= set(groups.values())
    for name, (axis, value) in planes.items():
        tagged = tags.find(groups[name])
        tagged = np.sort(tagged[tagged < n_owned])
        on_plane = mesh.locate_entities_boundary(
            msh, fdim, lambda x, a=axis, v=value: np.isclose(x[a], v))
        on_plane = np.sort(on_plane[on_plane < n_owned])
        np.testing.assert_array_equal(tagged, on_plane, err_msg=name)
        assert comm.allreduce(tagged.size) == counts[name], name
    # every facet is tagged once at most
    assert np.unique(tags.indices).size == tags.indices.size


SECTION_PLANES = {"base": (0, 0.0), "top": (0, H), "side_lo": (1, 0.0), "side_hi": (1, W)}
BOX_PLANES = {"base": (1, 0.0), "top": (1, H), "x_lo": (0, 0.0), "x_hi": (0, L),
              "z_lo": (2, 0.0), "z_hi": (2, W)}


@pytest.mark.mpi
@pytest.mark.parametrize("grading", [0.0, 0.5])
def test_section_is_section_mesh(grading):
    """Same nodes (as a set) and cells as section_mesh; the groups base/top/side_lo/side_hi
    tag the facets on y = 0, h and z = 0, W; a Q2 PeriodicMap in z finds a master for each of
    the 2 ny + 1 slaves (as on section_mesh)."""
    ny, nz = 6, 4
    msh, tags, groups = gmsh_mesh.section(comm, ny, nz, H, W, grading)
    ref = section_mesh(comm, ny, nz, H, W, grading)
    assert groups == {"base": 1, "top": 2, "side_lo": 3, "side_hi": 4, "section": 10}
    assert msh.geometry.dim == 2 and msh.topology.cell_type == mesh.CellType.quadrilateral
    _same_nodes(msh, ref)
    _check_tags(msh, tags, groups, SECTION_PLANES,
                {"base": nz, "top": nz, "side_lo": ny, "side_hi": ny})
    maps = [PeriodicMap(fem.functionspace(m, ("Lagrange", 2)), [(1, 0.0, W)])
            for m in (msh, ref)]
    assert maps[0].num_slaves == maps[1].num_slaves == 2 * ny + 1
    assert maps[0].n_global == maps[1].n_global == (2 * ny + 1) * 2 * nz


@pytest.mark.mpi
@pytest.mark.parametrize("grading", [0.0, 0.5])
def test_box_is_box_mesh(grading):
    """As the section, for the box against box_mesh: the six faces tagged, and a Q2
    PeriodicMap in x and z finds a master for every node on x = L or z = W."""
    n = nx, ny, nz = 3, 4, 2
    msh, tags, groups = gmsh_mesh.box(comm, nx, ny, nz, L, H, W, grading)
    ref = box_mesh(comm, n, L, H, W, grading)
    assert groups == {"base": 1, "top": 2, "z_lo": 3, "z_hi": 4, "x_lo": 5, "x_hi": 6,
                      "box": 10}
    assert msh.geometry.dim == 3 and msh.topology.cell_type == mesh.CellType.hexahedron
    _same_nodes(msh, ref)
    _check_tags(msh, tags, groups, BOX_PLANES,
                {"base": nx * nz, "top": nx * nz, "x_lo": ny * nz, "x_hi": ny * nz,
                 "z_lo": nx * ny, "z_hi": nx * ny})
    dirs = [(0, 0.0, L), (2, 0.0, W)]
    maps = [PeriodicMap(fem.functionspace(m, ("Lagrange", 2)), dirs) for m in (msh, ref)]
    slaves = (2 * ny + 1) * ((2 * nx + 1) * (2 * nz + 1) - 2 * nx * 2 * nz)
    assert maps[0].num_slaves == maps[1].num_slaves == slaves
    assert maps[0].n_global == maps[1].n_global


@pytest.mark.mpi
@pytest.mark.parametrize("nz", [10, 9])
def test_walled_flume_is_graded_toward_both_walls(nz):
    """wall_grading 0.5 with surface grading 0.5: the z levels are W wall_map(j / nz); the
    cell widths in z are symmetric, smallest at the two walls and grow toward z = W/2; the
    node set is its mirror image about z = W/2; y is graded as without walls; the groups still
    tag the walls."""
    ny, g_w = 4, 0.5
    msh, tags, groups = gmsh_mesh.section(comm, ny, nz, H, W, 0.5, wall_grading=g_w)
    _check_tags(msh, tags, groups, SECTION_PLANES,
                {"base": nz, "top": nz, "side_lo": ny, "side_hi": ny})
    X = _nodes(msh)
    if comm.rank == 0:
        assert X.shape[0] == (ny + 1) * (nz + 1)
        levels = np.unique(np.round(X[:, 1], 10))
        expect = W * gmsh_mesh.builders("section").wall_map(np.arange(nz + 1) / nz, g_w)
        np.testing.assert_allclose(levels, expect, atol=1e-9)
        dz = np.diff(levels)
        assert dz.size == nz
        np.testing.assert_allclose(dz, dz[::-1], rtol=0, atol=1e-9)
        assert dz[0] == pytest.approx(dz.min()) and dz[-1] == pytest.approx(dz.min())
        half = dz[: (nz + 1) // 2]
        assert np.all(np.diff(half) > 0)  # monotone from each wall to the centre
        assert dz[0] < 0.75 * W / nz < 1.25 * W / nz < dz[nz // 2]
        mirror = X.copy()
        mirror[:, 1] = W - mirror[:, 1]
        assert cKDTree(X).query(mirror)[0].max() < TOL
        ys = np.unique(np.round(X[:, 0], 10))
        ref = np.unique(np.round(_nodes(section_mesh(MPI.COMM_SELF, ny, 1, H, W, 0.5))[:, 0],
                                 10))
        np.testing.assert_allclose(ys, ref, atol=1e-9)


@pytest.mark.mpi
def test_cross_section_model_on_the_gmsh_mesh():
    """A light-near-base overturn (6 x 4 cells, surface grading 0.5, t = 0..5) gives the same
    diagnostics on the gmsh mesh as on section_mesh: the same steps, and h, v_avg, y_com,L,
    ke_plane and amp_light_1 to 1e-8 relative (measured 3e-13 in ke_plane, serial and 2 ranks:
    only the cell and dof ordering differ, so the sums are added in another order)."""
    cfg = {"mixture": {**BINARY, "initial": "light-near-base",
                       "interface_width": 2.0, "perturbation": {"amplitude": 0.5, "mode": 1}},
           "domain": {"kind": "cross-section"},
           "rheology": {"pressure_min": 0.5},  # the lid carries tension in the overturn
           "numerics": {"cells": 6, "cells_z": 4, "t_end": 5.0, "surface_grading": 0.5},
           "output": {"every": 1.0, "progress_every_s": 0.0, "profile_times": [],
                      "xdmf_every": 1e9, "checkpoint_every": 1e9}}
    ref = simulate(load_config(cfg), None, comm=comm, progress=False, prefix="gmsh_ref_")
    cfg["numerics"]["mesh"] = "gmsh"  # the same case on the gmsh mesh, through the config
    res = simulate(load_config(cfg), None, comm=comm, progress=False, prefix="gmsh_sec_")
    assert res.stats.steps == ref.stats.steps and len(res.rows) == len(ref.rows) == 6
    assert res.rows[-1]["ke_plane"] > 0
    for a, b in zip(ref.rows, res.rows, strict=True):
        for key in ("h", "v_avg", "ycom_light", "ke_plane", "amp_light_1", "steps"):
            assert b[key] == pytest.approx(a[key], rel=1e-8, abs=1e-30), (a["t"], key)


def test_box_model_on_the_gmsh_mesh():
    """The box (:class:`feseg.models.box.BoxModel`) on ``meshes/box.py``'s mesh, selected by
    ``numerics.mesh = "gmsh"``: a light-near-base start with a random oblique interface (2 x 4 x
    3 hexahedra, surface grading 0.5, quadrature 4 as in tests/test_box.py, t = 0..1) gives the
    built-in mesh's steps, and h, v_avg, y_com,L, ke_plane and the k_x split to 1e-8 relative
    (only the cell and dof ordering differ)."""
    cfg = {"mixture": {**BINARY, "initial": "light-near-base",
                       "interface_width": 2.0,
                       "perturbation": {"amplitude": 0.5, "mode": 0, "seed": 3}},
           "domain": {"kind": "box", "length": L, "width": L},
           "rheology": {"pressure_min": 0.5},
           "numerics": {"cells": 4, "cells_z": 3, "cells_x": 2, "t_end": 1.0,
                        "surface_grading": 0.5, "quadrature_degree": 4},
           "output": {"every": 0.5, "progress_every_s": 0.0, "profile_times": [],
                      "xdmf_every": 1e9, "checkpoint_every": 1e9}}
    ref = simulate(load_config(cfg), None, comm=MPI.COMM_SELF, progress=False,
                   prefix="gmsh_boxref_")
    cfg["numerics"]["mesh"] = "gmsh"
    res = simulate(load_config(cfg), None, comm=MPI.COMM_SELF, progress=False,
                   prefix="gmsh_box_")
    assert res.stats.steps == ref.stats.steps and len(res.rows) == len(ref.rows) == 3
    assert res.rows[-1]["ke_kx_nonzero"] > 0
    for a, b in zip(ref.rows, res.rows, strict=True):
        for key in ("h", "v_avg", "ycom_light", "ke_plane", "ke_kx0", "ke_kx_nonzero"):
            assert b[key] == pytest.approx(a[key], rel=1e-8, abs=1e-30), (a["t"], key)


def test_scripts_write_msh_files_that_dolfinx_reads(tmp_path):
    """``meshes/section.py`` (periodic and --walls) and ``meshes/box.py`` write .msh files:
    read back by dolfinx.io.gmsh.read_from_msh with their groups and cell counts; the periodic
    files pair every node on z = W (and x = L) with the node one period back, the walled one
    has no pairs; a bad grading exits with status 2."""
    import gmsh
    from dolfinx.io.gmsh import read_from_msh

    sec, box = gmsh_mesh.builders("section"), gmsh_mesh.builders("box")
    files = {"section": (tmp_path / "s.msh", 2, 6 * 4, [(1, W)]),
             "flume": (tmp_path / "f.msh", 2, 6 * 4, []),
             "box": (tmp_path / "b.msh", 3, 2 * 3 * 2, [(0, L), (2, W)])}
    common = ["--h", str(H), "--width", str(W), "--grading", "0.5"]
    assert sec.main(["--ny", "6", "--nz", "4", *common, "-o", str(files["section"][0])]) == 0
    assert sec.main(["--ny", "6", "--nz", "4", *common, "--walls", "--wall-grading", "0.3",
                     "-o", str(files["flume"][0])]) == 0
    assert box.main(["--nx", "2", "--ny", "3", "--nz", "2", "--length", str(L), *common,
                     "-o", str(files["box"][0])]) == 0
    assert sec.main(["--grading", "0.95", "-o", str(tmp_path / "bad.msh")]) == 2
    assert box.main(["--nx", "0", "-o", str(tmp_path / "bad.msh")]) == 2
    assert not (tmp_path / "bad.msh").exists()
    for path, gdim, cells, periods in files.values():
        data = read_from_msh(path, MPI.COMM_SELF, gdim=gdim)
        assert data.mesh.topology.index_map(gdim).size_global == cells
        assert data.facet_tags is not None and set(np.unique(data.facet_tags.values)) == set(
            range(1, 2 * gdim + 1))
        gmsh.initialize(readConfigFiles=False, interruptible=False)
        try:
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.open(str(path))
            tags, xyz, _ = gmsh.model.mesh.getNodes()
            X = dict(zip(tags.tolist(), xyz.reshape(-1, 3), strict=True))
            paired = set()
            for dim in range(gdim):
                for _, e in gmsh.model.getEntities(dim):
                    master, slaves, masters, _ = gmsh.model.mesh.getPeriodicNodes(dim, e)
                    if master == e:
                        continue
                    for s, m in zip(slaves, masters, strict=True):
                        d = X[s] - X[m]
                        assert any(np.allclose(d, np.eye(3)[a] * p, atol=TOL)
                                   for a, p in periods), (path, d)
                        paired.add(int(s))
        finally:
            gmsh.finalize()
        on_hi = {t for t, x in X.items() if any(abs(x[a] - p) < TOL for a, p in periods)}
        assert paired == on_hi, path


def test_gmsh_session_is_left_as_found():
    """feseg.fem.gmsh_mesh finalises a gmsh it initialised; in a session the caller opened it
    removes only its own model and restores the current model and the terminal option."""
    import gmsh

    assert not gmsh.isInitialized()
    gmsh_mesh.section(MPI.COMM_SELF, 2, 2, H, W, 0.0)
    assert not gmsh.isInitialized()
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.model.add("mine")
        gmsh.option.setNumber("General.Terminal", 1)
        gmsh_mesh.box(MPI.COMM_SELF, 1, 2, 1, L, H, W, 0.3)
        assert gmsh.isInitialized() and gmsh.model.getCurrent() == "mine"
        assert gmsh.option.getNumber("General.Terminal") == 1
        assert "feseg_box" not in gmsh.model.list()
        with pytest.raises(ValueError, match="wall_grading"):
            gmsh_mesh.section(MPI.COMM_SELF, 2, 2, H, W, 0.0, wall_grading=0.95)
        assert gmsh.model.getCurrent() == "mine" and "mine" in gmsh.model.list()
    finally:
        gmsh.finalize()


def test_wall_graded_flume_averages_across_its_graded_rows():
    """``numerics.wall_grading`` on a walled cross-section: the gmsh mesh is graded toward
    both walls, and the width averages of the profiles use the rows' own trapezoid weights:
    each y level's weights sum to W, the average of z is W/2, and the average of z^2 equals
    the composite trapezoid rule on that row's nodes (to round-off) and W^2/3 to the
    trapezoid error (2 %), closer than the plain node mean, which over-weights the finely
    spaced nodes at the walls."""
    cfg = load_config({
        "mixture": {"names": ["grain"], "density_ratios": [1.0], "composition": [1.0]},
        "domain": {"kind": "cross-section", "sides": "no-slip", "width": 10.0},
        "numerics": {"cells": 4, "cells_z": 10, "mesh": "gmsh", "wall_grading": 0.5,
                     "t_end": 1.0},
        "output": {"progress_every_s": 0.0}})
    m = CrossSectionModel(cfg, MPI.COMM_SELF, prefix="gmsh_flume_")
    X = m.V1.tabulate_dof_coordinates()
    dz = np.diff(np.unique(np.round(X[:, 1], 9)))
    assert dz[0] < 0.75 < 1.25 < dz[len(dz) // 2]  # graded: 1 d uniform
    w = m._weights
    np.testing.assert_allclose(m._wsum, 10.0, rtol=1e-12)
    z = X[:, 1]
    avg = np.bincount(m._bins, w * z) / m._wsum
    np.testing.assert_allclose(avg, 5.0, rtol=1e-12)
    avg2 = np.bincount(m._bins, w * z**2) / m._wsum
    # the composite trapezoid rule on each row's own nodes, computed independently
    trap = np.array([np.trapezoid(np.sort(z[m._bins == b]) ** 2, np.sort(z[m._bins == b]))
                     for b in range(m._wsum.size)]) / 10.0
    np.testing.assert_allclose(avg2, trap, rtol=1e-12)
    plain = np.bincount(m._bins, z**2) / np.bincount(m._bins)
    exact = 100.0 / 3.0
    assert np.all(np.abs(avg2 - exact) < 0.02 * exact)  # trapezoid error on the graded row
    assert np.all(np.abs(plain - exact) > np.abs(avg2 - exact))  # the node mean is worse


@pytest.mark.parametrize("over", [{"wall_grading": 0.5},
                                  {"wall_grading": 0.5, "mesh": "gmsh", "sides": "periodic"},
                                  {"mesh": "voronoi"}])
def test_bad_mesh_keys_name_the_key(over):
    from feseg.params import ConfigError

    sides = over.pop("sides", "no-slip")
    cfg = {"mixture": {"names": ["grain"], "density_ratios": [1.0], "composition": [1.0]},
           "domain": {"kind": "cross-section", "sides": sides}, "numerics": over}
    key = "numerics.mesh" if "voronoi" in over.values() else "numerics.wall_grading"
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(cfg)
