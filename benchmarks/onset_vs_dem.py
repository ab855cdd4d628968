"""One figure of the light-near-base onset against the DEM: ``docs/figures/onset_vs_dem.png``.

Panels, all for the binary case (ratio 2, 25°, 50/50, W = 20 d, h_min = 24 d):

(a) y_com(t) of both species: the 1D column; the 2D ensemble with the grains' fluctuations as
    the only seed (mean and min-max band, from ``benchmarks.onset_fluctuations``); the 3D box;
    the DEM's markers from the paper's section 7 (plumes at t = 300, the centres of mass "come
    close" at t = 350, the 1D model restarted from the DEM profiles works from t = 500);
(b) the dispersion sigma(lambda) of the column state at several base times (with the
    section's lid floor p_min = 0.5: like with like), lambda = W/n of the 20 d box marked, and
    the members' measured mode-1 rates as points at lambda = 20 d;
(c, d) the width-averaged f_light(y, t) of one 2D member beside the 1D column's;
(e) snapshots of f_light of that member at the DEM's times 250, 300, 350, 400 and 500, with
    the in-plane velocity on one common scale (the arrow key).

    .venv/bin/python -m benchmarks.onset_vs_dem [--ensemble TAG] [--box TAG[,TAG...]]

It runs what it lacks into ``out/onset_vs_dem/`` (the member with its snapshots, the column, the
dispersion: a few minutes) and reads the ensembles' npz files in ``benchmarks/results/``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
from mpi4py import MPI

import h5py
import numpy as np

from benchmarks.onset_fluctuations import CONFIGS, RESULTS
from feseg.io.output import read_csv
from feseg.io.plotting import CMAP, T_LABEL, YCOM_LABEL, pyplot, spacetime_map, species_colour
from feseg.params import load_config
from feseg.run import simulate

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "out" / "onset_vs_dem"
FIGURE = ROOT / "docs" / "figures" / "onset_vs_dem.png"
NAMES = ["light", "heavy"]
SNAP_TIMES = [250.0, 300.0, 350.0, 400.0, 500.0]
#: the DEM's markers (the paper's section 7, binary light-near-base)
DEM_MARKS = [(300.0, "DEM: plumes"), (350.0, "DEM: y_com close"),
             (500.0, "DEM: 1D restart works")]
BASE_TIMES = [100.0, 150.0, 200.0, 250.0]
WIDTH = 20.0


def member_run(seed: int, tau: float) -> Path:
    """One ensemble member (the benchmark's settings) with profiles and snapshots."""
    out = OUT / f"section_s{seed}_tau{tau:g}"
    if (out / "profiles.h5").exists():
        return out
    cfg = load_config(CONFIGS["binary"], {
        "mixture.perturbation": {"amplitude": 0.0}, "fluctuations.enabled": True,
        "fluctuations.seed": seed, "fluctuations.interval": tau,
        "numerics.cells": 24, "numerics.cells_z": 20, "numerics.t_end": 600.0,
        "numerics.bounds_tolerance": 2e-2, "output.every": 5.0,
        "output.profile_times": [*SNAP_TIMES, 600.0], "output.xdmf_every": 50.0,
        "output.progress_every_s": 30.0})
    simulate(cfg, out, comm=MPI.COMM_SELF, prefix="onset_dem_member_")
    return out


def column_run() -> Path:
    """The 1D column of the same case to t = 600."""
    out = OUT / "column"
    if (out / "profiles.h5").exists():
        return out
    cfg = load_config(CONFIGS["binary"].parent / "binary_r2_25deg_light_near_base.toml", {
        "numerics.t_end": 600.0, "output.every": 5.0, "output.progress_every_s": 0.0,
        "output.profile_times": [600.0]})
    simulate(cfg, out, comm=MPI.COMM_SELF, prefix="onset_dem_column_")
    return out


def dispersion() -> dict:
    """sigma(lambda) of the column (48 cells, p_min = 0.5) at :data:`BASE_TIMES` (cached)."""
    path = OUT / "dispersion.npz"
    if path.exists():
        return dict(np.load(path))
    from feseg.analysis.stability_scan import scan

    cfg = load_config(CONFIGS["binary"].parent / "binary_r2_25deg_light_near_base.toml", {
        "numerics.cells": 48, "rheology.pressure_min": 0.5, "output.progress_every_s": 0.0})
    lams = np.unique(np.r_[np.geomspace(4.0, 80.0, 21), WIDTH / np.arange(1, 6)])
    res = scan(cfg, BASE_TIMES, lams, progress=False)
    data = {"times": np.asarray(BASE_TIMES), "lams": res.wavelengths,
            "sigma": np.asarray(res.sigma)}
    OUT.mkdir(parents=True, exist_ok=True)
    np.savez(path, **data)
    return data


def ensemble(tag: str) -> tuple[dict[int, dict], list[dict]]:
    """{seed: series} and the CSV rows of an ensemble of benchmarks.onset_fluctuations."""
    npz = np.load(RESULTS / f"onset_fluctuations_{tag}.npz")
    series: dict[int, dict] = {}
    for key in npz.files:
        s, name = key.split("_", 1)
        series.setdefault(int(s[1:]), {})[name] = npz[key]
    lines = [ln for ln in (RESULTS / f"onset_fluctuations_{tag}.csv").read_text().splitlines()
             if not ln.startswith("#")]
    keys = lines[0].split(",")
    rows = [dict(zip(keys, ln.split(","), strict=True)) for ln in lines[1:]]
    return series, rows


def _band(series: dict[int, dict], key: str, t: np.ndarray) -> tuple[np.ndarray, ...]:
    """Mean, min and max of ``key`` over the members, on the common times ``t``."""
    vals = np.array([np.interp(t, s["t"], s[key], right=np.nan) for s in series.values()])
    return np.nanmean(vals, axis=0), np.nanmin(vals, axis=0), np.nanmax(vals, axis=0)


def panel_ycom(ax, series, column: dict, boxes: list[tuple[dict, str]]) -> None:
    """(a) y_com(t): column, 2D ensemble band, the boxes (series, label), DEM markers."""
    t = np.arange(0.0, 600.0 + 1e-9, 5.0)
    for n in NAMES:
        c = species_colour(n, NAMES)
        mean, lo, hi = _band(series, f"ycom_{n}", t)
        ax.fill_between(t, lo, hi, color=c, alpha=0.25, lw=0)
        ax.plot(t, mean, color=c, lw=2.0, label=f"2D {n}: {len(series)} noisy members")
        ax.plot(column["t"], column[f"ycom_{n}"], color=c, ls=":", lw=1.5, label=f"1D {n}")
        for (box, box_label), ls in zip(boxes, ("--", (0, (5, 2, 1, 2)), "-."), strict=False):
            ax.plot(box["t"], box[f"ycom_{n}"], color=c, ls=ls, lw=1.2,
                    label=f"3D {n} ({box_label})")
    for tm, label in DEM_MARKS:
        ax.axvline(tm, color="0.3", ls="-.", lw=0.8)
        ax.text(tm + 4, 22.5, label, rotation=90, va="top", fontsize=7, color="0.3")
    ax.set_xlim(0, 600)
    ax.set_ylim(4, 23)
    ax.set_xlabel(T_LABEL)
    ax.set_ylabel(YCOM_LABEL)
    ax.legend(fontsize=6.5, loc="center left", ncol=1)
    ax.set_title("(a) centres of mass: 1D, 2D ensemble (mean, min-max), 3D, DEM", fontsize=9)


def panel_dispersion(ax, disp: dict, rows: list[dict]) -> None:
    """(b) sigma(lambda) at the base times, lambda = W/n marked, measured rates as points."""
    plt = pyplot()
    cols = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, len(disp["times"])))
    for tb, sig, c in zip(disp["times"], disp["sigma"], cols, strict=True):
        ax.plot(disp["lams"], sig, color=c, label=f"column at t = {tb:g}")
    for n in range(1, 6):
        ax.axvline(WIDTH / n, color="0.6", lw=0.6, ls=":")
    rates = np.array([float(r["sigma1"]) for r in rows if r.get("sigma1") not in ("", "nan")])
    if rates.size:
        m = rates.mean()
        ax.errorbar([WIDTH], [m], yerr=[[m - rates.min()], [rates.max() - m]], fmt="o",
                    color="k", ms=4, capsize=3,
                    label=f"2D mode 1, measured ({rates.size} members)")
    ax.set_xscale("log")
    ax.set_xticks([5, 10, 20, 40, 80], ["5", "10", "20", "40", "80"])
    ax.minorticks_off()
    ax.set_xlabel(r"wavelength $\lambda/d$ (dotted: $W/n$)")
    ax.set_ylabel(r"growth rate $\sigma\,\sqrt{d/g}$")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.legend(fontsize=6.5)
    ax.set_title("(b) linear theory (p_min = 0.5) and the 2D rate", fontsize=9)


def panel_spacetime(ax, run: Path, title: str) -> object:
    """(c, d) width-averaged (or 1D) f_light over (t, y)."""
    with h5py.File(run / "profiles.h5", "r") as fh:
        st = fh["spacetime"]
        t, h, xi = st["t"][:], st["h"][:], st["xi"][:]
        f = st["f_light"][: t.size, :]
    mesh = spacetime_map(ax, t, h, xi, f, vmin=0.0, vmax=1.0, cmap=CMAP)
    ax.set_xlim(0, 600)
    ax.set_xlabel(T_LABEL)
    ax.set_ylabel(r"$y/d$")
    ax.set_title(title, fontsize=9)
    return mesh


def _every_fourth(x: np.ndarray) -> np.ndarray:
    """Nodes on every fourth level of the coordinate x (the arrows' lattice)."""
    _, idx = np.unique(np.round(x, 6), return_inverse=True)
    return idx.ravel() % 4 == 0


def panel_snapshots(fig, spec, run: Path) -> None:
    """(e) f_light(y, z) at the DEM's times, arrows on one scale with a key."""
    import matplotlib.tri as mtri

    with h5py.File(run / "profiles.h5", "r") as fh:
        snaps = sorted(((float(g.attrs["t"]), {k: g[k][:] for k in g})
                        for g in fh["snapshots"].values()), key=lambda p: p[0])
    snaps = [(t, g) for t, g in snaps if any(abs(t - s) < 1e-6 for s in SNAP_TIMES)]
    umax = max(float(np.hypot(g["u_y"], g["u_z"]).max()) for _, g in snaps)
    key = 10 ** math.floor(math.log10(umax)) if umax > 0 else 1.0
    for j, (t, g) in enumerate(snaps):
        ax = fig.add_subplot(spec[j])
        tri = mtri.Triangulation(g["z"], g["y"])
        im = ax.tripcolor(tri, g["f_light"], shading="gouraud", cmap=CMAP, vmin=0, vmax=1)
        sel = _every_fourth(g["y"]) & _every_fourth(g["z"])
        q = ax.quiver(g["z"][sel], g["y"][sel], g["u_z"][sel], g["u_y"][sel], color="w",
                      scale=umax * 4, scale_units="width", width=0.01)
        ax.set_aspect("equal")
        ax.set_title(f"t = {t:g}", fontsize=8)
        ax.set_xlabel(r"$z/d$", fontsize=8)
        ax.tick_params(labelsize=7)
        if j == 0:
            ax.set_ylabel(r"$y/d$", fontsize=8)
        if j == len(snaps) - 1:
            ax.quiverkey(q, 0.3, 1.2, key, rf"$|u_{{yz}}| = {key:g}\,\sqrt{{gd}}$",
                         labelpos="E", fontproperties={"size": 7})
            fig.colorbar(im, ax=ax, label=r"$f_L$", shrink=0.8)


def main(argv: list[str] | None = None) -> None:
    """Run what is missing, draw the figure."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ensemble", default="binary_tau2_lx20")
    ap.add_argument("--box", default="", help="ensemble tags of boxes, comma-separated, each "
                    "member drawn (else the seeded box)")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    series, rows = ensemble(args.ensemble)
    member = member_run(args.seed, 2.0)
    col_dir = column_run()
    column = read_csv(col_dir / "diagnostics.csv")
    boxes = []
    for tag in filter(None, args.box.split(",")):
        box_series, _ = ensemble(tag)
        boxes += [(b, f"noisy, seed {seed}") for seed, b in sorted(box_series.items())]
    if not boxes:
        boxes = [(read_csv(RESULTS / "box_dx2_lam8_diagnostics.csv"),
                  "random 0.1 d interface seed")]
    disp = dispersion()
    plt = pyplot()
    fig = plt.figure(figsize=(13, 11), layout="constrained")
    top, mid, bot = fig.subfigures(3, 1, height_ratios=[1.25, 1.0, 0.8])
    ax_a, ax_b = top.subplots(1, 2, width_ratios=[1.6, 1.0])
    panel_ycom(ax_a, series, column, boxes)
    panel_dispersion(ax_b, disp, rows)
    ax_c, ax_d = mid.subplots(1, 2, sharey=True)
    panel_spacetime(ax_c, member, f"(c) 2D member {args.seed}: width-averaged $f_L(y, t)$")
    mesh = panel_spacetime(ax_d, col_dir, "(d) 1D column: $f_L(y, t)$")
    mid.colorbar(mesh, ax=[ax_c, ax_d], label=r"$f_L$", shrink=0.9)
    panel_snapshots(bot, bot.add_gridspec(1, len(SNAP_TIMES)), member)
    bot.suptitle(f"(e) 2D member {args.seed}: $f_L$ at the DEM's snapshot times, in-plane "
                 "velocity", fontsize=9)
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE, dpi=130)
    print(f"wrote {FIGURE}")


if __name__ == "__main__":
    main()
