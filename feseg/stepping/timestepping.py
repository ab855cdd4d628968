"""Variable-step BDF integrators with predictor-corrector error estimates.

The time derivative at t_{n+1} is the derivative of the Lagrange polynomial through the q+1
states (t_{n+1}, u_{n+1}), (t_n, u_n), ..., (t_{n+1-q}, u_{n+1-q}):

    du/dt(t_{n+1}) ~ sum_j alpha_j u_{n+1-j},   alpha_j = l_j'(t_{n+1})

(q = 1 is backward Euler, q = 2 variable-step BDF2). The predictor is the degree-q polynomial
through the last q+1 accepted states, evaluated at t_{n+1}; it is the Newton initial guess and,
by Milne's device, gives the local error estimate

    e = C_c / (C_c - C_p) (u_corrector - u_predictor),

where C_c and C_p are the leading error constants of corrector and predictor on the actual,
uneven, time nodes (computed here from the (q+1)-th monomial, so no constant-step formula is
assumed).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def lagrange_weights(nodes: Sequence[float], t: float) -> np.ndarray:
    """l_j(t) for the Lagrange basis on ``nodes``."""
    x = np.asarray(nodes, dtype=float)
    w = np.ones(len(x))
    for j in range(len(x)):
        for k in range(len(x)):
            if k != j:
                w[j] *= (t - x[k]) / (x[j] - x[k])
    return w


def lagrange_derivative_weights(nodes: Sequence[float], t: float) -> np.ndarray:
    """l_j'(t) for the Lagrange basis on ``nodes``."""
    x = np.asarray(nodes, dtype=float)
    n = len(x)
    d = np.zeros(n)
    for j in range(n):
        s = 0.0
        for m in range(n):
            if m == j:
                continue
            p = 1.0 / (x[j] - x[m])
            for k in range(n):
                if k not in (j, m):
                    p *= (t - x[k]) / (x[j] - x[k])
            s += p
        d[j] = s
    return d


def bdf_weights(t_new: float, history: Sequence[float]) -> np.ndarray:
    """alpha_j for du/dt(t_new) on (t_new, *history) (order q = len(history))."""
    return lagrange_derivative_weights([t_new, *history], t_new)


def milne_factor(t_new: float, history: Sequence[float]) -> float:
    """C_c / (C_c - C_p) for BDF-q with the degree-q extrapolation predictor.

    ``history`` holds the q+1 accepted times (newest first); the corrector uses the first q.
    """
    q = len(history) - 1
    p = q + 1
    mono = lambda s: (s - t_new) ** p / math.factorial(p)
    alpha = bdf_weights(t_new, history[:q])
    r = sum(a * mono(s) for a, s in zip(alpha[1:], history[:q], strict=True))
    c_corr = -r / alpha[0]
    ell = lagrange_weights(history, t_new)
    c_pred = float(sum(w * mono(s) for w, s in zip(ell, history, strict=True)))
    return float(c_corr / (c_corr - c_pred))


def next_step(dt: float, err: float, order: int, *, safety: float = 0.9, grow: float = 2.0,
              shrink: float = 0.2) -> float:
    """Elementary controller dt_new = dt min(grow, max(shrink, safety err^(-1/(q+1))))."""
    if err <= 0.0:
        return dt * grow
    return dt * min(grow, max(shrink, safety * err ** (-1.0 / (order + 1))))
