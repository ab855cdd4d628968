"""Fluctuations from the grains: a stochastic species flux consistent with the model's diffusion
(fluctuating hydrodynamics), applied to the cross-section and the box as conservative impulses.

For N same-size species at number density n = phi / V_p (V_p = pi d^3 / 6) the fluxes

    J~_i = sqrt(2 D / n) sum_k (delta_ik - f_i) sqrt(f_k) xi_k,
    <xi_k(r, t) xi_l(r', t')> = delta_kl delta(r - r') delta(t - t') I,

give sum_i J~_i = 0 and <J~_i J~_j> = (2 D / n)(f_i delta_ij - f_i f_j) delta delta: the
multinomial covariance of grains, so that with the diffusive flux -D grad f_i the equilibrium
variance of f in a volume V is the binomial f (1 - f) / (n V) (fluctuation-dissipation). The
cross-section stands for an average over a downslope length L_x (``fluctuations.length_x``): its
n is the areal number density n L_x. The box resolves x (L_x = 1). D = b gdot d^2 is the model's
own diffusivity, so a layer at rest is quiet until it flows.

**Numerics** (``fluctuations.interval`` tau, ``fluctuations.correlation_length`` ell):

* White noise is not smooth in time, so it is not put into the BDF step (its Milne estimate and
  its history would see it as error). At every t_j = j tau the steps land on t_j, and the
  accepted state receives the impulse of the noise over one interval (Ito: its amplitude from
  the state at t_j, the increment independent of it):

      (M + ell^2 K) df_i = sum_q w_q dJ_i(x_q) . grad v(x_q),   dJ_i = J~_i integrated over tau,

  with the Wiener increments drawn at the quadrature points x_q of the residual's rule (variance
  tau / w_q, w_q the physical weight): with ell = 0 their covariance is 2 D s tau times the
  stiffness matrix K, the exact discrete counterpart of the continuum forcing, and the
  stationary covariance of the nodal f under M df = -D K f dt + dW is s M^{-1} (s = f(1 - f) /
  n): the binomial count, seen through the FE mass matrix (a cell average of f has variance
  s m_K^T M^{-1} m_K / |K|^2, m_K = int_K v; a resolved Fourier mode s / A).
* ell > 0 smooths the impulse with the Helmholtz filter (M + ell^2 K)^{-1} M: the modes k << 1/ell
  keep the binomial structure factor, shorter ones get it times (1 + ell^2 k^2)^{-2}. The
  continuum does not describe composition below the grain scale; the filter also bounds the
  relaxation rate of every impulse by D / ell^2, so the step controller can follow the response
  with steps much longer than a grain-scale diffusion time.
* The BDF history is shifted by the impulse (every stored state gets the same df), so BDF2 and
  its error estimate go on across impulses; the outputs interpolate the shifted history.
* The step controller measures the species error through the same filter, (M + ell^2 K)^{-1}
  M e_f: a kicked sharp interface relaxes on the grid scale faster than any useful step, and
  with the raw error the controller would follow every kick (on the demo's case at 1 d cells:
  204 steps and 60 rejections to t = 100 against 82 and 2 with the filter at ell = 1 d).
  Scales below ell are integrated L-stably but not followed in time.
* Both operators conserve every species exactly (the test function 1 has no gradient; K 1 = 0).
  Near f = 0 and 1 the amplitude vanishes, but a discrete impulse can still overshoot there:
  nodal values the impulse takes below min(0, f_before) or above max(1, f_before) are clipped
  (N species: projected onto the simplex), and the inventory clipped off is returned to the
  mixed nodes with the noise's own multinomial weights m_a (diag f_a - f_a f_a^T) lam (zero for
  an absent species and at a pure node; for N = 2 in proportion to m_a f_a (1 - f_a)), scaled
  down where it would leave the bounds, so every species is conserved to round-off. The
  clipped inventory is counted (``clipped``; ``lost``: what could not be returned).
* Reproducible and partition-independent: the Wiener increments are a counter-based hash of
  (seed, interval, original cell index, quadrature point, component, species), so 1 and 2
  ranks and a resumed run draw the same numbers.
* One Brownian path at every time resolution: tau = 64 / 2^k, and the increments of the
  intervals at k + 1 split those at k (Levy's construction, :func:`brownian_increment`), so a
  run at tau / 2 resolves the same noise as the run at tau: the time-resolution study is paired,
  member by member.
"""

from __future__ import annotations

import math

from mpi4py import MPI
from petsc4py import PETSc

import basix.ufl
import numpy as np
import ufl
from dolfinx import fem, la

from feseg.fem.periodic import PeriodicLinearProblem, PeriodicMap, lu_options
from feseg.parallel import SimulationError
from feseg.params import NOISE_BASE_INTERVAL, NOISE_MAX_LEVEL, noise_interval_level

#: volume of a grain of diameter d = 1
GRAIN_VOLUME = math.pi / 6.0
#: the packing fraction below which the number density of the noise amplitude is held
PHI_FLOOR = 0.3
#: rounds of the bounds projection's return of the clipped inventory
PROJECT_ITERATIONS = 8
#: a time within this fraction of tau of a kick time is that kick time
TIME_TOL = 1.0e-6

__all__ = ["BROWNIAN_BASE", "GRAIN_VOLUME", "Fluctuations", "brownian_increment",
           "gaussian_hash", "interval_level"]

_M64 = np.uint64(0xFFFFFFFFFFFFFFFF)


def _splitmix64(x: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser (Steele, Lea & Flood 2014) on uint64 arrays (wrapping arithmetic)."""
    x = (x + np.uint64(0x9E3779B97F4A7C15)) & _M64
    x = ((x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & _M64
    x = ((x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & _M64
    return x ^ (x >> np.uint64(31))


def gaussian_hash(seed: int, event: int, counters: np.ndarray) -> np.ndarray:
    """Standard normal numbers z(seed, event, c) for integer counters c >= 0 (Box-Muller on two
    SplitMix64 hashes): the same value for the same (seed, event, c) on any rank."""
    with np.errstate(over="ignore"):
        key = _splitmix64(np.array([seed], dtype=np.uint64))[0]
        key = _splitmix64(np.array([key ^ np.uint64(event)], dtype=np.uint64))[0]
        c = counters.astype(np.uint64) * np.uint64(2)
        h1 = _splitmix64(c ^ key)
        h2 = _splitmix64((c + np.uint64(1)) ^ key)
    u1 = ((h1 >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0**-53
    u2 = (h2 >> np.uint64(11)).astype(np.float64) * 2.0**-53
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * math.pi * u2)


#: the coarsest noise interval (:data:`feseg.params.NOISE_BASE_INTERVAL`)
BROWNIAN_BASE = NOISE_BASE_INTERVAL


def interval_level(tau: float) -> int:
    """k with tau = BROWNIAN_BASE / 2^k (:func:`feseg.params.noise_interval_level`);
    ValueError if tau is not of that form."""
    k = noise_interval_level(tau)
    if k is None:
        raise ValueError(f"{tau!r} is not {BROWNIAN_BASE:g} / 2^k for an integer "
                         f"0 <= k <= {NOISE_MAX_LEVEL}")
    return k


def brownian_increment(seed: int, m: int, level: int, counters: np.ndarray) -> np.ndarray:
    """Normalised Wiener increments n = dW / sqrt(tau) of interval m = [m tau, (m + 1) tau),
    tau = BROWNIAN_BASE / 2^level, for the independent paths ``counters``: N(0, 1) each, and
    the same path at every level. Levy's construction: the interval at level 0 draws
    n_0 ~ N(0, 1); each halving splits its parent as n = (n_parent +- z) / sqrt(2) with a fresh
    z ~ N(0, 1) of the parent, + for the first half and - for the second, so the two halves sum
    to the parent's increment and are independent of each other."""
    n = gaussian_hash(seed, m >> level, counters)
    for ell in range(1, level + 1):
        parent = m >> (level - ell + 1)
        z = gaussian_hash(seed, (ell << 48) | parent, counters)
        sign = -1.0 if (m >> (level - ell)) & 1 else 1.0
        n = (n + sign * z) / math.sqrt(2.0)
    return n


class Fluctuations:
    """The stochastic species flux of a cross-section or box model (module docstring)."""

    def __init__(self, model: object):
        """Forms and solver on ``model``'s mesh: the impulse's right-hand side, the filter
        M + ell^2 K on the species space, the quadrature weights; compiled once."""
        cfg = model.cfg
        fl = cfg.sections["fluctuations"]
        self.model, self.comm, self.N = model, model.comm, model.N
        self.tau, self.seed = float(fl["interval"]), int(fl["seed"])
        self.level = interval_level(self.tau)
        self.ell = float(fl["correlation_length"])
        self.landing = fl["landing"]
        # the section is an x-average over length_x; the box resolves x
        self.length_x = float(fl["length_x"]) if "x" not in model.MESH_AXES else 1.0
        msh = model.msh
        self.gdim = msh.geometry.dim
        self.qdeg = model.dx.metadata()["quadrature_degree"]
        Qe = basix.ufl.quadrature_element(msh.basix_cell(), value_shape=(self.gdim,),
                                          degree=self.qdeg)
        self.Q = fem.functionspace(msh, Qe)
        self.xi = [fem.Function(self.Q) for _ in range(self.N)]
        self.state = fem.Function(model.W)
        self.Vf, self.f_dofs = model.W.sub(2).collapse()
        self.f_dofs = np.asarray(self.f_dofs).ravel()
        self.df = fem.Function(self.Vf)
        dx = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": self.qdeg})
        v = ufl.TestFunction(self.Q)
        self._w_form = fem.form(ufl.inner(v, ufl.as_vector([1.0] * self.gdim)) * dx)
        self._ell2 = fem.Constant(msh, PETSc.ScalarType(self.ell**2))
        du, dv = ufl.TrialFunction(self.Vf), ufl.TestFunction(self.Vf)
        a = (ufl.inner(du, dv) + self._ell2 * ufl.inner(ufl.grad(du), ufl.grad(dv))) * dx
        L = self._impulse_form(dv, dx)
        self.pm = PeriodicMap(self.Vf, model.periodic_directions())
        self.problem = PeriodicLinearProblem(
            a, L, self.df, [], self.pm, petsc_options_prefix=f"{model.prefix}noise_",
            petsc_options=lu_options(self.comm))
        # the step controller's view of the species error: the same filter, on e
        self._e_in, self._e_out = fem.Function(self.Vf), fem.Function(self.Vf)
        self.error_filter = (PeriodicLinearProblem(
            a, ufl.inner(self._e_in, dv) * dx, self._e_out, [], self.pm,
            petsc_options_prefix=f"{model.prefix}noise_err_",
            petsc_options=lu_options(self.comm)) if self.ell > 0 else None)
        self._setup_counters()
        self._setup_lumped_mass()
        # this process's counts (not checkpointed): the inventory clipped off and returned,
        # the part that could not be returned, the kicks applied
        self.clipped = self.lost = 0.0
        self.impulses = 0

    def _impulse_form(self, dv: object, dx: ufl.Measure) -> ufl.Form:
        """sum_i int dJ_i . grad v_i dx, dJ_i = sqrt(2 D / (n L_x)) sum_k (delta_ik - f_i)
        sqrt(f_k^+) xi_k with xi_k the stored increments (already scaled by sqrt(tau / w_q))."""
        cl = self.model.closures(self.state)
        f = [ufl.min_value(ufl.max_value(fi, 0.0), 1.0) for fi in cl.f]
        # phi(I) = phi_max - beta I can drop toward 0 where I is large (under the lid in the
        # overturn): the noise of a dilute spot is not the dense model's, so n is floored
        n = ufl.max_value(cl.phi, PHI_FLOOR) / GRAIN_VOLUME * self.length_x
        amp = ufl.sqrt(2.0 * ufl.max_value(cl.D_f, 0.0) / n)
        root = [ufl.sqrt(fk) for fk in f]
        form = 0
        for i in range(self.N - 1):
            flux = sum(((1.0 if i == k else 0.0) - f[i]) * root[k] * self.xi[k]
                       for k in range(self.N))
            form += amp * ufl.inner(flux, ufl.grad(dv[i])) * dx
        return form

    def _setup_counters(self) -> None:
        """The hash counter of every owned quadrature value: (cell, point, component, species)
        with the original (input) cell index, and the owned quadrature dofs."""
        msh = self.model.msh
        tdim = msh.topology.dim
        n_cells = msh.topology.index_map(tdim).size_local
        self.n_cells_global = msh.topology.index_map(tdim).size_global
        orig = np.asarray(msh.topology.original_cell_index[:n_cells], dtype=np.int64)
        dofs = np.asarray(self.Q.dofmap.list[:n_cells], dtype=np.int64)  # (cells, nq)
        self.nq = dofs.shape[1]
        bs = self.gdim
        self._qidx = (dofs[:, :, None] * bs + np.arange(bs)[None, None, :]).ravel()
        point = np.arange(self.nq)[None, :, None]
        comp = np.arange(bs)[None, None, :]
        self._base = ((orig[:, None, None] * self.nq + point) * bs + comp).ravel()

    def _setup_lumped_mass(self) -> None:
        """m_a = int v_a of the species nodes (exact integrals of Lagrange fields:
        int f = sum_a m_a f_a), at the reference height; rescaled with h at use."""
        v = ufl.TestFunction(self.Vf)
        m = fem.assemble_vector(fem.form(v[0] * ufl.dx(domain=self.model.msh)))
        m.scatter_reverse(la.InsertMode.add)
        m.scatter_forward()
        bs = self.Vf.dofmap.index_map_bs
        self._m_ref, self._m_h = m.array[::bs].copy(), self.model.h
        self._n_owned_nodes = self.Vf.dofmap.index_map.size_local

    @property
    def node_mass(self) -> np.ndarray:
        """m_a = int v_a of the species nodes (owned, then ghosts) at the reference height."""
        return self._m_ref

    def smoothed_error(self, e_f: np.ndarray) -> np.ndarray:
        """(M + ell^2 K)^{-1} M e_f: the species error as the step controller sees it. The
        grains' noise is resolved down to ell, and the response of a kicked sharp interface
        on the grid scale below it is integrated (L-stably) but not followed in time; without
        the filter (ell = 0) e_f itself. Collective."""
        if self.error_filter is None:
            return e_f
        self._e_in.x.array[:] = e_f
        self._e_out.x.array[:] = 0.0
        self.error_filter.solve()
        if self.error_filter.solver.getConvergedReason() <= 0:
            return e_f  # judged unfiltered (stricter) rather than not at all
        return self._e_out.x.array.copy()

    def next_time(self, t: float) -> float:
        """The first kick time t_j = j tau after t (t within TIME_TOL tau of a kick time counts
        as that time, as in :meth:`due`)."""
        return (math.floor(t / self.tau + TIME_TOL) + 1) * self.tau

    def due(self, t: float) -> int | None:
        """j if t is the kick time j tau (j >= 1, within TIME_TOL tau), else None."""
        j = round(t / self.tau)
        return j if j >= 1 and abs(t / self.tau - j) <= TIME_TOL else None

    def landing_step(self, t: float, dt: float, t_end: float) -> float:
        """The step from t toward the next kick time t_j (before t_end; t_end itself is the
        stepper's). ``fluctuations.landing = "even"``: the n = ceil((t_j - t) / dt) steps left
        to t_j are made equal, (t_j - t) / n, none longer than dt; ``"direct"``: dt, cut (or
        stretched by up to 1e-3 dt) to land on t_j when it would pass it. A direct landing much
        shorter than dt restarts the controller's growth limit (2x a step) from it: on the
        noisy box 19 steps from t = 2 to 16 where the even landing takes 9 (one a kick from
        t = 4, docs/instability-2d.md section 9)."""
        t_next = self.next_time(t)
        if t_next >= t_end - 1e-12 * max(1.0, t_end):
            return dt
        gap = t_next - t
        if gap - dt < 1e-3 * dt:
            return gap
        if self.landing == "direct":
            return dt
        return gap / math.ceil(gap / dt - 1e-3)

    def draw(self, j: int) -> None:
        """Fill xi_k with the Wiener increments of the impulse at t_j = j tau, the noise of
        [(j - 1) tau, j tau) (:func:`brownian_increment`): N(0, tau / w_q) per quadrature value,
        w_q the physical weight at the current height."""
        wq = fem.assemble_vector(self._w_form).array[self._qidx]
        scale = np.sqrt(self.tau / wq)
        stride = self.n_cells_global * self.nq * self.gdim
        for k, xk in enumerate(self.xi):
            z = brownian_increment(self.seed, j - 1, self.level, self._base + k * stride)
            xk.x.array[self._qidx] = z * scale
            xk.x.scatter_forward()

    def increment(self, x: np.ndarray, j: int) -> np.ndarray:
        """The impulse df (in the state's species dofs, local incl. ghosts) at the state ``x``
        for interval j, before the bounds projection. Collective."""
        self.state.x.array[:] = x
        self.draw(j)
        self.df.x.array[:] = 0.0  # a linear solve: the same bits whatever came before
        self.problem.solve()
        reason = self.problem.solver.getConvergedReason()
        if reason <= 0:
            raise SimulationError(f"fluctuations: the impulse solve of interval {j} did not "
                                  f"converge (SNES reason {reason})")
        df = self.df.x.array.copy()
        if not self.comm.allreduce(bool(np.all(np.isfinite(df))), op=MPI.LAND):
            raise SimulationError(f"fluctuations: the impulse of interval {j} (t = "
                                  f"{j * self.tau:.6g}) is not finite")
        return df

    def apply(self, x: np.ndarray, j: int) -> np.ndarray:
        """df of interval j at state ``x``, projected onto the bounds (module docstring):
        returns the species-dof change to add to every stored state. Collective."""
        df = self.increment(x, j)
        before = x[self.f_dofs].reshape(-1, self.N - 1)
        after = before + df.reshape(-1, self.N - 1)
        after = self._project(before, after)
        self.impulses += 1
        return (after - before).ravel()

    def _project(self, before: np.ndarray, after: np.ndarray) -> np.ndarray:
        """Clip what the kick took out of [min(0, f_before), max(1, f_before)] for all N
        species (rows back onto sum f = 1), then return each species' clipped inventory
        delta_i to the mixed nodes with the multinomial weights of the noise itself,

            c_a = w_a * lam - w_a (w_a . lam),   w_a = f_a^+ / sum f_a^+,
            sum_a m_a c_a = delta  (A lam = delta, A = sum_a m_a (diag w_a - w_a w_a^T)),

        which sum to 0 over the species at every node and vanish for an absent species and at
        a pure node (for N = 2: c_1 = f (1 - f) delta_1 / sum m f (1 - f)). A correction that
        would leave the bounds is scaled down and the rest returned again (at most
        :data:`PROJECT_ITERATIONS` rounds); what cannot be returned is counted in ``lost``."""
        N, n = self.N, self._n_owned_nodes
        full_b = np.column_stack([before, 1.0 - before.sum(axis=1)])
        full_a = np.column_stack([after, 1.0 - after.sum(axis=1)])
        lo, hi = np.minimum(full_b, 0.0), np.maximum(full_b, 1.0)
        out = np.clip(full_a, lo, hi)
        s = out.sum(axis=1, keepdims=True)
        out = np.where(s > 0.0, out / np.where(s > 0.0, s, 1.0), out)
        m = self._m_ref * (self.model.h / self._m_h)
        target = self._sum(m[:n, None] * full_a[:n])
        scale = float(m[:n].sum()) if n else 0.0
        scale = self.comm.allreduce(scale, op=MPI.SUM)
        first = True
        for _ in range(PROJECT_ITERATIONS):
            delta = target - self._sum(m[:n, None] * out[:n])
            if first:
                self.clipped += 0.5 * float(np.abs(delta).sum())
                first = False
            if np.abs(delta).max() <= 1e-13 * scale:
                return out[:, : N - 1]
            pos = np.clip(out, 0.0, None)
            w = pos / np.maximum(pos.sum(axis=1, keepdims=True), 1e-300)
            A = self._sum(np.einsum("a,ai,ij->aij", m[:n], w[:n], np.eye(N))
                          - np.einsum("a,ai,aj->aij", m[:n], w[:n], w[:n]))
            lam = np.linalg.lstsq(A, delta, rcond=1e-12)[0]
            corr = w * lam[None, :] - w * (w @ lam)[:, None]
            theta = self._step_limit(out, corr, lo, hi)
            if theta <= 0.0:
                break
            out = out + theta * corr
        rest = target - self._sum(m[:n, None] * out[:n])
        self.lost += 0.5 * float(np.abs(rest).sum())
        return out[:, : N - 1]

    def _sum(self, a: np.ndarray) -> np.ndarray:
        """The sum over owned nodes (axis 0) and over all ranks."""
        loc = np.ascontiguousarray(a.sum(axis=0), dtype=float)
        glob = np.empty_like(loc)
        self.comm.Allreduce(loc, glob, op=MPI.SUM)
        return glob

    def _step_limit(self, out: np.ndarray, corr: np.ndarray, lo: np.ndarray,
                    hi: np.ndarray) -> float:
        """The largest theta <= 1 with lo <= out + theta corr <= hi at every node (all
        ranks)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            up = np.where(corr > 0.0, (hi - out) / corr, np.inf)
            down = np.where(corr < 0.0, (lo - out) / corr, np.inf)
        theta = float(min(1.0, np.min(up, initial=np.inf), np.min(down, initial=np.inf)))
        return self.comm.allreduce(max(theta, 0.0), op=MPI.MIN)
