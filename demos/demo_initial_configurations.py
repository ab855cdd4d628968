# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
#       format_version: '1.5'
#       jupytext_version: 1.16.1
# ---

# # Layered initial states: heavy near the base and light near the base (figures 9–11)
#
# Kumawat, Sahu & Tripathi (arXiv:2407.13412, section 6) start the flow from nearly segregated
# layers instead of a mixture:
#
# * **heavy-near-base** (stable stratification): a binary of density ratio 1.5 and the ternary
#   3:2:1, the layers in decreasing density from the base (figure 9). Segregation already
#   points the right way and diffusion, D = bγ̇d², slowly mixes the interfaces; the model
#   predicts DEM well;
# * **light-near-base** (unstable: heavy on top): a binary of ratio 2 and the ternary 3:2:1
#   (figures 10, 11). DEM overturns quickly, between t ≈ 250 and 500, by a Rayleigh–Taylor-like
#   instability in the y–z plane (plumes, heavy columns at the z boundaries, figures 12–14).
#   The 1D model cannot: it has no velocity normal to the base, so the species can only
#   exchange places by the segregation flux (g cosθ/(cπηd)) Σ_j (m_i − m_j) f_j f_i, which is
#   proportional to f_i f_j and so vanishes inside pure layers, and by diffusion.
#
# The equations are those of `demo_binary.py`; the initial layers are sigmoids of width 0.5 d
# (`mixture.interface_width`), each of thickness composition_i × h_min. feseg issues an
# `UnstableStratificationWarning` when the mixture density increases upwards; here the demo
# asserts that it does. Under `CI` / `FESEG_FAST` the runs end at t = 1000.

# +
import itertools
import math

import numpy as np

from feseg import cases as ct

root = ct.output_root("demo_initial_configurations")
checks = ct.Checks("initial_configurations")
# -

# ## Heavy near the base (figure 9)
#
# The paper, binary ratio 1.5: the heavy centre of mass "exhibits slow rise from y ≃ 6 to
# y ≃ 8 over a duration of 4000 time units"; the light one rises for a short time, then falls
# slowly and comes back to nearly its initial height by t = 4000. "≃ 6" is read as [5.5, 6.5].
# For the ternary the paper reports a very good match of all three centres of mass; the order
# of the layers never changes.

# +
T_HNB = 4000.0
hnb2 = ct.run_case("hnb_binary", "binary_r1p5_25deg_heavy_near_base.toml", root, T_HNB,
                   title="binary 1:1.5, 25°, heavy near base (paper fig 9a-c)",
                   profile_times=[0.0, 500.0, 1000.0, 2000.0, 4000.0])
hnb3 = ct.run_case("hnb_ternary", "ternary_321_25deg_heavy_near_base.toml", root, T_HNB,
                   title="ternary 1:2:3, 25°, heavy near base (paper fig 9d-f)",
                   profile_times=[0.0, 500.0, 1000.0, 2000.0, 4000.0])
ct.case_figure(hnb2, root / "hnb_binary.png",
               [("ycom", 0.0, 6.0, "≃6"), ("ycom", T_HNB, 8.0, "≃8")])
ct.case_figure(hnb3, root / "hnb_ternary.png")

checks.check("hnb_binary: heavy y_com at t = 0 ≃ 6", hnb2.ycom("heavy", 0.0), 5.5, 6.5,
             "paper §6.1, fig 9a")
checks.check("hnb_binary: heavy y_com at t = 4000 ≃ 8", hnb2.ycom("heavy", T_HNB), 7.5, 8.5,
             "paper §6.1, fig 9a", full=True)
i_max = int(np.argmax(hnb2.cols["ycom_light"]))
t_lmax, y_lmax = float(hnb2.t[i_max]), float(hnb2.cols["ycom_light"][i_max])
checks.check("hnb_binary: time of the light y_com maximum (a short initial rise)", t_lmax,
             1e-9, 500.0, "paper: rising trend for a short time")
checks.check("hnb_binary: light y_com falls after its maximum, by t = 4000 (d)",
             y_lmax - hnb2.ycom("light", T_HNB), 0.0, math.inf,
             "paper: followed by slow decrease", full=True)
order = hnb3.by_density()
gaps = [hnb3.cols[f"ycom_{a}"] - hnb3.cols[f"ycom_{b}"] for a, b in itertools.pairwise(order)]
checks.check("hnb_ternary: min over t of y_com(lighter) - y_com(heavier)", float(np.min(gaps)),
             0.0, math.inf, "layers keep their order (stable stratification)")
checks.check("hnb_ternary: heavy y_com rises (diffusive mixing), y_H(t_end) - y_H(0)",
             hnb3.ycom("heavy", hnb3.t[-1]) - hnb3.ycom("heavy", 0.0), 0.0, math.inf,
             "paper fig 9d")
for case in (hnb2, hnb3):
    checks.steady_matches_exact(case)
checks.add_case(hnb2, paper="fig 9a-c: heavy y_com rises slowly from ~6 to ~8 by t = 4000; "
                "light rises briefly, then falls back to about its initial height",
                figure="hnb_binary.png",
                verdict=f"agrees (heavy {hnb2.ycom('heavy', 0.0):.1f} -> "
                f"{hnb2.ycom('heavy', hnb2.t[-1]):.1f}); light y_com(t_end) - y_com(0) = "
                f"{hnb2.ycom('light', hnb2.t[-1]) - hnb2.ycom('light', 0.0):+.1f} d")
checks.add_case(hnb3, paper="fig 9d-f: slow diffusive mixing of the three layers, "
                "well predicted", figure="hnb_ternary.png",
                verdict="agrees (the paper states no numbers)")
checks.extra["hnb_binary_light_max"] = {"t": t_lmax, "ycom": y_lmax}
# -

# ## Light near the base (figures 10 and 11): what the 1D model misses
#
# In DEM (figures 10b, 12a) both centres of mass first rise with the dilating layer (until
# t ≈ 250), then the light one shoots up and the heavy one down; they come close at t ≈ 350
# and the overturn is over by t ≈ 500. The paper's model "deviates significantly". We check
# the model's side of this statement: feseg warns about the unstable stratification at t = 0,
# and its centres of mass have not crossed by t = 500. The 1D model still ends in the same
# steady state as the well-mixed start (the steady state depends only on the inventories).

# +
T_LNB = 6000.0
lnb2 = ct.run_case("lnb_binary", "binary_r2_25deg_light_near_base.toml", root, T_LNB,
                   title="binary 1:2, 25°, light near base (paper fig 10)",
                   profile_times=[0.0, 250.0, 500.0, 1000.0, 3000.0, 6000.0])
lnb3 = ct.run_case("lnb_ternary", "ternary_321_25deg_light_near_base.toml", root, T_LNB,
                   title="ternary 1:2:3, 25°, light near base (paper fig 11)",
                   profile_times=[0.0, 250.0, 500.0, 1000.0, 3000.0, 6000.0])
ct.case_figure(lnb2, root / "lnb_binary.png",
               [("ycom", 350.0, 12.6, "DEM: y_com meet ≈ 350")])
ct.case_figure(lnb3, root / "lnb_ternary.png", maps=["light", "heavy"])

lnb_numbers = {}
for case in (lnb2, lnb3):
    warned_at_0 = float(bool(case.warnings) and case.warnings[0].startswith(
        "unstable stratification at t = 0:"))
    checks.check(f"{case.key}: UnstableStratificationWarning raised at t = 0", warned_at_0,
                 1.0, 1.0, "feseg.run: heavier above lighter")
    t_x = case.crossing_time("light", "heavy")
    checks.check(f"{case.key}: y_com(light) and y_com(heavy) not crossed by t = 500", t_x,
                 500.0, math.inf, "paper §6.2: DEM overturns by t ≈ 500, the 1D model cannot")
    i_hmax = int(np.argmax(case.cols["ycom_heavy"]))
    checks.check(f"{case.key}: time of the initial rise (heavy y_com maximum)",
                 float(case.t[i_hmax]), 1e-9, 500.0,
                 "paper: both y_com rise first (dilation), up to t ≈ 250")
    checks.steady_matches_exact(case)
    # when does the base become heavy-rich in the model (the paper: only after t = 3000)?
    t_st, h_st, xi_st, f_base = ct.spacetime(case, "heavy")
    base = f_base[:, 0]
    first = {thr: (float(t_st[np.argmax(base > thr)]) if (base > thr).any() else math.inf)
             for thr in (0.5, 0.7, 0.8)}
    lnb_numbers[case.key] = {"t_cross": t_x, "t_heavy_ycom_max": float(case.t[i_hmax]),
                             "t_f_heavy_base_exceeds": first}
    print(f"{case.key}: y_com cross at t = {t_x:.0f}; f_heavy(base) first exceeds "
          + ", ".join(f"{k:g} at t = {v:g}" for k, v in first.items()))
checks.extra["lnb"] = lnb_numbers


def when(case):
    t_x = case.crossing_time("light", "heavy")
    return f"t = {t_x:.0f}" if math.isfinite(t_x) else f"no time up to t = {case.t[-1]:g}"


checks.add_case(lnb2, paper="fig 10: DEM overturns between t ~ 250 and 500 (y-z "
                "instability); the 1D model deviates significantly", figure="lnb_binary.png",
                verdict="differs from DEM, as the paper's model does: y_com cross at "
                f"{when(lnb2)}, DEM at t ~ 350")
checks.add_case(lnb3, paper="fig 11: as for the binary; quick segregation in the first 500 "
                "not captured", figure="lnb_ternary.png",
                verdict="differs from DEM, as the paper's model does: light/heavy y_com "
                f"cross at {when(lnb3)}, DEM before t = 500")
# -

# ## Checks

checks.write(root)
checks.assert_all()
