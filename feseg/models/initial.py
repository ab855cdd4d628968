"""Initial states: concentration profiles and velocity, as functions of y in [0, h].

* ``mixed``: f_i = composition_i;
* ``heavy-near-base`` / ``light-near-base``: layers ordered by density (decreasing / increasing
  from the base), layer i of thickness composition_i h, joined by sigmoids
  s(y) = 1 / (1 + exp(-(y - y_k) / w)) of width w = ``mixture.interface_width`` (w = 0: steps);
* a CSV path with columns y, f_1..f_N (header row optional), interpolated linearly in y/y_max.

A :class:`Profile` given to a model in memory (the hand-off of :mod:`feseg.handoff`) stands in
for both CSV files: its f and v_x are interpolated as theirs would be, without the files.

Velocity: ``rest`` (v = 0), ``bagnold``, the steady monodisperse profile
v(y) = (2/3) I_theta sqrt(phi g cos(theta) (1 - a tan(theta))) [h^1.5 - (h - y)^1.5], or a CSV
y, v_x (a width-averaged cross-section's, the hand-off of :mod:`feseg.handoff`), interpolated
linearly in y/y_max; its y_max is then the initial layer height.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from feseg.io.output import normalised_fractions
from feseg.params import INITIAL_KINDS as KINDS
from feseg.params import Config, ConfigError
from feseg.physics import rheology
from feseg.reference import analytic


def _sigmoid(z: np.ndarray, w: float) -> np.ndarray:
    if w == 0:
        return (z > 0).astype(float) + 0.5 * (z == 0)
    return 0.5 * (1.0 + np.tanh(z / (2.0 * w)))


def layered(y: np.ndarray, h: float, composition: np.ndarray, order: np.ndarray,
            width: float) -> np.ndarray:
    """Species layers stacked from the base in ``order``, with sigmoid interfaces; (N, n)."""
    N = len(composition)
    f = np.zeros((N, y.size))
    bounds = np.concatenate([[0.0], np.cumsum(composition[order])]) * h
    for k, i in enumerate(order):
        lower = np.ones_like(y) if k == 0 else _sigmoid(y - bounds[k], width)
        upper = np.ones_like(y) if k == N - 1 else 1.0 - _sigmoid(y - bounds[k + 1], width)
        f[i] = lower * upper
    return f / f.sum(axis=0)


@dataclass(frozen=True)
class Profile:
    """An initial state as a table in y: f (N, n) and v_x at the levels y (increasing, the last
    the layer height), as the two CSV files of ``mixture.initial`` and
    ``mixture.initial_velocity`` hold it."""

    y: np.ndarray
    f: np.ndarray
    v_x: np.ndarray

    @classmethod
    def from_average(cls, prof: dict[str, np.ndarray], names: list[str]) -> Profile:
        """From a width average {y, v_x, f_<name>} (:meth:`nodal_width_average`): the
        round-off excursions outside [0, 1] clipped and each level rescaled to sum 1, as
        :func:`feseg.io.output.write_profile_csv` writes it (:func:`normalised_fractions`)."""
        return cls(np.asarray(prof["y"], float), normalised_fractions(prof, names),
                   np.asarray(prof["v_x"], float))


def read_profile(path: str | Path, n_species: int) -> tuple[np.ndarray, np.ndarray]:
    """Read a CSV y, f_1..f_N; returns (y, f (N, n)). Raises ConfigError if unreadable."""
    try:
        raw = np.genfromtxt(path, delimiter=",", dtype=float)
    except (OSError, ValueError) as e:
        raise ConfigError("mixture.initial", f"cannot read profile {path}: {e}") from e
    raw = np.atleast_2d(raw)
    raw = raw[~np.isnan(raw).any(axis=1)]
    if raw.ndim != 2 or raw.shape[1] != n_species + 1 or raw.shape[0] < 2:
        raise ConfigError(
            "mixture.initial",
            f"profile {path} must have {n_species + 1} numeric columns y,f_1..f_{n_species} "
            f"and at least 2 rows",
        )
    y, f = raw[:, 0], raw[:, 1:].T
    if np.any(np.diff(y) <= 0):
        raise ConfigError("mixture.initial", f"profile {path}: y must increase strictly")
    if np.any(f < -1e-9) or np.any(f > 1 + 1e-9) or np.any(np.abs(f.sum(axis=0) - 1) > 1e-3):
        raise ConfigError("mixture.initial",
                          f"profile {path}: each f_i must lie in [0, 1] and sum to 1 per row")
    return y, f


def profile_inventory(path: str | Path, n_species: int) -> np.ndarray:
    """Depth-mean f_i of a CSV profile (its inventory at uniform phi), by the trapezoid rule
    over y / y_max in [0, 1] (the profile is rescaled so that its largest y is the surface)."""
    return table_inventory(*read_profile(path, n_species))


def table_inventory(y: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Depth-mean f_i (N,) of a table f (N, n) at the levels y, by the trapezoid rule over
    y / y_max in [0, 1], f(0) the first level's (:func:`profile_inventory`)."""
    s = np.concatenate([[0.0], y / y.max()])
    f = np.concatenate([f[:, :1], f], axis=1)  # f(0) = the first row's value
    f = f / f.sum(axis=0)
    return np.trapezoid(f, s, axis=1)


class InventoryWarning(UserWarning):
    """A CSV initial profile whose inventory differs from ``mixture.composition``."""


def check_profile_inventory(cfg: Config, profile: Profile | None = None) -> None:
    """Warn (InventoryWarning) if a CSV initial profile's (or ``profile``'s) depth-mean
    inventory differs from ``mixture.composition`` by more than 1e-3; the profile's is the one
    used."""
    if profile is None and cfg["mixture.initial"] in KINDS:
        return
    comp = np.asarray(cfg["mixture.composition"])
    inv = (table_inventory(profile.y, profile.f) if profile is not None
           else profile_inventory(cfg["mixture.initial"], cfg.n_species))
    if np.abs(inv - comp).max() > 1e-3:
        warnings.warn(
            f"mixture.initial: the profile's inventory {np.round(inv, 4).tolist()} differs "
            f"from mixture.composition {np.round(comp, 4).tolist()}; the profile's is used",
            InventoryWarning, stacklevel=3)


def concentrations(cfg: Config, y: np.ndarray, h: float,
                   profile: Profile | None = None) -> np.ndarray:
    """Initial f_i(y) for all N species, shape (N, len(y)) (from ``profile`` if given)."""
    if profile is not None:
        return _interpolated(y, h, profile.y, profile.f)
    mix = cfg.sections["mixture"]
    comp = np.asarray(mix["composition"])
    kind = mix["initial"]
    N = cfg.n_species
    if kind == "mixed":
        return np.repeat(comp[:, None], y.size, axis=1)
    if kind in ("heavy-near-base", "light-near-base"):
        order = np.argsort(cfg.masses, kind="stable")
        if kind == "heavy-near-base":
            order = order[::-1]
        return layered(y, h, comp, order, mix["interface_width"])
    return _interpolated(y, h, *read_profile(kind, N))


def _interpolated(y: np.ndarray, h: float, yd: np.ndarray, fd: np.ndarray) -> np.ndarray:
    """The table fd (N, n) at the levels yd, linear in y / y_max, at y of a layer of height h;
    each point rescaled to sum 1."""
    s = y / h * yd.max()
    f = np.array([np.interp(s, yd, fi) for fi in fd])
    return f / f.sum(axis=0)


def steady_state(cfg: Config) -> tuple[float, float, float]:
    """(I_theta, phi_theta, a_theta) of uniform steady flow at the config's inclination."""
    rh = cfg.sections["rheology"]
    I = analytic.steady_inertial_number(cfg.theta, rh["mu_s"], rh["mu_m"], rh["I0"],
                                        rh["anisotropy"], rh["a_constant"])
    phi = rheology.packing_fraction(I, rh["phi_max"], rh["beta"])
    a = rheology.anisotropy(I, rh["anisotropy"], rh["a_constant"])
    return I, float(phi), float(a)


def bagnold_velocity(cfg: Config, y: np.ndarray, h: float) -> np.ndarray:
    """Steady monodisperse v(y) = (2/3) I sqrt(phi g cos(theta)(1 - a tan(theta))) [..]."""
    I, phi, a = steady_state(cfg)
    th = cfg.theta
    k = (2.0 / 3.0) * I * math.sqrt(phi * math.cos(th) * (1.0 - a * math.tan(th)))
    return k * (h**1.5 - np.clip(h - y, 0.0, None) ** 1.5)


def read_velocity(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a CSV y, v_x (header row optional); (y, v). Raises ConfigError if unreadable."""
    try:
        raw = np.atleast_2d(np.genfromtxt(path, delimiter=",", dtype=float))
    except (OSError, ValueError) as e:
        raise ConfigError("mixture.initial_velocity", f"cannot read {path}: {e}") from e
    raw = raw[~np.isnan(raw).any(axis=1)]
    if raw.shape[1] != 2 or raw.shape[0] < 2 or np.any(np.diff(raw[:, 0]) <= 0):
        raise ConfigError("mixture.initial_velocity", f"{path} must have two numeric columns "
                          "y,v_x with y increasing strictly, and at least 2 rows")
    return raw[:, 0], raw[:, 1]


def initial_height(cfg: Config, profile: Profile | None = None) -> float:
    """The initial layer height: h_min; h_min phi_max / phi_theta for a Bagnold start of a
    dilatant layer; the largest y of a velocity CSV (or of ``profile``)."""
    if profile is not None:
        return float(profile.y[-1])
    vel = cfg["mixture.initial_velocity"]
    if vel == "bagnold" and cfg["numerics.layer_height"] == "dilatant":
        _, phi, _ = steady_state(cfg)
        return cfg["chute.h_min"] * cfg["rheology.phi_max"] / phi
    if vel not in ("rest", "bagnold"):
        return float(read_velocity(vel)[0][-1])
    return cfg["chute.h_min"]


def initial_velocity(cfg: Config, y: np.ndarray, h: float,
                     profile: Profile | None = None) -> np.ndarray:
    """u_x(y) of the initial state on [0, h]: rest, Bagnold, or a CSV (or ``profile``) in
    y / y_max."""
    if profile is not None:
        return np.interp(y / h, profile.y / profile.y[-1], profile.v_x)
    vel = cfg["mixture.initial_velocity"]
    if vel == "rest":
        return 0.0 * y
    if vel == "bagnold":
        return bagnold_velocity(cfg, y, h)
    yc, vc = read_velocity(vel)
    return np.interp(y / h, yc / yc[-1], vc)


def _too_short(period: float, m: np.ndarray, min_wavelength: float) -> np.ndarray:
    """Modes m > 0 of wavelength period / m < min_wavelength (none at the default 2 d, which
    keeps the random draw as it is)."""
    m = np.asarray(m)
    if min_wavelength <= 2.0:
        return np.zeros(m.shape, dtype=bool)
    return (m > 0) & (period < (min_wavelength - 1e-9) * m)


def interface_displacement(cfg: Config, z: np.ndarray) -> np.ndarray:
    """eta(z) in d, by which the layered initial profile is displaced: f(y, z) = f_0(y - eta(z)).

    ``mixture.perturbation`` (amplitude A, mode n, shift s, seed):
    * periodic sides: n > 0 gives eta = A cos(2 pi n (z - s) / W);
    * side walls (free-slip, no-slip, friction): n > 0 gives eta = A cos(pi n z / W), the wall
      modes (n half-wavelengths; a box of width W/2 with walls then holds the periodic mode-1
      state of width W);
    * n = 0: a seeded random sum of the modes m = 1..W/2 (wavelengths W/m down to 2 d; with
      walls 2W/m, down to 4 d) with normal amplitudes and uniform phases, scaled so that
      max |eta| = A. ``min_wavelength`` lambda_min > 2 d then drops the modes shorter than
      lambda_min, so that a mesh with >= 4 cells per lambda_min holds the seed it is given (a
      2 d mode on 2 d cells aliases onto the long modes): the modes kept have the amplitudes
      and phases of the full draw, so every mesh that resolves lambda_min starts from the same
      eta. Its max |eta| is then that of the kept part, usually well below A (seed 1, W = 20,
      lambda_min = 8: 0.29 A), and it can exceed A a little. The default 2 keeps the draw as
      it is.
    A = 0 gives the z-invariant state.
    """
    p = cfg["mixture.perturbation"]
    A, n, W = p["amplitude"], p["mode"], cfg["domain.width"]
    z = np.asarray(z, dtype=float)
    if A == 0:
        return np.zeros_like(z)
    walls = cfg["domain.sides"] != "periodic"
    if n > 0:
        return A * np.cos((math.pi if walls else 2 * math.pi) * n * (z - p["shift"]) / W)
    rng = np.random.default_rng(p["seed"])
    m = np.arange(1, max(2, int(W / 2)) + 1)
    amp, phase = rng.standard_normal(m.size), rng.uniform(0, 2 * math.pi, m.size)
    k = (math.pi if walls else 2 * math.pi) * m[:, None] / W
    eta = lambda s: (amp[:, None] * np.cos(k * s + (0.0 if walls else phase[:, None])))
    scale = np.abs(eta(np.linspace(0.0, W, 4001)).sum(axis=0)).max()
    # after the scale, so that the rest keep their amplitudes (walls: m half-wavelengths in W)
    amp[_too_short((2.0 if walls else 1.0) * W, m, p["min_wavelength"])] = 0.0
    return A * eta(z - p["shift"]).sum(axis=0) / scale


def interface_displacement_xz(cfg: Config, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """eta(x, z) in d for the 3D box: f(x, y, z) = f_0(y - eta(x, z)).

    Mode n > 0 (or A = 0): the cross-section's eta(z) (x-invariant). n = 0: a seeded random sum
    of the oblique modes cos(k_x x + k_z z + phase), k_x = 2 pi m / L, k_z = 2 pi n / W, for
    0 <= m <= max(2, L/2), |n| <= max(2, W/2) (wavelengths down to 2 d in each direction;
    (0, 0) and the duplicates (0, n < 0) left out), with normal amplitudes and uniform
    phases, scaled so that max |eta| = A: it holds downslope (m > 0) as well as cross-slope
    (m = 0) modes. ``min_wavelength`` lambda_min > 2 d then drops every mode with
    L/m < lambda_min (m > 0) or W/|n| < lambda_min (n != 0); the rest keep the amplitudes of
    the full draw, as in :func:`interface_displacement` (max |eta| is then the kept part's:
    the demo config's seed 1 with lambda_min = 8 d starts at 0.166 A).
    """
    p = cfg["mixture.perturbation"]
    A, n = p["amplitude"], p["mode"]
    if A == 0 or n > 0:
        return interface_displacement(cfg, z)
    L, W = cfg["domain.length"], cfg["domain.width"]
    mx, mz = np.meshgrid(np.arange(0, max(2, int(L / 2)) + 1),
                         np.arange(-max(2, int(W / 2)), max(2, int(W / 2)) + 1), indexing="ij")
    keep = (mx > 0) | (mz > 0)
    kx, kz = 2 * math.pi * mx[keep] / L, 2 * math.pi * mz[keep] / W
    rng = np.random.default_rng(p["seed"])
    amp, phase = rng.standard_normal(kx.size), rng.uniform(0, 2 * math.pi, kx.size)
    lam = p["min_wavelength"]
    short = _too_short(L, mx[keep], lam) | _too_short(W, np.abs(mz[keep]), lam)

    def eta(xs: np.ndarray, zs: np.ndarray) -> np.ndarray:
        """The mode sum at the points, a chunk of modes at a time (memory O(points))."""
        out = np.zeros(xs.size)
        for i in range(0, kx.size, 64):
            j = slice(i, i + 64)
            out += (amp[j, None] * np.cos(kx[j, None] * xs[None, :] + kz[j, None] * zs[None, :]
                                          + phase[j, None])).sum(axis=0)
        return out

    # max |eta| on a grid of >= 10 points per shortest wavelength in each direction
    nx, nz = max(201, 10 * int(mx.max()) + 1), max(201, 10 * int(mz.max()) + 1)
    gx, gz = np.meshgrid(np.linspace(0, L, nx), np.linspace(0, W, nz), indexing="ij")
    scale = np.abs(eta(gx.ravel(), gz.ravel())).max()
    amp[short] = 0.0  # after the scale: the modes kept have the amplitudes of the full draw
    x = np.asarray(x, dtype=float)
    return A * eta(x.ravel(), np.asarray(z, dtype=float).ravel() - p["shift"]).reshape(
        x.shape) / scale
