"""The parameters and the pointwise closure pieces every model composes: the fem.Constants of a
config, the mu(I) law in use (JFP or Barker-Gray), its ill-posedness indicator, the segregation
pressure floor, and the :class:`Closures` record of one state's derived fields."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from petsc4py import PETSc

import ufl
from dolfinx import fem, mesh

from feseg.params import Config
from feseg.physics import rheology


@dataclass
class Closures:
    """UFL expressions of every derived field of one state, the same record for every model
    (:meth:`feseg.physics.mixture.Mixture.closures` makes it). The velocity carries the
    model's components: (u_x,) in the column, (u_x, u_y, u_z) in the section and the box.

    Two stresses with two names: ``sigma_yy`` is the column's lithostatic normal stress, an
    unknown (None in 2D/3D); ``stress`` is the tensor of the momentum balance (the Cauchy
    stress -p (I + beta e_y e_y) + tau in 2D/3D, tau in the column, where the normal stresses
    do no work on u_x and enter through sigma_yy). ``p`` is the mechanical pressure (the
    unknown in 2D/3D, (1 - a tan theta) sigma_yy in the column), ``P`` the effective one of the
    mu(I) law, smooth max(p, p_min)."""

    u: Any
    f: list  # all N concentrations (the last is 1 - sum of the others)
    p: Any
    L: Any = None  # the 3x3 velocity gradient (derivatives off the mesh are zero)
    D: Any = None
    rho_mix: Any = None
    u_plane: Any = None  # the advecting velocity's components along the mesh axes (or None)
    u_adv: Any = None  # the advecting velocity u - u_mesh (u on a fixed mesh)
    sigma_yy: Any = None
    gdot: Any = None
    P: Any = None
    I: Any = None
    mu: Any = None
    phi: Any = None
    a: Any = None
    tau: Any = None
    stress: Any = None
    rho_b: Any = None
    inv_eta: Any = None
    D_f: Any = None
    eta: Any = None  # a Newtonian mixture's viscosity
    fluxes: list = field(default_factory=list)  # J_i of the N - 1 unknown species
    speeds: list = field(default_factory=list)  # their segregation speeds along e_n
    species_velocity: list = field(default_factory=list)  # a_i = u_plane + v_i e_n


def illposed_indicator(I: object, window: tuple[float, float], regularisation: str) -> object:
    """1 where the mu(I) law in use is ill-posed (Barker et al. 2015), else 0: outside the
    window (I_1^N, I_2^N) for the JFP law, above I_2^N with the Barker-Gray regularisation."""
    lo, hi = window
    high = ufl.conditional(ufl.gt(I, hi), 1.0, 0.0)
    if regularisation == "barker-gray-2017":
        return high
    return high + ufl.conditional(ufl.lt(I, lo), 1.0, 0.0)


def constant_values(cfg: Config) -> tuple[dict[str, float], list[float]]:
    """The values of every parameter Constant of :func:`model_constants` and the particle
    masses m_i = rho_i / rho_1, from ``cfg``."""
    rh, sg = cfg.sections["rheology"], cfg.sections["segregation"]
    th = cfg.theta
    vals = {"sin": math.sin(th), "cos": math.cos(th), "tan": math.tan(th),
            "c": sg["c"], "b": sg["b"], "pressure_floor": segregation_pressure_floor(cfg),
            **{k: rh[k] for k in ("mu_s", "mu_m", "I0", "phi_max", "beta", "a_constant",
                                  "shear_rate_eps", "pressure_min")}}
    window = rheology.wellposed_window(rh["mu_s"], rh["mu_m"], rh["I0"])
    vals["bg_I1"] = window[0]
    vals["bg_A"] = rheology.barker_gray_constant(window[0], rh["mu_s"], rh["mu_m"], rh["I0"])
    return {k: float(v) for k, v in vals.items()}, [float(m) for m in cfg.masses]


def model_constants(msh: mesh.Mesh, cfg: Config) -> tuple[dict, list, tuple[float, float]]:
    """Every parameter as a fem.Constant (one compiled form serves all parameter values), the
    particle masses, and the well-posed I window with the Barker-Gray constants bg_I1, bg_A."""
    const = lambda v: fem.Constant(msh, PETSc.ScalarType(v))
    vals, masses = constant_values(cfg)
    rh = cfg.sections["rheology"]
    window = rheology.wellposed_window(rh["mu_s"], rh["mu_m"], rh["I0"])
    return {k: const(v) for k, v in vals.items()}, [const(m) for m in masses], window


def set_constants(par: dict, mass_c: list, cfg: Config) -> tuple[float, float]:
    """Give the Constants of :func:`model_constants` the values of ``cfg`` (the same species
    count), in place: the compiled forms then compute ``cfg``'s model. Returns the well-posed
    I window of ``cfg``."""
    vals, masses = constant_values(cfg)
    if len(masses) != len(mass_c) or set(vals) != set(par):
        raise ValueError("set_constants: the config has another species count or parameter set")
    for k, v in vals.items():
        par[k].value = v
    for c, m in zip(mass_c, masses, strict=True):
        c.value = m
    rh = cfg.sections["rheology"]
    return rheology.wellposed_window(rh["mu_s"], rh["mu_m"], rh["I0"])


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
