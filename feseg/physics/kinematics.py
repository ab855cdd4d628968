"""Kinematics on a mesh that spans some of the axes (x, y, z) with a velocity that has some of
the components (u_x, u_y, u_z).

The 1D chute is the mesh spanning y with the velocity (u_x,); the 2D cross-section spans (y, z)
with (u_x, u_y, u_z); a 3D box spans all. Everything else in feseg is written with the 3x3
tensors returned here, so the 1D model is the x-, z-invariant special case of the general one.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import ufl

AXES = ("x", "y", "z")


def velocity_gradient(
    u: Any, mesh_axes: Sequence[str], velocity_axes: Sequence[str], grad: Any = None
) -> Any:
    """L_ab = du_a/dx_b as a 3x3 tensor; derivatives along axes not in the mesh vanish.

    ``grad`` (shape (n_velocity, n_mesh)) replaces ``ufl.grad(u)``: the derivatives of a
    Fourier jet (:mod:`feseg.analysis.linear_stability`)."""
    g = ufl.grad(u) if grad is None else grad  # shape (n_velocity, n_mesh)
    rows = []
    for a in AXES:
        row = []
        for b in AXES:
            if a in velocity_axes and b in mesh_axes:
                row.append(g[list(velocity_axes).index(a), list(mesh_axes).index(b)])
            else:
                row.append(0)
        rows.append(row)
    return ufl.as_matrix(rows)


def strain_rate(L: Any) -> Any:
    """D = (L + L^T) / 2."""
    return ufl.sym(L)


def shear_rate(D: Any, eps: float) -> Any:
    """Regularised gdot_eps = sqrt(2 D:D + eps^2)  (= sqrt(gdot^2 + eps^2) in simple shear)."""
    return ufl.sqrt(2.0 * ufl.inner(D, D) + eps**2)


def in_mesh_plane(vec3: Sequence[Any], mesh_axes: Sequence[str]) -> Any:
    """Components of a 3-vector along the mesh axes (e.g. gravity seen by the y-mesh)."""
    return ufl.as_vector([vec3[AXES.index(b)] for b in mesh_axes])


def embed(u: Any, velocity_axes: Sequence[str]) -> Any:
    """The 3-vector whose components along ``velocity_axes`` are u and 0 elsewhere."""
    return ufl.as_vector(
        [u[list(velocity_axes).index(a)] if a in velocity_axes else 0 for a in AXES]
    )
