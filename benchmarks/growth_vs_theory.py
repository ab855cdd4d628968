"""The cross-section's growth of one mode against the linear theory (issue 9, section 1).

The case is the demo's (`demos/configs/section_binary_r2_25deg_light_near_base.toml`: binary,
ratio 2, 25°, 50/50, light near the base, interface width 0.5 d, h_min = 24, p_min = 0.5,
SUPG), with ONE interface mode instead of the seeded random ones. The measured quantity is
A(t) = ``amp_light_1``, the amplitude of z-mode 1 of the depth-averaged f_light, and its rate

    s = ln(A(t2) / A(t1)) / (t2 - t1)                     (the window [t1, t2] per table)

against the frozen-time linear theory of the column (:mod:`feseg.analysis.linear_stability`),
sigma(t) of the 1D state at t on the same cells in y
(:func:`feseg.analysis.stability_scan.sigma_along`). Three comparisons:

1. **Frozen base in both calculations** (the like-with-like verification). The column runs to
   t0 = 100; the cross-section starts there from the column state (u_x, p = P, f, h) plus
   eps x the rightmost eigenmode (max |df| = 5e-5), with the body force -R(w0) that makes the
   z-invariant base steady (R(w) - R(w0), so the perturbation sees the frozen base that the
   theory linearises about), Galerkin transport and fixed h like the theory. s over
   [110, 200] against sigma(t0). Mesh: 12, 24, 48 (and 96) cells in y at square cells;
   dt_max 2 against 1; amplitude 5e-5 against 5e-4; SUPG against Galerkin.
2. **From rest, the base evolving** (the demo's own situation). Both models start at t = 0
   from the same light-near-base state at rest, the cross-section with eta(z) = 1e-4 d
   cos(2 pi z / W), and A(t2)/A(t1) is compared with exp(int sigma dt), sigma along the
   column's own evolution (base times every 2), over [150, 250]: after the start-up (the
   flow develops before t ~ 100), while linear (A grows x ~1e3 from 4e-6). The frozen-time
   values sigma(t1), sigma(mid), sigma(t2) show the size of the frozen-base effect.
3. **Seeded at t0 = 100 with the eigenmode, the base evolving**: separates what the start
   from rest adds from what the evolving base does to the mode.

lambda = 20 d is W = 20 mode 1 (the demo box); lambda = 10 d is W = 10 mode 1 (not W = 20
mode 2): the same cells at half the cost, and no mode-1 (lambda = 20, faster) component for
round-off or nonlinearity to seed. The 96-cell runs from rest (``l*_n96_*_walls``, defined but
not in the default sweep: ~1 h each on the shared machine) use the mirror half box (free-slip
walls at z = 0 and W = lambda/2, wall mode 1: the periodic mode-1 flow,
tests/test_cross_section.py) to halve the cost; the sweep checks that box on 12 cells.
Steps are capped at numerics.dt_max = 2 (sigma dt <= 0.045): the step
controller watches f to f_atol = 1e-3 absolute, which a 1e-5 perturbation never reaches: without
the cap (dt_max = 200, the default) it takes steps of 21-34 over the window and the rate is 13 %
off (``l20_n12_a1e-04_dt200``).

    .venv/bin/python -m benchmarks.growth_vs_theory           # runs what is missing (~1-2 h
                                                              #   on a quiet core), then writes
    .venv/bin/python -m benchmarks.growth_vs_theory --no-run  # only the tables and figure
    .venv/bin/python -m benchmarks.growth_vs_theory --quick   # the 12-cell cases (~5 min)

writes ``benchmarks/results/growth_vs_theory.md`` and ``.csv`` and
``docs/figures/growth_vs_theory.png``; the runs are cached in ``out/growth_vs_theory/``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
from mpi4py import MPI

import numpy as np

from benchmarks import STUDY_CONTROLLER
from feseg.params import Config, load_config

if TYPE_CHECKING:
    from feseg.analysis.linear_stability import FourierStability, Mode
    from feseg.models.section import CrossSectionModel

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "demos" / "configs" / "section_binary_r2_25deg_light_near_base.toml"
#: the solver settings the results (benchmarks/results/growth_vs_theory.md) were measured with:
#: the demo config's until it took the Jacobian lag 10, Newton 1e-6 and quadrature 6 of
#: docs/work-precision-2d.md. With those, the CI case's sigma moves by 9e-4 relative and its
#: s / sigma - 1 from -2.36 % to -2.40 %, past the bounds of tests/test_growth_vs_theory.py
SOLVER = {"numerics.jacobian_lag": 3, "numerics.snes_rtol": 1e-9, "numerics.quadrature_degree": 0,
          **STUDY_CONTROLLER}
RESULTS = ROOT / "benchmarks" / "results"
RUNS = ROOT / "out" / "growth_vs_theory"
FIGURE = ROOT / "docs" / "figures" / "growth_vs_theory.png"
T_END = 300.0
T_FROZEN = 200.0  # frozen-base runs: t0 = 100 to 200


@dataclass(frozen=True)
class Case:
    """One cross-section run: ny x nz cells on a box of width W, a single interface mode
    eta(z) = A cos(2 pi n z / W) (periodic) or A cos(pi n z / W) (free-slip walls), whose
    wavelength is lam = W / n (periodic) or 2 W / n (walls)."""

    name: str
    ny: int
    nz: int
    width: float
    sides: str
    mode: int
    amplitude: float
    dt_max: float
    t_end: float = T_END
    t0: float = 0.0  # > 0: start at t0 from the column state plus its LSA eigenmode
    frozen: bool = False  # freeze the base at t0 (a body force -R(w0)), Galerkin transport
    stabilisation: str = "auto"
    surface: str = "lid"  # domain.surface: the flat lid, or the free surface

    @property
    def wavelength(self) -> float:
        """lam = W / n on a periodic box, 2 W / n between free-slip walls."""
        return self.width / self.mode * (2.0 if self.sides == "free-slip" else 1.0)


def _case(lam: int, ny: int, amp: float = 1e-4, dt: float = 2.0, walls: bool = False,
          t_end: float = T_END, t0: float = 0.0, frozen: bool = False,
          stabilisation: str | None = None, surface: str = "lid") -> Case:
    """The case of wavelength ``lam`` on ``ny`` cells in y (square cells of 24/ny d), mode 1
    of a periodic box W = lam, or of a walled half box W = lam / 2 (mirror symmetric)."""
    width = lam / 2 if walls else float(lam)
    nz = round(width * ny / 24)
    tag = f"l{lam}_n{ny}_a{amp:.0e}_dt{dt:g}" + ("_walls" if walls else "") + \
        (f"_t{t_end:g}" if t_end != T_END else "") + (f"_eig{t0:g}" if t0 else "") + \
        ("_frozen" if frozen else "")
    stab = stabilisation or ("none" if frozen else "auto")
    if stabilisation:
        tag += f"_{stabilisation}"
    if surface != "lid":
        tag += f"_{surface}"
    return Case(tag, ny, nz, width, "free-slip" if walls else "periodic", 1, amp, dt, t_end,
                t0, frozen, stab, surface)


CASES = {c.name: c for c in [
    _case(20, 48), _case(10, 48),                      # the demo resolution
    _case(20, 48, dt=1.0), _case(10, 48, dt=1.0),      # dt_max halved
    _case(20, 24), _case(10, 24),                      # coarse
    _case(20, 24, amp=1e-3), _case(10, 24, amp=1e-3),  # linearity
    _case(20, 24, dt=1.0),                             # dt_max halved, coarse
    _case(20, 12, dt=200.0),                           # no cap (the config's default)
    _case(20, 12), _case(10, 12), _case(20, 12, walls=True),  # coarsest; the CI test's case
    _case(20, 96, walls=True), _case(10, 96, walls=True),  # fine (mirror half boxes)
    # seeded with the eigenmode of the column state at t0 = 100 (max |df| = amp)
    _case(10, 48, amp=5e-5, t0=100.0), _case(10, 24, amp=5e-5, t0=100.0),
    _case(20, 48, amp=5e-5, t0=100.0), _case(20, 24, amp=5e-5, t0=100.0),
    _case(10, 12, amp=5e-5, t0=100.0), _case(20, 12, amp=5e-5, t0=100.0),
    _case(10, 48, amp=5e-4, t0=100.0), _case(10, 48, amp=5e-5, t0=100.0, dt=1.0),
    # the same, the base frozen at t0 = 100 in the 2D run too (T_FROZEN long)
    *[_case(lam, ny, amp=5e-5, t0=100.0, frozen=True, t_end=T_FROZEN)
      for lam in (20, 10) for ny in (12, 24, 48)],
    _case(20, 48, amp=5e-5, t0=100.0, frozen=True, t_end=T_FROZEN, stabilisation="supg"),
    _case(20, 48, amp=5e-4, t0=100.0, frozen=True, t_end=T_FROZEN),
    _case(20, 48, amp=5e-5, t0=100.0, frozen=True, t_end=T_FROZEN, dt=1.0),
    _case(20, 96, amp=5e-5, t0=100.0, frozen=True, t_end=T_FROZEN),
    # the free surface (domain.surface = "free"), frozen base: the relief in the eigenmode
    *[_case(20, ny, amp=5e-5, t0=100.0, frozen=True, t_end=T_FROZEN, surface="free")
      for ny in (12, 24, 48)],
]}


def case_config(c: Case) -> Config:
    """The demo config with the case's mesh, box, single mode and dt cap; outputs every 1."""
    return load_config(CONFIG, {
        **SOLVER, "numerics.cells": c.ny, "numerics.cells_z": c.nz, "domain.width": c.width,
        "domain.sides": c.sides, "numerics.t_end": c.t_end, "numerics.dt_max": c.dt_max,
        "mixture.perturbation": {"amplitude": 0.0 if c.t0 else c.amplitude, "mode": c.mode,
                                 "shift": 0.0, "seed": 0}, "numerics.t_start": c.t0,
        "output.every": 1.0, "output.profile_times": [], "output.xdmf_every": 1e9,
        "output.checkpoint_every": 1e9, "output.progress_every_s": 30.0,
        "numerics.stabilisation": c.stabilisation, "domain.surface": c.surface,
        "numerics.layer_height": "fixed" if c.frozen else "dilatant"})


def _by_y(y_from: np.ndarray, y_to: np.ndarray) -> np.ndarray:
    """Index into ``y_from`` of each ``y_to`` (the 1D and 2D Lagrange nodes share their y
    levels on matching uniform meshes); raises if a level is missing."""
    order = np.argsort(y_from)
    pos = np.clip(np.searchsorted(y_from[order], y_to), 1, len(order) - 1)
    left, right = order[pos - 1], order[pos]
    idx = np.where(np.abs(y_from[left] - y_to) < np.abs(y_from[right] - y_to), left, right)
    if np.abs(y_from[idx] - y_to).max() > 1e-9 * max(1.0, y_to.max()):
        raise ValueError("the 1D and 2D meshes do not share their y levels")
    return idx


def _pick(space: object, comp: int | None) -> object:
    """Component ``comp`` of a (sub)space; the space itself if it has no components
    (the binary's f element of shape (1,))."""
    return space if comp is None or space.num_sub_spaces == 0 else space.sub(comp)


def _one_d(space: object, sub: int | None) -> tuple[np.ndarray, np.ndarray]:
    """(y of the dofs, dof indices) of a (sub)space of the 1D spaces."""
    V, idx = _pick(space, sub).collapse()
    return V.tabulate_dof_coordinates()[:, 0], np.asarray(idx).ravel()


def _column_theory(c: Case) -> tuple[FourierStability, float]:
    """The frozen-time linear theory about the column state w0 at t0 = ``c.t0`` (the demo
    config's column on ``c.ny`` cells, steps capped at ``c.dt_max``; the case's surface), and
    h(t0)."""
    from feseg.analysis.linear_stability import FourierStability
    from feseg.analysis.stability_scan import (
        column_config,
        column_evolution,
        set_base_from_column,
        state_at,
    )

    base_cfg = load_config(CONFIG, {**SOLVER, "numerics.cells": c.ny})
    col, states = column_evolution(base_cfg, c.t0, c.dt_max, prefix=f"gvt_seed_{c.ny}_")
    x, h0 = state_at(states, c.t0)
    col.set_height(h0)
    col.w.x.array[:] = x
    stab = FourierStability(column_config(base_cfg, c.t0), col.msh, col.k,
                            prefix=f"gvt_seed_lsa_{c.ny}_{c.surface}_", surface=c.surface)
    set_base_from_column(stab, col)
    return stab, h0


def _rightmost_mode(stab: FourierStability, lam: float) -> tuple[complex, Mode]:
    """(sigma, eigenpair) of the rightmost eigenvalue at wavelength ``lam``, the pair from a
    shift just right of sigma."""
    from feseg.analysis.stability_scan import rightmost

    sig = rightmost(stab, lam, 0.5)
    mode = stab.growth_rates(lam, target=sig.real + 1e-4, nev=2)[0]
    return sig, mode


def _seed_scale(stab: FourierStability, mode: Mode, amplitude: float) -> float:
    """eps = amplitude / max |f part of the mode| (over its cos and sin parts)."""
    np1 = stab.n_parts
    fpart = [mode.vector[_one_d(stab.V.sub(p), 0)[1]] for p in (2, np1 + 2)]
    return amplitude / max(np.abs(v).max() for v in fpart)


def _frozen_base_force(model: CrossSectionModel, tests: tuple) -> object:
    """-R(w0; v) with u_t = f_t = 0 (the same SUPG rate and cell size as the step's residual,
    so R(w0) - R(w0) = 0 exactly); creates ``model.w_base``, the w0 it is evaluated at."""
    import ufl
    from dolfinx import fem

    from feseg.physics.mixture import Tests

    model.w_base = fem.Function(model.W)
    cl = model.closures(model.w_base)
    w_u, q, *rest = tests
    w_f = [rest[0][i] for i in range(model.N - 1)] if model.N > 1 else []
    tj = Tests(w_u, ufl.grad(w_u), q, w_f, [ufl.grad(v) for v in w_f])
    zero = ufl.as_vector([0.0, 0.0, 0.0])
    rate = 2.0 * model.alpha[0] if model.stabilised else None
    return -model.physics.residual(cl, zero, [0.0] * (model.N - 1), tj, model.dx,
                                   supg_rate=rate,
                                   cell_size=ufl.CellDiameter(model.msh) / model.k)


def _set_seeded_state(model: CrossSectionModel, stab: FourierStability, mode: Mode, eps: float,
                      k: float, h0: float, frozen: bool) -> float:
    """w = w0(y) + eps (w_c(y) cos kz + w_s(y) sin kz) at h(t0), by matching the 2D dofs' y to
    the 1D dofs' per part and component (and w_base = w0 if ``frozen``); returns h(t0)."""
    np1 = stab.n_parts
    model.set_height(h0)
    arr = model.w.x.array
    arr[:] = 0.0
    barr = model.w_base.x.array if frozen else np.zeros_like(arr)
    parts = [(0, j) for j in range(3)] + [(1, None)] + \
        [(2, j) for j in range(model.N - 1)]
    if model.free_surface:  # the relief (the same part index in both: the last)
        parts.append((model.i_eta, None))
    for part, comp in parts:
        V2, i2 = _pick(model.W.sub(part), comp).collapse()
        X = V2.tabulate_dof_coordinates()
        y, z = X[:, 0], X[:, 1]
        bsub = stab.B.sub(part)
        yb, ib = _one_d(bsub, comp)
        yc, ic = _one_d(stab.V.sub(part), comp)
        ys, is_ = _one_d(stab.V.sub(np1 + part), comp)
        base = stab.base.x.array[ib[_by_y(yb, y)]]
        val = base + eps * (mode.vector[ic[_by_y(yc, y)]] * np.cos(k * z)
                            + mode.vector[is_[_by_y(ys, y)]] * np.sin(k * z))
        arr[np.asarray(i2).ravel()] = val
        barr[np.asarray(i2).ravel()] = base
    model.w.x.scatter_forward()
    return h0


def _seeded_class(c: Case, stab: FourierStability, mode: Mode, eps: float, h0: float) -> type:
    """The :class:`CrossSectionModel` subclass started from the column state plus eps x
    ``mode`` at h0 (see :func:`eigen_seeded_model`)."""
    from feseg.models.section import CrossSectionModel

    k = 2.0 * math.pi / c.wavelength

    class Seeded(CrossSectionModel):
        """The cross-section started from the column state and its eigenmode (above); with
        ``c.frozen`` the residual gets the body force -R_steady(w0), so that the z-invariant
        base w0 is a steady solution and the perturbation sees the frozen base that the
        linear theory assumes: R_frozen(w) = R(w) - R(w0)|_{u_t = f_t = 0}."""

        def __init__(self, cfg: Config, comm: MPI.Comm = MPI.COMM_WORLD,
                     prefix: str = "feseg_section_"):
            """The model, with the frozen-base body force if ``c.frozen``."""
            super().__init__(cfg, comm, prefix=prefix,
                             source=self._frozen_force if c.frozen else None)

        def _frozen_force(self, model: CrossSectionModel, tests: tuple) -> object:
            """-R(w0; v) with u_t = f_t = 0 (:func:`_frozen_base_force`)."""
            return _frozen_base_force(model, tests)

        def set_initial_state(self, cfg: Config, profile=None) -> float:
            """w0(y) + eps (w_c(y) cos kz + w_s(y) sin kz) at h(t0); returns h(t0)."""
            return _set_seeded_state(self, stab, mode, eps, k, h0, c.frozen)

    return Seeded


def eigen_seeded_model(c: Case) -> tuple[type, float]:
    """A :class:`CrossSectionModel` subclass whose initial state at t0 = ``c.t0`` is the column
    state w0(y) at t0 (u = (u_x, 0, 0), p = P, f; h(t0)) plus the rightmost eigenmode of the
    frozen-time problem at lam = ``c.wavelength``:

        w(y, z, t0) = w0(y) + eps [w_c(y) cos kz + w_s(y) sin kz],   k = 2 pi / lam,

    scaled so that max |f part| = ``c.amplitude``. The start-up transient from rest is then not
    in the 2D run, and neither are the other (slowly decaying) modes a displaced interface
    projects onto."""
    stab, h0 = _column_theory(c)
    sig, mode = _rightmost_mode(stab, c.wavelength)
    eps = _seed_scale(stab, mode, c.amplitude)
    return _seeded_class(c, stab, mode, eps, h0), sig.real


def run_case(c: Case, out: Path = RUNS) -> Path:
    """Run one case serially (COMM_SELF); write ``NAME.csv`` (t, h, amp_light_1, amp_light_2,
    dt, steps) and ``NAME.json`` (wall, setup and solve seconds, steps, Newton its)."""
    from feseg.run import simulate

    out.mkdir(parents=True, exist_ok=True)
    tic = time.perf_counter()
    model_class, sigma0 = eigen_seeded_model(c) if c.t0 else (None, None)
    res = simulate(case_config(c), None, comm=MPI.COMM_SELF, prefix=f"gvt_{c.ny}_",
                   model_class=model_class)
    wall = time.perf_counter() - tic
    path = out / f"{c.name}.csv"
    cols = ["t", "h", "amp_light_1", "amp_light_2", "dt", "steps"]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in res.rows:
            w.writerow([repr(float(r[k])) for k in cols])
    meta = {"wall_s": wall, "setup_s": res.stats.setup_s, "solve_s": res.stats.solve_s,
            "steps": res.stats.steps, "newton_its": res.stats.newton_its,
            "rejected": res.stats.rejected, "sigma_seed": sigma0,
            "command": f".venv/bin/python -m benchmarks.growth_vs_theory --run-case {c.name}"}
    (out / f"{c.name}.json").write_text(json.dumps(meta, indent=1))
    return path


def theory_path(ny: int, dt_max: float, out: Path = RUNS) -> Path:
    """The cache file of the 1D theory on ``ny`` cells with column steps capped at dt_max."""
    return out / f"theory_n{ny}_dt{dt_max:g}.npz"


def run_theory(ny: int, dt_max: float, t_end: float = T_END, every: float = 2.0,
               wavelengths: tuple[float, ...] = (20.0, 10.0), out: Path = RUNS) -> Path:
    """sigma(t) at each wavelength along the column run of the demo config on ``ny`` cells
    (:func:`feseg.analysis.stability_scan.sigma_along`, base times 0, every, .., t_end), cached as
    npz with its wall time."""
    from feseg.analysis.stability_scan import sigma_along

    out.mkdir(parents=True, exist_ok=True)
    cfg = load_config(CONFIG, {**SOLVER, "numerics.cells": ny})
    tic = time.perf_counter()
    ev = sigma_along(cfg, np.arange(0.0, t_end + 1e-9, every), wavelengths, dt_max=dt_max,
                     prefix=f"gvt_lsa_{ny}_")
    path = theory_path(ny, dt_max, out)
    np.savez(path, times=ev.times, heights=ev.heights, wavelengths=ev.wavelengths,
             sigma=ev.sigma, sigma_imag=ev.sigma_imag, wall_s=time.perf_counter() - tic)
    return path


def load_run(name: str, out: Path = RUNS) -> tuple[np.ndarray, np.ndarray, dict]:
    """(t, A = amp_light_1, meta) of a finished case."""
    raw = np.genfromtxt(out / f"{name}.csv", delimiter=",", names=True)
    meta = json.loads((out / f"{name}.json").read_text())
    return raw["t"], raw["amp_light_1"], meta


def load_theory(ny: int, dt_max: float, out: Path = RUNS) -> tuple[object, float]:
    """The cached :class:`feseg.analysis.stability_scan.Evolution` of :func:`run_theory`, and its
    wall time."""
    from feseg.analysis.stability_scan import Evolution

    d = np.load(theory_path(ny, dt_max, out))
    return Evolution(d["times"], d["heights"], d["wavelengths"], d["sigma"],
                     d["sigma_imag"]), float(d["wall_s"])


def measured_rate(t: np.ndarray, A: np.ndarray, t1: float, t2: float) -> float:
    """s = ln(A(t2) / A(t1)) / (t2 - t1): the mean exponential rate of the mode's amplitude
    over the window (A at exact output times, linear interpolation in ln A between them)."""
    la = np.log(A)
    return float((np.interp(t2, t, la) - np.interp(t1, t, la)) / (t2 - t1))


def local_rate(t: np.ndarray, A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t_mid, d ln A/dt) by differences of consecutive outputs (second order at t_mid)."""
    la = np.log(A)
    return 0.5 * (t[1:] + t[:-1]), np.diff(la) / np.diff(t)


# ---------------------------------------------------------------------- the comparisons
INTRO = """# The cross-section's growth of one mode against the linear theory

Issue 9 §1, "the cross-section against linear theory". Case, method and commands:
`benchmarks/growth_vs_theory.py` (its docstring). Figure: `docs/figures/growth_vs_theory.png`.
A(t) = `amp_light_1`; measured rate s = ln(A(t2)/A(t1))/(t2 − t1); theory: the rightmost
eigenvalue σ of the frozen-time problem of the column state (`feseg.analysis.linear_stability`) on
the same cells in y.

## Reading

**Frozen base in both calculations (like with like): agreement to ≤ 0.05 %.** From the column
state at t0 = 100 plus its eigenmode, with the base held steady in the 2D run by the body force
−R(w0), the mode grows at σ(t0) to +0.05 % (λ = 20 d) and −0.01 % (λ = 10 d) at the demo
resolution (48 cells in y, 0.5 d cells), and the local rate d ln A/dt is constant over the window
to 4e-4 (λ = 20 d) and 3e-5 (λ = 10 d) of σ. Mesh: at λ = 20 d the 2D rate (0.019241 /
0.019365 / 0.019407 / 0.019347 on 12 / 24 / 48 / 96 cells in y) follows the theory's own mesh
value to +0.02 / +0.05 / +0.05 / +0.05 %. At λ = 10 d it is −2.26 / −0.14 / −0.01 %: the z
resolution (5, 10, 20 Q2 cells per wavelength; λ = 20 d on 12 × 10 has 10 per wavelength and
agrees to 0.02 %). The rest of the agreement budget:
- time step: dt_max 2 → 1 moves s by −0.04 % (+0.05 → +0.01 %): BDF2's (σ dt)² error, 4× smaller
  at dt_max = 1 (σ dt = 0.039 → 0.019). The adaptive controller alone would not have held dt:
  it watches f to f_atol = 1e-3 absolute, which a 5e-5 perturbation never reaches;
- amplitude: 5e-5 → 5e-4 moves s by +6e-5 relative (linear);
- SUPG against Galerkin transport: −0.05 % (the theory is Galerkin).

**From rest, the base evolving: +2.1 % at λ = 20 d, +40 % at λ = 10 d, against exp(∫σ dt).**
Both models start at t = 0 from the same state at rest; the 2D run has a single interface mode of
1e-4 d. Over the window t = 150–250 (after the start-up: the flow develops before t ≈ 100;
linear: A grows from 4.2e-6 at t = 0 to 1.2e-3 at t = 300, and 10× the amplitude moves s by
+0.04 %), the measured growth exceeds the adiabatic prediction exp(∫σ dt), σ along the column's
own evolution, by +2.40 / +2.60 / +2.09 % (λ = 20 d; 12 / 24 / 48 cells) and by +34 / +40 / +40 %
(λ = 10 d). The excess is neither resolution (it does not fall with the mesh at λ = 10 d), time
step (dt_max 2 → 1 at 24 cells: +2.60 → +2.55 %; without the cap, dt_max = 200 as in the
config, the controller takes steps of 21–34 in the window and the 12-cell rate is +13.0 % off
instead of +2.40 %), amplitude, nor SUPG (all above). It is the
base's evolution acting on the mode, an absolute rate of ≈ 4–5e-4 common to both wavelengths
(d ln A/dt − σ(t) at 48 cells, t = 150 / 250: +4.9e-4 / +4.3e-4 at λ = 20 d, +7.6e-4 / +4.3e-4 at
λ = 10 d): 2 % of σ ≈ 0.022 at λ = 20 d, but 30–50 % of σ ≈ 0.0015 at λ = 10 d. The seeded runs
show it directly: started at t0 = 100 from the column state plus its exact eigenmode, the 2D
rate starts at σ (λ = 20 d: −0.2 % at t = 101, +0.1 % at 105) and departs as the base evolves,
to +1.5 % at t = 150 and +1.9 % at 200–250 (λ = 10 d: +1.2 %, +12 %, +23 %), the same excess
as the run from rest by t ≈ 250. So the start from rest is not the cause; the frozen-time
(adiabatic) rate is only the leading term when the base changes on the mode's own time scale.
At λ = 10 d this is severe: the gap between the rightmost eigenvalue and the next
(σ1 = 0.0026, σ2 = −0.00023 at t = 100) is ≈ 1/350, slower than the base's evolution (σ1 falls
by a factor 3 between t = 100 and 250), so no mode is isolated and ∫σ dt does not predict A.

**The frozen-base effect (σ at a fixed time against σ along the evolution).** λ = 20 d, 48 cells,
window 150–250: ⟨σ⟩ = 0.022256, while σ(150) = 0.02169 (−2.5 %), σ(200) = 0.02238 (+0.6 %),
σ(250) = 0.02231 (+0.2 %). Over the whole run from rest the base's evolution dominates:
ln A(300)/A(0) = 5.67 measured against ∫0^300 σ dt = 5.55, but 300 σ(250) = 6.69 and
300 σ(100) = 5.82 with a frozen base. At λ = 10 d σ falls from 0.0026 (t = 100) to 0.0009
(t = 250), so any frozen value is off by a factor up to 3.

**The theory by mesh.** σ(t = 100) of the column at λ = 20 d: 0.019237 / 0.019356 / 0.019398 /
0.019338 on 12 / 24 / 48 / 96 cells (non-monotone at the 0.3 % level: the 0.5 d interface
spans 0.5, 1, 2 and 4 cells, so even 96 cells are not in the asymptotic range); ⟨σ⟩ over
150–250: 0.022813 / 0.022180 / 0.022256 / 0.022184.
The column's step cap (2 → 1) changes ⟨σ⟩ by 4e-5 relative.

**The mirror half box** (free-slip walls, W = λ/2, wall mode 1) reproduces the periodic W = λ
mode-1 rate from rest to 3e-6 relative (12 cells: 0.0233603 and 0.0233602). It would halve the
cost of the 96-cell runs from rest (`l20_n96_a1e-04_dt2_walls`, `l10_n96_…`), which were not
run: ~1 h each on this shared machine.

**Verdict against the issue's criterion** (2 % at the demo resolution): met like with like (frozen
base in both calculations, −0.01 % and +0.05 %); from rest against exp(∫σ dt) it is met only
approximately at λ = 20 d (+2.09 % over 150–250, +1.9 % at t = 250–300) and not at λ = 10 d
(+40 %), for the physical reason above, which the CI test (`tests/test_growth_vs_theory.py`:
the frozen-base case at λ = 10 d on 12 × 5 cells, −2.36 % measured, asserted < 2.4 %) does not
cover.
"""
FROZEN_WINDOW = (110.0, T_FROZEN)   # frozen base: after 10 time units of the seeded start
REST_WINDOW = (150.0, 250.0)        # from rest: after the start-up, while linear
QUICK = ["l20_n12_a5e-05_dt2_t200_eig100_frozen", "l10_n12_a5e-05_dt2_t200_eig100_frozen",
         "l20_n12_a1e-04_dt2", "l10_n12_a1e-04_dt2"]
FULL = [
    # frozen base at t0 = 100, both calculations (the 2 % verification and the mesh study)
    *[f"l{lam}_n{ny}_a5e-05_dt2_t200_eig100_frozen" for lam in (20, 10) for ny in (12, 24, 48)],
    "l20_n96_a5e-05_dt2_t200_eig100_frozen", "l20_n48_a5e-05_dt1_t200_eig100_frozen",
    "l20_n48_a5e-04_dt2_t200_eig100_frozen", "l20_n48_a5e-05_dt2_t200_eig100_frozen_supg",
    # from rest, the base evolving: against int sigma dt along the column's evolution
    *[f"l{lam}_n{ny}_a1e-04_dt2" for lam in (20, 10) for ny in (12, 24, 48)],
    "l20_n12_a1e-04_dt2_walls", "l20_n12_a1e-04_dt200", "l20_n24_a1e-04_dt1",
    "l20_n24_a1e-03_dt2",
    "l10_n24_a1e-03_dt2",
    # seeded with the eigenmode at t0 = 100, the base evolving
    "l10_n48_a5e-05_dt2_eig100", "l20_n48_a5e-05_dt2_eig100",
]
THEORY = [(12, 2.0), (24, 2.0), (48, 2.0), (96, 2.0), (48, 1.0), (24, 1.0)]
#: ``--surface``: the frozen-base verification with the free surface, beside the lid's
FREE = [f"l20_n{ny}_a5e-05_dt2_t200_eig100_frozen{s}" for s in ("", "_free")
        for ny in (12, 24, 48)]
FREE_INTRO = """# The growth of one mode against the linear theory: the free surface

`.venv/bin/python -m benchmarks.growth_vs_theory --surface` (the lid's frozen-base cases of
`growth_vs_theory.md` beside the same with `domain.surface = "free"`, serial). The frozen base
at t0 = 100, lambda = 20 d, seeded with the rightmost eigenmode of the linear theory with the
same surface (for the free surface the mode carries a relief eta); the measured rate over
t = 110-200 against that eigenvalue.
"""


def frozen_sigma(ny: int, lam: float, t0: float) -> tuple[float, float]:
    """(sigma at the base time t0 on ny cells, wall s): the rate the frozen-base run must show
    (the eigenvalue its seed was taken from; the same column run, steps capped at 2)."""
    ev, wall = load_theory(ny, 2.0)
    j = int(np.argmin(np.abs(ev.wavelengths - lam)))
    return float(np.interp(t0, ev.times, ev.sigma[:, j])), wall


def compare(names: list[str], out: Path = RUNS) -> list[dict]:
    """One row per finished case: measured rate s over its window against the theory.

    * frozen base: s = ln(A(t2)/A(t1))/(t2 - t1) against sigma(t0), the eigenvalue whose mode
      seeded the run (of the column state at t0; wall_1d_s is that of the cached 1D scan);
    * evolving base: s against <sigma> = (1/(t2 - t1)) int_{t1}^{t2} sigma(t) dt along the
      column's own evolution (the same mesh in y, steps capped at the case's dt_max), and the
      frozen-time values sigma(t1), sigma((t1 + t2)/2), sigma(t2) (the frozen-base effect).
    """
    rows = []
    for name in names:
        if not (out / f"{name}.csv").exists():
            continue
        c = CASES[name]
        t, A, meta = load_run(name, out)
        lam = c.wavelength
        row = {"case": name, "lam": lam, "ny": c.ny, "nz": c.nz, "width": c.width,
               "sides": c.sides, "amplitude": c.amplitude, "dt_max": c.dt_max,
               "stabilisation": c.stabilisation, "wall_2d_s": meta["wall_s"],
               "steps": meta["steps"], "command": meta["command"]}
        if c.frozen:
            t1, t2 = FROZEN_WINDOW
            wall = (frozen_sigma(c.ny, lam, c.t0)[1] if theory_path(c.ny, 2.0).exists()
                    else float("nan"))  # (the 1D scan's wall, if it is cached)
            sig = float(meta["sigma_seed"])  # the eigenvalue of the seed's own base state
            row.update(kind="frozen", t1=t1, t2=t2, sigma_theory=sig, sigma_t1=sig,
                       sigma_mid=sig, sigma_t2=sig, wall_1d_s=wall)
        else:
            t1, t2 = REST_WINDOW
            dt_th = c.dt_max if (c.ny, c.dt_max) in THEORY else 2.0
            ev, wall = load_theory(c.ny, dt_th)
            j = int(np.argmin(np.abs(ev.wavelengths - lam)))
            at = lambda tt, jj=j, e=ev: float(np.interp(tt, e.times, e.sigma[:, jj]))
            row.update(kind="seeded" if c.t0 else "rest", t1=t1, t2=t2,
                       sigma_theory=ev.mean(j, t1, t2), sigma_t1=at(t1),
                       sigma_mid=at(0.5 * (t1 + t2)), sigma_t2=at(t2), wall_1d_s=wall)
        row["sigma_measured"] = measured_rate(t, A, t1, t2)
        row["rel_diff"] = row["sigma_measured"] / row["sigma_theory"] - 1.0
        rows.append(row)
    return rows


COLS = ["kind", "case", "lam", "ny", "nz", "width", "sides", "amplitude", "dt_max",
        "stabilisation", "t1", "t2", "sigma_theory", "sigma_measured", "rel_diff", "sigma_t1",
        "sigma_mid", "sigma_t2", "sigma_100", "steps", "wall_2d_s", "wall_1d_s", "command"]


def write_csv(rows: list[dict], path: Path) -> None:
    """The comparison rows as CSV (columns COLS)."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, COLS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.8g}" if isinstance(v, float) else v) for k, v in r.items()})


def theory_table() -> list[dict]:
    """sigma at t = 100 and <sigma> over REST_WINDOW on each cached 1D mesh: the theory's own
    convergence in the cells in y."""
    rows = []
    for ny, dt in THEORY:
        if not theory_path(ny, dt).exists():
            continue
        ev, wall = load_theory(ny, dt)
        for j, lam in enumerate(ev.wavelengths):
            rows.append({"ny": ny, "dt": dt, "lam": float(lam),
                         "sigma_100": float(np.interp(100.0, ev.times, ev.sigma[:, j])),
                         "mean_rest": ev.mean(j, *REST_WINDOW), "wall_s": wall})
    return rows


def plot(path: Path, out: Path = RUNS) -> None:
    """ln A(t)/A(t1) of the 48-cell runs with the theory lines: (a) frozen base, exp(sigma
    (t - t0)); (b) from rest, exp(int sigma dt) along the column's evolution and the frozen-time
    line sigma(t_mid)(t - t_mid) through the window's middle; (c) d ln A/dt against sigma(t),
    from rest and from the eigenmode seeded at t0 = 100 (the base evolving in both)."""
    from feseg.analysis.stability_scan import cumulative_growth
    from feseg.io.plotting import DPI, pyplot

    plt = pyplot()
    fig, ax = plt.subplots(1, 3, figsize=(14.5, 3.9))
    fig.subplots_adjust(wspace=0.3)
    cols = {20.0: "C0", 10.0: "C3"}
    for lam in (20, 10):
        name = f"l{lam}_n48_a5e-05_dt2_t200_eig100_frozen"
        if (out / f"{name}.csv").exists():
            t, A, _ = load_run(name, out)
            sig, _ = frozen_sigma(48, lam, 100.0)
            ax[0].plot(t, np.log(A / A[0]), color=cols[lam], lw=2, alpha=0.6,
                       label=fr"2D, $\lambda$ = {lam} d")
            ax[0].plot(t, sig * (t - t[0]), "k--", lw=0.9)
        name = f"l{lam}_n48_a1e-04_dt2"
        if (out / f"{name}.csv").exists():
            t, A, _ = load_run(name, out)
            ev, _ = load_theory(48, 2.0)
            j = int(np.argmin(np.abs(ev.wavelengths - lam)))
            G = np.interp(t, ev.times, cumulative_growth(ev.times, ev.sigma[:, j]))
            t1, t2 = REST_WINDOW
            i1 = int(np.argmin(np.abs(t - t1)))
            ax[1].plot(t, np.log(A / A[i1]), color=cols[lam], lw=2, alpha=0.6,
                       label=fr"2D, $\lambda$ = {lam} d")
            ax[1].plot(t, G - G[i1], "k--", lw=0.9)
            tm = 0.5 * (t1 + t2)
            sm = float(np.interp(tm, ev.times, ev.sigma[:, j]))
            Gm = float(np.interp(tm, t, G - G[i1]))
            ax[1].plot(t, Gm + sm * (t - tm), ":", color="0.4", lw=0.9)
            tr, r = local_rate(t, A)
            ax[2].plot(tr, r, color=cols[lam], lw=2, alpha=0.6,
                       label=fr"2D d ln A/dt, $\lambda$ = {lam} d")
            ax[2].plot(ev.times, ev.sigma[:, j], "k--", lw=0.9)
        name = f"l{lam}_n48_a5e-05_dt2_eig100"
        if (out / f"{name}.csv").exists():
            t, A, _ = load_run(name, out)
            tr, r = local_rate(t, A)
            ax[2].plot(tr, r, color=cols[lam], lw=0.9, ls="-.",
                       label=fr"seeded at t0 = 100 with the mode, $\lambda$ = {lam} d")
    for a in ax[1:]:
        for tt in REST_WINDOW:
            a.axvline(tt, color="0.8", lw=0.8)
    ax[0].set_title("frozen base (t0 = 100), 48 cells: -- exp(σ t)", fontsize=9)
    ax[1].set_title("from rest, base evolving: -- exp(∫σ dt), ··· frozen σ(200)", fontsize=9)
    ax[2].set_title("base evolving: d ln A/dt, -- σ(t) of the column", fontsize=9)
    for a in ax:
        a.set_xlabel(r"$t$ ($\sqrt{d/g}$)")
        a.legend(fontsize=7)
    ax[0].set_ylabel(r"$\ln A(t)/A(t_1)$")
    ax[2].set_ylabel(r"rate ($\sqrt{g/d}$)")
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)


def _fmt_rows(rows: list[dict], kind: str) -> list[str]:
    """Markdown table lines of one kind of comparison."""
    out = ["| case | λ (d) | cells y × z (W) | A | dt_max | transport | window | σ theory | "
           "σ measured | measured/theory − 1 | σ(t1) / σ(mid) / σ(t2) | 2D wall (s) |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["kind"] != kind:
            continue
        walls = ", walls" if r["sides"] == "free-slip" else ""
        out.append(
            f"| `{r['case']}` | {r['lam']:g} | {r['ny']} × {r['nz']} ({r['width']:g}{walls}) | "
            f"{r['amplitude']:.0e} | {r['dt_max']:g} | {r['stabilisation']} | "
            f"{r['t1']:g}–{r['t2']:g} | {r['sigma_theory']:.6f} | {r['sigma_measured']:.6f} | "
            f"{100 * r['rel_diff']:+.2f} % | {r['sigma_t1']:.5f} / {r['sigma_mid']:.5f} / "
            f"{r['sigma_t2']:.5f} | {r['wall_2d_s']:.0f} |")
    return out


def write_markdown(rows: list[dict], th: list[dict], path: Path, intro: str) -> None:
    """The results page: ``intro`` (the reading of the numbers), then the generated tables
    (frozen base, from rest, seeded with the base evolving, the 1D theory by mesh) with the
    commands and wall times."""
    lines = [intro.strip(), "",
             "## Frozen base in both calculations (t0 = 100)", "",
             "σ theory: the rightmost eigenvalue of the column state at t0 whose mode seeded "
             "the run; measured: ln(A(t2)/A(t1))/(t2 − t1) of `amp_light_1`.", "",
             *_fmt_rows(rows, "frozen"), ""]
    if not th:  # the frozen-base page alone (--surface)
        path.write_text("\n".join([*lines, "Commands: each row's `--run-case NAME`; the page: "
                                   "`.venv/bin/python -m benchmarks.growth_vs_theory --surface`.",
                                   ""]))
        return
    lines += ["## From rest, the base evolving", "",
              "σ theory: ⟨σ⟩ = (1/(t2 − t1)) ∫ σ(t) dt, σ(t) of the column's own state at t "
              "(base times every 2, same cells in y, column steps capped at the case's dt_max "
              "where cached, else 2); σ(t1) / σ(mid) / σ(t2): the frozen-time values.", "",
              *_fmt_rows(rows, "rest"), "",
              "## Seeded with the eigenmode at t0 = 100, the base evolving", "",
              *_fmt_rows(rows, "seeded"), "",
              "## The 1D theory by mesh", "",
              "| cells in y | column dt_max | λ (d) | σ(t = 100) | ⟨σ⟩ over t = 150–250 | "
              "wall (s, 151 base times × 2 λ) |", "|---|---|---|---|---|---|"]
    for r in th:
        lines.append(f"| {r['ny']} | {r['dt']:g} | {r['lam']:g} | {r['sigma_100']:.7f} | "
                     f"{r['mean_rest']:.7f} | {r['wall_s']:.0f} |")
    lines += ["", "Commands: each 2D row's `command` column in `growth_vs_theory.csv` "
              "(`.venv/bin/python -m benchmarks.growth_vs_theory --run-case NAME`); the 1D "
              "theory `--run-theory NY:DT`; everything missing and this page: "
              "`.venv/bin/python -m benchmarks.growth_vs_theory`. Wall times are on the shared "
              "2-core machine with 3–5 jobs running (ours and others'): they support no speed "
              "claim.", ""]
    path.write_text("\n".join(lines))


def ensure(names: list[str], theory: list[tuple[int, float]]) -> None:
    """Run every missing 1D theory and 2D case, each in a fresh serial subprocess (one at a
    time: the machine is shared), logging to RUNS/NAME.log."""
    RUNS.mkdir(parents=True, exist_ok=True)
    jobs = [(f"{ny}:{dt:g}", ["--run-theory", f"{ny}:{dt:g}"]) for ny, dt in theory
            if not theory_path(ny, dt).exists()]
    jobs += [(n, ["--run-case", n]) for n in names if not (RUNS / f"{n}.json").exists()]
    for tag, args in jobs:
        print(f"growth_vs_theory: running {tag}", flush=True)
        with open(RUNS / f"{tag.replace(':', '_dt')}.log", "w") as log:
            rc = subprocess.call([sys.executable, "-m", "benchmarks.growth_vs_theory", *args],
                                 cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
        if rc != 0:
            raise SystemExit(f"growth_vs_theory: {tag} failed (rc {rc}); see its log")


def main(argv: list[str] | None = None) -> int:
    """CLI: run what is missing, compare, write the CSV, the Markdown table and the figure.
    ``--run-case NAME`` / ``--run-theory NY:DT`` run one piece (used by the driver)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="the 12-cell cases only (~5 min); prints, writes out/.../quick.csv")
    ap.add_argument("--no-run", action="store_true", help="only analyse the cached runs")
    ap.add_argument("--surface", action="store_true",
                    help="the frozen-base cases with the free surface beside the lid's; "
                         "writes benchmarks/results/growth_vs_theory_free.md")
    ap.add_argument("--run-case", choices=sorted(CASES))
    ap.add_argument("--run-theory", metavar="NY:DT")
    args = ap.parse_args(argv)
    if args.run_case:
        run_case(CASES[args.run_case])
        return 0
    if args.run_theory:
        ny, dt = args.run_theory.split(":")
        run_theory(int(ny), float(dt))
        return 0
    if args.surface:
        if not args.no_run:
            ensure(FREE, [])
        rows = compare(FREE)
        for r in rows:
            print(f"{r['case']:48s} sigma {r['sigma_theory']:.6g} measured "
                  f"{r['sigma_measured']:.6g} ({100 * r['rel_diff']:+.2f} %)")
        write_markdown(rows, [], RESULTS / "growth_vs_theory_free.md", FREE_INTRO)
        return 0
    names = QUICK if args.quick else FULL
    theory = [(12, 2.0)] if args.quick else THEORY
    if not args.no_run:
        ensure(names, theory)
    rows = compare(names)
    th = [] if args.quick else theory_table()
    csv_path = RUNS / "quick.csv" if args.quick else RESULTS / "growth_vs_theory.csv"
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    write_csv(rows + [{"kind": "theory_1d", "case": f"--run-theory {r['ny']}:{r['dt']:g}",
                       "lam": r["lam"], "ny": r["ny"], "dt_max": r["dt"],
                       "t1": REST_WINDOW[0], "t2": REST_WINDOW[1],
                       "sigma_theory": r["mean_rest"], "sigma_100": r["sigma_100"],
                       "wall_1d_s": r["wall_s"]} for r in th], csv_path)
    for r in rows:
        print(f"{r['kind']:7s} {r['case']:42s} sigma {r['sigma_theory']:.6g} measured "
              f"{r['sigma_measured']:.6g} ({100 * r['rel_diff']:+.2f} %)")
    if not args.quick:
        plot(FIGURE)
        write_markdown(rows, th, RESULTS / "growth_vs_theory.md", INTRO)
    return 0


if __name__ == "__main__":
    sys.exit(main())
