"""Pointwise check of the granular closures of the cross-section and of the box
(``CrossSectionModel.closures_of``, :class:`feseg.physics.mixture.GranularMixture`) against an
independent NumPy evaluation of the DOCUMENTED model (docs/model-2d.md, docs/numerics-1d.md and
the paper's equations, Kumawat, Sahu & Tripathi, arXiv:2407.13412), written without feseg's
rheology functions.

The manufactured-solution tests take their source from the model's own residual, so they cannot
see a wrong stress tensor; the column tests see only simple shear. Here a polynomial state with
every velocity component nonzero, in-plane (y-z) as well as downslope shear, NOT divergence-free
on purpose (so tr D != 0 and tau is pinned to D itself, as documented, not to dev D), a
positive pressure near the floor p_min and a binary concentration goes through ``closures_of``;
every closure the weak form uses is evaluated with fem.Expression at interior points of every
cell and compared to 1e-12 relative (of the largest entry of that closure).
The regularisations are set large (eps = 0.2, p_min = 0.5, P_floor = 0.8) so that they count.
"""

import math

from mpi4py import MPI

import numpy as np
import ufl
from dolfinx import fem

from feseg.models.box import BoxModel
from feseg.models.section import CrossSectionModel
from feseg.params import load_config

H = WIDTH = LENGTH = 2.0
THETA, EPS, P_MIN, P_FLOOR, C_DRAG, B_DIFF = 28.0, 0.2, 0.5, 0.8, 2.7, 0.05
MASSES = (1.0, 2.0)  # binary, density ratio 2
# the paper's table 1 (feseg's defaults, not passed in the config)
MU_S, MU_M = math.tan(math.radians(20.16)), math.tan(math.radians(37.65))
I0, PHI_MAX, BETA_PHI = 0.434, 0.59, 0.16
RTOL = 1e-12


def fields(x, y, z):
    """u, p, f_1: polynomials valid for UFL coordinates and NumPy arrays alike."""
    u = (0.5 * y + 0.2 * z**2 + 0.1 * y * z + 0.1 * x * y,
         0.3 * y * z - 0.1 * y**2 + 0.05 * x * z,
         0.2 * y**2 + 0.15 * z - 0.1 * y * z + 0.05 * x**2)
    p = 1.0 + 0.4 * (H - y) + 0.1 * y * z + 0.05 * x * z
    f1 = 0.3 + 0.1 * y + 0.05 * y * z - 0.05 * z**2 + 0.02 * x
    return u, p, f1


def grads(x, y, z):
    """By hand: L_ab = du_a/dx_b (rows u_x, u_y, u_z; columns d/dx, d/dy, d/dz), grad f_1."""
    one = np.ones_like(y)
    L = np.array([[0.1 * y, 0.5 + 0.1 * z + 0.1 * x, 0.4 * z + 0.1 * y],
                  [0.05 * z, 0.3 * z - 0.2 * y, 0.3 * y + 0.05 * x],
                  [0.1 * x, 0.4 * y - 0.1 * z, 0.15 * one - 0.1 * y]])
    gf = np.array([0.02 * one, 0.1 + 0.05 * z, 0.05 * y - 0.1 * z])
    return np.moveaxis(L, -1, 0), gf.T


def reference(X: np.ndarray, axes: tuple) -> dict:
    """The documented closures at the points X (n, 3) of a mesh spanning ``axes``."""
    x, y, z = X.T
    u, p, f1 = fields(x, y, z)
    L, gf = grads(x, y, z)
    if "x" not in axes:  # the section is x-invariant: its fields are those at x = 0
        L[:, :, 0], gf[:, 0] = 0.0, 0.0
    plane = [("x", "y", "z").index(a) for a in axes]
    tan, cos = math.tan(math.radians(THETA)), math.cos(math.radians(THETA))
    D = 0.5 * (L + np.swapaxes(L, 1, 2))
    gdot = np.sqrt(2.0 * np.einsum("nab,nab->n", D, D) + EPS**2)  # sqrt(2 D:D + eps^2)
    P = 0.5 * (p + np.sqrt(p**2 + P_MIN**2))  # p_eff = smooth max(p, p_min)
    f = [f1, 1.0 - f1]
    rho_mix = 6.0 / math.pi * sum(m * fi for m, fi in zip(MASSES, f, strict=True))
    I = gdot / np.sqrt(P / rho_mix)  # I = gdot d / sqrt(P / rho_mix)
    mu = MU_S + (MU_M - MU_S) / (1.0 + I0 / I)  # JFP
    phi = PHI_MAX - BETA_PHI * I
    a = (0.35 - 0.27 * I) / 3.0
    beta = a * tan / (1.0 - a * tan)
    tau = (mu * P / (gdot / 2.0))[:, None, None] * D
    e_y = np.array([0.0, 1.0, 0.0])
    sigma = -p[:, None, None] * (np.eye(3) + beta[:, None, None] * np.outer(e_y, e_y)) + tau
    inv_eta = gdot / (mu * (P**4 + P_FLOOR**4) ** 0.25)  # 1/eta = gdot / (mu P_s)
    # v_1 = -(g cos / (c pi eta d)) sum_j (m_1 - m_j) f_j (f_j^+ = f_j to 1e-17 for f >= 0.1)
    v1 = -cos * inv_eta / (C_DRAG * math.pi) * sum((MASSES[0] - m) * fj
                                                   for m, fj in zip(MASSES, f, strict=True))
    D_f = B_DIFF * gdot  # D = b gdot d^2
    J1 = (f1 * v1)[:, None] * e_y[plane] - D_f[:, None] * gf[:, plane]
    return {"L": L, "D": D, "gdot": gdot, "P": P, "I": I, "mu": mu, "phi": phi,
            "rho_mix": rho_mix, "rho_b": phi * rho_mix, "tau": tau, "sigma": sigma,
            "D_f": D_f, "speed_1": v1, "flux_1": J1, "f_1": f[0], "f_2": f[1],
            "u_plane": np.array(u).T[:, plane], "Lu": np.einsum("nab,bn->na", L, np.array(u))}


def _config(kind: str) -> dict:
    num = {"cells": 2, "cells_z": 2}
    if kind == "box":
        num.update(cells_x=2, quadrature_degree=4)
    return load_config({
        "mixture": {"names": ["light", "heavy"], "density_ratios": list(MASSES),
                    "composition": [0.5, 0.5]},
        "domain": {"kind": kind, "width": WIDTH, "length": LENGTH, "sides": "periodic"},
        "chute": {"h_min": H, "theta_deg": THETA},
        "rheology": {"shear_rate_eps": EPS, "pressure_min": P_MIN},
        "segregation": {"c": C_DRAG, "b": B_DIFF, "pressure_floor": P_FLOOR},
        "numerics": num, "output": {"progress_every_s": 0.0}})


def evaluate(model, pts: np.ndarray) -> tuple[dict, dict]:
    """(closures by feseg, documented closures) at reference points ``pts`` of every cell."""
    msh, axes = model.msh, model.MESH_AXES
    X = ufl.SpatialCoordinate(msh)
    coord = {a: X[i] for i, a in enumerate(axes)}
    u, p, f1 = fields(coord.get("x", 0.0), coord["y"], coord["z"])
    cl = model.closures_of(ufl.as_vector(u), p, [f1])
    exprs = {k: getattr(cl, k) for k in ("L", "D", "gdot", "P", "I", "mu", "phi", "rho_mix",
                                         "rho_b", "tau", "D_f", "u_plane")}
    exprs.update(sigma=cl.stress, speed_1=cl.speeds[0], flux_1=cl.fluxes[0], f_1=cl.f[0],
                 f_2=cl.f[1], Lu=cl.L * cl.u)
    flat, shapes = [], {}
    for k, e in exprs.items():
        e = ufl.as_ufl(e)
        shapes[k] = e.ufl_shape
        flat += [e[i] for i in np.ndindex(e.ufl_shape)] if e.ufl_shape else [e]
    cells = np.arange(msh.topology.index_map(msh.topology.dim).size_local, dtype=np.int32)
    vals = fem.Expression(ufl.as_vector([*flat, *X]), pts, comm=msh.comm).eval(msh, cells)
    vals = vals.reshape(cells.size * len(pts), -1)
    Xp = np.zeros((vals.shape[0], 3))
    Xp[:, [("x", "y", "z").index(a) for a in axes]] = vals[:, len(flat):]
    got, j = {}, 0
    for k, s in shapes.items():
        n = int(np.prod(s)) if s else 1
        got[k] = vals[:, j:j + n].reshape(-1, *s)
        j += n
    return got, reference(Xp, axes)


def _compare(got: dict, ref: dict) -> dict:
    """max |feseg - documented| / max |documented| per closure; asserts <= RTOL."""
    rel = {k: float(np.abs(got[k] - ref[k]).max() / np.abs(ref[k]).max()) for k in ref}
    print("\nmax relative difference:", {k: f"{v:.1e}" for k, v in rel.items()})
    assert set(got) == set(ref)
    assert all(v <= RTOL for v in rel.values()), rel
    return rel


def test_cross_section_closures_match_the_documented_model():
    """Section (mesh (y, z), u = u(0, y, z)), at 3 points in each of 4 cells:
    L_ab = du_a/dx_b (x-column zero), D = (L + L^T)/2, gdot = sqrt(2 D:D + eps^2),
    P = p_eff = (p + sqrt(p^2 + p_min^2))/2, rho_mix = (6/pi) sum m_j f_j,
    I = gdot d sqrt(rho_mix / P), mu = mu_s + (mu_m - mu_s)/(1 + I0/I), phi = phi_max - beta I,
    rho_b = phi rho_mix, tau = mu P D / (gdot/2), sigma = -p (Id + beta_a e_y e_y) + tau with
    beta_a = a tan/(1 - a tan), a = (0.35 - 0.27 I)/3; 1/eta = gdot/(mu P_s),
    P_s = (P^4 + P_floor^4)^(1/4), v_1 = -(cos/(c pi eta)) sum_j (m_1 - m_j) f_j,
    J_1 = f_1 v_1 e_y - b gdot grad f_1, D_f = b gdot, u_plane = (u_y, u_z), f_2 = 1 - f_1, L u."""
    model = CrossSectionModel(_config("cross-section"), MPI.COMM_SELF, prefix="clpw_sec_")
    pts = np.array([[0.2, 0.3], [0.7, 0.6], [0.45, 0.85]])
    got, ref = evaluate(model, pts)
    assert ref["I"].min() > 0.1 and np.ptp(ref["I"]) > 0.1  # a nontrivial range of I
    assert np.abs(ref["L"][:, 1:, 1:]).min() > 0  # in-plane shear present (at these points)
    _compare(got, ref)


def test_box_closures_match_the_documented_model():
    """The same equations in the box (mesh (x, y, z), u = u(x, y, z), every entry of L
    nonzero), at 2 points in each of 8 hexahedra (quadrature degree 4)."""
    model = BoxModel(_config("box"), MPI.COMM_SELF, prefix="clpw_box_")
    pts = np.array([[0.2, 0.3, 0.7], [0.8, 0.6, 0.25]])
    got, ref = evaluate(model, pts)
    assert np.abs(ref["L"]).min() > 0
    _compare(got, ref)

