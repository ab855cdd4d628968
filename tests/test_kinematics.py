"""feseg.physics.kinematics: the 3x3 velocity gradient on meshes spanning some of (x, y, z).

Exact polynomial velocities (representable in P2) on

* a (y, z) unit square (mesh coordinate x[0] = y, x[1] = z) with all three components
  (u_x, u_y, u_z): the layout of the 2D cross-section model;
* a y interval with (u_x,): the layout of the 1D chute.

L and 2 D:D are checked pointwise (fem.Expression at interior reference points) and as the
assembled integral of 2 D:D against its exact value (Gauss quadrature of the exact
derivatives, exact for these polynomials). Also checked: ``in_mesh_plane`` (gravity seen by
the mesh) and ``embed`` (in-plane velocity as a 3-vector). All forms are built on COMM_WORLD,
so under mpiexec they are assembled in parallel.
"""

from __future__ import annotations

import math

from mpi4py import MPI

import basix.ufl
import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh

from feseg.physics.kinematics import (
    embed,
    in_mesh_plane,
    shear_rate,
    strain_rate,
    velocity_gradient,
)

pytestmark = pytest.mark.mpi  # cheap: every test here also runs in the parallel pass

XYZ = ("x", "y", "z")
# reference points inside a triangle / an interval (not on cell boundaries, where the
# gradient of a P2 function is continuous anyway, but nodes are shared between ranks)
TRI_PTS = np.array([[1 / 6, 1 / 6], [2 / 3, 1 / 6], [1 / 6, 2 / 3], [1 / 3, 1 / 3]])
INT_PTS = np.array([[0.2], [0.5], [0.9]])


# (u_x, u_y, u_z)(y, z) and its exact derivatives d/dy, d/dz
def u_exact(y, z):
    return np.array([y**2 + 2 * y * z, 3 * z - y * z + 0.5 * y, y**2 - z**2 + y])


def grad_exact(y, z):
    """rows: u_x, u_y, u_z; columns: d/dy, d/dz."""
    one = np.ones_like(y)
    return np.array([[2 * y + 2 * z, 2 * y],
                     [-z + 0.5 * one, 3 * one - y],
                     [2 * y + one, -2 * z]])


def L_exact(y, z):
    """The 3x3 L_ab = du_a/dx_b (nothing depends on x) at the points (y, z)."""
    g = grad_exact(y, z)
    L = np.zeros((3, 3, *np.shape(y)))
    L[:, 1:] = g
    return L


def two_DD(L):
    D = 0.5 * (L + np.swapaxes(L, 0, 1))
    return 2.0 * np.einsum("ab...,ab...->...", D, D)


def gauss_square(n=6):
    """Tensor Gauss-Legendre rule on [0, 1]^2: exact for degree <= 2n - 1 per direction."""
    x, w = np.polynomial.legendre.leggauss(n)
    x, w = 0.5 * (x + 1), 0.5 * w
    Y, Z = np.meshgrid(x, x, indexing="ij")
    return Y.ravel(), Z.ravel(), np.outer(w, w).ravel()


@pytest.fixture(scope="module")
def square():
    msh = mesh.create_unit_square(MPI.COMM_WORLD, 5, 4)
    V = fem.functionspace(msh, basix.ufl.element("Lagrange", msh.basix_cell(), 2, shape=(3,)))
    u = fem.Function(V)
    u.interpolate(lambda x: u_exact(x[0], x[1]))
    return msh, u


def _eval(expr, msh, pts):
    """Values of ``expr`` at reference points ``pts`` of this rank's owned cells, with the
    physical coordinates there: (values (n_cells * n_pts, *shape), coordinates)."""
    n_cells = msh.topology.index_map(msh.topology.dim).size_local
    cells = np.arange(n_cells, dtype=np.int32)
    shape = expr.ufl_shape
    val = fem.Expression(expr, pts, comm=msh.comm).eval(msh, cells)
    X = fem.Expression(ufl.SpatialCoordinate(msh), pts, comm=msh.comm).eval(msh, cells)
    return (val.reshape(n_cells * len(pts), *shape),
            X.reshape(n_cells * len(pts), msh.geometry.dim))


def _integral(form, comm):
    return comm.allreduce(fem.assemble_scalar(fem.form(form)), op=MPI.SUM)


def test_velocity_gradient_three_components_on_yz_mesh(square):
    msh, u = square
    L = velocity_gradient(u, ("y", "z"), XYZ)
    assert L.ufl_shape == (3, 3)
    vals, X = _eval(L, msh, TRI_PTS)
    ref = np.moveaxis(L_exact(X[:, 0], X[:, 1]), -1, 0)
    np.testing.assert_allclose(vals, ref, atol=1e-11)
    assert np.all(vals[:, :, 0] == 0.0)  # nothing varies along x


def test_two_D_colon_D_on_yz_mesh(square):
    """Pointwise and integrated 2 D:D; and the regularised shear rate built on it."""
    msh, u = square
    D = strain_rate(velocity_gradient(u, ("y", "z"), XYZ))
    dd = 2.0 * ufl.inner(D, D)
    vals, X = _eval(dd, msh, TRI_PTS)
    np.testing.assert_allclose(vals, two_DD(L_exact(X[:, 0], X[:, 1])), rtol=1e-11)
    y, z, w = gauss_square()
    exact = float(w @ two_DD(L_exact(y, z)))
    assert _integral(dd * ufl.dx, msh.comm) == pytest.approx(exact, rel=1e-12)
    eps = 0.3
    gd, X = _eval(shear_rate(D, eps), msh, TRI_PTS)
    np.testing.assert_allclose(gd, np.sqrt(two_DD(L_exact(X[:, 0], X[:, 1])) + eps**2),
                               rtol=1e-11)


def test_velocity_gradient_simple_shear_components():
    """u = (u_x(y), 0, 0) on the (y, z) mesh: 2 D:D = (du_x/dy)^2, the simple-shear rate."""
    msh = mesh.create_unit_square(MPI.COMM_WORLD, 3, 3)
    V = fem.functionspace(msh, basix.ufl.element("Lagrange", msh.basix_cell(), 2, shape=(3,)))
    u = fem.Function(V)
    u.interpolate(lambda x: np.array([x[0] ** 2, 0 * x[0], 0 * x[0]]))
    D = strain_rate(velocity_gradient(u, ("y", "z"), XYZ))
    # int_0^1 (2 y)^2 dy = 4/3
    assert _integral(2 * ufl.inner(D, D) * ufl.dx, msh.comm) == pytest.approx(4 / 3, rel=1e-12)


def test_velocity_gradient_1d_chute_layout():
    """The 1D chute: mesh y in [0, 2], velocity (u_x,) = (y^2 - y^3 / 3,)."""
    msh = mesh.create_interval(MPI.COMM_WORLD, 7, [0.0, 2.0])
    V = fem.functionspace(msh, basix.ufl.element("Lagrange", msh.basix_cell(), 3, shape=(1,)))
    u = fem.Function(V)
    u.interpolate(lambda x: (x[0] ** 2 - x[0] ** 3 / 3)[None, :])
    L = velocity_gradient(u, ("y",), ("x",))
    vals, X = _eval(L, msh, INT_PTS)
    y = X[:, 0]
    ref = np.zeros((y.size, 3, 3))
    ref[:, 0, 1] = 2 * y - y**2
    np.testing.assert_allclose(vals, ref, atol=1e-11)
    dd = 2.0 * ufl.inner(strain_rate(L), strain_rate(L))
    # int_0^2 (2y - y^2)^2 dy = 16/15
    assert _integral(dd * ufl.dx, msh.comm) == pytest.approx(16 / 15, rel=1e-12)


def test_in_mesh_plane_gravity():
    """Gravity (sin th, -cos th, 0) seen by the (y, z) mesh and by the y mesh."""
    th = math.radians(25.0)
    g3 = (math.sin(th), -math.cos(th), 0.0)
    assert in_mesh_plane(g3, ("y", "z")).ufl_shape == (2,)
    msh = mesh.create_unit_square(MPI.COMM_WORLD, 2, 2)
    for axes, ref in [(("y", "z"), [-math.cos(th), 0.0]), (("y",), [-math.cos(th)]),
                      (("z", "x"), [0.0, math.sin(th)]), (XYZ, list(g3))]:
        g = in_mesh_plane(g3, axes)
        assert g.ufl_shape == (len(axes),)
        for i, r in enumerate(ref):  # the unit square has area 1
            assert _integral(g[i] * ufl.dx(domain=msh), msh.comm) == pytest.approx(r, abs=1e-15)
    # a UFL vector works as well: the body force on the (y, z) mesh of a 2D model
    c = fem.Constant(msh, np.array(g3))
    gv = in_mesh_plane(c, ("y", "z"))
    assert _integral(ufl.inner(gv, gv) * ufl.dx, msh.comm) == pytest.approx(math.cos(th) ** 2)


def test_embed_and_its_gradient(square):
    """embed puts the components where they belong; grad(embed(u)) is L's mesh columns."""
    msh, u = square
    # the in-plane velocity (u_y, u_z) of the cross-section, and the whole (u_x, u_y, u_z)
    Vp = fem.functionspace(msh, basix.ufl.element("Lagrange", msh.basix_cell(), 2, shape=(2,)))
    up = fem.Function(Vp)
    up.interpolate(lambda x: u_exact(x[0], x[1])[1:])
    e = embed(up, ("y", "z"))
    assert e.ufl_shape == (3,)
    vals, X = _eval(e, msh, TRI_PTS)
    ref = u_exact(X[:, 0], X[:, 1]).T
    ref[:, 0] = 0.0
    np.testing.assert_allclose(vals, ref, atol=1e-12)
    vals, X = _eval(embed(u, XYZ), msh, TRI_PTS)
    np.testing.assert_allclose(vals, u_exact(X[:, 0], X[:, 1]).T, atol=1e-12)
    # order of velocity_axes is honoured: (u_z, u_x) given as a 2-vector
    e2 = embed(ufl.as_vector([u[2], u[0]]), ("z", "x"))
    vals, X = _eval(e2, msh, TRI_PTS)
    ref = u_exact(X[:, 0], X[:, 1]).T
    ref[:, 1] = 0.0
    np.testing.assert_allclose(vals, ref, atol=1e-12)
    # grad of the embedded velocity = the y, z columns of the 3x3 velocity gradient
    L = velocity_gradient(up, ("y", "z"), ("y", "z"))
    diff = ufl.grad(e) - ufl.as_matrix([[L[a, b] for b in (1, 2)] for a in range(3)])
    assert _integral(ufl.inner(diff, diff) * ufl.dx, msh.comm) == pytest.approx(0.0, abs=1e-24)
    assert _integral(ufl.inner(ufl.grad(e), ufl.grad(e)) * ufl.dx, msh.comm) > 1.0
