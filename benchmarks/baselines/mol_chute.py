"""Independent method-of-lines peer solver of the 1D periodic-chute segregation model.

This is what a user of the paper's ``pdepe`` approach (Kumawat, Sahu & Tripathi,
arXiv:2407.13412, section 3 and Algorithm 1) would write in Python with SciPy.  It shares
no code with ``feseg``; only the parameter values are the same.  Its purpose is to be a
second, independently written solution of the same equations for cross-checking.

Units and notation
------------------
Lengths in d, times in sqrt(d/g), velocities in sqrt(g d), so ``d = g = 1``.  Species
differ only in density; ``R_i = rho_i / rho_L`` are the density ratios to the lightest
species, the light material density is ``rho_L = 6/pi`` so the particle masses are
``m_i = rho_i pi d^3 / 6 = R_i``.  ``y`` runs from the base (0) to the free surface (h).

Model (N >= 1 species; unknowns v(y, t) and N - 1 of the concentrations f_i(y, t))
-------------------------------------------------------------------------------------
Species transport, zero total flux at y = 0 and y = h::

    df_i/dt = d/dy [ g cos(th) / (c pi eta d) * sum_j (m_i - m_j) f_j f_i
                     + b |gdot| d^2 df_i/dy ]

Momentum, v(0) = 0 and tau(h) = 0::

    phi rho_mix dv/dt = phi rho_mix g sin(th) + d/dy( mu(I) P sgn(gdot) )

Closures::

    gdot = dv/dy,   1/eta = |gdot| / (mu(I) P),   rho_mix = sum_i rho_i f_i
    P(y) = g cos(th) (1 - a(I) tan(th)) M(y),     M(y) = int_y^h phi rho_mix dy'
    a(I) = (0.35 - 0.27 I) / 3,   I = |gdot| d / sqrt(P / rho_mix)
    mu(I) = mu_s + (mu_m - mu_s) / (1 + I0 / I),  phi = phi_max - beta I
    h(t) = h_min phi_max / mean(phi)

Discretisation
--------------
* Finite volumes on ``n`` uniform cells of width ``dy = h/n``; ``f`` and ``v`` are
  cell-centred.  All flux quantities (gdot, rho_mix, M, P, I, mu, eta, D) live on the
  faces ``y_k = k dy``, k = 0..n-1, as in pdepe (which evaluates its flux ``L`` between
  nodes).  At the base the ghost value v = 0 sits on the face: ``gdot_0 = v_0 / (dy/2)``.
  The top face carries P = 0, hence tau = 0 and zero species flux.
* ``phi`` in a cell uses the mean of the I of its two faces (the top cell uses its lower
  face), and the cell mass is ``phi_k rho_k dy``; ``M`` on face k is the sum of the cell
  masses above it.  In steady flow this makes I = I_theta uniform on every face, exactly.
* Local P-I coupling: with ``A = g cos(th) M``, ``s = sqrt(P)`` and ``G = |gdot| d
  sqrt(rho_mix)`` the relation P = A (1 - a(G/s) tan th) is the cubic
  ``s^3 - A alpha0 s - A alpha1 G = 0`` (alpha0 = 1 - 0.35 tan/3, alpha1 = 0.27 tan/3),
  which has exactly one positive root.  It is solved to round-off by a fixed number of
  Newton steps started from an upper bound (monotone convergence), so the RHS is smooth.
* Species fluxes use Scharfetter-Gummel (exponential) fitting, which is exact for a
  locally constant drift and diffusivity, reduces to central differences at small cell
  Peclet number and to upwinding at large: near the free surface P -> 0 and the cell
  Peclet number ``Pe = g cos (m_i - m_mix) dy / (c pi mu P b d^3)`` reaches about 5 at
  200 cells, where central differences would oscillate.  Note |gdot| cancels in Pe.
  The lightest species is the implicit one (f = 1 - sum of the others): it dominates at
  the surface, where the solved (heavier) species go to zero and the exponential fit
  keeps them positive.
* Regularisation: ``|gdot|_eps = sqrt(gdot^2 + eps^2)`` and ``sgn_eps(gdot) = gdot /
  |gdot|_eps`` (eps = 1e-4 by default), used everywhere (I, 1/eta, D, tau).  At rest this
  is a very viscous fluid (viscosity mu_s P / eps) rather than a yield stress; the stiff
  BDF integrator does not mind.  P gets a small additive floor ``p_floor`` (only matters
  if a face ever had no mass above it, which the face layout avoids).

Time integration and the layer height
-------------------------------------
``scipy.integrate.solve_ivp(method="BDF")`` with a sparse finite-difference Jacobian
(see below).  Following Algorithm 1 of the paper, the grid is rescaled to h(t)
between integration intervals while the nodal values are kept: the solver integrates
over intervals of length ``h_update_interval`` (default 1.0; the paper uses its output
step 0.1) with h frozen, then sets h = h_min phi_max / mean(phi) from the current state
and continues (each interval is a fresh solve_ivp call, started with the last accepted
step size of the previous one).  This is a first-order splitting in time, O(interval):
on 100 cells, v_avg during spin-up (t <= 300) moves by ~1e-4 (relative) between intervals
1.0 and 0.1, and by ~2e-3 at interval 10; the binary y_com at t = 6000 moves by ~1e-4 d
between intervals 1 and 50.  Diagnostics at time t use h(t) = h_min phi_max / mean(phi)
of the state at t (at interval ends this is the height the next interval uses).

Pressure in the Jacobian (``pressure=`` option)
-----------------------------------------------
P contains the column integral M, which couples each cell to every cell above it, so the
exact Jacobian is block upper-Hessenberg (row k depends on columns >= k - 1) and no
columns can be grouped for finite differencing.  Two treatments are provided:

* ``"lagged"`` (default): the cell masses ``phi rho_mix dy`` that make up M are taken
  from the state at the start of each h-interval and extrapolated linearly in time over
  the interval, at the rate d(phi rho_mix)/dt measured over the previous interval (on a
  fixed grid); ``extrapolate_mass=False`` freezes them instead, like h.  The local P-I
  relation (a(I), I) stays fully implicit.  The RHS is then local in y and its Jacobian
  is block tridiagonal (3-point stencil), differenced in 3 N + 1 RHS evaluations by a
  3-colouring of the cells (``ColouredJacobian``; ``jacobian="sparsity"`` hands the same
  pattern to solve_ivp's ``jac_sparsity`` instead, which is slower only because it
  re-colours the pattern at every solve_ivp call).  Steady states are unchanged (lagged
  = current once steady).  With the extrapolation, lagged and coupled runs agree to
  ~1e-5 in v_avg at interval 1.0 (frozen masses: ~6e-4 during spin-up).
* ``"coupled"``: M is rebuilt from the current state in every RHS evaluation (the
  implicit phi(I) - M relation down the column is solved by ``n_fixed_point``
  fixed-point sweeps, contraction factor about beta I / (2 phi) ~ 0.03), with the full
  upper-Hessenberg pattern.  Costs ~n N RHS evaluations per Jacobian; use it to check
  that lagging is harmless (see ``test_mol_chute.py``).

The agreement test between this peer solver and feseg itself lives in ``tests/`` of the
main package (written by the lead), not here.
"""

from __future__ import annotations

import argparse
import itertools
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

if TYPE_CHECKING:
    from scipy.optimize import OptimizeResult

FloatArray = NDArray[np.float64]
#: diagnostics of one output time: (h(t), v_avg, y_com (N,), f (N, n)), see _diagnostics
Record = tuple[float, float, FloatArray, FloatArray]

# Rheology and dilatancy (paper table 1), gravity and diameter scales.
MU_S: float = float(np.tan(np.radians(20.16)))
MU_M: float = float(np.tan(np.radians(37.65)))
I0: float = 0.434
PHI_MAX: float = 0.59
BETA: float = 0.16
RHO_L: float = 6.0 / np.pi
G: float = 1.0
D_P: float = 1.0

_NEWTON_STEPS = 3  # from an upper bound: relative residual < 1e-13 for I < 5
_DIAG_SWEEPS = 10  # converged phi-M column sweeps for h updates and diagnostics


@dataclass(frozen=True)
class LaggedMass:
    """Cell masses phi rho_mix dy used for M within one h-interval (``pressure="lagged"``).

    ``m(t) = m0 + (t - t0) rate``: frozen (rate = 0) or linearly extrapolated from the
    change over the previous interval, which makes the lag error second order.
    """

    m0: FloatArray
    rate: FloatArray
    t0: float

    def at(self, t: float) -> FloatArray:
        """Cell masses at time t."""
        return self.m0 + (t - self.t0) * self.rate


@dataclass(frozen=True)
class ChuteModel:
    """Parameters of one run, with species sorted so that the lightest is last.

    Attributes:
        theta: inclination (rad).
        ratios: density ratios R_i, heaviest first, lightest last (implicit species).
        n: number of cells.
        c, b: drag and diffusion coefficients.
        eps: shear-rate regularisation.
        p_floor: additive pressure floor.
        n_fixed_point: column sweeps of the phi-M relation (``pressure="coupled"``).
    """

    theta: float
    ratios: FloatArray
    n: int
    c: float
    b: float
    eps: float
    p_floor: float
    n_fixed_point: int

    @property
    def nspec(self) -> int:
        return int(self.ratios.size)

    @property
    def masses(self) -> FloatArray:
        """Particle masses m_i = rho_i pi d^3 / 6 = R_i (units of m_L)."""
        return self.ratios * 1.0

    @property
    def rho(self) -> FloatArray:
        """Material densities rho_i = (6/pi) R_i."""
        return RHO_L * self.ratios

    # ------------------------------------------------------------------ state helpers
    def split(self, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """State vector -> (f of all N species, shape (N, n); v, shape (n,))."""
        n, ns = self.n, self.nspec
        fs = u[: (ns - 1) * n].reshape(ns - 1, n)
        f = np.vstack([fs, 1.0 - fs.sum(axis=0, keepdims=True)])
        return f, u[(ns - 1) * n :]

    def join(self, f: FloatArray, v: FloatArray) -> FloatArray:
        """(f of all N species, v) -> state vector (drops the lightest species)."""
        return np.concatenate([np.asarray(f)[:-1].ravel(), np.asarray(v)])

    # ---------------------------------------------------------------- local closures
    def mu(self, inertial: FloatArray) -> FloatArray:
        """JFP friction mu(I) = mu_s + (mu_m - mu_s) I / (I + I0)."""
        return MU_S + (MU_M - MU_S) * inertial / (inertial + I0)

    def pressure(self, mass_above: FloatArray, g_scaled: FloatArray) -> FloatArray:
        """Solve P = g cos(th) (1 - a(I) tan(th)) M with I = G / sqrt(P) for P.

        With s = sqrt(P), A = g cos(th) M, p = A alpha0, q = A alpha1 G: s^3 - p s - q = 0.
        Newton from the upper bound s0 = sqrt(p) + q / (2 p) converges monotonically
        (the cubic is convex and increasing for s >= sqrt(p)).
        """
        tan = np.tan(self.theta)
        a_cap = G * np.cos(self.theta) * mass_above + self.p_floor
        p = a_cap * (1.0 - 0.35 * tan / 3.0)
        q = a_cap * (0.27 * tan / 3.0) * g_scaled
        s = np.sqrt(p) + q / (2.0 * p)
        for _ in range(_NEWTON_STEPS):
            s = s - (s**3 - p * s - q) / (3.0 * s**2 - p)
        return s**2

    def faces(
        self, f: FloatArray, v: FloatArray, h: float
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Face shear rate, regularised |gdot|, face rho_mix and cell rho_mix.

        Faces k = 0..n-1 sit at y = k dy (the top face, P = 0, is handled by the callers).
        """
        dy = h / self.n
        rho_c = self.rho @ f
        gdot = np.empty(self.n)
        gdot[0] = v[0] / (0.5 * dy)
        gdot[1:] = np.diff(v) / dy
        rho_f = np.empty(self.n)
        rho_f[0] = rho_c[0]
        rho_f[1:] = 0.5 * (rho_c[1:] + rho_c[:-1])
        return gdot, np.sqrt(gdot**2 + self.eps**2), rho_f, rho_c

    def column(
        self,
        f: FloatArray,
        v: FloatArray,
        h: float,
        cell_mass: FloatArray | None = None,
        phi_guess: FloatArray | None = None,
        sweeps: int | None = None,
    ) -> dict[str, FloatArray]:
        """Pressure, inertial number, friction and packing on faces/cells.

        Args:
            f, v: concentrations (N, n) and velocity (n,).
            h: layer height of the grid.
            cell_mass: frozen cell masses phi rho_mix dy (lagged pressure), or None to
                build them from the current state by fixed-point sweeps.
            phi_guess: starting cell phi for those sweeps (default phi_max).
            sweeps: number of sweeps (default ``n_fixed_point``).
        """
        dy = h / self.n
        gdot, agd, rho_f, rho_c = self.faces(f, v, h)
        g_scaled = agd * D_P * np.sqrt(rho_f)

        def from_mass(m: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
            mass_above = np.cumsum(m[::-1])[::-1]
            p = self.pressure(mass_above, g_scaled)
            inertial = g_scaled / np.sqrt(p)
            i_cell = np.empty(self.n)
            i_cell[:-1] = 0.5 * (inertial[:-1] + inertial[1:])
            i_cell[-1] = inertial[-1]
            return p, inertial, PHI_MAX - BETA * i_cell

        if cell_mass is not None:
            p, inertial, phi = from_mass(cell_mass)
        else:
            phi = np.full(self.n, PHI_MAX) if phi_guess is None else phi_guess
            for _ in range(self.n_fixed_point if sweeps is None else sweeps):
                p, inertial, phi = from_mass(phi * rho_c * dy)
        return {
            "gdot": gdot,
            "agd": agd,
            "rho_f": rho_f,
            "rho_c": rho_c,
            "P": p,
            "I": inertial,
            "mu": self.mu(inertial),
            "phi": phi,
        }

    # ------------------------------------------------------------------------ RHS
    def rhs(
        self,
        t: float,
        u: FloatArray,
        h: float,
        lag: LaggedMass | None,
        phi_guess: FloatArray | None,
    ) -> FloatArray:
        """Semi-discrete right-hand side d(state)/dt on a grid of height h.

        ``lag`` gives the column cell masses (lagged pressure); with None they are built
        from the state, starting the column sweeps from ``phi_guess``.

        Momentum (cell k, faces k and k+1, tau_n = 0)::

            dv_k/dt = g sin(th) + (tau_{k+1} - tau_k) / (phi_k rho_k dy),
            tau = mu(I) P sgn_eps(gdot)

        Species (zero flux F_0 = F_n = 0; face k between cells k-1 and k)::

            df_k/dt = (F_{k+1} - F_k) / dy,
            F = (D/dy) [B(-Pe) f_k - B(Pe) f_{k-1}],   B(x) = x / (e^x - 1),
            D = b |gdot|_eps d^2,  Pe = g cos(th) (m_i - m_mix) dy / (c pi mu P b d^3)

        which is the exponentially fitted form of F = K f_i (m_i - m_mix) + D df_i/dy,
        K = g cos(th) / (c pi eta d) with 1/eta = |gdot|_eps / (mu P).
        """
        n = self.n
        dy = h / n
        f, v = self.split(u)
        cell_mass = None if lag is None else lag.at(t)
        col = self.column(f, v, h, cell_mass=cell_mass, phi_guess=phi_guess)

        tau = np.zeros(n + 1)
        tau[:n] = col["mu"] * col["P"] * col["gdot"] / col["agd"]
        dvdt = G * np.sin(self.theta) + np.diff(tau) / (col["phi"] * col["rho_c"] * dy)

        if self.nspec == 1:
            return dvdt

        fs = f[:-1]
        f_face = 0.5 * (f[:, 1:] + f[:, :-1])
        m_mix = self.masses @ f_face
        p_i = col["P"][1:]
        mu_i = col["mu"][1:]
        diff_face = self.b * col["agd"][1:] * D_P**2
        pe = (
            G
            * np.cos(self.theta)
            * (self.masses[:-1, None] - m_mix[None, :])
            * dy
            / (self.c * np.pi * mu_i * p_i * self.b * D_P**3)
        )
        flux = np.zeros((self.nspec - 1, n + 1))
        flux[:, 1:n] = (diff_face / dy) * (
            _bernoulli(-pe) * fs[:, 1:] - _bernoulli(pe) * fs[:, :-1]
        )
        dfdt = np.diff(flux, axis=1) / dy
        return np.concatenate([dfdt.ravel(), dvdt])

    def sparsity(self, pressure: str) -> sp.csr_matrix:
        """Jacobian pattern: block tridiagonal (lagged P) or block upper-Hessenberg."""
        nv = self.nspec  # N - 1 species + velocity
        if pressure == "lagged":
            block = sp.diags([1.0, 1.0, 1.0], [-1, 0, 1], shape=(self.n, self.n))
        else:
            block = sp.csr_matrix(np.triu(np.ones((self.n, self.n)), -1))
        return sp.csr_matrix(sp.kron(np.ones((nv, nv)), block))


class ColouredJacobian:
    """Forward-difference Jacobian of the lagged-pressure RHS by a 3-colouring of cells.

    The RHS row of cell k depends only on cells k-1, k, k+1, so perturbing one variable in
    all cells k = c (mod 3) at once gives 3 N RHS evaluations per Jacobian and each
    difference quotient belongs to exactly one column of the pattern.  This is what
    ``jac_sparsity`` does inside solve_ivp, without re-colouring the pattern at every
    solve_ivp call and without the step-size bookkeeping of scipy's ``num_jac``.
    """

    def __init__(self, model: ChuteModel) -> None:
        self.model = model
        pattern = model.sparsity("lagged").tocoo()
        n = model.n
        self.rows, self.cols = pattern.row, pattern.col
        variable, cell = np.divmod(np.arange(model.nspec * n), n)
        self.colour = 3 * variable + cell % 3
        self.shape = pattern.shape
        self.nfev = 0  # RHS evaluations spent here (solve_ivp does not see them)

    def __call__(
        self,
        t: float,
        u: FloatArray,
        h: float,
        lag: LaggedMass | None,
        phi_guess: FloatArray | None,
    ) -> sp.csc_matrix:
        """J = dF/du at (t, u) as a sparse matrix."""
        f0 = self.model.rhs(t, u, h, lag, phi_guess)
        delta = np.sqrt(np.finfo(float).eps) * np.maximum(np.abs(u), 1.0)
        diffs = np.empty((self.colour.max() + 1, u.size))
        for group in range(diffs.shape[0]):  # 3 N evaluations, not a loop over cells
            step = np.where(self.colour == group, delta, 0.0)
            diffs[group] = self.model.rhs(t, u + step, h, lag, phi_guess) - f0
        self.nfev += 1 + diffs.shape[0]
        vals = diffs[self.colour[self.cols], self.rows] / delta[self.cols]
        return sp.csc_matrix((vals, (self.rows, self.cols)), shape=self.shape)


def _bernoulli(x: FloatArray) -> FloatArray:
    """B(x) = x / (e^x - 1), with B(0) = 1, evaluated stably."""
    x = np.clip(x, -700.0, 700.0)
    small = np.abs(x) < 1e-6
    xs = np.where(small, 1.0, x)
    return np.where(small, 1.0 - 0.5 * x, xs / np.expm1(xs))


def initial_profiles(
    ratios: FloatArray,
    composition: FloatArray,
    initial: str | ArrayLike,
    y: FloatArray,
    h: float,
    width: float,
) -> FloatArray:
    """Initial concentrations, shape (N, n), in the order of ``ratios``.

    * ``"mixed"``: f_i = composition_i everywhere.
    * ``"heavy_base"`` / ``"light_base"``: layers ordered by decreasing / increasing
      density from the base, the k-th layer from the base (k = 1..N) of thickness
      composition h, between Y_{k-1} and Y_k, joined by sigmoids of width w::

          f = U_{k-1}(y) - U_k(y),   U_j(y) = S((y - Y_j) / w),   S(x) = 1 / (1 + e^-x),

      with U_0 = 1 and U_N = 0 (no interface at y = 0 or h), so that sum_i f_i = 1.

    * an array of shape (N, n): used as given.
    """
    nspec = ratios.size
    if not isinstance(initial, str):
        f = np.asarray(initial, dtype=float)
        if f.shape != (nspec, y.size):
            raise ValueError(f"initial profile must have shape {(nspec, y.size)}")
        return f
    if initial == "mixed":
        return np.repeat(composition[:, None], y.size, axis=1)
    if initial not in ("heavy_base", "light_base"):
        raise ValueError(f"unknown initial state {initial!r}")
    order = np.argsort(-ratios if initial == "heavy_base" else ratios, kind="stable")
    tops = h * np.cumsum(composition[order])
    above = np.empty((nspec + 1, y.size))  # U_j: about 1 above interface j, 0 below
    above[0] = 1.0
    above[-1] = 0.0
    above[1:-1] = 0.5 * (1.0 + np.tanh(0.5 * (y[None, :] - tops[:-1, None]) / width))
    f = np.empty((nspec, y.size))
    f[order] = above[:-1] - above[1:]
    return f


def _diagnostics(
    model: ChuteModel, u: FloatArray, h_grid: float, h_min: float
) -> tuple[float, float, FloatArray, FloatArray]:
    """(h(t), v_avg, y_com (N,), f (N, n)) of a state living on a grid of height h_grid.

    h(t) = h_min phi_max / mean(phi) with phi from the exact (converged) column relation;
    y_com,i = int y phi f_i dy / int phi f_i dy on cell centres of that h(t).
    """
    f, v = model.split(u)
    col = model.column(f, v, h_grid, sweeps=_DIAG_SWEEPS)
    phi = col["phi"]
    h_t = h_min * PHI_MAX / phi.mean()
    y = (np.arange(model.n) + 0.5) * h_t / model.n
    w = phi * f
    ycom = (w * y).sum(axis=1) / w.sum(axis=1)
    return h_t, float(v.mean()), ycom, f


def _checked_species(
    density_ratios: ArrayLike, composition: ArrayLike, pressure: str, jacobian: str
) -> tuple[FloatArray, FloatArray]:
    """(R_i, composition) as 1D arrays in the user's order, after checking the options.

    Raises ValueError unless both have the same length, the composition sums to 1 and
    ``pressure`` / ``jacobian`` are known.
    """
    ratios_in = np.atleast_1d(np.asarray(density_ratios, dtype=float))
    comp_in = np.atleast_1d(np.asarray(composition, dtype=float))
    if ratios_in.shape != comp_in.shape:
        raise ValueError("density_ratios and composition must have the same length")
    if not np.isclose(comp_in.sum(), 1.0):
        raise ValueError("composition must sum to 1")
    if pressure not in ("lagged", "coupled"):
        raise ValueError("pressure must be 'lagged' or 'coupled'")
    if jacobian not in ("coloured", "sparsity"):
        raise ValueError("jacobian must be 'coloured' or 'sparsity'")
    return ratios_in, comp_in


def _sorted_model(
    theta_deg: float,
    ratios_in: FloatArray,
    cells: int,
    c: float,
    b: float,
    eps: float,
    p_floor: float,
    n_fixed_point: int,
) -> tuple[ChuteModel, NDArray[np.intp], NDArray[np.intp]]:
    """(model with species heaviest first, lightest last, the implicit one; the permutation
    user -> internal order; its inverse)."""
    perm = np.argsort(-ratios_in, kind="stable")
    inv = np.argsort(perm)
    model = ChuteModel(
        theta=float(np.radians(theta_deg)),
        ratios=ratios_in[perm],
        n=int(cells),
        c=c,
        b=b,
        eps=eps,
        p_floor=p_floor,
        n_fixed_point=n_fixed_point,
    )
    return model, perm, inv


def _time_grid(
    t_end: float, h_update_interval: float, output_times: ArrayLike | None
) -> tuple[FloatArray, FloatArray]:
    """(interval bounds 0, dt_h, 2 dt_h, ..., t_end; sorted output times in [0, t_end]).

    The output times default to the interval bounds.
    """
    n_int = max(1, int(np.ceil(t_end / h_update_interval - 1e-9)))
    bounds = np.minimum(np.arange(n_int + 1) * h_update_interval, t_end)
    t_out = bounds.copy() if output_times is None else np.asarray(output_times, dtype=float)
    t_out = np.unique(t_out[(t_out >= 0.0) & (t_out <= t_end)])
    return bounds, t_out


def _jacobian_options(model: ChuteModel, pressure: str, jacobian: str) -> dict[str, object]:
    """solve_ivp keywords for the Jacobian: own 3-colour differences (lagged P only) or
    solve_ivp's ``jac_sparsity`` with the pattern of ``pressure``."""
    if jacobian == "coloured" and pressure == "lagged":
        return {"jac": ColouredJacobian(model)}
    return {"jac_sparsity": model.sparsity(pressure)}


def _lagged_mass(
    col: dict[str, FloatArray], bulk_rate: FloatArray, dy: float, t0: float, extrapolate: bool
) -> LaggedMass:
    """Column cell masses of one interval: m(t) = phi rho_mix dy + (t - t0) rate dy, with
    rate = d(phi rho_mix)/dt of the previous interval (or 0 if not ``extrapolate``)."""
    return LaggedMass(
        m0=col["phi"] * col["rho_c"] * dy,
        rate=bulk_rate * dy if extrapolate else np.zeros(bulk_rate.size),
        t0=float(t0),
    )


def _integrate_interval(
    model: ChuteModel,
    u: FloatArray,
    span: tuple[float, float],
    h: float,
    lag: LaggedMass | None,
    phi_guess: FloatArray,
    first_step: float | None,
    dense: bool,
    solver_options: dict[str, object],
) -> OptimizeResult:
    """One solve_ivp BDF call over ``span`` = (t0, t1) with h (and ``lag``) frozen.

    ``first_step`` (the last accepted step of the previous interval) is capped at t1 - t0;
    ``solver_options`` holds rtol, atol and the Jacobian keywords.  Raises RuntimeError if
    the integration fails.
    """
    t0, t1 = span
    sol = solve_ivp(
        model.rhs,
        (t0, t1),
        u,
        method="BDF",
        **solver_options,
        args=(h, lag, phi_guess),
        dense_output=dense,
        first_step=None if first_step is None else min(first_step, t1 - t0),
    )
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed on [{t0}, {t1}]: {sol.message}")
    return sol


def _rescale_height(
    model: ChuteModel,
    u: FloatArray,
    h: float,
    h_min: float,
    col: dict[str, FloatArray],
    duration: float,
) -> tuple[dict[str, FloatArray], FloatArray, float]:
    """Algorithm 1 at an interval end: h = h_min phi_max / mean(phi), nodal values kept.

    Returns the column on the new grid, the rate d(phi rho_mix)/dt over the interval just
    ended (on its fixed grid, from its start column ``col``) and the new h.
    """
    col_end = model.column(*model.split(u), h, sweeps=_DIAG_SWEEPS)
    bulk_rate = (col_end["phi"] * col_end["rho_c"] - col["phi"] * col["rho_c"]) / duration
    h = h_min * PHI_MAX / col_end["phi"].mean()
    col = model.column(*model.split(u), h, sweeps=_DIAG_SWEEPS)
    return col, bulk_rate, h


def _march(
    model: ChuteModel,
    u: FloatArray,
    h: float,
    h_min: float,
    bounds: FloatArray,
    t_out: FloatArray,
    solver_options: dict[str, object],
    lagged: bool,
    extrapolate_mass: bool,
) -> tuple[FloatArray, float, list[float], list[Record], dict[str, int]]:
    """Integrate interval by interval over ``bounds``, h frozen within each (Algorithm 1).

    Records the diagnostics (:func:`_diagnostics`) at ``t_out``.  Returns the final state
    and h, the recorded times and diagnostics, and the summed solve_ivp statistics.
    """
    stats = {"nfev": 0, "njev": 0, "nlu": 0}
    rec_t: list[float] = []
    rec: list[Record] = []

    def record(t: float, state: FloatArray, h_grid: float) -> None:
        rec_t.append(t)
        rec.append(_diagnostics(model, state, h_grid, h_min))

    if t_out.size and t_out[0] == 0.0:
        record(0.0, u, h)
    first_step: float | None = None
    lag: LaggedMass | None = None
    bulk_rate = np.zeros(model.n)  # d(phi rho_mix)/dt over the previous interval, fixed grid
    col = model.column(*model.split(u), h, sweeps=_DIAG_SWEEPS)
    for t0, t1 in itertools.pairwise(bounds):
        if lagged:
            lag = _lagged_mass(col, bulk_rate, h / model.n, t0, extrapolate_mass)
        inside = t_out[(t_out > t0) & (t_out <= t1)]
        sol = _integrate_interval(
            model, u, (t0, t1), h, lag, col["phi"], first_step, inside.size > 0, solver_options
        )
        for key in stats:
            stats[key] += int(getattr(sol, key))
        steps = np.diff(sol.t)
        first_step = float(steps[-2] if steps.size > 1 else steps[-1])
        for t in inside:
            record(float(t), sol.y[:, -1] if t == t1 else sol.sol(t), h)
        u = sol.y[:, -1]
        col, bulk_rate, h = _rescale_height(model, u, h, h_min, col, t1 - t0)
    return u, h, rec_t, rec, stats


def _results(
    model: ChuteModel,
    u: FloatArray,
    h: float,
    rec_t: list[float],
    rec: list[Record],
    stats: dict[str, int],
    inv: NDArray[np.intp],
    start: float,
) -> dict[str, FloatArray]:
    """The dict returned by :func:`solve`, species back in the user's order (``inv``)."""
    n = model.n
    f, v = model.split(u)
    return {
        "t": np.asarray(rec_t),
        "h": np.array([r[0] for r in rec]),
        "v_avg": np.array([r[1] for r in rec]),
        "ycom": np.array([r[2][inv] for r in rec]).reshape(len(rec), -1),
        "f_hist": np.array([r[3][inv] for r in rec]).reshape(len(rec), model.nspec, n),
        "y": (np.arange(n) + 0.5) * h / n,
        "f": f[inv],
        "v": v.copy(),
        "wall_s": np.float64(time.perf_counter() - start),
        "nfev": np.int64(stats["nfev"]),
        "njev": np.int64(stats["njev"]),
        "nlu": np.int64(stats["nlu"]),
    }


def solve(
    theta_deg: float = 25.0,
    density_ratios: ArrayLike = (1.0, 2.0),
    composition: ArrayLike = (0.5, 0.5),
    initial: str | ArrayLike = "mixed",
    t_end: float = 6000.0,
    cells: int = 200,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    c: float = 3.0,
    b: float = 0.041,
    h_min: float = 24.0,
    output_times: ArrayLike | None = None,
    h_update_interval: float = 1.0,
    pressure: Literal["lagged", "coupled"] = "lagged",
    eps: float = 1e-4,
    p_floor: float = 1e-10,
    width: float = 0.5,
    n_fixed_point: int = 4,
    jacobian: Literal["coloured", "sparsity"] = "coloured",
    extrapolate_mass: bool = True,
) -> dict[str, FloatArray]:
    """Integrate the 1D chute model from rest and return histories and final profiles.

    Args:
        theta_deg: inclination in degrees.
        density_ratios: R_i = rho_i / rho_L for each species (any order, N >= 1).
        composition: overall volume fractions (sum 1), same order.
        initial: "mixed", "heavy_base", "light_base" or an (N, n) array of f.
        t_end: final time (units sqrt(d/g)).
        cells: number of finite-volume cells n.
        rtol, atol: solve_ivp tolerances.
        c, b: Stokes drag coefficient and diffusion prefactor.
        h_min: settled layer height (at phi_max).
        output_times: times at which to record diagnostics (default: every h update,
            0, dt_h, 2 dt_h, ..., t_end).
        h_update_interval: length of the intervals with frozen h (and frozen column mass
            for ``pressure="lagged"``).
        pressure: "lagged" (banded Jacobian) or "coupled" (full column pattern).
        eps: regularisation of |gdot| and sgn(gdot).
        p_floor: additive floor on P.
        width: sigmoid width (in d) of layered initial states.
        n_fixed_point: column sweeps of the phi-M relation in ``pressure="coupled"``.
        jacobian: "coloured" (own 3-colour finite differences, lagged pressure only) or
            "sparsity" (solve_ivp's ``jac_sparsity``; always used for "coupled").
        extrapolate_mass: with ``pressure="lagged"``, extrapolate the column cell masses
            linearly in time over each interval from the previous one (default), instead
            of freezing them.

    Returns:
        dict with "t", "h", "v_avg" (n_t,), "ycom" (n_t, N), "f_hist" (n_t, N, n), the
        final "y" (n,), "f" (N, n), "v" (n,), and solver statistics "wall_s", "nfev",
        "njev", "nlu" (summed over all intervals).  Species keep the user's order.
    """
    start = time.perf_counter()
    ratios_in, comp_in = _checked_species(density_ratios, composition, pressure, jacobian)
    model, perm, inv = _sorted_model(theta_deg, ratios_in, cells, c, b, eps, p_floor, n_fixed_point)
    h = float(h_min)
    y0 = (np.arange(model.n) + 0.5) * h / model.n
    f0 = initial_profiles(ratios_in, comp_in, initial, y0, h, width)[perm]
    u = model.join(f0, np.zeros(model.n))
    bounds, t_out = _time_grid(t_end, h_update_interval, output_times)
    jac_options = _jacobian_options(model, pressure, jacobian)
    solver_options = {"rtol": rtol, "atol": atol, **jac_options}
    u, h, rec_t, rec, stats = _march(
        model, u, h, h_min, bounds, t_out, solver_options, pressure == "lagged", extrapolate_mass
    )
    if "jac" in jac_options:
        stats["nfev"] += jac_options["jac"].nfev
    return _results(model, u, h, rec_t, rec, stats, inv, start)


def main() -> None:
    """CLI: run the main case and print the final centres of mass and the wall time."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--theta", type=float, default=25.0)
    parser.add_argument("--ratios", type=float, nargs="+", default=[1.0, 2.0])
    parser.add_argument("--composition", type=float, nargs="+", default=[0.5, 0.5])
    parser.add_argument("--initial", default="mixed")
    parser.add_argument("--t-end", type=float, default=6000.0)
    parser.add_argument("--cells", type=int, default=200)
    parser.add_argument("--h-update-interval", type=float, default=1.0)
    parser.add_argument("--pressure", choices=["lagged", "coupled"], default="lagged")
    args = parser.parse_args()
    res = solve(
        theta_deg=args.theta,
        density_ratios=tuple(args.ratios),
        composition=tuple(args.composition),
        initial=args.initial,
        t_end=args.t_end,
        cells=args.cells,
        h_update_interval=args.h_update_interval,
        pressure=args.pressure,
    )
    h_end = res["h"][-1]
    for ratio, yc in zip(args.ratios, res["ycom"][-1], strict=True):
        print(f"R = {ratio:g}: y_com = {yc:.4f}  (y_com/h = {yc / h_end:.4f})")
    print(f"h = {h_end:.4f}, v_avg = {res['v_avg'][-1]:.4f}")
    print(
        f"wall = {res['wall_s']:.1f} s, nfev = {res['nfev']}, njev = {res['njev']}, "
        f"nlu = {res['nlu']}"
    )


if __name__ == "__main__":
    main()
