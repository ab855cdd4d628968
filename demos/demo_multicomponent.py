# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
#       format_version: '1.5'
#       jupytext_version: 1.16.1
# ---

# # Ternary and quaternary density mixtures (the paper's figures 7 and 8)
#
# Kumawat, Sahu & Tripathi (arXiv:2407.13412, section 5) extend the particle-force segregation
# model to N species of the same size:
#
# $$\partial_t f_i = \partial_y\Big[\frac{g\cos\theta}{c\pi\eta d}\sum_{j=1}^N (m_i - m_j)
#   f_j f_i + b\dot\gamma d^2\,\partial_y f_i\Big],\qquad i = 1..N,\quad \sum_i f_i = 1,$$
#
# coupled, as for a binary, to the momentum balance with the mixture μ(I) rheology
# (ρ_mix = Σ ρ_i f_i). A species is pushed up by the heavier ones and down by the lighter ones,
# so a species of intermediate density rises where heavier grains dominate and sinks where
# lighter ones do: it gathers mid-depth.
#
# feseg solves for f_1..f_{N−1} (f_N = 1 − Σ f_i) in one mixed space with v_x and the normal
# stress. The zero-flux steady state is again exact: f_i = α_i e^{ρ_i ξ}/Σ_j α_j e^{ρ_j ξ}
# with a stretched depth coordinate ξ(y) (see `feseg.reference.analytic.steady_segregation`).
#
# Cases (θ = 25°, equal compositions, well mixed, from rest): ternary 3:2:1 and quaternary
# 4:3:2:1. The paper shows profiles at t = 2 … 4000 (figure 7) and y_com(t) (figure 8).
# Under `CI` / `FESEG_FAST` the runs end at t = 1000.

# +
import itertools
import math

import numpy as np

from feseg import cases as ct
from feseg.io import plotting
from feseg.io.output import read_profiles

root = ct.output_root("demo_multicomponent")
checks = ct.Checks("multicomponent")
T_PAPER = 6000.0
FIG7_TIMES = [2.0, 500.0, 1000.0, 2000.0, 4000.0, 6000.0]

tern = ct.run_case("ternary", "ternary_321_25deg_mixed.toml", root, T_PAPER,
                   title="ternary 1:2:3, 25°, equal thirds, well mixed (paper figs 7, 8a)",
                   profile_times=FIG7_TIMES)
quat = ct.run_case("quaternary", "quaternary_4321_25deg_mixed.toml", root, T_PAPER,
                   title="quaternary 1:2:3:4, 25°, equal quarters, well mixed (paper fig 8b)",
                   profile_times=[500.0, 1000.0, 2000.0, 4000.0, 6000.0])
ct.case_figure(tern, root / "ternary.png")
ct.case_figure(quat, root / "quaternary.png")
# -

# ## Ordering of the centres of mass
#
# The paper (figure 8): the centres of mass separate in the order of density, the medium
# species between the others; DEM and model agree. We check that after t = 100 (when the
# differences exceed round-off) every species lies above every heavier one, at all output
# times, and that at the end of the run the medium species is strictly between.

# +
for case in (tern, quat):
    order = case.by_density()
    sel = case.t >= 100.0
    gaps = [case.cols[f"ycom_{a}"][sel] - case.cols[f"ycom_{b}"][sel]
            for a, b in itertools.pairwise(order)]
    checks.check(f"{case.key}: min over t >= 100 of y_com(lighter) - y_com(heavier)",
                 float(np.min(gaps)), 0.0, math.inf, "paper fig 8: ordered by density")
    checks.steady_matches_exact(case)
t_end = float(tern.t[-1])
yl, ym, yh = (tern.ycom(n, t_end) for n in ("light", "medium", "heavy"))
print(f"ternary y_com at t = {t_end:g}: light {yl:.3f}, medium {ym:.3f}, heavy {yh:.3f}")
checks.check("ternary: medium y_com between light and heavy: (y_L - y_M)(y_M - y_H) > 0",
             (yl - ym) * (ym - yh), 0.0, math.inf, "paper §5: medium gathers mid-depth")
# -

# ## The profiles at t = 4000 (figure 7)
#
# The paper: at t = 4000 the heavy species is absent near the free surface, and the medium
# species is more concentrated in the middle of the layer than at the base or the surface.
# "Absent" is taken as below 1 % (the DEM's concentration in 1 d bins) in the top diameter.

# +
if not ct.FAST:
    p4 = tern.profile(4000.0)
    y, h = p4["y"], float(p4["y"].max())
    f_m = p4["f_medium"]
    inner = (y > 0.1 * h) & (y < 0.9 * h)
    bump = float(f_m[inner].max() - max(f_m[0], f_m[-1]))
    y_bump = float(y[inner][np.argmax(f_m[inner])] / h)
    top_heavy = float(p4["f_heavy"][y > h - 1.0].max())
    print(f"t = 4000: f_M base {f_m[0]:.3f}, surface {f_m[-1]:.3g}, max {f_m[inner].max():.3f} "
          f"at y/h = {y_bump:.2f}; max f_H in the top 1 d: {top_heavy:.2g}")
else:
    bump = y_bump = top_heavy = math.nan
checks.check("ternary: t = 4000, max f_M inside minus max(f_M(base), f_M(surface))", bump, 0.0,
             math.inf, "paper fig 7b: medium larger mid-layer than at base and surface",
             full=True)
checks.check("ternary: t = 4000, height of the f_M maximum, y/h", y_bump, 0.25, 0.75,
             "paper fig 7b: 'in the middle region'", full=True)
checks.check("ternary: t = 4000, max f_H within 1 d of the surface", top_heavy, -0.01, 0.01,
             "paper fig 7a: f_H zero near the free surface", full=True)
checks.extra["ternary_t4000"] = {"f_medium_bump": bump, "y_bump_over_h": y_bump,
                                 "f_heavy_top_1d": top_heavy}
# -

# A figure in the layout of the paper's figure 7: f_H, f_M and f_L against y at several
# times (each the average of 20 snapshots 0.1 apart, as the paper averages).

# +
plt = ct.pyplot()
fig, axes = plt.subplots(1, 3, figsize=(12, 3.8), sharey=True, layout="constrained")
profs = read_profiles(tern.outdir / "profiles.h5", "avg")
colours = plotting.time_colours(len(profs))
for ax, name in zip(axes, ("heavy", "medium", "light"), strict=True):
    for (tk, p), col in zip(profs, colours, strict=True):
        ax.plot(p[f"f_{name}"], p["y"], color=col, label=f"t = {tk:g}")
    ax.set_xlabel(plotting.concentration_label(name, tern.names))
    ax.set_xlim(-0.02, 1.02)
    ax.grid(alpha=0.3)
axes[0].set_ylabel(plotting.Y_LABEL)
axes[0].legend(fontsize="x-small", loc="upper right", title=plotting.T_LABEL,
               title_fontsize="x-small")
fig.suptitle("ternary 1:2:3, 25°, well mixed: concentration profiles (paper fig 7)",
             fontsize="medium")
fig.savefig(root / "ternary_profiles.png", dpi=ct.DPI)
plt.close(fig)
# -

# ## Checks

checks.add_case(tern, paper="figs 7, 8a: heavy sinks, light rises, medium gathers mid-depth "
                "(f_M larger in the middle at t = 4000; f_H = 0 near the surface)",
                figure="ternary.png", verdict="agrees")
checks.add_case(quat, paper="fig 8b: four centres of mass ordered by density; DEM and model "
                "agree", figure="quaternary.png",
                verdict="agrees (the paper states no numbers)")
checks.write(root)
checks.assert_all()
