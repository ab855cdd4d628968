"""The 3D box against the 2D cross-section (docs/box-3d.md, section 4).

    python -m benchmarks.box_vs_section BOX_DIR SECTION_DIR [--png docs/figures/box-3d.png]

Reads the two runs' diagnostics.csv and prints, at the box's output times, y_com of each
species in both, the box's in-plane energy split (ke_kx0, ke_kx_nonzero) and the section's
ke_plane; the e-folding rates of ke_kx0 and ke_kx_nonzero over the windows where they grow or
decay steadily; and the crossing times (y_com,light = y_com,heavy, linear interpolation; inf
if none; :mod:`feseg.io.timeseries`). With ``--png`` it draws the energies (semilog) and y_com(t)
of both. The runs of the doc:

    mpiexec -n 2 feseg run demos/configs/box_binary_r2_25deg_light_near_base.toml --out BOX_DIR
    feseg run demos/configs/section_binary_r2_25deg_light_near_base.toml --out SECTION_DIR \\
        --set numerics.cells=12 --set numerics.cells_z=10 --set numerics.t_end=500 \\
        --set mixture.interface_width=2.0 --set mixture.initial_velocity=bagnold \\
        --set numerics.quadrature_degree=6 --set numerics.jacobian_lag=10 \\
        --set numerics.snes_rtol=1e-6

These runs were made with the former step control: add ``--set numerics.plane_rtol=0`` (and
``--set numerics.t_end=500`` where no t_end is given) to reproduce the numbers of
docs/box-3d.md (benchmarks.STUDY_CONTROLLER).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from feseg.io.output import read_csv
from feseg.io.timeseries import crossing
from feseg.io.timeseries import e_folding_rate as rate


def main() -> None:
    """Command line (module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("box", type=Path)
    p.add_argument("section", type=Path)
    p.add_argument("--png", type=Path, default=None)
    a = p.parse_args()
    box, sec = read_csv(a.box / "diagnostics.csv"), read_csv(a.section / "diagnostics.csv")
    tb, ts = box["t"], sec["t"]
    print(" t      ycom_l box/2D    ycom_h box/2D    ke_kx0     ke_kx!=0   ke_plane 2D")
    for i, t in enumerate(tb):
        j = np.argmin(np.abs(ts - t))
        print(f"{t:6.1f}  {box['ycom_light'][i]:6.3f} {sec['ycom_light'][j]:6.3f}  "
              f"{box['ycom_heavy'][i]:7.3f} {sec['ycom_heavy'][j]:6.3f}  "
              f"{box['ke_kx0'][i]:.3e}  {box['ke_kx_nonzero'][i]:.3e}  {sec['ke_plane'][j]:.3e}")
    for t0, t1 in ((50.0, 150.0), (100.0, 250.0)):
        r0, rn = rate(tb, box["ke_kx0"], t0, t1), rate(tb, box["ke_kx_nonzero"], t0, t1)
        print(f"energy rates over [{t0:g}, {t1:g}]: box ke_kx0 {r0:.4f}, ke_kx_nonzero "
              f"{rn:.4f}; section ke_plane {rate(ts, sec['ke_plane'], t0, t1):.4f}")
    r1 = rate(tb, box["ke_kx_nonzero"], 10, 60)
    print(f"energy rate of ke_kx_nonzero over [10, 60]: {r1:.4f}")
    print(f"crossing: box {crossing(tb, box['ycom_light'], box['ycom_heavy']):.1f}, section "
          f"{crossing(ts, sec['ycom_light'], sec['ycom_heavy']):.1f}")
    if a.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (e_ax, y_ax) = plt.subplots(1, 2, figsize=(9, 3.4), layout="constrained")
        L = 20.0  # the box's energies integrate over its length, the section's per unit length
        e_ax.semilogy(tb, box["ke_kx0"] / L, label="box, $k_x = 0$")
        e_ax.semilogy(tb, np.maximum(box["ke_kx_nonzero"], 1e-30) / L, label=r"box, $k_x \neq 0$")
        e_ax.semilogy(ts, sec["ke_plane"], "k--", lw=1, label="2D section")
        e_ax.set_xlabel(r"$t/\sqrt{d/g}$")
        e_ax.set_ylabel("in-plane kinetic energy per unit length")
        e_ax.set_ylim(1e-16, None)
        e_ax.legend(fontsize=8)
        for name, style in (("light", "-"), ("heavy", "--")):
            y_ax.plot(tb, box[f"ycom_{name}"], style, color="C0", label=f"box, {name}")
            y_ax.plot(ts, sec[f"ycom_{name}"], style, color="k", lw=1, label=f"2D, {name}")
        y_ax.set_xlabel(r"$t/\sqrt{d/g}$")
        y_ax.set_ylabel(r"$y_{com}/d$")
        y_ax.legend(fontsize=8)
        a.png.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(a.png, dpi=120)
        print(f"wrote {a.png}")


if __name__ == "__main__":
    main()
