# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
#       format_version: '1.5'
#       jupytext_version: 1.16.1
# ---

# # Binary density segregation in a periodic chute (the paper's figures 2, 3, 5 and 6)
#
# This demo reproduces the binary well-mixed cases of Kumawat, Sahu & Tripathi
# (arXiv:2407.13412, section 4) with feseg's 1D chute model, and checks the numbers the paper
# states:
#
# * the main case: density ratio 2, θ = 25°, 50/50, well mixed (figures 2 and 3);
# * the same mixture with 20 % and 80 % light grains (figure 5);
# * density ratio 3 at 25° and 29° (figure 6);
# * the sensitivity of the main case to the drag coefficient c (2.5–3.7, the paper does not
#   give its value) and to the settled height h_min (22.2 d, the DEM inventory, against 24 d).
#
# ## The model
#
# Same-size grains of density ratios m_i flow down a chute inclined at θ; everything depends
# on the height y and the time t only (units d, √(d/g), √(gd)). The concentrations obey
#
# $$\partial_t f_i = \partial_y\Big[\frac{g\cos\theta}{c\pi\eta d}\sum_j (m_i - m_j) f_j f_i
#   + b\dot\gamma d^2\,\partial_y f_i\Big],\qquad \sum_i f_i = 1,$$
#
# with zero flux at the base and at the free surface, 1/η = γ̇/(μP) and D = bγ̇d². The
# velocity v_x follows from the momentum balance
#
# $$\phi\rho_{mix}\,\partial_t v_x = \phi\rho_{mix} g\sin\theta + \partial_y\big(\mu(I) P\big),
#   \qquad P = g\cos\theta\,(1 - a\tan\theta)\int_y^h \phi\rho_{mix}\,dy',$$
#
# with the JFP friction μ(I), I = γ̇d/√(P/ρ_mix), the dilatancy φ = φ_max − βI, the normal
# stress anisotropy a(I) = (0.35 − 0.27I)/3 and the layer height h = h_min φ_max/⟨φ⟩. The
# layer starts at rest. feseg solves this with one mixed finite-element space and one Newton
# solve per adaptive BDF2 step (see docs/numerics-1d.md).
#
# The zero-flux steady state has an exact (Boltzmann-type) solution once τ = g sinθ times the
# mass above y; `feseg.reference.analytic.steady_segregation` evaluates it. The demos compare with
# it.
#
# ## Set-up
#
# `feseg.cases` runs each case twice: to the paper's horizon (t = 6000, or 1000 when the
# environment variable `CI` or `FESEG_FAST` is set) with every output, and to t = 20000 with
# sparse output for the steady state. The output goes to `out_demo_binary/` (or `--out DIR`).

# +
import math
import shutil

import numpy as np

from feseg import cases as ct
from feseg.io import plotting

root = ct.output_root("demo_binary")
checks = ct.Checks("binary")
T_PAPER = 6000.0
FIG2_TIMES = [2.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 6000.0]  # the paper's figure 2
# -

# ## The main case (figures 2 and 3)
#
# The paper: light grains rise and heavy grains sink; the profiles are steady after t ≈ 6000,
# y_com constant for t ≥ 5000; v_avg rises fast, is largest "around 500 time units" and then
# decreases slowly, because the mixture's rheology changes as it segregates.

# +
main = ct.run_case("main", "binary_r2_25deg_mixed.toml", root, T_PAPER,
                   title="binary 1:2, 25°, 50/50 well mixed (paper figs 2-3)",
                   profile_times=FIG2_TIMES)
ct.case_figure(main, root / "main.png")
shutil.copy(root / "main" / "profiles.png", root / "main_profiles.png")
v_rtol = main.cfg["numerics.v_rtol"]
t_pk, v_pk, _ = main.peak()
window = main.peak_window(v_rtol)
print(f"v_avg peak {v_pk:.4f} at t = {t_pk:g}; within v_rtol of it for t in {window}")
# -

# The maximum of v_avg is flat: v_avg stays within the time integrator's relative tolerance
# (v_rtol = 1e-3) of its peak over a window of about a hundred time units, so the peak time is
# only defined to within that window. The check is that the paper's 500 lies inside it. After
# the peak v_avg must fall by much more than the tolerance (10 v_rtol).

# +
checks.check("main: paper's peak time 500 inside our v_avg peak window (start)", 500.0,
             window[0], math.inf, "paper §4, fig 3d: maximum around 500")
checks.check("main: paper's peak time 500 inside our v_avg peak window (end)", 500.0,
             -math.inf, window[1], "paper §4, fig 3d: maximum around 500")
drop = (v_pk - main.steady["v_avg"]) / v_pk
checks.check("main: relative fall of v_avg from its peak to the steady state", drop,
             10 * v_rtol, 1.0, "paper: v_avg then decreases slowly (non-monotonic)")
checks.check("main: v_avg at t_end below the peak by > 10 v_rtol",
             (v_pk - main.cols["v_avg"][-1]) / v_pk, 10 * v_rtol, 1.0, "paper fig 3d")
checks.check("main: t90 of the segregation <= 5000", main.t90(), 0.0, 5000.0,
             "paper: y_com constant for t >= 5000", full=True)
checks.steady_matches_exact(main)
checks.add_case(main, paper="fig 2-3: light rises, heavy sinks, steady by ~6000 (y_com const "
                "for t >= 5000); v_avg peaks around t = 500 then decreases slowly",
                figure="main.png", verdict="agrees")
# -

# ## Composition: 20 % and 80 % light (figure 5)
#
# The paper: the light centre of mass rises from about 12 to about 22 for 20 % light, but only
# to about 15 for 80 % light. "About 22" is read as the nearest integer, [21.5, 22.5]; the
# paper's DEM runs until the properties are steady, so the steady value is compared.

# +
marks20 = [("ycom", 0.0, 12.0, "≈12"), ("ycom", T_PAPER, 22.0, "≈22")]
marks80 = [("ycom", 0.0, 12.0, "≈12"), ("ycom", T_PAPER, 15.0, "≈15")]
light20 = ct.run_case("light20", "binary_r2_25deg_light20_mixed.toml", root, T_PAPER,
                      title="binary 1:2, 25°, 20 % light (paper fig 5a-b)",
                      profile_times=[500.0, 1000.0, 2000.0, 6000.0])
light80 = ct.run_case("light80", "binary_r2_25deg_light80_mixed.toml", root, T_PAPER,
                      title="binary 1:2, 25°, 80 % light (paper fig 5c-d)",
                      profile_times=[500.0, 1000.0, 2000.0, 6000.0])
ct.case_figure(light20, root / "light20.png", marks20)
ct.case_figure(light80, root / "light80.png", marks80)
for case, target in ((light20, 22.0), (light80, 15.0)):
    checks.check(f"{case.key}: initial light y_com ≈ 12", case.ycom("light", 0.0), 11.5, 12.5,
                 "paper §4, fig 5")
    checks.check(f"{case.key}: steady light y_com ≈ {target:g}", case.steady["ycom_light"],
                 target - 0.5, target + 0.5, "paper §4, fig 5: rises to about "
                 f"{target:g}")
    checks.steady_matches_exact(case)
checks.check("light80: light y_com at t = 6000 ≈ 15", light80.ycom("light", T_PAPER), 14.5,
             15.5, "paper §4, fig 5d", full=True)
checks.add_case(light20, paper="fig 5a-b: light y_com rises from ~12 to ~22",
                figure="light20.png",
                verdict=f"agrees at steady state ({light20.steady['ycom_light']:.1f}); at "
                f"t = {light20.t[-1]:g} still {light20.ycom('light', light20.t[-1]):.1f}")
checks.add_case(light80, paper="fig 5c-d: light y_com rises from ~12 to only ~15",
                figure="light80.png", verdict="agrees")
# -

# ## Density ratio 3 at 25° and 29° (figure 6)
#
# The paper: at both inclinations v_avg rises quickly, reaches a maximum and then decreases
# slowly; the steady v_avg at 29° is more than twice that at 25°.

# +
r3_25 = ct.run_case("r3_25deg", "binary_r3_25deg_mixed.toml", root, T_PAPER,
                    title="binary 1:3, 25°, 50/50 well mixed (paper fig 6a-b)")
r3_29 = ct.run_case("r3_29deg", "binary_r3_29deg_mixed.toml", root, T_PAPER,
                    title="binary 1:3, 29°, 50/50 well mixed (paper fig 6c-d)")
ct.case_figure(r3_25, root / "r3_25deg.png")
ct.case_figure(r3_29, root / "r3_29deg.png")
ratio = r3_29.steady["v_avg"] / r3_25.steady["v_avg"]
print(f"steady v_avg: {r3_25.steady['v_avg']:.4f} (25°), {r3_29.steady['v_avg']:.4f} (29°), "
      f"ratio {ratio:.3f}")
checks.check("r3_29deg: steady v_avg(29°) / v_avg(25°) > 2", ratio, 2.0, math.inf,
             "paper §4, fig 6: more than twice")
for case in (r3_25, r3_29):
    tp, vp, interior = case.peak()
    checks.check(f"{case.key}: fall of v_avg from its peak to the steady state",
                 (vp - case.steady["v_avg"]) / vp, 10 * v_rtol, 1.0,
                 "paper: achieves a maximum and then slowly decreases")
    checks.steady_matches_exact(case)
checks.add_case(r3_25, paper="fig 6a-b: v_avg rises, peaks, decreases slowly",
                figure="r3_25deg.png", verdict="agrees")
checks.add_case(r3_29, paper="fig 6c-d: as at 25°; steady v_avg more than twice that at 25°",
                figure="r3_29deg.png", verdict=f"agrees (ratio {ratio:.2f})")
checks.extra["r3_steady_v_ratio"] = ratio
# -

# ## Sensitivity to the drag coefficient c and to h_min
#
# The paper takes c "from Tripathi & Khakhar (2013)" without the number; c lies in 2.5–3.7 and
# feseg's default is 3.0. The segregation flux scales as 1/c, so a larger c segregates more
# slowly and less (the steady state depends on c through κ = (R − 1)/(6cbφ tanθ)). The DEM
# inventory (10,000 grains on 20d × 20d at φ_max) gives h_min = 22.2 d; the paper reports
# a settled height of about 24 d. With h_min = 22.2 the 20 % / 80 % light centres of mass
# scale down by about 22.2/24, away from the paper's 22 and 15.

# +
sens = {3.0: main}
for c in (2.5, 3.7):
    sens[c] = ct.run_case(f"c{c:g}", "binary_r2_25deg_mixed.toml", root, T_PAPER,
                          title=f"main case, c = {c:g}", overrides=[f"segregation.c={c}"])
hmin = ct.run_case("hmin22.2", "binary_r2_25deg_mixed.toml", root, T_PAPER,
                   title="main case, h_min = 22.2", overrides=["chute.h_min=22.2"])
hmin20 = ct.run_case("light20_hmin22.2", "binary_r2_25deg_light20_mixed.toml", root, T_PAPER,
                     title="20 % light, h_min = 22.2", overrides=["chute.h_min=22.2"])
hmin80 = ct.run_case("light80_hmin22.2", "binary_r2_25deg_light80_mixed.toml", root, T_PAPER,
                     title="80 % light, h_min = 22.2", overrides=["chute.h_min=22.2"])
cs = sorted(sens)
heavy_steady = [sens[c].steady["ycom_heavy"] for c in cs]
t90s = [sens[c].t90() for c in cs]
print("c:", cs, "steady heavy y_com:", np.round(heavy_steady, 3), "t90:", np.round(t90s))
checks.check("sensitivity: steady heavy y_com increases with c (weaker segregation)",
             float(np.min(np.diff(heavy_steady))), 0.0, math.inf, "y_com(c) from the exact "
             "steady state")
checks.check("sensitivity: t90 increases with c (flux ~ 1/c)", float(np.min(np.diff(t90s))), 0.0,
             math.inf, "segregation flux scales as 1/c", full=True)
for case in (sens[2.5], sens[3.7], hmin):
    checks.steady_matches_exact(case)
miss24 = abs(light20.steady["ycom_light"] - 22) + abs(light80.steady["ycom_light"] - 15)
miss22 = abs(hmin20.steady["ycom_light"] - 22) + abs(hmin80.steady["ycom_light"] - 15)
checks.check("sensitivity: h_min = 24 fits the paper's 22 and 15 better than 22.2,"
             " miss(22.2) - miss(24)",
             miss22 - miss24, 0.0, math.inf,
             "docs/validation-1d.md (sensitivity): h_min = 24 fits much better")
for case in (*(sens[c] for c in (2.5, 3.7)), hmin, hmin20, hmin80):
    checks.add_case(case, paper="sensitivity (not in the paper)", in_paper=False)
checks.extra["hmin_miss"] = {"24": miss24, "22.2": miss22}
# -

# One figure: the centres of mass and v_avg of the main case for the three values of c and
# for h_min = 22.2.

# +
plt = ct.pyplot()
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.8), layout="constrained")
styles = {2.5: ":", 3.0: "-", 3.7: "--"}
for c in cs:
    case = sens[c]
    for n, col in (("light", "C0"), ("heavy", "C1")):
        ax1.plot(case.t, case.cols[f"ycom_{n}"], color=col, ls=styles[c],
                 label=f"{n}, c = {c:g}")
    ax2.plot(case.t, case.cols["v_avg"], color="k", ls=styles[c], label=f"c = {c:g}")
for n, col in (("light", "C0"), ("heavy", "C1")):
    ax1.plot(hmin.t, hmin.cols[f"ycom_{n}"], color=col, ls="-", lw=3, alpha=0.35,
             label=f"{n}, h_min = 22.2")
ax2.plot(hmin.t, hmin.cols["v_avg"], color="C3", lw=3, alpha=0.5, label="c = 3, h_min = 22.2")
ax1.set_ylabel(plotting.YCOM_LABEL)
ax2.set_ylabel(plotting.V_AVG_LABEL)
for ax in (ax1, ax2):
    ax.set_xlabel(plotting.T_LABEL)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="x-small", ncol=2 if ax is ax1 else 1)
fig.suptitle("main case (1:2, 25°, 50/50): sensitivity to c (h_min = 24) and to h_min (c = 3)",
             fontsize="medium")
fig.savefig(root / "sensitivity.png", dpi=ct.DPI)
plt.close(fig)
# -

# ## Checks
#
# The numbers are written to `summary_binary.json` first, then every check is asserted.

checks.write(root)
checks.assert_all()
