"""When would a column state overturn in the cross-section? The linear theory of the box's
mode driven by the grains' fluctuations, along the column's own evolution (the regime map's
verdict, docs/regime-maps.md).

The mode-1 amplitude A of the depth-averaged f of the lightest species in a periodic box of width
W (the section's ``amp_<light>_1``) is modelled as one linear mode with a growth rate sigma(t)
(the rightmost eigenvalue at lambda = W/n of :mod:`feseg.analysis.linear_stability`, on the
column state at t) and a random forcing whose strength the fluctuation-dissipation balance fixes
(the noise of :mod:`feseg.physics.fluctuations`):

    dA^2/dt = 2 sigma A^2 + q,      q = 2 r a_eq^2,

* a_eq^2 = 4 int f (1 - f) dy / (n L_x h^2 W): the equilibrium (binomial) variance of that mode
  amplitude of the grains' composition noise, n = 6 phi / pi the grains per d^3 and L_x the
  length the section stands for (``fluctuations.length_x``): what the noise alone would give
  a stable mode (an Ornstein-Uhlenbeck process with relaxation rate r keeps A^2 at a_eq^2);
* r = k^2 D_w, k = 2 pi / lambda, D_w = int D f (1 - f) dy / int f (1 - f) dy with
  D = b gdot d^2: the diffusive relaxation rate of that composition mode where the noise is.

So A^2(t) = e^{2G(t)} int_{t0}^t q(s) e^{-2G(s)} ds with G = int sigma dt: for a constant
sigma > 0 the mode starts from the effective seed a_eq sqrt(r / sigma), far below a_eq, and grows
at sigma. The predicted times are those at which the mean-square amplitude reaches
``ONSET_AMPLITUDE`` (t_amp05, the sections' t(amp_1 = 0.05)) and ``OVERTURN_AMPLITUDE`` (the
overturn: the y_com of the lightest and the heaviest species cross). The overturn's level A_c = 1
is the linear amplitude extrapolated to the crossing: in the demo's noisy ensemble the crossing
comes 145 +- 10 after amp_1 = 0.05 at sigma_1 ~ 0.022, i.e. 3.2 e-folds later (0.05 e^3.2 = 1.2;
docs/instability-2d.md section 9); it is an order-one amplitude, not fitted to any crossing time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: the amplitude whose arrival is the sections' onset, t(amp_1 = 0.05)
ONSET_AMPLITUDE = 0.05
#: the linear amplitude at the overturn (the y_com crossing): order one (module docstring)
OVERTURN_AMPLITUDE = 1.0


def noise_variance(y: np.ndarray, f: np.ndarray, phi: np.ndarray, h: float, width: float,
                   length_x: float) -> float:
    """a_eq^2 = 4 int f (1 - f) dy / (n L_x h^2 W), n = 6 <phi> / pi (d = 1): the binomial
    variance of the mode amplitude of the depth-averaged f in a W-periodic box of length L_x."""
    g = float(np.trapezoid(np.clip(f * (1.0 - f), 0.0, None), y))
    n = 6.0 / math.pi * float(np.trapezoid(phi, y)) / h
    return 4.0 * g / (n * length_x * h * h * width)


def relaxation_rate(y: np.ndarray, f: np.ndarray, v_x: np.ndarray, b: float,
                    wavelength: float) -> float:
    """r = k^2 int b |dv_x/dy| f (1 - f) dy / int f (1 - f) dy, k = 2 pi / lambda: the
    diffusive decay rate of the composition mode where the mixture is mixed (0 if it is not)."""
    w = np.clip(f * (1.0 - f), 0.0, None)
    g = float(np.trapezoid(w, y))
    if g <= 0.0:
        return 0.0
    gdot = np.abs(np.gradient(v_x, y))
    k = 2.0 * math.pi / wavelength
    return k * k * b * float(np.trapezoid(gdot * w, y)) / g


@dataclass
class Prediction:
    """What :func:`predict` gives: the times the mode reaches the onset and the overturn
    amplitudes (nan: not before the horizon), the e-folds G = int sigma dt it would get over
    the whole period to the horizon (sigma t_mix: what the column's unstable period offers),
    the effective seed a_seed = A e^{-G} at the overturn (or the horizon; nan if the mode
    never grew), and the verdict."""

    t_amp05: float
    t_overturn: float
    efolds: float
    a_seed: float
    needs_2d: bool


def mean_square_amplitude(t: np.ndarray, sigma: np.ndarray,
                          q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A^2, G) on the nodes t: A^2(t) = e^{2G(t)} int_{t_0}^t q(s) e^{-2G(s)} ds of
    dA^2/dt = 2 sigma A^2 + q, A^2(t_0) = 0, with G = int sigma dt and both integrals by the
    trapezoid rule (on a grid fine enough that sigma dt << 1: the caller's). The sum is taken
    in logarithms (np.logaddexp), so that neither a long decay (G << 0) nor a long growth
    overflows."""
    G = np.concatenate([[0.0], np.cumsum(0.5 * (sigma[1:] + sigma[:-1]) * np.diff(t))])
    with np.errstate(divide="ignore"):
        lf = np.log(np.clip(q, 0.0, None)) - 2.0 * G  # ln(q e^{-2G}) at the nodes
        piece = np.log(0.5 * np.diff(t)) + np.logaddexp(lf[1:], lf[:-1])  # each interval
    log_inner = np.concatenate([[-np.inf], np.logaddexp.accumulate(piece)])
    return np.exp(2.0 * G + log_inner), G


def first_time(t: np.ndarray, value: np.ndarray, level: float) -> float:
    """The first t at which ``value`` reaches ``level`` (linear in ln value between nodes),
    nan if it never does."""
    hit = np.flatnonzero(value >= level)
    if hit.size == 0:
        return math.nan
    i = int(hit[0])
    if i == 0:
        return float(t[0])
    lo, hi = math.log(max(value[i - 1], 1e-300)), math.log(value[i])
    s = (math.log(level) - lo) / (hi - lo) if hi > lo else 1.0
    return float(t[i - 1] + s * (t[i] - t[i - 1]))


def predict(t: np.ndarray, sigma: np.ndarray, q: np.ndarray, horizon: float) -> Prediction:
    """The verdict on the nodes ``t`` (sigma and q there, up to the ``horizon``: the end of
    the column's run or of its unstable stratification): the 2D overturn comes first if the
    rms amplitude reaches OVERTURN_AMPLITUDE before the horizon."""
    keep = t <= horizon
    t, sigma, q = t[keep], sigma[keep], q[keep]
    A2, G = mean_square_amplitude(t, sigma, q)
    A = np.sqrt(np.clip(A2, 0.0, None))
    t05 = first_time(t, A, ONSET_AMPLITUDE)
    tov = first_time(t, A, OVERTURN_AMPLITUDE)
    end = int(np.searchsorted(t, tov)) if math.isfinite(tov) else t.size - 1
    end = min(end, t.size - 1)
    # the effective seed of a growing mode (nan: the mode never grew)
    a_seed = float(A[end] * math.exp(-G[end])) if A[end] > 0 and G[end] > 0 else math.nan
    return Prediction(t05, tov, float(G[-1]), a_seed, math.isfinite(tov))


__all__ = ["ONSET_AMPLITUDE", "OVERTURN_AMPLITUDE", "Prediction", "first_time",
           "mean_square_amplitude", "noise_variance", "predict", "relaxation_rate"]
