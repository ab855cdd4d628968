"""Dispersion curves sigma(lambda) of the 1D column's states: ``feseg stability``.

The base states are the 1D (column) run of the configuration (a cross-section config is run as
its column) at the requested times; for each,
:class:`feseg.analysis.linear_stability.FourierStability` gives the rightmost growth rate sigma at
every cross-slope wavelength lambda = 2 pi / k_z of the scan and every downslope wavenumber k_x
(``--kx``, default 0: the cross-slope modes; oblique modes e^{i(k_x x + k_z z)} otherwise,
docs/oblique-modes.md), and the most unstable wavelength lambda_max and sigma_max are refined by a
parabola in ln(lambda) through the three best points. Files: ``dispersion.csv`` (t, h, wavelength,
k, sigma, sigma_imag, kx; k = k_z, sigma = Re, sigma_imag = Im of the rightmost eigenvalue, c =
-sigma_imag / kx the phase speed), ``most_unstable.csv`` (t, h, lambda_max, sigma_max,
e_folding_time, kx) and ``dispersion.png``; the base run's own outputs in ``base/``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from mpi4py import MPI

import numpy as np
import ufl

from feseg.analysis.linear_stability import FourierStability
from feseg.params import COLUMN_OFF, Config, load_config


@dataclass
class Scan:
    """sigma(lambda) at each base time and k_x, and the refined maxima. ``sigma``,
    ``sigma_imag``, ``lam_max`` and ``sigma_max`` are those at ``kx[0]`` (0 by default);
    ``sigma_kx[i, m, j]`` (and ``sigma_imag_kx``) is at times[i], kx[m], wavelengths[j], and
    ``lam_max_kx[i, m]``, ``sigma_max_kx[i, m]`` its maxima over the wavelengths."""

    times: list[float]
    heights: list[float]
    wavelengths: np.ndarray
    sigma: np.ndarray  # (n_times, n_wavelengths), real part of the rightmost eigenvalue
    sigma_imag: np.ndarray
    lam_max: list[float] = field(default_factory=list)
    sigma_max: list[float] = field(default_factory=list)
    stability: FourierStability | None = None  # the operator, at the last base state
    kx: np.ndarray = field(default_factory=lambda: np.zeros(1))
    sigma_kx: np.ndarray | None = None  # (n_times, n_kx, n_wavelengths)
    sigma_imag_kx: np.ndarray | None = None
    lam_max_kx: np.ndarray | None = None  # (n_times, n_kx)
    sigma_max_kx: np.ndarray | None = None


def column_config(cfg: Config, t_end: float) -> Config:
    """The column (1D) configuration of ``cfg`` run to ``t_end``, quietly (its surface is
    free already: ``domain.surface`` back to its default)."""
    over = {"domain.kind": "column", **COLUMN_OFF,
            "numerics.t_end": float(t_end),
            "output.progress_every_s": 0.0}
    return load_config(dict(cfg.sections), over)


def set_base_from_column(stab: FourierStability, model) -> None:
    """Base (u_x, 0, 0; p = P; f) from a :class:`feseg.models.column.ChuteModel` state ``model.w``
    (the stability problem lives on the column's mesh)."""
    cl = model.closures(model.w)
    parts = ufl.split(model.w)
    f = parts[1] if model.N > 1 else None
    stab.set_base(parts[0][0], cl.p, f)


def rightmost(stab: FourierStability, wavelength: float, target: float, nev: int = 8) -> complex:
    """The eigenvalue with the largest real part. Shift-and-invert finds the eigenvalues nearest
    a target; for a target right of the whole spectrum (``target``, an upper bound of the growth
    rates, e.g. the shear rate) the nearest is the rightmost (every eigenvalue nearer to it lies
    further right, for a rightmost eigenvalue on or near the real axis). A second pass about a
    target just right of that answer polishes it (the first pass sees a weak separation)."""
    sig = stab.growth_rates(wavelength, target=target, nev=nev)[0].sigma
    polish = sig.real + max(0.3 * abs(sig.real), 1e-3 * abs(target))
    best = stab.growth_rates(wavelength, target=polish, nev=4)[0].sigma
    return best if best.real >= sig.real - 1e-9 * abs(target) else sig


def growth_rate(stab: FourierStability, wavelength: float, kx: float, target: float) -> complex:
    """The rightmost eigenvalue at k_z = 2 pi / wavelength and k_x: :func:`rightmost`
    (shift-and-invert, as before) for k_x = 0, where it lies on or near the real axis; for
    k_x != 0 the base's advection moves it off the axis by -i k_x c (c up to the surface
    speed), where a real target misses it, so a dense solve of the e^{+i theta} pencil
    (:meth:`FourierStability.rightmost_dense`)."""
    if kx == 0.0:
        return rightmost(stab, wavelength, target)
    return stab.rightmost_dense(wavelength, kx).sigma


def refine_maximum(lams: np.ndarray, sig: np.ndarray) -> tuple[float, float]:
    """(lambda_max, sigma_max): a parabola in ln(lambda) through the best point and its two
    neighbours (the end point itself if the maximum is at an end of the scan)."""
    i = int(np.argmax(sig))
    if i == 0 or i == len(sig) - 1:
        return float(lams[i]), float(sig[i])
    x = np.log(lams[i - 1:i + 2])
    a, b, c = np.polyfit(x, sig[i - 1:i + 2], 2)
    if a >= 0:
        return float(lams[i]), float(sig[i])
    xm = -b / (2 * a)
    return float(math.exp(xm)), float(c - b * b / (4 * a))


def scan(cfg: Config, times: Sequence[float], wavelengths: Sequence[float],
         outdir: Path | None = None, target: float = 0.5, progress: bool = True,
         kx: Sequence[float] = (0.0,)) -> Scan:
    """Run the column to each base time and scan sigma(k_x, lambda) (serial: the 1D problems
    are small). The run to the last time writes its outputs to ``outdir/base``; the others are
    the same run stopped earlier (the stepper lands on t_end exactly), without files. Any
    k_x != 0 makes the operator oblique (:class:`FourierStability` ``oblique=True``; at
    k_x = 0 it assembles the cross-slope matrices, the same numbers)."""
    from feseg.run import simulate

    comm = MPI.COMM_SELF
    times = sorted(float(t) for t in times)
    kxs = np.asarray(list(kx), dtype=float)
    base_dir = None if outdir is None else Path(outdir) / "base"
    lams = np.asarray(sorted(wavelengths), dtype=float)
    shape = (len(times), kxs.size, lams.size)
    sig, sig_i = np.empty(shape), np.empty(shape)
    lmax, smax = np.empty(shape[:2]), np.empty(shape[:2])
    res = Scan(times, [], lams, sig[:, 0, :], sig_i[:, 0, :], kx=kxs, sigma_kx=sig,
               sigma_imag_kx=sig_i, lam_max_kx=lmax, sigma_max_kx=smax)
    for it, t in enumerate(times):
        last = it == len(times) - 1
        run = simulate(column_config(cfg, t), base_dir if last else None, comm=comm,
                       progress=False, prefix="feseg_stability_base_")
        model = run.model
        # on this run's own mesh, at its h(t) (a previous run's mesh has a previous h)
        stab = FourierStability(column_config(cfg, t), model.msh, model.k,
                                oblique=bool(np.any(kxs != 0.0)),
                                surface=cfg["domain.surface"])
        set_base_from_column(stab, model)
        res.heights.append(model.h)
        for m, kxm in enumerate(kxs):
            for j, lam in enumerate(lams):
                s = growth_rate(stab, lam, float(kxm), target)
                sig[it, m, j], sig_i[it, m, j] = s.real, s.imag
            lmax[it, m], smax[it, m] = refine_maximum(lams, sig[it, m])
            if progress:
                _report(t, model.h, float(kxm), lmax[it, m], smax[it, m], kxs.size > 1
                        or kxm != 0.0)
        res.stability = stab
        res.lam_max.append(float(lmax[it, 0]))
        res.sigma_max.append(float(smax[it, 0]))
    return res


def _report(t: float, h: float, kx: float, lm: float, sm: float, with_kx: bool) -> None:
    """One progress line: lambda_max, sigma_max and the e-folding time 1 / sigma_max."""
    at = f", k_x = {kx:g}" if with_kx else ""
    print(f"feseg stability: t = {t:g}, h = {h:.4f}{at}: lambda_max = {lm:.3g} d, "
          f"sigma_max = {sm:.4g} (e-folding time {1 / sm if sm > 0 else math.inf:.4g})",
          flush=True)


def write(res: Scan, outdir: Path) -> None:
    """dispersion.csv, most_unstable.csv and dispersion.png in ``outdir``: one row per (t,
    k_x, wavelength) and per (t, k_x), k_x the last column."""
    outdir.mkdir(parents=True, exist_ok=True)
    sig = res.sigma_kx if res.sigma_kx is not None else res.sigma[:, None, :]
    sig_i = res.sigma_imag_kx if res.sigma_imag_kx is not None else res.sigma_imag[:, None, :]
    lmax = res.lam_max_kx if res.lam_max_kx is not None else np.array(res.lam_max)[:, None]
    smax = res.sigma_max_kx if res.sigma_max_kx is not None else np.array(res.sigma_max)[:, None]
    with open(outdir / "dispersion.csv", "w") as fh:
        fh.write("t,h,wavelength,k,sigma,sigma_imag,kx\n")
        for i, t in enumerate(res.times):
            for m, kx in enumerate(res.kx):
                for j, lam in enumerate(res.wavelengths):
                    fh.write(f"{t:.10g},{res.heights[i]:.10g},{lam:.10g},"
                             f"{2 * math.pi / lam:.10g},{sig[i, m, j]:.10g},"
                             f"{sig_i[i, m, j]:.10g},{kx:.10g}\n")
    with open(outdir / "most_unstable.csv", "w") as fh:
        fh.write("t,h,lambda_max,sigma_max,e_folding_time,kx\n")
        for i, t in enumerate(res.times):
            for m, kx in enumerate(res.kx):
                lm, sm = lmax[i, m], smax[i, m]
                tau = 1.0 / sm if sm > 0 else math.inf
                fh.write(f"{t:.10g},{res.heights[i]:.10g},{lm:.10g},{sm:.10g},{tau:.10g},"
                         f"{kx:.10g}\n")
    plot(res, outdir / "dispersion.png")


def plot(res: Scan, path: Path) -> None:
    """sigma against lambda, one curve per base time, the maxima marked; with several k_x,
    one panel per base time and one curve per k_x."""
    from feseg.io.plotting import DPI, pyplot, time_colours

    plt = pyplot()
    if res.kx.size > 1:
        _plot_kx(res, path, plt, DPI)
        return
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    cols = time_colours(len(res.times))
    for i, t in enumerate(res.times):
        col = cols[i]
        ax.semilogx(res.wavelengths, res.sigma[i], color=col, label=f"t = {t:g}")
        ax.plot(res.lam_max[i], res.sigma_max[i], "o", color=col, ms=4)
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel(r"wavelength $\lambda$ ($d$)")
    ax.set_ylabel(r"growth rate $\sigma$ ($\sqrt{g/d}$)")
    kx = f", $k_x$ = {res.kx[0]:g}" if res.kx[0] != 0.0 else ""
    ax.set_title(f"frozen-time linear stability of the column states{kx}")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)


def _plot_kx(res: Scan, path: Path, plt: object, dpi: int) -> None:
    """Re sigma(lambda = 2 pi / k_z): a panel per base time, a curve per k_x."""
    n = len(res.times)
    fig, axs = plt.subplots(1, n, figsize=(3.6 * n + 0.8, 3.6), sharey=True, squeeze=False)
    cols = plt.get_cmap("viridis")(np.linspace(0.0, 0.9, res.kx.size))
    for i, t in enumerate(res.times):
        ax = axs[0, i]
        for m, kx in enumerate(res.kx):
            ax.semilogx(res.wavelengths, res.sigma_kx[i, m], color=cols[m],
                        label=f"$k_x$ = {kx:g}")
            ax.plot(res.lam_max_kx[i, m], res.sigma_max_kx[i, m], "o", color=cols[m], ms=3)
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set_title(f"t = {t:g}, h = {res.heights[i]:.2f}", fontsize=9)
        ax.set_xlabel(r"cross-slope wavelength $2\pi/k_z$ ($d$)")
    axs[0, 0].set_ylabel(r"growth rate Re $\sigma$ ($\sqrt{g/d}$)")
    axs[0, -1].legend(fontsize=7)
    fig.suptitle(r"oblique modes $e^{i(k_x x + k_z z)}$ of the frozen column states",
                 fontsize=10)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)


def parse_wavelengths(text: str) -> np.ndarray:
    """'5:100:40' (log-spaced, 40 points) or a comma list '10,20,40'."""
    if ":" in text:
        lo, hi, n = text.split(":")
        return np.geomspace(float(lo), float(hi), int(n))
    return np.array([float(v) for v in text.split(",")])


def parse_kx(text: str) -> np.ndarray:
    """A comma list of downslope wavenumbers k_x >= 0 (1/d), '0,0.1,0.3'; duplicates dropped,
    sorted (k_x < 0 is the mirror image z -> -z of |k_x|: the same Re sigma)."""
    kx = np.array([float(v) for v in text.split(",")])
    return np.unique(kx)


# ---------------------------------------------------------------------- along the evolution
@dataclass
class ColumnState:
    """One accepted state of the column run: time, dof array and layer height."""

    t: float
    x: np.ndarray
    h: float


@dataclass
class Evolution:
    """sigma(lambda) along the base's own evolution: ``sigma[i, j]`` at ``times[i]``,
    ``wavelengths[j]``, each eigen-solve on the column state of that time (frozen there)."""

    times: np.ndarray
    heights: np.ndarray
    wavelengths: np.ndarray
    sigma: np.ndarray  # (n_times, n_wavelengths), real part of the rightmost eigenvalue
    sigma_imag: np.ndarray

    def integral(self, j: int, t1: float, t2: float) -> float:
        """G = int_{t1}^{t2} sigma_j(t) dt by the trapezoid rule on ``times`` (t1, t2
        interpolated linearly), so that the linear amplitude grows by exp(G) over [t1, t2]."""
        return float(np.interp(t2, self.times, cumulative_growth(self.times, self.sigma[:, j]))
                     - np.interp(t1, self.times,
                                 cumulative_growth(self.times, self.sigma[:, j])))

    def mean(self, j: int, t1: float, t2: float) -> float:
        """<sigma_j> = G / (t2 - t1): the constant rate with the same growth over [t1, t2]."""
        return self.integral(j, t1, t2) / (t2 - t1)


def cumulative_growth(times: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """G(t_i) = int_{t_0}^{t_i} sigma dt (trapezoid), G(t_0) = 0: ln A(t)/A(t_0) of a mode
    that follows the frozen-time growth rate adiabatically."""
    t, s = np.asarray(times, dtype=float), np.asarray(sigma, dtype=float)
    return np.concatenate([[0.0], np.cumsum(0.5 * (s[1:] + s[:-1]) * np.diff(t))])


def column_evolution(cfg: Config, t_end: float, dt_max: float | None = None,
                     prefix: str = "feseg_stability_evol_") -> tuple[object, list[ColumnState]]:
    """Run the column of ``cfg`` (serially) from t_start to ``t_end`` with steps capped at
    ``dt_max`` (None: the config's), and keep every accepted state (the initial one first).

    Returns (model, states); the model's mesh is the one the states live on (its height is
    that of the last state)."""
    from feseg.models.column import ChuteModel
    from feseg.run import simulate

    states: list[ColumnState] = []

    class _Recording(ChuteModel):
        """The column, keeping its initial state."""

        def set_initial_state(self, c: Config, profile=None) -> float:
            """As :meth:`ChuteModel.set_initial_state`, and store (t_start, x_0, h_0)."""
            h = super().set_initial_state(c, profile)
            states.append(ColumnState(c["numerics.t_start"], self.w.x.array.copy(), h))
            return h

    def keep(t_n: float, dt: float, a: object) -> None:
        """on_attempt: store each accepted state."""
        if a.why is None and a.state is not None:
            states.append(ColumnState(a.state.t, a.state.x.copy(), a.state.h))

    ccfg = column_config(cfg, t_end)
    if dt_max is not None:
        ccfg = load_config(dict(ccfg.sections), {"numerics.dt_max": float(dt_max)})
    run = simulate(ccfg, None, comm=MPI.COMM_SELF, progress=False, prefix=prefix,
                   model_class=_Recording, on_attempt=keep)
    return run.model, states


def state_at(states: Sequence[ColumnState], t: float) -> tuple[np.ndarray, float]:
    """(x, h) at time t on the integrator's polynomial: for t in [t_i, t_{i+1}] the quadratic
    x(t) = sum_j l_j(t) x_j through t_{i+1}, t_i, t_{i-1} (linear on the first step), the
    interpolant the recorder uses for the outputs."""
    from feseg.stepping.timestepping import lagrange_weights

    ts = np.array([s.t for s in states])
    if t <= ts[0] + 1e-12:
        return states[0].x.copy(), states[0].h
    if t > ts[-1] + 1e-9:
        raise ValueError(f"t = {t} is after the last state ({ts[-1]})")
    i = min(int(np.searchsorted(ts, t, side="left")), len(ts) - 1)  # ts[i-1] < t <= ts[i]
    nodes = [states[j] for j in range(i, max(i - 3, -1), -1)]
    w = lagrange_weights([s.t for s in nodes], t)
    x = sum(wj * s.x for wj, s in zip(w, nodes, strict=True))
    h = float(sum(wj * s.h for wj, s in zip(w, nodes, strict=True)))
    return x, h


def sigma_along(cfg: Config, times: Sequence[float], wavelengths: Sequence[float],
                dt_max: float | None = None, target: float = 0.5,
                prefix: str = "feseg_stability_evol_") -> Evolution:
    """sigma_j(t_i): the rightmost eigenvalue of the frozen-time problem
    -A(w0(t_i)) x = sigma M(w0(t_i)) x at each wavelength, with w0(t_i) the column state of
    ``cfg`` at t_i along ONE column run (steps capped at ``dt_max``; states between steps on the
    integrator's polynomial). One :class:`FourierStability` is built and re-based at every time.
    Every search starts from ``target`` (right of the spectrum), not from the previous time's
    eigenvalue: the rightmost eigenvalue grows from ~1e-6 at rest, and a target just right of a
    small old value finds the eigenvalue nearest to it, not the rightmost one."""
    times = np.asarray(sorted(float(t) for t in times))
    lams = np.asarray(wavelengths, dtype=float)
    model, states = column_evolution(cfg, float(times[-1]), dt_max, prefix=prefix)
    stab = FourierStability(column_config(cfg, float(times[-1])), model.msh, model.k,
                            prefix=prefix + "lsa_", surface=cfg["domain.surface"])
    sig = np.empty((times.size, lams.size))
    sig_i = np.empty_like(sig)
    heights = np.empty(times.size)
    for i, t in enumerate(times):
        x, h = state_at(states, float(t))
        model.set_height(h)
        model.w.x.array[:] = x
        set_base_from_column(stab, model)
        heights[i] = h
        for j, lam in enumerate(lams):
            s = rightmost(stab, float(lam), float(target))
            sig[i, j], sig_i[i, j] = s.real, s.imag
    return Evolution(times, heights, lams, sig, sig_i)


__all__ = ["ColumnState", "Evolution", "Scan", "column_config", "column_evolution",
           "cumulative_growth", "growth_rate", "parse_kx", "parse_wavelengths", "refine_maximum",
           "rightmost", "scan",
           "set_base_from_column", "sigma_along", "state_at", "write"]
