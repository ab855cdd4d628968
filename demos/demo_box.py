# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
#       format_version: '1.5'
#       jupytext_version: 1.16.1
# ---

# # The 3D periodic box: why the instability lives in the y–z plane (the paper's section 7)
#
# The paper's DEM box is periodic downslope (x) and cross-slope (z). Its light-near-base start
# overturns in the y–z plane only, and the paper leaves the reason open. This demo runs the
# binary case (ratio 2, 25°, 50/50) in feseg's 3D box (`feseg/models/box.py`): the cross-section's
# model on hexahedra periodic in x and z, from an interface displaced by a seeded random sum
# of oblique modes cos(k_x x + k_z z + phase). It splits the in-plane energy into the
# downslope-invariant modes and the rest,
#
# $$ke_{k_x=0} = \tfrac{\bar\rho}{2}\int |\langle u_p\rangle_x|^2\,dV,\qquad
#   ke_{k_x\neq0} = \tfrac{\bar\rho}{2}\int |u_p - \langle u_p\rangle_x|^2\,dV,
#   \qquad u_p = (u_y, u_z),$$
#
# and compares the box with the 2D cross-section on the same y–z mesh. The linear theory of
# oblique modes (`docs/oblique-modes.md`) predicts that the base shear damps every mode with
# k_x ≠ 0, so that only the streamwise rolls, the y–z plumes, grow (`docs/box-3d.md`).
#
# ## Set-up
#
# The full run is the coarse box of `demos/configs/box_binary_r2_25deg_light_near_base.toml`
# (20 × 24 × 20 d, 2 d cells) to t = 600: about 25 minutes on 2 ranks,
#
#     .venv/bin/mpiexec -n 2 .venv/bin/python demos/demo_box.py
#
# Under `CI` or `FESEG_FAST` it runs 4 d cells to t = 60 (the oblique modes' decay and the
# rolls' growth are visible by then) and skips the checks that need the overturn. Outputs go
# to `out_demo_box/` (or `--out DIR`).

# +
import math

from mpi4py import MPI

import numpy as np

from feseg import cases as ct
from feseg.io.plotting import plot_run
from feseg.io.timeseries import crossing
from feseg.io.timeseries import e_folding_rate as rate

comm = MPI.COMM_WORLD
ct.parallel_safe(comm)
root = ct.output_root("demo_box")
checks = ct.Checks("box")
ROOT0 = comm.rank == 0
# under CI: 4 d cells (5 x 6 x 5 hexahedra) with a 4 d interface, quadrature 4 (the form the
# box tests compile), to t = 60
FAST = (["numerics.cells=6", "numerics.cells_z=5", "numerics.cells_x=5",
         "mixture.interface_width=4.0", "numerics.quadrature_degree=4",
         "output.profile_times=[60.0]", "output.xdmf_every=30.0"] if ct.FAST else [])
T_END = 60.0 if ct.FAST else 600.0
DEM_WINDOW = (250.0, 500.0)
# the section with the box's y-z mesh, start and numerics
SECTION = ["domain.width=20.0", "mixture.initial_velocity=bagnold",
           "numerics.jacobian_lag=10", "numerics.snes_rtol=1e-6"]


def run(config: str, key: str, extra: list[str]) -> tuple[dict | None, float]:
    """A run of ``config`` to T_END in root/key (a completed one is reused: ``--fresh`` reruns
    it): its diagnostics columns (rank 0), wall time (nan when reused)."""
    return ct.run_resolved(config, key, root, T_END, checks, extra, reuse=True)


# -

# ## The runs

# +
box, wall_box = run("box_binary_r2_25deg_light_near_base.toml", "box", FAST)
mesh_2d = ([o for o in FAST if o.startswith(("numerics.cells=", "numerics.cells_z=",
                                              "mixture.", "numerics.quad", "output."))]
           if ct.FAST else ["numerics.cells=12", "numerics.cells_z=10",
                            "mixture.interface_width=2.0", "numerics.quadrature_degree=6"])
sec, wall_sec = run("section_binary_r2_25deg_light_near_base.toml", "section",
                    SECTION + mesh_2d)
# -

# ## Checks
#
# * The oblique (k_x ≠ 0) energy decays while the streamwise (k_x = 0) energy grows, at the
#   section's rate.
# * Until the overturn the box's y_com is the section's.
# * Species are conserved.

# +
if ROOT0:
    t, e0, e1 = box["t"], box["ke_kx0"], box["ke_kx_nonzero"]
    i10, iend = np.argmin(abs(t - 10.0)), len(t) - 1
    ratio = (e1[iend] / e0[iend]) / (e1[i10] / e0[i10])
    checks.check("box: k_x != 0 / k_x = 0 energy, end against t = 10", ratio, 0.0, 1e-2,
                 "the base shear damps oblique modes (docs/oblique-modes.md)")
    checks.check("box: the k_x != 0 energy decays from t = 10", rate(t, e1, 10.0, t[-1]),
                 -math.inf, 0.0)
    # the shortened run ends before the rolls' exponential regime (the random start's short
    # cross-slope modes are still decaying): there only growth is checked
    t_lo, t_hi = (20.0, 60.0) if ct.FAST else (50.0, 150.0)
    r_box = rate(t, e0, t_lo, t_hi)
    r_sec = rate(sec["t"], sec["ke_plane"], t_lo, t_hi)
    checks.check(f"box: the k_x = 0 energy grows, t = {t_lo:g}-{t_hi:g}", r_box, 0.0, math.inf)
    checks.check(f"box: k_x = 0 energy growth / section's, t = {t_lo:g}-{t_hi:g}",
                 r_box / r_sec, 0.9, 1.1,
                 "the same rolls (measured 0.90 on 2 d cells; 0.92 at plane_rtol 0)", full=True)
    j = np.argmin(abs(sec["t"] - min(200.0, T_END)))
    k = np.argmin(abs(t - sec["t"][j]))
    checks.check("box: |y_com,light - section's| before the overturn (d)",
                 abs(box["ycom_light"][k] - sec["ycom_light"][j]), 0.0, 0.05)
    drift = max(np.ptp(box[f"mean_f_{n}"]) for n in ("light", "heavy"))
    checks.check("box: largest drift of a species' mean", drift, 0.0, 1e-9, "conservation")
    t_cross = crossing(t, box["ycom_light"], box["ycom_heavy"])
    checks.check(f"box: overturns (y_com light passes heavy) by t = {T_END:g}", t_cross, 0.0,
                 T_END, full=True)
    checks.compare("box: crossing time against the DEM window", t_cross, *DEM_WINDOW,
                   "the DEM's quick segregation", full=True)
    if math.isfinite(wall_box):  # not when a completed run was reused
        checks.check("box: wall time of the run (s)", wall_box, 0.0, 3600.0,
                     "issue 11: under 1 hour on 2 cores", full=True)
    checks.extra.update({"ratio_kx": ratio, "rate_box": r_box, "rate_section": r_sec,
                         "cross_box": t_cross, "wall_box_s": wall_box,
                         "wall_section_s": wall_sec})
# -

# ## Pictures
#
# The energies, and the slices of the paper's DEM figures: the y–z slice at x = 0 shows the
# plumes, the x–y slice at z = 0 shows layers that stay flat along x (it cuts the streamwise
# rolls lengthwise).

# +
figure = None
if ROOT0:
    plt = ct.pyplot()
    fig, (ax, ay) = plt.subplots(1, 2, figsize=(9, 3.4), layout="constrained")
    L = 20.0  # the box's energies are per box, the section's per unit length
    ax.semilogy(t, e0 / L, label="box, $k_x = 0$")
    ax.semilogy(t, np.maximum(e1, 1e-30) / L, label=r"box, $k_x \neq 0$")
    ax.semilogy(sec["t"], sec["ke_plane"], "k--", lw=1, label="2D section")
    ax.set_xlabel(r"$t/\sqrt{d/g}$")
    ax.set_ylabel("in-plane kinetic energy per unit length")
    ax.legend(fontsize=8)
    for name, style in (("light", "-"), ("heavy", "--")):
        ay.plot(t, box[f"ycom_{name}"], style, color="C0", label=f"box, {name}")
        ay.plot(sec["t"], sec[f"ycom_{name}"], style, color="k", lw=1, label=f"2D, {name}")
    ay.set_xlabel(r"$t/\sqrt{d/g}$")
    ay.set_ylabel(r"$y_{com}/d$")
    ay.legend(fontsize=8)
    figure = "box_energy.png"
    fig.savefig(root / figure, dpi=120)
    plot_run(root / "box")
    checks.cases["box"] = {"figure": figure, "t_cross": t_cross, "paper": (
        "instability only in the y-z plane, reason left open (section 7)"),
        "verdict": "oblique modes decay, streamwise rolls grow at the section's rate"}
    checks.write(root)
    checks.assert_all()
# -
