# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
#       format_version: '1.5'
#       jupytext_version: 1.16.1
# ---

# # Why v_avg rises and then falls: the sudden mass change (the paper's figure 4)
#
# In the main binary case (`demo_binary.py`) the depth-averaged velocity v_avg first rises,
# peaks near t = 500 and then slowly decreases. Kumawat, Sahu & Tripathi (arXiv:2407.13412,
# section 4) separate the two effects with two further runs:
#
# 1. a **monodisperse** layer starting from rest: only the acceleration of the layer, no
#    segregation; v_avg rises and "reaches a plateau around 500 time units";
# 2. the **sudden mass change**: from the steady monodisperse flow, half of the grains, picked at
#    random, are made twice as heavy. That is a well-mixed 50/50 mixture of density ratio 2 that
#    starts at the steady monodisperse velocity; from there on only segregation acts, and
#    v_avg "keeps decreasing with time".
#
# Joining run 1 up to t = 500 and run 2 after it (shifted by 500) approximately rebuilds the
# main case's v_avg (the paper's inset): the rise is the acceleration, the slow fall is the
# segregation changing the mixture's rheology.
#
# For one species of uniform density the steady flow is Bagnold's: a uniform inertial number
# I_θ solving μ(I) = tanθ/(1 − a(I) tanθ), φ = φ_max − βI_θ, h = h_min φ_max/φ and
#
# $$v(y) = \tfrac{2}{3} I_\theta \sqrt{\phi g\cos\theta\,(1 - a\tan\theta)}\;
#   \big[h^{3/2} - (h - y)^{3/2}\big],\qquad v_{avg} = \tfrac{3}{5} v(h).$$
#
# Doubling the mass of half the grains does not change this velocity (I is independent of
# the density), so run 2 starts exactly steady (`mixture.initial_velocity = "bagnold"`).
# Under `CI` / `FESEG_FAST` the runs end at t = 1000.

# +
import math

import numpy as np

from feseg import cases as ct
from feseg.io import plotting
from feseg.reference import analytic

root = ct.output_root("demo_mass_change")
checks = ct.Checks("mass_change")
T_SHIFT = 500.0  # the paper changes the masses at t = 500 of the monodisperse run

mono = ct.run_case("mono", "mono_25deg_from_rest.toml", root, 3000.0,
                   title="monodisperse, 25°, from rest (paper fig 4, red)")
change = ct.run_case("mass_change", "binary_r2_25deg_mass_change.toml", root, 6000.0 - T_SHIFT,
                     title="half the grains made twice as heavy in steady flow (fig 4, purple)")
main = ct.run_case("fig4_main", "binary_r2_25deg_mixed.toml", root, 6000.0,
                   title="binary 1:2, 25°, 50/50 from rest (fig 4 inset, dashed)", plots=False)
ct.case_figure(change, root / "mass_change.png")
# -

# ## The monodisperse run
#
# The exact steady v_avg is 3/5 of the Bagnold surface velocity. feseg's verification
# (tests/test_bagnold.py) bounds its velocity error by 2e-3 of the surface velocity; that is
# the tolerance here. "A plateau around 500" is read as: v_avg within 1 % of its final value
# from a time that rounds to 500, i.e. in [450, 550).

# +
rh = mono.cfg.sections["rheology"]
theta = mono.cfg.theta
I = analytic.steady_inertial_number(theta, rh["mu_s"], rh["mu_m"], rh["I0"])
phi = rh["phi_max"] - rh["beta"] * I
a = float(analytic.anisotropy(I))
h = mono.cfg["chute.h_min"] * rh["phi_max"] / phi
v_surf = float(analytic.bagnold_velocity(np.array([h]), h, theta, 1.0, phi, I, a)[0])
v_avg_exact = 0.6 * v_surf
v_final = mono.steady["v_avg"]
t99 = float(mono.t[np.argmax(mono.cols["v_avg"] >= 0.99 * v_final)])
print(f"Bagnold: I = {I:.5f}, phi = {phi:.5f}, h = {h:.4f}, v_avg = {v_avg_exact:.5f}; "
      f"feseg steady v_avg = {v_final:.5f}; within 1 % from t = {t99:g}")
checks.check("mono: steady v_avg = Bagnold 3/5 v_surface", v_final,
             v_avg_exact - 2e-3 * v_surf, v_avg_exact + 2e-3 * v_surf,
             "exact steady flow; tolerance of tests/test_bagnold.py")
checks.check("mono: v_avg within 1 % of its plateau from t", t99, 450.0, 549.999,
             "paper fig 4: reaches a plateau around 500")
# -

# ## The mass change
#
# v_avg must start at the monodisperse steady value, never increase (up to the time
# integrator's relative tolerance v_rtol), and end in the same steady state as the main case
# (the steady state depends only on the inventories).

# +
v_rtol = change.cfg["numerics.v_rtol"]
v_c = change.cols["v_avg"]
checks.check("mass_change: v_avg(0) = Bagnold v_avg", float(v_c[0]),
             v_avg_exact - 2e-3 * v_surf, v_avg_exact + 2e-3 * v_surf,
             "initial state: steady monodisperse flow")
checks.check("mass_change: largest increase of v_avg between outputs, / v_avg(0)",
             float(np.max(np.diff(v_c)) / v_c[0]), -math.inf, v_rtol,
             "paper fig 4: v_avg keeps decreasing")
checks.check("mass_change: steady v_avg / main steady v_avg - 1",
             change.steady["v_avg"] / main.steady["v_avg"] - 1.0, -v_rtol, v_rtol,
             "same inventories, same steady state")
checks.steady_matches_exact(change)
# -

# ## The reconstruction (the paper's inset)
#
# v_rec(t) = v_mono(t) for t < 500 and v_change(t − 500) after. The paper calls the agreement
# with the main case approximate but "excellent". We require the largest relative deviation
# from the main case to be below half of the main case's fall from its peak to the steady
# state: then the reconstruction explains the non-monotonic shape it is meant to explain.

# +
t_m = main.t
v_rec = np.where(t_m < T_SHIFT, np.interp(t_m, mono.t, mono.cols["v_avg"]),
                 np.interp(t_m - T_SHIFT, change.t, v_c))
ok = (t_m > 0) & (t_m - T_SHIFT <= change.t[-1])
dev = np.abs(v_rec[ok] - main.cols["v_avg"][ok]) / main.cols["v_avg"][ok]
_, v_pk, _ = main.peak()
fall = (v_pk - main.steady["v_avg"]) / v_pk
print(f"reconstruction: max deviation {dev.max():.4f} at t = {t_m[ok][np.argmax(dev)]:g}; "
      f"main: fall from the peak {fall:.4f}")
checks.check("mass_change: reconstruction, max |v_rec - v_main| / v_main", float(dev.max()),
             0.0, fall / 2, "paper fig 4 inset: main case approximately rebuilt")
checks.extra["reconstruction"] = {"max_rel_dev": float(dev.max()),
                                  "t_of_max": float(t_m[ok][np.argmax(dev)]),
                                  "main_fall": fall, "mono_t99": t99,
                                  "mono_v50": mono.at("v_avg", 50.0),
                                  "mono_v100": mono.at("v_avg", 100.0),
                                  "bagnold_v_avg": v_avg_exact}
# -

# The figure, in the layout of the paper's figure 4: (a) the monodisperse run and the mass
# change applied at t = 500; (b) the inset: the reconstruction against the main case.

# +
plt = ct.pyplot()
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.8), layout="constrained")
ax1.plot(mono.t, mono.cols["v_avg"], color="C3", label="monodisperse, from rest")
ax1.plot(change.t + T_SHIFT, v_c, color="C4", label="masses of half the grains doubled "
         "at t = 500")
ax1.axhline(v_avg_exact, color="0.5", lw=0.8, ls=":", label=f"Bagnold {v_avg_exact:.3f}")
ax2.plot(t_m[t_m < T_SHIFT], v_rec[t_m < T_SHIFT], color="C3", label="monodisperse (t < 500)")
ax2.plot(t_m[t_m >= T_SHIFT], v_rec[t_m >= T_SHIFT], color="C4",
         label="mass change (t ≥ 500)")
ax2.plot(t_m, main.cols["v_avg"], "k--", label="binary from rest (main case)")
for ax, title in ((ax1, "(a) monodisperse and mass change"),
                  (ax2, "(b) reconstruction of the main case")):
    ax.set_xlabel(plotting.T_LABEL)
    ax.set_ylabel(plotting.V_AVG_LABEL)
    ax.set_ylim(0, 1.1 * v_avg_exact)
    ax.set_xlim(0, float(t_m[-1]))
    ax.grid(alpha=0.3)
    ax.legend(fontsize="x-small", loc="lower right")
    ax.set_title(title, fontsize="medium")
fig.suptitle("the paper's figure 4: acceleration, then segregation", fontsize="medium")
fig.savefig(root / "fig4_mass_change.png", dpi=ct.DPI)
plt.close(fig)
# -

# ## Checks

checks.add_case(mono, paper="fig 4 (red): v_avg rises and reaches a plateau around t = 500",
                figure="fig4_mass_change.png", verdict="agrees")
checks.add_case(change, paper="fig 4 (purple): from steady monodisperse flow, v_avg keeps "
                "decreasing; with the monodisperse run up to 500 it rebuilds fig 3d",
                figure="fig4_mass_change.png",
                verdict=f"agrees (rebuilds the main case within {100 * dev.max():.1f} %)")
checks.write(root)
checks.assert_all()
