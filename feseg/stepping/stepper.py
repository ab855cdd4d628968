"""Adaptive variable-step BDF stepping, shared by every model (column, cross-section, box).

A model offers the stepper a small interface (:class:`SteppedModel`): the mixed state ``w`` with
its two previous states ``w_n``, ``w_nm1`` and BDF weight constants ``alpha``, a Newton
``solve()``, the layer height ``h`` with ``set_height(h)`` and the height ``implied_height(w)``
that the state's own packing fraction gives, ``bounds(state)`` of the concentrations and an
``error_norm``. One step from t to t + dt:

1. predict u^p = sum_j l_j(t + dt) u_{n-j} (degree q through the last q+1 accepted states) and
   h^p likewise;
2. solve the BDF-q system at the grid height h, starting from u^p with h = h^p, then update
   the layer height to the fixed point of h = H(u_{n+1}(h)) = h_min phi_max / <phi(u_{n+1})>,
   each iterate re-solving from the last one (on the last factorisation, see
   :meth:`feseg.models.base.ModelBase.solve`), until |H - h| <= ``numerics.h_rtol`` h, so the
   stored (u_{n+1}, h_{n+1}) are consistent (h is then second-order in time like u);
3. accept or reject:
   * SNES did not converge, or the height iteration did not  -> reject, dt /= 4;
   * some f_i outside [-tol, 1 + tol]  -> reject, dt /= 4;
   * adaptive and the Milne estimate max(|e_u|, |e_f|, |e_h|) (scaled) exceeds 1  -> reject,
     dt from the controller.

After an accepted step the next dt comes from an error filter,
dt_new = dt min(2, max(0.2, 0.9 (e_n^0.7 e_{n-1}^0.3)^(-1/(q+1)))), capped at
``numerics.dt_max`` (and, for BDF2, at twice the last step, its zero-stability limit).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from feseg.stepping.timestepping import bdf_weights, milne_factor, next_step

#: iterations of the layer-height fixed point before a step is rejected
H_ITER_MAX = 8


class SteppedModel(Protocol):
    """What :class:`Stepper` needs from a model."""

    w: Any
    w_n: Any
    w_nm1: Any
    alpha: list
    h: float

    def set_height(self, h: float) -> None: ...
    def implied_height(self, state: np.ndarray) -> float: ...
    def solve(self, reuse_jacobian: bool = False) -> tuple[int, int, int]: ...
    def bounds(self, state: np.ndarray) -> tuple[float, float] | None: ...
    def error_norm(self, e: np.ndarray, new: np.ndarray) -> float: ...
    def is_finite(self, state: np.ndarray) -> bool: ...
    def begin_attempt(self, hist: History) -> None: ...


@dataclass
class State:
    """One accepted state: time, dof array and layer height."""

    t: float
    x: np.ndarray
    h: float


@dataclass
class History:
    """Accepted states, newest first, as many as the highest order needs (q_max + 1)."""

    q_max: int
    states: list[State] = field(default_factory=list)

    def push(self, s: State) -> None:
        """Insert the newest accepted state and drop what no order needs."""
        self.states.insert(0, s)
        del self.states[self.q_max + 1:]

    @property
    def newest(self) -> State:
        """The last accepted state."""
        return self.states[0]

    def times(self, n: int | None = None) -> list[float]:
        """The first ``n`` times (newest first)."""
        return [s.t for s in self.states[:n]]

    def polynomial(self, t: float, n: int | None = None) -> State:
        """u(t) = sum_j l_j(t) u_j through the newest ``n`` states (also h).

        The arithmetic of ``sum(l_j * u_j)`` with the weights of
        :func:`feseg.stepping.timestepping.lagrange_weights`, operation for operation (the same
        bits), in place and with the weights in Python floats (a third of the time)."""
        sts = self.states[:n]
        if len(sts) == 1 or abs(t - sts[0].t) < 1e-12:
            return State(t, sts[0].x, sts[0].h)
        w = _lagrange_weights([s.t for s in sts], t)
        x = np.multiply(sts[0].x, w[0])
        x += 0.0  # sum() starts from 0: 0 + l_0 u_0 turns a -0.0 into +0.0
        h = 0.0 + w[0] * sts[0].h
        tmp = np.empty_like(x)
        for wj, s in zip(w[1:], sts[1:], strict=True):
            x += np.multiply(s.x, wj, out=tmp)
            h += wj * s.h
        return State(t, x, float(h))


def _lagrange_weights(nodes: list[float], t: float) -> list[float]:
    """:func:`feseg.stepping.timestepping.lagrange_weights` in Python floats: l_j(t) = prod_k (t -
    x_k) / (x_j - x_k), the same operations in the same order (the same bits)."""
    x = [float(v) for v in nodes]
    w = []
    for j, xj in enumerate(x):
        wj = 1.0
        for k, xk in enumerate(x):
            if k != j:
                wj *= (t - xk) / (xj - xk)
        w.append(wj)
    return w


@dataclass
class Attempt:
    """The outcome of one attempted step."""

    state: State | None
    why: str | None  # None: accepted
    err: float
    estimated: bool
    its: int
    lits: int
    h_iterations: int
    violation: float = 0.0  # how far f left [0, 1] (0 inside)


class Stepper:
    """Adaptive BDF1/BDF2 with Milne error estimates and the layer-height fixed point."""

    def __init__(self, model: SteppedModel, nu: dict, reason_name: Any):
        self.model, self.nu, self.reason_name = model, nu, reason_name
        self.q_max = 2 if nu["integrator"] == "bdf2" else 1
        self.adaptive = nu["adaptive"]
        self.err_prev = 1.0

    def resume(self, err_prev: float) -> None:
        """Go on with the controller's memory of a checkpointed run: the last accepted step's
        error estimate (the PI controller's previous error)."""
        self.err_prev = float(err_prev)

    def order(self, hist: History) -> int:
        """The BDF order q the stored history supports (1 on the first step)."""
        return max(1, min(self.q_max, len(hist.states) - 1))

    def attempt(self, hist: History, dt: float) -> Attempt:
        """Predict, solve and judge one step of size ``dt`` from ``hist.newest``."""
        m, nu = self.model, self.nu
        q = self.order(hist)
        t_new = hist.newest.t + dt
        pred = hist.polynomial(t_new, q + 1)
        alpha = bdf_weights(t_new, hist.times(q))
        for c, a in zip(m.alpha, [*alpha, 0.0, 0.0][:3], strict=True):
            c.value = a
        m.w_n.x.array[:] = hist.states[0].x
        if q > 1:
            m.w_nm1.x.array[:] = hist.states[1].x
        m.w.x.array[:] = pred.x
        m.begin_attempt(hist)  # coefficients lagged on the accepted history (if any)
        h = pred.h if nu["layer_height"] == "dilatant" else hist.newest.h
        reason, its, lits, k, h = self._solve_with_height(h)
        new = m.w.x.array.copy()
        why, violation = self._judge(reason, its, k, new)
        err, estimated = 0.0, False
        if why is None and self.adaptive and len(hist.states) >= q + 1:
            estimated = True
            fac = milne_factor(t_new, hist.times(q + 1))
            err = max(m.error_norm(fac * (new - pred.x), new),
                      abs(fac * (h - pred.h)) / (nu["v_rtol"] * h))
            if err > 1.0:
                why = f"error estimate {err:.3g} > 1"
        if why is not None:
            m.set_height(hist.newest.h)
        return Attempt(State(t_new, new, h) if why is None else None, why, err, estimated,
                       its, lits, k, violation)

    def _solve_with_height(self, h: float) -> tuple[int, int, int, int, float]:
        """Newton solves at grid heights h_k -> H(u(h_k)) until |H - h| <= h_rtol h.

        Returns (reason, Newton its, linear its, height iterations, h). With a fixed layer
        height one solve is made. A failed solve ends the iteration with its reason.
        """
        m, nu = self.model, self.nu
        its = lits = 0
        for k in range(1, H_ITER_MAX + 1):
            m.set_height(h)
            reason, i, li = m.solve(reuse_jacobian=k > 1)
            its, lits = its + i, lits + li
            if reason <= 0 or nu["layer_height"] != "dilatant":
                return reason, its, lits, k, h
            h_impl = m.implied_height(m.w.x.array)
            if not np.isfinite(h_impl):
                return reason, its, lits, k, h
            if abs(h_impl - h) <= nu["h_rtol"] * h:
                return reason, its, lits, k, h
            h = h_impl
        return reason, its, lits, -1, h

    def _judge(self, reason: int, its: int, h_iterations: int,
               new: np.ndarray) -> tuple[str | None, float]:
        """(why the solved state cannot be accepted or None, how far f leaves [0, 1])."""
        m, tol = self.model, self.nu["bounds_tolerance"]
        if reason <= 0 or not m.is_finite(new):
            return f"SNES {self.reason_name(reason)} after {its} its", 0.0
        if h_iterations < 0:
            return f"layer height not converged in {H_ITER_MAX} iterations", 0.0
        b = m.bounds(new)
        if b is not None:
            lo, hi = b
            violation = max(-lo, hi - 1.0, 0.0)
            if violation > tol:
                return (f"f outside [0, 1] by more than numerics.bounds_tolerance = {tol:g} "
                        f"(min {lo:.6g}, max {hi:.6g})"), violation
            return None, violation
        return None, 0.0

    def dt_after_rejection(self, a: Attempt, dt: float, q: int) -> float:
        """dt from the controller after an error rejection, else dt / 4."""
        if a.why is not None and a.why.startswith("error"):
            return next_step(dt, a.err, q)
        return dt / 4.0

    def dt_after_acceptance(self, a: Attempt, dt: float, q: int) -> float:
        """Error filter dt (e_n^0.7 e_{n-1}^0.3), capped at dt_max and (BDF2) 2 dt."""
        nu = self.nu
        if a.estimated:
            e = max(a.err, 1e-10) ** 0.7 * max(self.err_prev, 1e-10) ** 0.3
            new = next_step(dt, e, q)
            if self.q_max == 2:
                new = min(new, 2.0 * dt)
            self.err_prev = a.err
        else:
            new = dt
            if not self.adaptive and dt < nu["dt"]:
                new = min(2.0 * dt, nu["dt"])  # a fixed-dt run returns to its dt after a retry
        return min(new, nu["dt_max"])
