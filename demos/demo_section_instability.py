# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
#       format_version: '1.5'
#       jupytext_version: 1.16.1
# ---

# # The light-near-base instability in the y–z cross-section (the paper's section 7)
#
# Kumawat, Sahu & Tripathi (arXiv:2407.13412, section 7) start their periodic DEM chute with
# the light grains below the heavy ones. The DEM overturns between t ≈ 250 and 500: plumes of
# light grains rise in the cross-slope (y–z) plane, the heavy grains collect in columns at the
# z boundaries of the 20 d box, and the light grains reach the surface. The paper's 1D model
# cannot do this: it needs until t ≈ 2400 to bring the light grains up.
#
# This demo runs feseg's cross-section model (docs/model-2d.md) on the binary case (ratio 2,
# 25°, 50/50) and the ternary case (1:2:3, equal thirds), and compares them with the 1D column
# and with the linear stability of the column's own states (docs/instability-2d.md).
#
# ## The model
#
# On the (y, z) section, invariant downslope, with u = (u_x, u_y, u_z), p and f_i:
#
# $$\rho_b(\partial_t u + (u\cdot\nabla)u - g) = \nabla\cdot\sigma,\quad \nabla\cdot u = 0,\quad
#   \partial_t f_i + \nabla\cdot(u f_i + f_i v_i e_y - D\nabla f_i) = 0,$$
#
# with σ = −p(I + β e_y e_y) + μ(I) p D/(γ̇/2) (the 1D anisotropy as a normal stress on planes
# parallel to the base), ρ_b = φ(I)ρ_mix, and the segregation velocity and diffusivity of the
# 1D model. The z-invariant section *is* the 1D column (tests/test_cross_section.py).
#
# ## Linear theory
#
# A mode ∝ cos(kz) e^{σt} of the column state at time t grows at the rate σ(k; t) that
# `feseg.analysis.linear_stability` computes from the same weak form. In a box of width W only
# λ = W/n fit.
#
# ## Set-up
#
# Under `CI` or `FESEG_FAST` the cross-sections run on 2 d cells (with a 2 d interface) to
# t = 600 (binary) and 500 (ternary), and the checks that need the full runs are skipped.
# Run it under MPI to halve the time:
#
#     .venv/bin/mpiexec -n 2 .venv/bin/python demos/demo_section_instability.py
#
# The outputs go to `out_demo_section_instability/` (or `--out DIR`). A run folder that already
# holds the completed run of the same configuration is reused; `--fresh` reruns everything.

# +
import math

from mpi4py import MPI

import numpy as np

from feseg import cases as ct
from feseg.analysis.stability_scan import scan
from feseg.io.output import read_profiles
from feseg.io.plotting import plot_run, species_colour
from feseg.io.timeseries import crossing, first_reaching
from feseg.params import load_config

comm = MPI.COMM_WORLD
ct.parallel_safe(comm)
root = ct.output_root("demo_section_instability")
checks = ct.Checks("section_instability")
ROOT0 = comm.rank == 0
# under CI: 2 d cells, with the interface widened to 2 d so that they resolve it, and uniform
# (the ternary's lid grading would make its lower cells 3 d, too coarse for that interface)
FAST_MESH = (["numerics.cells=12", "numerics.cells_z=10", "mixture.interface_width=2.0",
              "numerics.surface_grading=0.0"] if ct.FAST else [])
T_2D = 600.0 if ct.FAST else 1000.0  # the 2 d cells of CI overturn later (cross at t ~ 508)
DEM_WINDOW = (250.0, 500.0)


def run(config, key, t_end, extra=()):
    """A run of ``config`` to t_end in root/key (reused if already complete); its diagnostics
    columns and wall time."""
    return ct.run_resolved(config, key, root, t_end, checks, extra, reuse=True,
                           note="a numerical failure keeps its outputs (docs/instability-2d.md)")


# -

# ## 1. The column's linear stability
#
# σ(λ) of the binary light-near-base column (started from rest, as the 2D runs) at
# t = 50–300. Only λ = 20 d (mode 1) and 10 d (mode 2) fit the DEM's box. The column takes the
# section's lid floor p_min = 0.5, so that theory and section compare like with like (the
# column's default 1e-3 gives σ(20 d) 3.5 % higher at t = 100).

# +
cfg_1d = load_config(ct.CONFIGS / "binary_r2_25deg_light_near_base.toml",
                     ["numerics.cells=48", "output.progress_every_s=0",
                      "rheology.pressure_min=0.5"])
base_times = [100.0, 200.0, 300.0] if ct.FAST else [50.0, 100.0, 150.0, 200.0, 250.0, 300.0]
lams = np.geomspace(5.0, 100.0, 9 if ct.FAST else 25)
I200 = base_times.index(200.0)
if ROOT0:
    from feseg.analysis.stability_scan import write as write_scan

    disp = scan(cfg_1d, base_times, np.unique(np.r_[lams, 10.0, 20.0]), progress=True)
    write_scan(disp, root / "stability")
    j20 = int(np.argmin(np.abs(disp.wavelengths - 20.0)))
    j10 = int(np.argmin(np.abs(disp.wavelengths - 10.0)))
    sigma20 = disp.sigma[:, j20]
    sigma10 = disp.sigma[:, j10]
    for t, s20, s10, lm in zip(base_times, sigma20, sigma10, disp.lam_max, strict=True):
        print(f"  t = {t:4.0f}: sigma(20 d) = {s20:.4f}, sigma(10 d) = {s10:.4f}, "
              f"lambda_max = {lm:.1f} d")
    checks.check("binary: the 20 d mode grows faster than the 10 d mode at t = 200",
                 sigma20[I200] - sigma10[I200], 0.0, math.inf, "linear theory")
    checks.check("binary: e-folding time of the 20 d mode at t = 200", 1 / sigma20[I200], 20,
                 100,
                 "RT in O(10-100) against O(1000) for 1D segregation")
# -

# ## 2. The binary case: 1D column against the cross-section

# +
col, wall_1d = run("binary_r2_25deg_light_near_base.toml", "binary_column", 3000.0,
                   ["output.xdmf_every=3000"])
sec, wall_2d = run("section_binary_r2_25deg_light_near_base.toml", "binary_section", T_2D,
                   FAST_MESH)
if ROOT0:
    plot_run(root / "binary_section", dpi=ct.DPI)
    t1, t2 = col["t"], sec["t"]
    cross_1d = crossing(t1, col["ycom_light"], col["ycom_heavy"])
    cross_2d = crossing(t2, sec["ycom_light"], sec["ycom_heavy"])
    ct.say(f"y_com cross: 2D t = {cross_2d:.1f}, 1D t = {cross_1d:.1f}")
    checks.check("binary: 1D crossing time", cross_1d, 2000, 2900, "paper: 1D ~ 2400")
    checks.check("binary: 2D crossing time inside the DEM window", cross_2d, *DEM_WINDOW,
                 "paper section 7: DEM overturns between t ~ 250 and 500", full=True)
    checks.check("binary: 2D crossing / 1D crossing", cross_2d / cross_1d, 0.0, 0.3,
                 "quick segregation in 2D")
    # one heavy column per period (the DEM's columns at the box's z boundaries, up to a shift:
    # the periodic box has no preferred z)
    k = int(np.argmin(np.abs(t2 - min(400.0, T_2D))))
    checks.check("binary: mode 1 / mode 2 amplitude of the heavy grains at t = 400",
                 sec["amp_heavy_1"][k] / max(sec["amp_heavy_2"][k], 1e-30), 1.0, math.inf,
                 "paper: heavy grains in columns at the z boundaries")
    # species conserved
    drift = max(abs(sec[f"mean_f_{n}"] - sec[f"mean_f_{n}"][0]).max() for n in ("light", "heavy"))
    checks.check("binary: largest drift of a species' mean", drift, 0.0, 1e-9, "conservation")
    # growth of mode 1 in the linear phase against the theory
    win = (t2 >= 100.0) & (t2 <= 200.0)
    rate = np.polyfit(t2[win], np.log(sec["amp_light_1"][win]), 1)[0]
    theory = float(np.mean(np.interp(t2[win], base_times, sigma20)))
    ct.say(f"mode-1 growth t = 100-200: {rate:.4f} (linear theory along the base: {theory:.4f})")
    checks.check("binary: measured mode-1 growth / linear theory, t = 100-200", rate / theory,
                 0.8, 1.2, "the random start is not a pure eigenmode (see "
                 "benchmarks/growth_vs_theory.py for the controlled comparison)", full=True)
# -

# ## 3. The ternary case
#
# The DEM shows the medium and then the light grains at the surface by t ≈ 250–300, and a pure
# light top layer that grows until t ≈ 500. "At the surface" here: the lid mean of the
# species' concentration (the diagnostics' surface_f, every 5 time units) reaches its mean
# fraction 1/3 (it is enriched there; the medium species, sandwiched between the others, passes
# through the surface layer on its way: 0.6 at most). The
# DEM's times are a comparison, printed [in]/[out], not an assertion: the model is slower than
# the DEM here, and docs/instability-2d.md says why.

# +
T_3 = 500.0 if ct.FAST else 600.0
col3, _ = run("ternary_321_25deg_light_near_base.toml", "ternary_column", 3000.0,
              ["output.xdmf_every=3000"])
sec3, _ = run("section_ternary_321_25deg_light_near_base.toml", "ternary_section", T_3,
              FAST_MESH)


def surface_arrival(cols, name, level):
    """The first time the lid mean of f_name (the diagnostics' surface_f_<name>, every
    output.every) reaches ``level`` (the species' mean fraction: it is enriched at the
    surface), interpolated between the outputs; inf if never."""
    return first_reaching(cols["t"], cols[f"surface_f_{name}"], level)


def pure_layer(outdir, name, level=0.9):
    """(t, thickness of the top layer where the width-averaged f_name > level) at the profile
    times: the distance from the surface down to the first node below ``level``."""
    out = []
    for t, prof in read_profiles(outdir / "profiles.h5", "raw"):
        y, f = prof["y"][::-1], prof[f"f_{name}"][::-1]  # from the surface down
        below = np.flatnonzero(f < level)
        out.append((t, float(y[0] - y[below[0]]) if below.size else float(y[0] - y[-1])))
    return out


if ROOT0:
    plot_run(root / "ternary_section", dpi=ct.DPI)
    d3 = root / "ternary_section"
    third = 1.0 / 3.0  # each species' mean fraction
    t_med, t_light = (surface_arrival(sec3, "medium", third),
                      surface_arrival(sec3, "light", third))
    ct.say(f"ternary 2D: lid mean of the medium at 1/3 at t = {t_med:.1f}, of the light at "
           f"t = {t_light:.1f}")
    layer = pure_layer(d3, "light")
    ct.say("ternary 2D: pure-light top layer (f > 0.9) " +
        ", ".join(f"t = {t:g}: {th:.2f} d" for t, th in layer))
    checks.compare("ternary: light reaches the surface (2D) against the DEM", t_light, 200.0,
                   350.0, "paper: light at the surface by t ~ 250-300", full=True)
    checks.check("ternary: the medium arrives before the light", t_light - t_med, 1.0,
                 math.inf, "paper: medium, then light", full=True)
    checks.check("ternary: light reaches the surface long before the 1D crossing", t_light,
                 0.0, 600.0, "quick segregation in 2D", full=True)
    th = dict(layer)
    checks.check("ternary: pure-light layer grows from t = 300 to 500", th.get(500.0, 0.0)
                 - th.get(300.0, 0.0), 0.0, math.inf, "paper: grows until t ~ 500", full=True)
    c3 = crossing(col3["t"], col3["ycom_light"], col3["ycom_heavy"])
    c3_2d = crossing(sec3["t"], sec3["ycom_light"], sec3["ycom_heavy"])
    ct.say(f"ternary light/heavy y_com cross: 2D t = {c3_2d:.1f}, 1D t = {c3:.1f}")
    checks.check("ternary: 2D light/heavy crossing / 1D", c3_2d / c3, 0.0, 0.3,
                 "quick segregation in 2D")
# -

# ## 4. The grains' fluctuations as the only seed
#
# The runs above start from a hand-made random interface of 0.1 d, and every amplitude from
# 0.01 to 1 d crosses inside the DEM window (docs/instability-2d.md §8). With
# `fluctuations.enabled = true` and no perturbation, the grains' own noise, a stochastic
# species flux consistent with D = b γ̇ d² for a section that stands for a 20 d long box,
# seeds the overturn (feseg/physics/fluctuations.py, docs/instability-2d.md §9). One member here, on
# 1 d cells (the ensemble of 8: `benchmarks.onset_fluctuations`, 402 ± 45). The model's
# predictions are asserted (conservation, bounds, growth from the noise alone); the DEM's
# y_com "come close" at t ≈ 350 is a printed comparison.

# +
NOISE = ["mixture.perturbation={amplitude=0}", "fluctuations.enabled=true",
         "fluctuations.seed=1", "numerics.bounds_tolerance=0.02",
         "fluctuations.landing=direct"]  # as its documented run (the default is now "even")
NOISE_MESH = FAST_MESH if ct.FAST else ["numerics.cells=24", "numerics.cells_z=20"]
T_N = 150.0 if ct.FAST else 600.0
noisy, wall_n = run("section_binary_r2_25deg_light_near_base.toml", "binary_noise", T_N,
                    NOISE + NOISE_MESH)
if ROOT0:
    tn = noisy["t"]
    drift = max(abs(noisy[f"mean_f_{n}"] - noisy[f"mean_f_{n}"][0]).max()
                for n in ("light", "heavy"))
    checks.check("noise: largest drift of a species' mean", drift, 0.0, 1e-9,
                 "every kick is conservative")
    checks.check("noise: f stays within the bounds tolerance", max(
        -noisy["f_min"].min(), noisy["f_max"].max() - 1.0), -math.inf, 0.02, "the projection")
    a50 = float(np.interp(50.0, tn, noisy["amp_light_1"]))
    checks.check("noise: mode 1 grows from the noise alone, amp(t_end) / amp(50)",
                 noisy["amp_light_1"][-1] / a50, 2.0, math.inf, "the grains seed the instability")
    cross_n = crossing(tn, noisy["ycom_light"], noisy["ycom_heavy"])
    ct.say(f"noise-seeded crossing: t = {cross_n:.1f} (seeded 0.1 d: {cross_2d:.1f})")
    checks.compare("noise: 2D crossing, one member, against the DEM's y_com close at ~350",
                   cross_n, 300.0, 400.0, "paper section 7; the ensemble's sd is 45", full=True)
# -

# ## 5. Figure: y_com(t) in 2D, in 1D and the DEM window

# +
if ROOT0:
    plt = ct.pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    ax = axes[0]
    for name in ("light", "heavy"):
        c = species_colour(name, ["light", "heavy"])
        ax.plot(sec["t"], sec[f"ycom_{name}"], color=c, label=f"{name}, 2D")
        ax.plot(col["t"], col[f"ycom_{name}"], color=c, ls="--", label=f"{name}, 1D")
        ax.plot(noisy["t"], noisy[f"ycom_{name}"], color=c, ls=":",
                label=f"{name}, 2D, noise only")
    ax.axvspan(*DEM_WINDOW, color="0.85", label="DEM overturn")
    ax.set_xlim(0, 1000)
    ax.set_xlabel("t")
    ax.set_ylabel(r"$y_{com}$ ($d$)")
    ax.set_title("binary, ratio 2")
    ax.legend(fontsize=7)
    ax = axes[1]
    for name in ("light", "medium", "heavy"):
        c = species_colour(name, ["light", "medium", "heavy"])
        ax.plot(sec3["t"], sec3[f"ycom_{name}"], color=c, label=f"{name}, 2D")
        ax.plot(col3["t"], col3[f"ycom_{name}"], color=c, ls="--")
    ax.axvspan(*DEM_WINDOW, color="0.85")
    ax.set_xlim(0, 1000)
    ax.set_xlabel("t")
    ax.set_title("ternary 1:2:3 (dashed: 1D)")
    ax.legend(fontsize=7)
    ax = axes[2]
    ax.semilogy(sec["t"], sec["amp_light_1"], color="k", label="mode 1 (λ = 20 d)")
    ax.semilogy(sec["t"], sec["amp_light_2"], color="0.5", label="mode 2 (λ = 10 d)")
    t_th = np.array(base_times)
    a100 = float(np.interp(100.0, sec["t"], sec["amp_light_1"]))
    pred = a100 * np.exp(np.cumsum(np.r_[0, np.diff(t_th[t_th >= 100]) *
                                         0.5 * (sigma20[t_th >= 100][1:] +
                                                sigma20[t_th >= 100][:-1])]))
    ax.semilogy(t_th[t_th >= 100], pred, "o:", color="C1",
                label=r"linear theory, $e^{\int\sigma dt}$")
    ax.set_xlabel("t")
    ax.set_ylabel("amplitude of f_light")
    ax.set_xlim(0, 600)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(root / "section_instability.png", dpi=ct.DPI)
    checks.extra.update({"cross_2d": cross_2d, "cross_1d": cross_1d, "wall_2d_s": wall_2d,
                         "ranks": comm.size})
    checks.write(root)
    checks.assert_all()
# -
