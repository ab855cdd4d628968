"""The parameters and the pointwise closure pieces every model composes: the fem.Constants of a
config, the mu(I) law in use (JFP or Barker-Gray), its ill-posedness indicator, the segregation
pressure floor, and the :class:`Closures` record of one state's derived fields."""

from __future__ import annotations

import math
from dataclasses import dataclass

from petsc4py import PETSc

import ufl
from dolfinx import fem, mesh

from feseg.params import Config
from feseg.physics import rheology


@dataclass
class Closures:
    """UFL expressions of every derived field, for one mixed Function."""

    u: object
    f: list  # all N concentrations (the last is 1 - sum of the others)
    P: object
    shear_rate: object
    I: object
    mu: object
    phi: object
    a: object
    rho_mix: object
    rho_b: object
    tau: object
    tau_xy: object
    sigma: object
    inv_eta: object
    fluxes: list  # J_i for the N-1 unknown species


def illposed_indicator(I: object, window: tuple[float, float], regularisation: str) -> object:
    """1 where the mu(I) law in use is ill-posed (Barker et al. 2015), else 0: outside the
    window (I_1^N, I_2^N) for the JFP law, above I_2^N with the Barker-Gray regularisation."""
    lo, hi = window
    high = ufl.conditional(ufl.gt(I, hi), 1.0, 0.0)
    if regularisation == "barker-gray-2017":
        return high
    return high + ufl.conditional(ufl.lt(I, lo), 1.0, 0.0)


def model_constants(msh: mesh.Mesh, cfg: Config) -> tuple[dict, list, tuple[float, float]]:
    """Every parameter as a fem.Constant (one compiled form serves all parameter values), the
    particle masses, and the well-posed I window with the Barker-Gray constants bg_I1, bg_A."""
    const = lambda v: fem.Constant(msh, PETSc.ScalarType(v))
    rh, sg = cfg.sections["rheology"], cfg.sections["segregation"]
    th = cfg.theta
    par = {
        "sin": const(math.sin(th)), "cos": const(math.cos(th)), "tan": const(math.tan(th)),
        "c": const(sg["c"]), "b": const(sg["b"]),
        "pressure_floor": const(segregation_pressure_floor(cfg)),
        **{k: const(rh[k]) for k in ("mu_s", "mu_m", "I0", "phi_max", "beta", "a_constant",
                                     "shear_rate_eps", "pressure_min")},
    }
    window = rheology.wellposed_window(rh["mu_s"], rh["mu_m"], rh["I0"])
    par["bg_I1"] = const(window[0])
    par["bg_A"] = const(rheology.barker_gray_constant(window[0], rh["mu_s"], rh["mu_m"],
                                                      rh["I0"]))
    return par, [const(float(m)) for m in cfg.masses], window


def friction(I: object, par: dict, cfg: Config) -> object:
    """mu(I): JFP, or with the Barker-Gray (2017) low-I branch (``rheology.regularisation``)."""
    if cfg["rheology.regularisation"] == "barker-gray-2017":
        return rheology.friction_coefficient_regularised(
            I, par["mu_s"], par["mu_m"], par["I0"], par["bg_I1"], par["bg_A"])
    return rheology.friction_coefficient(I, par["mu_s"], par["mu_m"], par["I0"])


def segregation_pressure_floor(cfg: Config) -> float:
    """P_floor of :func:`feseg.physics.segregation.inverse_viscosity`.

    ``auto``: the weight of the top two node intervals at the densest packing,
    g cos(theta) phi_max max(rho_i) 2 dy_top / k (k the degree; for P2 one cell, for P1 two), a
    numerical regularisation that vanishes under refinement (so the discrete steady state
    converges to the floor-free exact one). One P1 cell is not enough: P1 on 400 cells then
    dips to f = -1.25e-3 below the surface at t ~ 60 (docs/stability-1d.md).
    """
    value = cfg["segregation.pressure_floor"]
    if value != "auto":
        return float(value)
    n, g = cfg["numerics.cells"], cfg["numerics.surface_grading"]
    dy_top = cfg["chute.h_min"] * ((1 - g) / n + g / n**2)
    rho_max = 6.0 / math.pi * float(max(cfg.masses))
    k = cfg["numerics.degree"]
    return math.cos(cfg.theta) * cfg["rheology.phi_max"] * rho_max * 2.0 * dy_top / k
