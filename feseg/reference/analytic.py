"""Closed-form and semi-analytic reference solutions for the feseg models (numpy/scipy only).

Units (as in ``docs/numerics-1d.md`` and the paper, Kumawat, Sahu & Tripathi,
arXiv:2407.13412): lengths in the particle diameter d, times in sqrt(d/g), so
g = d = 1; the light material density is rho_L = 6/pi, so that a particle of density ratio R_i has
mass m_i = R_i and material density rho_i = (6/pi) R_i; stresses are in m_L g / d^2. Angles are in
radians.

Contents:

* rheology: the JFP friction law, the normal-stress anisotropy a(I), the uniform inertial number
  of steady chute flow, the Bagnold velocity profile and the plug acceleration at start-up;
* the exact zero-flux steady state of the N-species density-segregation equation of the seed
  model (``steady_segregation``, ``steady_segregation_binary``) and species centres of mass;
* the Gray & Chugunov (2006) constant-coefficient segregation-diffusion equation: steady state and
  the exact Cole-Hopf transient.

This module must not import dolfinx or anything from feseg: it is the independent reference the
finite-element code is tested against.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

# scipy (optimize ~0.3 s, special ~0.06 s of import) is imported inside the few functions that
# use it: a model run imports this module (feseg.models.initial) but rarely calls them.

__all__ = [
    "RHO_LIGHT",
    "anisotropy",
    "bagnold_velocity",
    "centre_of_mass",
    "gray_chugunov_steady",
    "gray_chugunov_transient",
    "jfp_friction",
    "plug_acceleration",
    "segregation_exponent",
    "steady_inertial_number",
    "steady_segregation",
    "steady_segregation_binary",
]

RHO_LIGHT = 6.0 / math.pi
"""Material density of the light species, rho_L = 6/pi (unit particle mass m_L = rho_L pi/6)."""

_ANISOTROPY_KINDS = ("variable", "constant", "off")


def _logsumexp(x: ArrayLike, axis: int | None = None) -> NDArray[np.float64]:
    """log(sum(exp(x))) along ``axis`` without overflow (lean version of scipy's, no -inf rows)."""
    x = np.asarray(x, dtype=float)
    m = np.max(x, axis=axis, keepdims=True)
    out = np.log(np.sum(np.exp(x - m), axis=axis, keepdims=True)) + m
    return np.squeeze(out, axis=axis) if axis is not None else out.reshape(())


# Gauss-Legendre rule used on every panel of the steady-segregation quadrature.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(20)


# --------------------------------------------------------------------------------------------
# Rheology
# --------------------------------------------------------------------------------------------


def jfp_friction(I: ArrayLike, mu_s: float, mu_m: float, I0: float) -> NDArray[np.float64]:
    """JFP friction law mu(I) = mu_s + (mu_m - mu_s) / (1 + I0 / I).

    Evaluated as mu_s + (mu_m - mu_s) I / (I + I0), so I = 0 gives mu_s without a division by 0.

    Args:
        I: inertial number(s), I >= 0.
        mu_s: static friction coefficient mu(0).
        mu_m: limiting friction coefficient mu(infinity).
        I0: the inertial number at which mu is half-way between mu_s and mu_m.

    Returns:
        mu(I), with the shape of ``I``.
    """
    x = np.asarray(I, dtype=float)
    return mu_s + (mu_m - mu_s) * x / (x + I0)


def anisotropy(
    I: ArrayLike,
    kind: str = "variable",
    a_const: float = 0.35 / 3.0,
) -> NDArray[np.float64]:
    """Normal-stress anisotropy a(I), which scales the pressure as P = (1 - a tan(theta)) sigma_yy.

    * ``"variable"``: a(I) = (0.35 - 0.27 I) / 3 (the seed model's fit; negative for I > 35/27);
    * ``"constant"``: a(I) = a_const;
    * ``"off"``: a(I) = 0.

    Args:
        I: inertial number(s).
        kind: ``"variable"``, ``"constant"`` or ``"off"``.
        a_const: the value used for ``kind="constant"``.

    Returns:
        a(I), with the shape of ``I``.

    Raises:
        ValueError: for an unknown ``kind``.
    """
    x = np.asarray(I, dtype=float)
    if kind == "variable":
        return (0.35 - 0.27 * x) / 3.0
    if kind == "constant":
        return np.full_like(x, float(a_const))
    if kind == "off":
        return np.zeros_like(x)
    raise ValueError(f"anisotropy kind must be one of {_ANISOTROPY_KINDS}, got {kind!r}")


def steady_inertial_number(
    theta: float,
    mu_s: float,
    mu_m: float,
    I0: float,
    anisotropy_kind: str = "variable",
    a_const: float = 0.35 / 3.0,
) -> float:
    """Uniform inertial number of steady chute flow: mu(I) = tan(theta) / (1 - a(I) tan(theta)).

    In steady uniform flow tau/sigma_yy = tan(theta) at every depth, and P = (1 - a tan) sigma_yy,
    so mu(I) = tau/P = tan(theta)/(1 - a(I) tan(theta)). For constant a (or a = 0) the root is
    I = I0 (r - mu_s)/(mu_m - r) with r = tan/(1 - a tan); for a(I) it is found by brentq (the
    left side increases and the right side decreases with I, so the root is unique).

    Args:
        theta: inclination (rad).
        mu_s, mu_m, I0: JFP parameters (see :func:`jfp_friction`).
        anisotropy_kind: ``"variable"``, ``"constant"`` or ``"off"`` (see :func:`anisotropy`).
        a_const: a for ``anisotropy_kind="constant"``.

    Returns:
        I_theta.

    Raises:
        ValueError: if no steady flow exists, i.e. tan/(1 - a tan) is not in (mu_s, mu_m).
    """
    t = math.tan(theta)
    if anisotropy_kind not in _ANISOTROPY_KINDS:
        raise ValueError(
            f"anisotropy kind must be one of {_ANISOTROPY_KINDS}, got {anisotropy_kind!r}"
        )

    def ratio(x: float) -> float:
        den = 1.0 - float(anisotropy(x, anisotropy_kind, a_const)) * t
        if den <= 0.0:
            raise ValueError(f"1 - a tan(theta) = {den:.4g} <= 0: the pressure is not positive")
        return t / den

    r0 = ratio(0.0)
    if anisotropy_kind != "variable":
        if not mu_s < r0 < mu_m:
            raise ValueError(
                f"no steady flow at theta = {math.degrees(theta):.4g} deg: "
                f"tan(theta)/(1 - a tan(theta)) = {r0:.6g} must lie in (mu_s, mu_m) = "
                f"({mu_s:.6g}, {mu_m:.6g})"
            )
        return I0 * (r0 - mu_s) / (mu_m - r0)

    def g(x: float) -> float:
        return float(jfp_friction(x, mu_s, mu_m, I0)) - ratio(x)

    if g(0.0) >= 0.0:
        raise ValueError(
            f"no steady flow at theta = {math.degrees(theta):.4g} deg: "
            f"tan(theta)/(1 - a(I) tan(theta)) = {r0:.6g} at I = 0 must lie in (mu_s, mu_m) = "
            f"({mu_s:.6g}, {mu_m:.6g}) (the layer does not flow)"
        )
    # a(I) -> -infinity as I grows, so tan/(1 - a tan) -> 0 < mu_m: a bracket always exists, but
    # for I > 35/27 it relies on a < 0, an extrapolation of the fit.
    hi = 1.0
    while g(hi) <= 0.0:
        hi *= 2.0
        if hi > 1e8:  # pragma: no cover - unreachable for finite parameters
            raise ValueError("steady_inertial_number: no bracket found")
    import scipy.optimize

    return float(scipy.optimize.brentq(g, 0.0, hi, xtol=1e-15, rtol=4.0 * np.finfo(float).eps))


def bagnold_velocity(
    y: ArrayLike,
    h: float,
    theta: float,
    rho: float,
    phi: float,
    I_theta: float,
    a: float,
    rho_inertial: float | None = None,
) -> NDArray[np.float64]:
    """Steady monodisperse (Bagnold) velocity profile of the seed model, no slip at y = 0.

    With P = g cos(theta) (1 - a tan(theta)) phi rho (h - y) and I = gdot d / sqrt(P / rho_I)
    uniform (= I_theta), gdot = I_theta sqrt(phi (rho/rho_I) g cos(theta) (1 - a tan) (h - y)) and

        u(y) = (2/3) I_theta sqrt(phi (rho/rho_I) g cos(theta) (1 - a tan(theta)))
               [h^(3/2) - (h - y)^(3/2)].

    feseg builds I on the material density (rho_I = rho, the default; docs/numerics-1d.md): rho
    cancels and u_s = 10.22 at 25 deg, 24.36 at 29 deg for h = 24 with the paper's parameters.
    Building I on the bulk density (rho_I = phi rho) drops the factor phi.

    Args:
        y: heights above the base, 0 <= y <= h.
        h: layer thickness.
        theta: inclination (rad).
        rho: particle material density (the value cancels unless ``rho_inertial`` is given).
        phi: uniform packing fraction.
        I_theta: the uniform inertial number (:func:`steady_inertial_number`).
        a: anisotropy a(I_theta).
        rho_inertial: density in the definition of I; default ``rho``.

    Returns:
        u(y), with the shape of ``y``.
    """
    y = np.asarray(y, dtype=float)
    rho_i = rho if rho_inertial is None else rho_inertial
    k = phi * (rho / rho_i) * math.cos(theta) * (1.0 - a * math.tan(theta))
    depth = np.clip(h - y, 0.0, None)
    return (2.0 / 3.0) * I_theta * math.sqrt(k) * (h**1.5 - depth**1.5)


def plug_acceleration(theta: float, mu_s: float, a0: float) -> float:
    """Uniform (plug) acceleration at t = 0+ of a layer released from rest.

    Away from the base gdot = 0, so mu = mu_s and P = g cos(theta)(1 - a(0) tan(theta)) M:

        du/dt = g (sin(theta) - mu_s cos(theta) (1 - a0 tan(theta))).

    Args:
        theta: inclination (rad).
        mu_s: static friction coefficient.
        a0: anisotropy at I = 0 (0.35/3 for the seed model, 0 for plain JFP).

    Returns:
        The acceleration in units of g.
    """
    return math.sin(theta) - mu_s * math.cos(theta) * (1.0 - a0 * math.tan(theta))


# --------------------------------------------------------------------------------------------
# Exact steady density segregation of the seed model
# --------------------------------------------------------------------------------------------


def segregation_exponent(R: float, c: float, b: float, phi: float, theta: float) -> float:
    """Exponent of the binary steady state, kappa = (R - 1) / (6 c b phi tan(theta)).

    The steady heavy fraction satisfies ln f - R ln(1 - f) = kappa ln M + C0, so f ~ M^kappa
    near the free surface.
    """
    return (R - 1.0) / (6.0 * c * b * phi * math.tan(theta))


@dataclass(frozen=True)
class _Panels:
    """Composite Gauss-Legendre quadrature of Z(xi)^lam on [xi_min, 0] plus a closed-form tail."""

    edges: NDArray[np.float64]  # panel edges, xi_min = edges[0] < ... < edges[-1] = 0
    cum: NDArray[np.float64]  # F(edges) = int_{-inf}^{edge} Z^lam dxi
    rate: float  # below xi_min, F(xi) = cum[0] exp(rate (xi - xi_min))
    f_min: NDArray[np.float64]  # f_i(xi_min)
    nodes: NDArray[np.float64]  # (P, n) quadrature nodes
    weights: NDArray[np.float64]  # (P, n) quadrature weights


class _SteadySegregation:
    """Zero-flux steady state of the N-species density-segregation equation (constant phi).

    The zero-flux condition f_i v_i = D df_i/dy, with D = b gdot d^2,
    v_i = -(g cos(theta) / (c pi eta d)) sum_j (m_i - m_j) f_j, eta gdot = tau = g sin(theta) M
    and m_i - m_j = (pi/6)(rho_i - rho_j), gives

        df_i/dy = -sum_j (rho_i - rho_j) f_i f_j / (6 c b tan(theta) M),   dM/dy = -phi rho_mix.

    Because sum_j f_j = 1, d ln(f_i/f_k)/dy = -(rho_i - rho_k)/(6 c b tan M) is the same for all
    pairs, so with dxi/dy = -1/(6 c b tan(theta) M) the solution is a Boltzmann distribution

        f_i = alpha_i exp(rho_i xi) / Z(xi),   Z = sum_j alpha_j exp(rho_j xi),   M = M0 Z^lam,

    with lam = 6 c b tan(theta) phi (from dM/dxi = lam rho_mix M = lam M dlnZ/dxi). xi = 0 at the
    base (alpha_i = f_i(0), Z(0) = 1, M(0) = M0 = phi h sum_i rho_i fbar_i) and xi -> -inf at
    the surface. The height follows from dy = -6 c b tan(theta) M dxi:

        h - y = (h / I_0) F(xi),   F(xi) = int_{-inf}^{xi} Z^lam dxi',   I_0 = F(0),

    with I_0 = 1/(lam rho_bar), rho_bar = sum_i rho_i fbar_i. The species inventories are
    h I_i / I_0 with I_i = int_{-inf}^0 f_i Z^lam dxi, and the N - 1 free alpha's solve
    ln(I_i / I_0) = ln fbar_i (scipy root finder). The integrals use quadrature: Z^lam is analytic
    in a strip of half-width ~ pi / max(rho_i - rho_j), so composite 20-point Gauss-Legendre panels
    of width 1 / (spread of the densities still present) are accurate to round-off. Below xi_min
    either the heavier species' weight is < 1e-17 (then Z = alpha_L e^(rho_L xi) and the tail is
    exact) or F < 1e-18 I_0 (a layer thinner than the round-off of y); there
    F(xi) = F(xi_min) exp(lam rho_mix(xi_min) (xi - xi_min)).
    """

    def __init__(
        self,
        h: float,
        composition: NDArray[np.float64],
        rho: NDArray[np.float64],
        lam: float,
        phi: float,
    ) -> None:
        self.h = float(h)
        self.fbar = composition
        self.rho = rho
        self.lam = float(lam)
        self.phi = float(phi)
        self.rho_min = float(rho.min())
        rho_bar = float(rho @ composition)
        # species within 1e-9 of the lightest density share its surface tail
        self.light = rho - self.rho_min <= 1e-9 * self.rho_min
        # F(xi) <= exp(lam rho_min xi)/(lam rho_min) and I_0 = 1/(lam rho_bar): F/I_0 < 1e-18 here
        self.xi_floor = (math.log(1e-18) - math.log(rho_bar / self.rho_min)) / (
            self.lam * self.rho_min
        )
        self.mass0 = self.phi * self.h * rho_bar  # M(0)
        self.log_alpha = self._solve_alpha()
        self.panels = self._panels(self.log_alpha)
        self.F_total = float(self.panels.cum[-1])

    # --- quadrature ---------------------------------------------------------------------

    def _log_z(self, xi: NDArray[np.float64], log_alpha: NDArray[np.float64]) -> NDArray:
        return _logsumexp(log_alpha + self.rho * xi[..., None], axis=-1)

    def _panels(self, log_alpha: NDArray[np.float64]) -> _Panels:
        lam = self.lam
        heavy = ~self.light
        xi_min = 0.0
        cuts = np.zeros(0)
        if heavy.any():
            # below cut_j the weight of heavy species j relative to the light ones is < 1e-17/N
            log_amin = float(_logsumexp(log_alpha[self.light]))
            gaps = self.rho[heavy] - self.rho_min
            cuts = (math.log(1e-17 / self.rho.size) + log_amin - log_alpha[heavy]) / gaps
            xi_min = min(0.0, max(float(np.min(cuts)), self.xi_floor))
        logz0 = float(self._log_z(np.array(xi_min), log_alpha))
        f_min = np.exp(log_alpha + self.rho * xi_min - logz0)
        rate = lam * float(self.rho @ f_min)
        tail = math.exp(lam * logz0) / rate
        if xi_min >= 0.0:
            empty = np.zeros((0, _GL_X.size))
            return _Panels(np.array([xi_min]), np.array([tail]), rate, f_min, empty, empty)
        # segments between the cuts; the panel width follows the density spread still present
        bounds = np.unique(np.concatenate([[xi_min, 0.0], cuts[(cuts > xi_min) & (cuts < 0.0)]]))
        pieces = []
        for lo, hi in itertools.pairwise(bounds):
            active = cuts <= lo
            gap = float(np.max(gaps[active])) if active.any() else 0.0
            width = min(1.0 / gap if gap > 0.0 else np.inf, 4.0 / (lam * (self.rho_min + gap)))
            pieces.append(np.linspace(lo, hi, math.ceil((hi - lo) / width) + 1)[:-1])
        edges = np.concatenate([*pieces, [0.0]])
        half = 0.5 * np.diff(edges)[:, None]
        nodes = 0.5 * (edges[:-1] + edges[1:])[:, None] + half * _GL_X
        weights = half * _GL_W
        g = np.exp(lam * self._log_z(nodes, log_alpha))
        cum = tail + np.concatenate([[0.0], np.cumsum(np.sum(weights * g, axis=1))])
        return _Panels(edges, cum, rate, f_min, nodes, weights)

    def _species_integrals(self, log_alpha: NDArray[np.float64]) -> NDArray[np.float64]:
        """I_i = int_{-inf}^0 f_i Z^lam dxi for every species."""
        pan = self._panels(log_alpha)
        out = np.zeros(self.rho.size)
        if pan.nodes.size:
            logz = self._log_z(pan.nodes, log_alpha)
            logf = log_alpha + self.rho * pan.nodes[..., None] - logz[..., None]
            g = np.exp(self.lam * logz)
            out += np.einsum("pn,pn,pni->i", pan.weights, g, np.exp(logf))
        # tail: f_i ~ exp((rho_i - rho_mix) xi) below xi_min (exact when only light species remain)
        rho_mix0 = pan.rate / self.lam
        out += pan.f_min * pan.cum[0] * pan.rate / (pan.rate + self.rho - rho_mix0)
        return out

    def _solve_alpha(self) -> NDArray[np.float64]:
        n = self.rho.size
        log_fbar = np.log(self.fbar)
        if n == 1 or np.all(self.light):
            return log_fbar - _logsumexp(log_fbar)

        def unpack(beta: NDArray[np.float64]) -> NDArray[np.float64]:
            la = np.concatenate([[0.0], beta])
            return la - _logsumexp(la)

        def residual(beta: NDArray[np.float64]) -> NDArray[np.float64]:
            ints = self._species_integrals(unpack(beta))
            return np.log(ints[1:]) - math.log(float(ints.sum())) - log_fbar[1:]

        import scipy.optimize

        beta0 = log_fbar[1:] - log_fbar[0]
        sol = scipy.optimize.root(residual, beta0, method="hybr", options={"xtol": 1e-14})
        res = residual(sol.x)
        if not np.all(np.isfinite(res)) or np.max(np.abs(res)) > 1e-11:
            # strongly segregated N > 2 states: continuation from a weak density contrast
            rho, beta = self.rho.copy(), beta0
            try:
                for s in np.linspace(0.05, 1.0, 20):
                    self.rho = rho.min() + s * (rho - rho.min())
                    sol = scipy.optimize.root(residual, beta, method="hybr",
                                              options={"xtol": 1e-14})
                    beta = sol.x
            finally:
                self.rho = rho
            res = residual(sol.x)
        if not np.all(np.isfinite(res)) or np.max(np.abs(res)) > 1e-11:
            raise RuntimeError(
                f"steady_segregation: amplitude solve failed (residual {np.max(np.abs(res)):.3g},"
                f" {sol.message})"
            )
        return unpack(sol.x)

    # --- evaluation ---------------------------------------------------------------------

    def _xi_of_target(self, target: NDArray[np.float64]) -> NDArray[np.float64]:
        """Solve F(xi) = target (0 <= target <= I_0) for xi (vectorised safeguarded Newton)."""
        pan, lam = self.panels, self.lam
        la = self.log_alpha
        xi = np.full(target.shape, -np.inf)
        in_tail = target <= pan.cum[0]
        pos = in_tail & (target > 0.0)
        xi[pos] = pan.edges[0] + np.log(target[pos] / pan.cum[0]) / pan.rate
        rest = ~in_tail
        if not rest.any():
            return xi
        T = target[rest]
        k = np.clip(np.searchsorted(pan.cum, T) - 1, 0, pan.edges.size - 2)
        a = pan.edges[k]
        lo, hi = a.copy(), pan.edges[k + 1].copy()
        Fa, Fb = pan.cum[k], pan.cum[k + 1]
        x = a + (hi - a) * np.clip((np.log(T) - np.log(Fa)) / (np.log(Fb) - np.log(Fa)), 0, 1)
        for _ in range(60):
            half = 0.5 * (x - a)
            nodes = (a + half)[:, None] + half[:, None] * _GL_X
            G = Fa + half * np.sum(_GL_W * np.exp(lam * self._log_z(nodes, la)), axis=1)
            dG = np.exp(lam * self._log_z(x, la))
            above = G > T
            hi = np.where(above, x, hi)
            lo = np.where(above, lo, x)
            step = (G - T) / dG
            x_new = x - step
            bad = (x_new < lo) | (x_new > hi) | ~np.isfinite(x_new)
            x_new = np.where(bad, 0.5 * (lo + hi), x_new)
            done = np.max(np.abs(x_new - x)) < 1e-13 * (1.0 + np.max(np.abs(x)))
            x = x_new
            if done:
                break
        xi[rest] = x
        return xi

    def evaluate(self, y: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        """f (N, ny) and M (ny) at heights y."""
        target = np.clip(self.F_total * (self.h - y) / self.h, 0.0, self.F_total)
        target[y <= 0.0] = self.F_total
        xi = self._xi_of_target(target)
        la = self.log_alpha
        f = np.empty((self.rho.size, y.size))
        mass = np.zeros(y.size)
        fin = np.isfinite(xi)
        if fin.any():
            logz = self._log_z(xi[fin], la)
            f[:, fin] = np.exp(la + self.rho * xi[fin, None] - logz[:, None]).T
            mass[fin] = self.mass0 * np.exp(self.lam * logz)
        if (~fin).any():  # free surface: only the lightest species
            share = np.where(self.light, np.exp(la - _logsumexp(la[self.light])), 0.0)
            f[:, ~fin] = share[:, None]
        return f, mass


def steady_segregation(
    y: ArrayLike,
    h: float,
    composition: ArrayLike,
    density_ratios: ArrayLike,
    c: float,
    b: float,
    phi: float,
    theta: float,
    return_mass: bool = False,
) -> NDArray[np.float64] | tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact zero-flux steady concentration profiles of N species (uniform phi).

    Solves, with M(y) = int_y^h phi sum_j rho_j f_j dy' (rho_j = (6/pi) R_j) and mean f_i = fbar_i,

        df_i/dy = -sum_j (rho_i - rho_j) f_i f_j / (6 c b tan(theta) M).

    This is the zero-flux condition of the seed model's species equation with eta gdot =
    g sin(theta) M; g, d, mu(I) and a drop out. The solution is the Boltzmann form
    f_i = alpha_i e^(rho_i xi) / sum_j alpha_j e^(rho_j xi), M = M(0) Z^(6 c b phi tan(theta)),
    with xi(y) and the N - 1 amplitudes from exact quadrature (see ``_SteadySegregation``).

    Args:
        y: heights, 0 <= y <= h.
        h: layer thickness (in d).
        composition: mean volume fractions fbar_i (> 0 or = 0, summing to 1).
        density_ratios: R_i = rho_i / rho_L.
        c: Stokes drag coefficient.
        b: diffusion prefactor (D = b gdot d^2).
        phi: uniform packing fraction.
        theta: inclination (rad).
        return_mass: also return M(y), the bulk mass above y (units m_L / d^2).

    Returns:
        f of shape (N, len(y)) (rows in the order of ``composition``), and M(y) if requested.

    Raises:
        ValueError: for inconsistent inputs.
    """
    y_arr = np.atleast_1d(np.asarray(y, dtype=float))
    comp = np.asarray(composition, dtype=float).ravel()
    ratios = np.asarray(density_ratios, dtype=float).ravel()
    if comp.shape != ratios.shape or comp.size == 0:
        raise ValueError("composition and density_ratios must have the same (non-zero) length")
    if np.any(comp < 0.0) or abs(comp.sum() - 1.0) > 1e-8:
        raise ValueError(f"composition must be non-negative and sum to 1, got {comp}")
    if np.any(ratios <= 0.0):
        raise ValueError("density_ratios must be positive")
    if min(h, c, b, phi) <= 0.0 or not 0.0 < theta < 0.5 * math.pi:
        raise ValueError("h, c, b, phi must be positive and 0 < theta < pi/2")
    if np.any(y_arr < -1e-12 * h) or np.any(y_arr > h * (1 + 1e-12)):
        raise ValueError("y must lie in [0, h]")
    y_arr = np.clip(y_arr, 0.0, h)
    comp = comp / comp.sum()
    present = comp > 0.0
    lam = 6.0 * c * b * math.tan(theta) * phi
    sol = _SteadySegregation(h, comp[present], RHO_LIGHT * ratios[present], lam, phi)
    f_present, mass = sol.evaluate(y_arr)
    f = np.zeros((comp.size, y_arr.size))
    f[present] = f_present
    if return_mass:
        return f, mass
    return f


def steady_segregation_binary(
    y: ArrayLike,
    h: float,
    fbar: float,
    R: float,
    c: float,
    b: float,
    phi: float,
    theta: float,
) -> NDArray[np.float64]:
    """Exact zero-flux steady heavy fraction f(y) of a binary mixture (density ratio R).

    f solves df/dy = -Delta_rho f (1 - f) / (6 c b tan(theta) M) with
    dM/dy = -phi (rho_L + Delta_rho f), M(h) = 0 and mean f = fbar; equivalently

        ln f - R ln(1 - f) = kappa ln M + C0,   kappa = (R - 1) / (6 c b phi tan(theta)),

    with C0 fixed by the inventory. Computed by :func:`steady_segregation` with two species.

    Args:
        y: heights, 0 <= y <= h.
        h: layer thickness.
        fbar: mean volume fraction of the heavy species (density ratio R to the light one).
        R: density ratio rho_H / rho_L.
        c, b, phi, theta: as in :func:`steady_segregation`.

    Returns:
        f(y), with the shape of ``np.atleast_1d(y)``.
    """
    f = steady_segregation(y, h, [1.0 - fbar, fbar], [1.0, R], c, b, phi, theta)
    return f[1]


def centre_of_mass(
    y: ArrayLike, f: ArrayLike, phi: ArrayLike | None = None
) -> float | NDArray[np.float64]:
    """Species centre of mass y_cm = int y phi f dy / int phi f dy (trapezoidal rule on y).

    Args:
        y: increasing grid covering the layer.
        f: concentrations on ``y``, shape (ny,) or (N, ny).
        phi: packing fraction on ``y`` (scalar or (ny,)); uniform if None.

    Returns:
        y_cm (a float for 1D ``f``, else one value per row).
    """
    y = np.asarray(y, dtype=float)
    f = np.asarray(f, dtype=float)
    w = f if phi is None else f * np.asarray(phi, dtype=float)
    out = np.trapezoid(y * w, y, axis=-1) / np.trapezoid(w, y, axis=-1)
    return float(out) if np.ndim(out) == 0 else out


# --------------------------------------------------------------------------------------------
# Gray & Chugunov (2006): constant-coefficient segregation-diffusion
# --------------------------------------------------------------------------------------------


def gray_chugunov_steady(z: ArrayLike, phi0: float, Pe: float) -> NDArray[np.float64]:
    """Steady solution of phi_t - d_z[S phi (1 - phi)] = d_z(D phi_z), zero flux, mean phi0.

        phi(z) = (1 - e^(-phi0 Pe)) / [1 - e^(-phi0 Pe) + e^(-Pe (phi0 - z)) - e^(-Pe (1 - z))],

    evaluated as the logistic 1 / (1 + K e^(Pe (z - phi0))) with
    K = (1 - e^(-Pe (1 - phi0))) / (1 - e^(-Pe phi0)) (for phi0 = 1/2, K = 1).

    Args:
        z: positions in [0, 1] (z up; the small/heavy phase percolates to z = 0).
        phi0: mean concentration, 0 < phi0 < 1.
        Pe: Peclet number S / D (>= 0).

    Returns:
        phi(z), with the shape of ``z``.
    """
    z = np.asarray(z, dtype=float)
    if not 0.0 < phi0 < 1.0:
        raise ValueError("phi0 must lie in (0, 1)")
    if Pe == 0.0:
        return np.full_like(z, phi0)
    from scipy.special import expit

    log_k = math.log(-math.expm1(-Pe * (1.0 - phi0))) - math.log(-math.expm1(-Pe * phi0))
    return expit(-(Pe * (z - phi0) + log_k))


def gray_chugunov_transient(
    z: ArrayLike,
    t: float,
    S: float,
    D: float,
    phi_init: float = 0.5,
    n_terms: int | None = None,
) -> NDArray[np.float64]:
    """Exact transient of phi_t - d_z[S phi (1 - phi)] = D phi_zz from a uniform phi_init.

    Cole-Hopf: u = S (2 phi - 1) solves Burgers' equation; u = -2 D theta_z / theta with
    theta_t = D theta_zz, and the no-flux walls become fixed Dirichlet data for
    Theta = theta e^(-S^2 t / 4D), which solves Theta_t = D Theta_zz - (S^2/4D) Theta, so

        Theta = Theta_s(z) + sum_n b_n sin(n pi z) exp(-(D n^2 pi^2 + S^2/(4 D)) t),
        phi = 1/2 - (D/S) Theta_z / Theta.

    Here k = Pe/2, q = k (2 phi_init - 1), Theta(z, 0) = e^(-q z),
    Theta_s = [sinh(k (1 - z)) + e^(-q) sinh(k z)] / sinh(k), and the sine coefficients are exact
    (no quadrature needed):

        b_n = 2 n pi (1 - (-1)^n e^(-q)) [1/(q^2 + n^2 pi^2) - 1/(k^2 + n^2 pi^2)].

    Args:
        z: positions in [0, 1].
        t: time (>= 0).
        S: segregation velocity scale (> 0).
        D: diffusivity (> 0).
        phi_init: uniform initial concentration in (0, 1).
        n_terms: number of sine modes; default chooses enough for e^(-D n^2 pi^2 t) < 1e-18.

    Returns:
        phi(z, t), with the shape of ``z``.
    """
    z = np.asarray(z, dtype=float)
    if S <= 0.0 or D <= 0.0 or not 0.0 < phi_init < 1.0 or t < 0.0:
        raise ValueError("need S > 0, D > 0, 0 < phi_init < 1 and t >= 0")
    if t == 0.0:
        return np.full_like(z, phi_init)
    Pe = S / D
    k = 0.5 * Pe
    q = k * (2.0 * phi_init - 1.0)
    # Dirichlet data Theta(0) = 1, Theta(1) = e^(-q), both scaled by e^(-max(0, -q)) (phi only
    # depends on Theta_z / Theta) so that nothing overflows
    shift = max(0.0, -q)
    theta0, theta1 = math.exp(-shift), math.exp(-q - shift)
    if n_terms is None:
        n_terms = max(64, math.ceil(math.sqrt(42.0 / (D * math.pi**2 * t))) + 8)
    zf = z.ravel()
    # steady part Theta_s and its derivative, written with bounded sinh/cosh ratios
    # sinh(k (1 - z)) / sinh(k) = e^(-k z) (1 - e^(-2k (1 - z))) / (1 - e^(-2k)), etc.
    den = -math.expm1(-2.0 * k)
    lo, hi = np.exp(-k * zf) / den, np.exp(-k * (1.0 - zf)) / den
    e_lo, e_hi = np.exp(-2.0 * k * (1.0 - zf)), np.exp(-2.0 * k * zf)
    theta_s = theta0 * lo * (1.0 - e_lo) + theta1 * hi * (1.0 - e_hi)
    dtheta_s = k * (-theta0 * lo * (1.0 + e_lo) + theta1 * hi * (1.0 + e_hi))
    big_theta = theta_s.copy()
    dbig_theta = dtheta_s.copy()
    decay0 = S**2 / (4.0 * D)
    block = 4096
    for n0 in range(1, n_terms + 1, block):
        n = np.arange(n0, min(n0 + block, n_terms + 1), dtype=float)
        w = n * math.pi
        sign = np.where(n % 2 == 0, 1.0, -1.0)
        bn = 2.0 * w * (theta0 - sign * theta1) * (1.0 / (q * q + w * w) - 1.0 / (k * k + w * w))
        amp = bn * np.exp(-(D * w * w + decay0) * t)
        arg = np.outer(zf, w)
        big_theta += np.sin(arg) @ amp
        dbig_theta += np.cos(arg) @ (amp * w)
    phi = 0.5 - (D / S) * dbig_theta / big_theta
    return phi.reshape(z.shape)
