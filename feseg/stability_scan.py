"""Dispersion curves sigma(lambda) of the 1D column's states: ``feseg stability``.

The base states are the 1D (column) run of the configuration (a cross-section config is run as
its column) at the requested times; for each, :class:`feseg.linear_stability.FourierStability`
gives the rightmost growth rate sigma at every wavelength of the scan, and the most unstable
wavelength lambda_max and sigma_max are refined by a parabola in ln(lambda) through the three
best points. Files: ``dispersion.csv`` (t, h, wavelength, k, sigma, sigma_imag),
``most_unstable.csv`` (t, h, lambda_max, sigma_max, e_folding_time) and ``dispersion.png``; the
base run's own outputs in ``base/``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from mpi4py import MPI

import numpy as np
import ufl

from feseg.linear_stability import FourierStability
from feseg.params import Config, load_config


@dataclass
class Scan:
    """sigma(lambda) at each base time, and the refined maxima."""

    times: list[float]
    heights: list[float]
    wavelengths: np.ndarray
    sigma: np.ndarray  # (n_times, n_wavelengths), real part of the rightmost eigenvalue
    sigma_imag: np.ndarray
    lam_max: list[float] = field(default_factory=list)
    sigma_max: list[float] = field(default_factory=list)
    stability: FourierStability | None = None  # the operator, at the last base state


def column_config(cfg: Config, t_end: float) -> Config:
    """The column (1D) configuration of ``cfg`` run to ``t_end``, quietly."""
    over = {"domain.kind": "column", "numerics.t_end": float(t_end),
            "output.progress_every_s": 0.0}
    return load_config(dict(cfg.sections), over)


def set_base_from_column(stab: FourierStability, model) -> None:
    """Base (u_x, 0, 0; p = P; f) from a :class:`feseg.chute.ChuteModel` state ``model.w``
    (the stability problem lives on the column's mesh)."""
    cl = model.closures(model.w)
    parts = ufl.split(model.w)
    f = parts[1] if model.N > 1 else None
    stab.set_base(parts[0][0], cl.P, f)


def rightmost(stab: FourierStability, wavelength: float, guess: float, nev: int = 6,
              passes: int = 4) -> complex:
    """The eigenvalue with the largest real part, by shift-and-invert about targets placed just
    right of the current estimate until it no longer moves (every eigenvalue nearer to a target
    right of the spectrum than the rightmost one lies further right, so a target right of the
    answer finds it)."""
    target = guess
    best = None
    for _ in range(passes):
        sig = stab.growth_rates(wavelength, target=target, nev=nev)[0].sigma
        if best is not None and abs(sig - best) <= 1e-8 * max(abs(sig), 1e-12):
            return sig
        best = sig
        target = sig.real + max(0.3 * abs(sig.real), 1e-4)
    return best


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
         outdir: Path | None = None, target: float = 0.5, progress: bool = True) -> Scan:
    """Run the column to each base time and scan sigma(lambda) (serial: the 1D problems are
    small). The run to the last time writes its outputs to ``outdir/base``; the others are the
    same run stopped earlier (the stepper lands on t_end exactly), without files."""
    from feseg.run import simulate

    comm = MPI.COMM_SELF
    times = sorted(float(t) for t in times)
    base_dir = None if outdir is None else Path(outdir) / "base"
    lams = np.asarray(sorted(wavelengths), dtype=float)
    res = Scan(times, [], lams, np.empty((len(times), lams.size)),
               np.empty((len(times), lams.size)))
    stab = None
    for it, t in enumerate(times):
        last = it == len(times) - 1
        run = simulate(column_config(cfg, t), base_dir if last else None, comm=comm,
                       progress=False, prefix="feseg_stability_base_")
        model = run.model
        if stab is None:
            stab = FourierStability(column_config(cfg, t), model.msh, model.k)
        set_base_from_column(stab, model)
        res.heights.append(model.h)
        guess = target
        for j, lam in enumerate(lams):
            sig = rightmost(stab, lam, guess)
            res.sigma[it, j], res.sigma_imag[it, j] = sig.real, sig.imag
            guess = sig.real + max(0.3 * abs(sig.real), 1e-4)
        res.stability = stab
        lm, sm = refine_maximum(lams, res.sigma[it])
        res.lam_max.append(lm)
        res.sigma_max.append(sm)
        if progress:
            print(f"feseg stability: t = {t:g}, h = {model.h:.4f}: lambda_max = {lm:.3g} d, "
                  f"sigma_max = {sm:.4g} (e-folding time {1 / sm if sm > 0 else math.inf:.4g})",
                  flush=True)
    return res


def write(res: Scan, outdir: Path) -> None:
    """dispersion.csv, most_unstable.csv and dispersion.png in ``outdir``."""
    outdir.mkdir(parents=True, exist_ok=True)
    with open(outdir / "dispersion.csv", "w") as fh:
        fh.write("t,h,wavelength,k,sigma,sigma_imag\n")
        for i, t in enumerate(res.times):
            for j, lam in enumerate(res.wavelengths):
                fh.write(f"{t:.10g},{res.heights[i]:.10g},{lam:.10g},{2 * math.pi / lam:.10g},"
                         f"{res.sigma[i, j]:.10g},{res.sigma_imag[i, j]:.10g}\n")
    with open(outdir / "most_unstable.csv", "w") as fh:
        fh.write("t,h,lambda_max,sigma_max,e_folding_time\n")
        for t, h, lm, sm in zip(res.times, res.heights, res.lam_max, res.sigma_max, strict=True):
            tau = 1.0 / sm if sm > 0 else math.inf
            fh.write(f"{t:.10g},{h:.10g},{lm:.10g},{sm:.10g},{tau:.10g}\n")
    plot(res, outdir / "dispersion.png")


def plot(res: Scan, path: Path) -> None:
    """sigma against lambda, one curve per base time, the maxima marked."""
    from feseg.plotting import DPI, _pyplot, time_colours

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    cols = time_colours(len(res.times))
    for i, t in enumerate(res.times):
        col = cols[i]
        ax.semilogx(res.wavelengths, res.sigma[i], color=col, label=f"t = {t:g}")
        ax.plot(res.lam_max[i], res.sigma_max[i], "o", color=col, ms=4)
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel(r"wavelength $\lambda$ ($d$)")
    ax.set_ylabel(r"growth rate $\sigma$ ($\sqrt{g/d}$)")
    ax.set_title("frozen-time linear stability of the column states")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)


def parse_wavelengths(text: str) -> np.ndarray:
    """'5:100:40' (log-spaced, 40 points) or a comma list '10,20,40'."""
    if ":" in text:
        lo, hi, n = text.split(":")
        return np.geomspace(float(lo), float(hi), int(n))
    return np.array([float(v) for v in text.split(",")])


__all__ = ["Scan", "column_config", "parse_wavelengths", "refine_maximum", "rightmost", "scan",
           "set_base_from_column", "write"]
