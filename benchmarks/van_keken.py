"""The van Keken et al. (1997) Rayleigh-Taylor benchmark (cases 1a, 1b, 1c) through feseg's own
cross-section machinery: :class:`feseg.models.section.CrossSectionModel` with the constant-
viscosity closures :class:`feseg.physics.mixture.NewtonianMixture`, the shared weak form, SUPG
transport and the adaptive BDF2 stepper of :func:`feseg.run.simulate`. No form is rewritten here.

Set-up (van Keken et al. 1997, J. Geophys. Res. 102(B10), 22477; the mesh coordinate y is
vertical, z horizontal):

* box 0 <= z <= W = 0.9142, 0 <= y <= 1; free-slip side walls, no slip at the top and bottom;
* light fluid below, heavy above, the interface at y = 0.2 + 0.02 cos(pi z / W)
  (``mixture.initial = "light-near-base"`` with composition (0.2, 0.8), the wall mode 1 of
  ``mixture.perturbation``);
* eta_bottom / eta_top = 1, 0.1, 0.01 (cases 1a, 1b, 1c); delta rho g h / eta_top = 1;
* the composition is advected without diffusion (SUPG, the stabilisation of the model).

Stokes from an inertial code. The model keeps rho (u_t + L u): the momentum balance is
rho_mix (u_t + L u - g) = div(-p I + 2 eta D). Its inertia relative to the viscous stress is
Re = rho gamma L^2 / eta. In feseg's units rho_i = (6/pi) m_i with m = (1, 2) (so delta rho =
6/pi); we take gravity g = (0, -G, 0) with G = 1e4 and eta_top = delta rho G h, so that the time
unit eta_top / (delta rho G h) is 1 (the benchmark's) and Re = rho_L gamma h2^2 / eta_bottom
(:func:`inertia_number`, h2 = 0.2) is 4.4e-8 (1a), 1.9e-6 (1b), 4.2e-5 (1c). The residual effect
was measured by rerunning 1a with G = 1 and 0.1 (``--gravity``): the peak-time shift scales as
1/G and is 7e-8 relative at G = 1e4 (benchmarks/results/van_keken.md).

Status (benchmarks/results/van_keken.md): 1a is within 1 % of the published numbers at 64^2 and
within 3 % from 24^2 (the CI test). 1b and 1c are not reproduced: the unlimited (SUPG) species
transport lets f oscillate in the thin low-viscosity layer until it leaves [-0.5, 1.5] (1c on
32^2 at t ~ 11; 1b on 16^2 at t = 67, on 32^2 after the peak).

Measured, from the v_rms = sqrt(int (u_y^2 + u_z^2) dA / (W h)) series (``v_rms_plane``) at
output times every t_ref / 400 (t_ref the published peak time):

* ``gamma_fit``: the initial growth rate, d ln v_rms / dt at t = 0 from a quadratic fit of
  ln v_rms over 0 < t <= 0.2 t_peak (the linear coefficient; the quadratic term takes the
  start of the nonlinear saturation). This is the quantity the exact (Ramberg 1968)
  infinitesimal-amplitude rate predicts;
* ``gamma_half``: Underworld's ln(v_rms(t_half) / v_rms(0)) / t_half, t_half = t_peak / 2, with
  v_rms(0) the Stokes velocity of the initial state (the fit's intercept: the run starts from
  rest and reaches the Stokes velocity within the inertial time rho L^2 / eta ~ 1e-5);
* ``t_peak``, ``vrms_peak``: the first maximum of v_rms, from a parabola through the largest
  output and its two neighbours.

    .venv/bin/python -m benchmarks.van_keken                      # 1a, 1b, 1c on 32^2, 64^2 (hours)
    .venv/bin/python -m benchmarks.van_keken --cases 1a --cells 32,64,128
    .venv/bin/python -m benchmarks.van_keken --quick              # 1a on 32^2

writes ``benchmarks/results/van_keken.csv`` (each row with its command and machine).
"""

from __future__ import annotations

import argparse
import csv
import functools
import math
import platform
import sys
import time
from pathlib import Path

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
from mpi4py import MPI

import numpy as np

from feseg.models.section import CrossSectionModel
from feseg.params import Config, load_config
from feseg.physics.mixture import NewtonianMixture
from feseg.reference import rt_theory
from feseg.run import SimulationError, simulate

RESULTS = Path(__file__).parent / "results" / "van_keken.csv"

WIDTH = 0.9142
HEIGHT = 1.0
H_LIGHT = 0.2          # thickness of the light bottom layer
AMPLITUDE = 0.02       # interface displacement
DENSITY_RATIOS = (1.0, 2.0)  # light, heavy: rho_i = (6/pi) m_i, delta rho = 6/pi
GRAVITY = 1.0e4        # |g| in feseg's units; eta_top = delta rho |g| h

#: eta_bottom / eta_top per case
CASES = {"1a": 1.0, "1b": 0.1, "1c": 0.01}

#: exact infinitesimal-amplitude growth rates (Ramberg 1968; docs/instability-2d.md section 1),
#: checked against :func:`ramberg_growth_rate` when the module runs
GAMMA_EXACT = {"1a": 0.010940, "1b": 0.047055, "1c": 0.103835}

#: published (gamma, t of the first v_rms peak, first peak value): van Keken et al. 1997 as
#: tabulated in the Underworld notebook ("approximately"); for 1a the consensus of the codes
#: (CND 48^2 208.5 / 0.0030943, HS 81^2 208.99 / 0.0030916, Tackley & King 2003 209.2 / 0.003102)
#: is a peak of 0.00309 at t = 208-211
PUBLISHED = {"1a": (0.0112, 208.99, 0.00309), "1b": (0.0459, 71.92, 0.0095),
             "1c": (0.1042, 49.57, 0.0146)}

#: run each case to this time (past the first peak)
#: run each case to this time (past the first peak; the unlimited transport of the sharp front
#: fails later: 1b on 32^2 at t = 89)
T_END = {"1a": 260.0, "1b": 85.0, "1c": 60.0}


def ramberg_growth_rate(visc_ratio: float, h1: float = HEIGHT - H_LIGHT, h2: float = H_LIGHT,
                        wavelength: float = 2 * WIDTH) -> float:
    """Stokes growth rate of two layers between no-slip plates in units of delta rho g h /
    eta_top (Ramberg 1968; Gerya 2010): heavy fluid 1 (h1, eta_1 = 1) over light fluid 2 (h2,
    eta_2 = visc_ratio), :func:`feseg.reference.rt_theory.ramberg_growth_rate`."""
    return abs(rt_theory.ramberg_growth_rate(h1, h2, wavelength, 1.0, visc_ratio, 1.0))


def default_interface_width(cells: int) -> float:
    """w = 0.32 / cells: 0.64 of the Q2 node spacing 1 / (2 cells), the narrowest sigmoid that
    the unlimited (SUPG) advection carries with overshoots of ~1e-3 at the start (w = 0.32
    spacings: 3e-2; a step: 0.34). It shrinks with the mesh, so the runs converge to the
    sharp interface of the benchmark: by linear theory (a 1D Stokes eigenproblem for the
    smooth profile) w lowers the case-1a rate by 0.67 % at w = 0.01 (32^2), 0.20 % at 0.005
    (64^2), 0.05 % at 0.0025 (128^2), i.e. as w^2."""
    return 0.32 / cells


def config(case: str, cells: int, *, interface_width: float | None = None,
           f_atol: float = 1e-3,
           t_end: float | None = None, every: float | None = None,
           jacobian_lag: int = 5, stabilisation: str = "supg") -> Config:
    """The feseg configuration of case ``case`` on cells x cells Q2 cells.

    ``chute.theta_deg`` stays at its default: the Newtonian closures take their own (vertical)
    gravity, and the granular validation of the inclination is left intact.
    """
    if case not in CASES:
        raise ValueError(f"case must be one of {', '.join(CASES)} (got {case!r})")
    t_ref = PUBLISHED[case][1]
    return load_config({
        "domain": {"kind": "cross-section", "width": WIDTH, "sides": "free-slip"},
        "chute": {"h_min": HEIGHT},
        "mixture": {"names": ["light", "heavy"], "density_ratios": list(DENSITY_RATIOS),
                    "composition": [H_LIGHT, 1.0 - H_LIGHT], "initial": "light-near-base",
                    "interface_width": (default_interface_width(cells)
                                        if interface_width is None else interface_width),
                    "perturbation": {"amplitude": AMPLITUDE, "mode": 1}},
        "numerics": {"cells": cells, "cells_z": cells, "layer_height": "fixed",
                     "stabilisation": stabilisation, "t_end": t_end or T_END[case], "dt": 0.01,
                     "dt_min": 1e-8, "dt_max": t_ref / 50, "f_atol": f_atol,
                     "v_rtol": 1e-3, "bounds_tolerance": 0.5, "plane_rtol": 0.0,
                     "jacobian_lag": jacobian_lag, "jacobian_lag_persists": jacobian_lag > 1},
        "output": {"every": every or t_ref / 400, "profile_times": [], "xdmf_every": 1e9,
                   "checkpoint_every": 1e9, "progress_every_s": 30.0},
    })


def physics(case: str, gravity: float = GRAVITY, bounded: bool = True,
            diffusivity: float = 0.0) -> functools.partial:
    """NewtonianMixture with eta_top = delta rho |g| h, eta_bottom = ratio eta_top, g = -|g| e_y;
    ``bounded``: the viscosity sees f clipped to [0, 1] (the SUPG over- and undershoots at the
    sharp front would otherwise take eta of case 1c below eta_bottom, even below 0)."""
    m = np.asarray(DENSITY_RATIOS) / min(DENSITY_RATIOS)
    drho = 6.0 / math.pi * (m[1] - m[0])
    eta_top = drho * gravity * HEIGHT
    return functools.partial(NewtonianMixture, viscosities=[CASES[case] * eta_top, eta_top],
                             gravity=(0.0, -gravity, 0.0), bounded=bounded,
                             diffusivity=diffusivity)


def inertia_number(case: str, gravity: float = GRAVITY) -> float:
    """Re = rho gamma h2^2 / eta of the light (bottom) layer, the larger of the two layers':
    rho_L = 6/pi, gamma the exact rate, h2 = 0.2 (the plume scale), eta_bottom."""
    m = np.asarray(DENSITY_RATIOS) / min(DENSITY_RATIOS)
    drho = 6.0 / math.pi * (m[1] - m[0])
    eta_b = CASES[case] * drho * gravity * HEIGHT
    return 6.0 / math.pi * m[0] * GAMMA_EXACT[case] * H_LIGHT**2 / eta_b


def analyse(t: np.ndarray, v: np.ndarray) -> dict[str, float]:
    """gamma_fit, gamma_half, v0 (= v_rms(0)), t_peak and vrms_peak of a v_rms(t) series (see
    the module docstring). Raises ValueError if the series has no interior maximum."""
    t, v = np.asarray(t, float), np.asarray(v, float)
    i = next((k for k in range(1, len(v) - 1) if v[k] > 0 and v[k] >= v[k - 1]
              and v[k] > v[k + 1]), None)
    if i is None:
        raise ValueError("v_rms has no first maximum before the end of the run")
    # vertex of the parabola through (t[i-1], v[i-1]), (t[i], v[i]), (t[i+1], v[i+1])
    c = np.polyfit(t[i - 1:i + 2] - t[i], v[i - 1:i + 2], 2)
    dt_v = -c[1] / (2 * c[0])
    t_peak, v_peak = t[i] + dt_v, float(np.polyval(c, dt_v))
    early = (t > 0) & (t <= 0.2 * t_peak) & (v > 0)
    q = np.polyfit(t[early], np.log(v[early]), 2)
    gamma_fit, v0 = float(q[1]), float(math.exp(q[2]))
    t_half = 0.5 * t_peak
    v_half = float(np.interp(t_half, t, v))
    return {"gamma_fit": gamma_fit, "gamma_half": math.log(v_half / v0) / t_half, "v0": v0,
            "t_peak": float(t_peak), "vrms_peak": v_peak}


def run_case(case: str, cells: int, *, comm: MPI.Comm = MPI.COMM_WORLD,
             gravity: float = GRAVITY, interface_width: float | None = None,
             f_atol: float = 1e-3, t_end: float | None = None, jacobian_lag: int = 5,
             bounded: bool = True, diffusivity: float = 0.0,
             stabilisation: str = "supg", series: Path | None = None,
             progress: bool = False) -> dict:
    """One run: the measured numbers, their errors against the published ones, and the cost.
    ``series``: also write the (t, v_rms, f_min, f_max) rows to this CSV; ``progress``: a
    progress line on stderr every 30 s of wall time."""
    cfg = config(case, cells, interface_width=interface_width, f_atol=f_atol, t_end=t_end,
                 jacobian_lag=jacobian_lag, stabilisation=stabilisation)
    model = functools.partial(CrossSectionModel, physics=physics(case, gravity, bounded,
                                                                       diffusivity))
    row: dict = {"case": case, "cells": f"{cells}x{cells}", "ranks": comm.size,
                 "gravity": gravity, "interface_width": cfg["mixture.interface_width"],
                 "f_atol": f_atol,
                 "jacobian_lag": jacobian_lag, "bounded_viscosity": bounded,
                 "diffusivity": diffusivity, "stabilisation": stabilisation,
                 "inertia_Re": inertia_number(case, gravity)}
    t0 = time.perf_counter()
    try:
        res = simulate(cfg, None, comm=comm, progress=progress, model_class=model,
                       prefix=f"vk{case}_{cells}_")
    except SimulationError as e:
        row.update(status=f"failed: {e}", wall_s=time.perf_counter() - t0)
        return row
    t = np.array([r["t"] for r in res.rows])
    v = np.array([r["v_rms_plane"] for r in res.rows])
    if series is not None and comm.rank == 0:
        np.savetxt(series, [[r[k] for k in ("t", "v_rms_plane", "f_min", "f_max")]
                            for r in res.rows], delimiter=",", header="t,v_rms,f_min,f_max",
                   comments="")
    s = res.stats
    row.update(status="ok", wall_s=time.perf_counter() - t0, setup_jit_s=s.setup_s,
               solve_s=s.solve_s, steps=s.steps, rejected=s.rejected, newton_its=s.newton_its,
               f_min=min(r["f_min"] for r in res.rows), f_max=max(r["f_max"] for r in res.rows),
               mass_drift=max(abs(r["mean_f_light"] / res.rows[0]["mean_f_light"] - 1)
                              for r in res.rows))
    try:
        row.update(analyse(t, v))
    except ValueError as e:
        row["status"] = f"no peak: {e}"
        return row
    _, t_pub, v_pub = PUBLISHED[case]
    row.update(gamma_exact=GAMMA_EXACT[case],
               err_gamma_fit=row["gamma_fit"] / GAMMA_EXACT[case] - 1,
               err_gamma_half=row["gamma_half"] / GAMMA_EXACT[case] - 1,
               t_pub=t_pub, err_t_peak=row["t_peak"] / t_pub - 1,
               vrms_pub=v_pub, err_vrms_peak=row["vrms_peak"] / v_pub - 1)
    return row


def _machine() -> str:
    import os
    return f"{platform.node()} {platform.processor() or platform.machine()} " \
           f"{os.cpu_count()} cores, Python {platform.python_version()}"


def main(argv: list[str] | None = None) -> int:
    """Run the cases on the meshes and append the rows to ``benchmarks/results/van_keken.csv``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default="1a,1b,1c")
    ap.add_argument("--cells", default="32,64")
    ap.add_argument("--quick", action="store_true", help="1a on 32^2 only")
    ap.add_argument("--gravity", type=float, default=GRAVITY,
                    help="|g| (eta scales with it: the inertia goes as 1/|g|)")
    ap.add_argument("--interface-width", type=float, default=None,
                    help="sigmoid width of the initial interface (default 0.32 / cells)")
    ap.add_argument("--f-atol", type=float, default=1e-3, help="numerics.f_atol")
    ap.add_argument("--jacobian-lag", type=int, default=5, help="numerics.jacobian_lag "
                    "(persisting across steps when > 1)")
    ap.add_argument("--t-end", type=float, default=None,
                    help="end time (default: per case, past the first peak)")
    ap.add_argument("--diffusivity", type=float, default=0.0,
                    help="a numerical diffusivity D of the composition (default 0)")
    ap.add_argument("--stabilisation", default="supg",
                    help="numerics.stabilisation: supg, none or entropy-viscosity")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    ap.add_argument("--fresh", action="store_true", help="overwrite the CSV instead of appending")
    args = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    for case, lam in CASES.items():  # the exact rates quoted are the formula's
        assert abs(ramberg_growth_rate(lam) / GAMMA_EXACT[case] - 1) < 1e-4, case
    cases = ["1a"] if args.quick else args.cases.split(",")
    cells = [32] if args.quick else [int(c) for c in args.cells.split(",")]
    command = (f".venv/bin/mpiexec -n {comm.size} " if comm.size > 1 else "") + \
        ".venv/bin/python -m benchmarks.van_keken " + " ".join(sys.argv[1:] if argv is None
                                                               else argv)
    rows = []
    for case in cases:
        for n in cells:
            row = run_case(case, n, comm=comm, gravity=args.gravity,
                           interface_width=args.interface_width, f_atol=args.f_atol,
                           jacobian_lag=args.jacobian_lag, t_end=args.t_end,
                           diffusivity=args.diffusivity, stabilisation=args.stabilisation,
                           progress=not args.quiet)
            row.update(command=command.strip(), machine=_machine())
            rows.append(row)
            if comm.rank == 0:
                if row["status"] == "ok":
                    print(f"{case} {row['cells']:>8}: gamma_fit {row['gamma_fit']:.6f} "
                          f"({row['err_gamma_fit']:+.2%} vs exact), gamma_half "
                          f"{row['gamma_half']:.6f}, peak {row['vrms_peak']:.6f} "
                          f"({row['err_vrms_peak']:+.2%}) at t = {row['t_peak']:.2f} "
                          f"({row['err_t_peak']:+.2%}); {row['steps']} steps, solve "
                          f"{row['solve_s']:.1f} s, JIT {row['setup_jit_s']:.1f} s",
                          flush=True)
                else:
                    print(f"{case} {row['cells']}: {row['status']}", flush=True)
    if comm.rank == 0:
        keys = list(dict.fromkeys(k for r in rows for k in r))
        args.out.parent.mkdir(parents=True, exist_ok=True)
        old: list[dict] = []
        if args.out.exists() and not args.fresh:
            with args.out.open() as fh:
                old = list(csv.DictReader(fh))
            keys = list(dict.fromkeys([*(old[0].keys() if old else []), *keys]))
        with args.out.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=keys)
            w.writeheader()
            for r in [*old, *rows]:
                w.writerow({k: (f"{v:.8g}" if isinstance(v, float) else v)
                            for k, v in r.items()})
    return 0 if all(r["status"] == "ok" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
