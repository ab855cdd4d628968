"""Configuration: defaults (the paper's values), TOML loading, ``--set`` overrides, validation.

Every key except ``mixture.names``, ``mixture.density_ratios`` and ``mixture.composition`` has a
default, so a five-line config runs. Invalid input raises :class:`ConfigError`, which names the
key and the allowed range; the CLI prints it without a traceback.

Units: lengths in particle diameters d, times in sqrt(d/g), velocities in sqrt(g d), stresses
in m_L g / d^2 (m_L the mass of the lightest particle).
"""

from __future__ import annotations

import copy
import math
import tomllib
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


class ConfigError(ValueError):
    """Invalid user input; ``key`` is the dotted config key at fault."""

    def __init__(self, key: str, message: str):
        super().__init__(f"{key}: {message}")
        self.key = key
        self.message = message


#: how far mixture.composition may miss a sum of 1 (it is then rescaled to sum exactly 1)
COMPOSITION_TOL = 1.0e-4

REQUIRED = ("mixture.names", "mixture.density_ratios", "mixture.composition")

DEFAULTS: dict[str, dict[str, Any]] = {
    "domain": {"kind": "column", "width": 20.0, "length": 20.0, "sides": "periodic",
               "wall_friction": 0.3, "surface": "lid", "surface_tension": 0.0},
    "chute": {"theta_deg": 25.0, "h_min": 24.0},
    "mixture": {
        "initial": "mixed",
        "interface_width": 0.5,
        "initial_velocity": "rest",
        "perturbation": {"amplitude": 0.0, "mode": 1, "shift": 0.0, "seed": 0,
                         "min_wavelength": 2.0},
    },
    "segregation": {"c": 3.0, "b": 0.041, "pressure_floor": "auto"},
    "rheology": {
        "mu_s": math.tan(math.radians(20.16)),
        "mu_m": math.tan(math.radians(37.65)),
        "I0": 0.434,
        "phi_max": 0.59,
        "beta": 0.16,
        "anisotropy": "variable",
        "a_constant": 0.35 / 3.0,
        "shear_rate_eps": 1.0e-5,
        # "auto": per model and start (_resolve_model_defaults)
        "pressure_min": "auto",
        # phi(I), a(I) and the segregation drag held at I = fit_I_max above it (0: off;
        # rheology.held_inertial_number, segregation.held_shear_rate)
        "fit_I_max": 0.0,
        "regularisation": "none",
    },
    "numerics": {
        "cells": 100,
        "cells_z": 0,
        "cells_x": 0,
        "mesh": "builtin",
        "wall_grading": 0.0,
        "degree": 2,
        "t_start": 0.0,
        "t_end": 6000.0,
        "integrator": "bdf2",
        "adaptive": True,
        "dt": 0.05,
        "dt_min": 1.0e-6,
        "dt_max": 200.0,
        "v_rtol": 1.0e-3,
        "f_atol": 1.0e-3,
        "plane_rtol": "auto",
        "bounds_tolerance": "auto",
        "max_rejections": 12,
        "layer_height": "dilatant",
        "stabilisation": "auto",
        "sharpening_speed": 1.0,
        # "auto": min(H_RTOL_MAX, H_RTOL_RATIO min(v_rtol, f_atol)) (_resolve_h_rtol)
        "h_rtol": "auto",
        "surface_diffusion": 0.0,
        # gamma int div(u) div(w) dx in the momentum balance (0: off; physics.forms)
        "grad_div": 0.0,
        "surface_grading": 0.0,
        "snes_atol": 1.0e-10,
        "snes_rtol": 1.0e-9,
        "snes_max_it": 25,
        "jacobian_lag": "auto",
        "jacobian_lag_persists": "auto",
        # > 0: rebuild the Jacobian when the chord contracts by less than this (no lag)
        "jacobian_contraction": 0.0,
        "linear_solver": "auto",
        "quadrature_degree": 0,
    },
    "output": {
        "every": 10.0,
        "profile_times": [50.0, 100.0, 500.0, 1000.0, 3000.0, 6000.0],
        "profile_average": True,
        "xdmf_every": 100.0,
        "checkpoint_every": 500.0,
        "checkpoint_wall_s": 30.0,
        "progress_every_s": 2.0,
    },
    # the stochastic species flux of the grains (feseg.physics.fluctuations): cross-section and box
    "fluctuations": {
        "enabled": False,
        "length_x": 20.0,
        "seed": 0,
        "interval": 2.0,
        "correlation_length": 1.0,
        # the box's step control judges the species error by its x-mean along each downslope
        # line (the rolls, which grow); "full": every node (docs/instability-2d.md section 9)
        "species_error": "x-mean",
        # the steps to the next kick: "even" (equal, none longer than the controller's dt) or
        # "direct" (the controller's dt, the last one cut to land: the ensembles of 2026-12)
        "landing": "even",
    },
    # the hybrid run (feseg.handoff): the cross-section until the overturning is over, then the
    # column from the width-averaged state
    "handoff": {
        "to_column": False,
        "ke_fraction": 0.01,
        "amplitude_max": 0.05,
        "inversion_max": 0.02,
        "check_every": 10.0,
        "at": 0.0,
    },
}

_CHOICES = {
    "domain.kind": ("column", "cross-section", "box"),
    "domain.sides": ("periodic", "free-slip", "no-slip", "friction"),
    "domain.surface": ("lid", "free"),
    "numerics.mesh": ("builtin", "gmsh"),
    "mixture.initial_velocity": ("rest", "bagnold"),
    "rheology.anisotropy": ("variable", "constant", "off"),
    "rheology.regularisation": ("none", "barker-gray-2017"),
    "numerics.integrator": ("bdf1", "bdf2"),
    "numerics.layer_height": ("dilatant", "fixed"),
    "numerics.stabilisation": ("auto", "none", "supg", "entropy-viscosity",
                               "interface-sharpening"),
    # feseg.fem.linear_solvers takes its SOLVERS from here (params imports no PETSc)
    "numerics.linear_solver": ("auto", "mumps", "superlu_dist", "petsc", "schur-lu",
                               "schur-gamg"),
    "fluctuations.species_error": ("x-mean", "full"),
    "fluctuations.landing": ("even", "direct"),
}
INITIAL_KINDS = ("mixed", "heavy-near-base", "light-near-base")


def choices(key: str) -> tuple[str, ...]:
    """The allowed words of a choice key (e.g. ``numerics.linear_solver``)."""
    return _CHOICES[key]


@dataclass(frozen=True)
class Config:
    """A validated configuration: ``sections[section][key]`` plus typed helpers."""

    sections: dict[str, dict[str, Any]]

    def __getitem__(self, dotted: str) -> Any:
        sec, key = dotted.split(".", 1)
        return self.sections[sec][key]

    @property
    def n_species(self) -> int:
        """Number of species N."""
        return len(self.sections["mixture"]["names"])

    @property
    def names(self) -> list[str]:
        """Species names, in config order."""
        return list(self.sections["mixture"]["names"])

    @property
    def masses(self) -> np.ndarray:
        """Particle masses m_i = rho_i / rho_lightest (same size, so mass ratio = density ratio)."""
        r = np.asarray(self.sections["mixture"]["density_ratios"], dtype=float)
        return r / r.min()

    @property
    def theta(self) -> float:
        """Inclination in radians."""
        return math.radians(self.sections["chute"]["theta_deg"])

    def to_toml(self, extra_header: str = "") -> str:
        """Serialise the resolved configuration as TOML."""
        lines = [extra_header] if extra_header else []
        for sec, vals in self.sections.items():
            lines.append(f"[{sec}]")
            for k, v in vals.items():
                lines.append(f"{k} = {_toml_value(v)}")
            lines.append("")
        return "\n".join(lines)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``section.key=value`` (value in TOML syntax, bare words taken as strings)."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise ConfigError(text, "override must look like section.key=value")
    key, raw = (s.strip() for s in text.split("=", 1))
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def load_config(
    source: str | Path | dict | None = None, overrides: list[str] | dict | None = None
) -> Config:
    """Read a TOML file (or a dict), merge the defaults, apply overrides, validate."""
    if source is None:
        raw: dict = {}
    elif isinstance(source, dict):
        raw = copy.deepcopy(source)
    else:
        path = Path(source)
        try:
            raw = tomllib.loads(path.read_text())
        except FileNotFoundError as e:
            raise ConfigError("config", f"file not found: {path}") from e
        except IsADirectoryError as e:
            raise ConfigError("config", f"{path} is a folder, not a TOML file") from e
        except (OSError, UnicodeDecodeError) as e:
            raise ConfigError("config", f"cannot read {path}: {e}") from e
        except tomllib.TOMLDecodeError as e:
            raise ConfigError("config", f"{path} is not valid TOML: {e}") from e
        _resolve_profile_path(raw, path.parent)
    if isinstance(overrides, dict):
        items = list(overrides.items())
    else:
        items = [parse_override(o) for o in overrides or []]
    for key, value in items:
        sec, _, k = key.partition(".")
        raw.setdefault(sec, {})[k] = value
    return validate(raw)


def _resolve_profile_path(raw: dict, folder: Path) -> None:
    """A relative CSV path in ``mixture.initial`` or ``mixture.initial_velocity`` is relative
    to the config file's folder."""
    mix = raw.get("mixture")
    if not isinstance(mix, dict):
        return
    for key, words in (("initial", INITIAL_KINDS),
                       ("initial_velocity", _CHOICES["mixture.initial_velocity"])):
        v = mix.get(key)
        if isinstance(v, str) and v not in words and not Path(v).is_absolute():
            mix[key] = str((folder / v).resolve())


def validate(raw: dict) -> Config:
    """Merge ``raw`` over :data:`DEFAULTS` and check every key; raise :class:`ConfigError`."""
    merged = _merge(raw)
    _validate_mixture(merged)
    _validate_domain(merged)
    _resolve_model_defaults(merged)
    _validate_physics(merged)
    _validate_numerics(merged)
    _validate_output(merged)
    _validate_handoff(merged)
    _validate_fluctuations(merged)
    _validate_surface(merged)
    cfg = Config(merged)
    _check_steady_flow_exists(cfg)
    return cfg


#: the smallest lid floor with which the light-near-base cross-section goes through its overturn
#: (docs/stability-2d.md section 4: 1e-3 fails at t ~ 150, 0.1 at t ~ 240, 0.5 and 1 go through)
SECTION_PRESSURE_MIN = 0.5

#: the "auto" values of the keys that depend on the model (_resolve_model_defaults): the 1D
#: defaults, and those of a light-near-base cross-section or box (lid tension in the overturn,
#: a thin pure top layer), binary / three species and more; the box's chord Newton
MODEL_DEFAULTS = {
    "rheology.pressure_min": {"column": 1.0e-3, "overturn": (SECTION_PRESSURE_MIN, 1.0)},
    "numerics.bounds_tolerance": {"column": 1.0e-3, "overturn": (5.0e-3, 5.0e-3)},
    "numerics.jacobian_lag": {"column": 1, "box": (10, 3)},
    "numerics.jacobian_lag_persists": {"column": False, "box": (True, True)},
}


_AUTO_RANGES = {"rheology.pressure_min": "a number in (0, 1]",
                "numerics.bounds_tolerance": "a number in [0, 0.5]",
                "numerics.jacobian_lag": "an integer in [1, 100]",
                "numerics.jacobian_lag_persists": "true or false"}


def _resolve_model_defaults(merged: dict) -> None:
    """The keys of :data:`MODEL_DEFAULTS` set to "auto" (their default) take the value that works
    for the model and the start, and are written so into the run's config.toml:

    * a cross-section or box started light-near-base (it overturns): the lid floor
      rheology.pressure_min = 0.5 (binary) or 1.0 (three species or more; with 1e-3 the
      binary fails in the overturn at t ~ 150, docs/stability-2d.md section 4) and
      numerics.bounds_tolerance = 5e-3 (f leaves [0, 1] by ~4e-3 under the lid after the
      overturn, docs/instability-2d.md section 6); every other scene: 1e-3 and 1e-3; under a
      free surface (domain.surface = "free", no lid tension) the floor is the column's 1e-3;
    * the box: a chord Newton, numerics.jacobian_lag = 10 (binary) or 3 (three species or more)
      with jacobian_lag_persists = true (with fresh Jacobians a box step costs minutes,
      docs/box-3d.md section 5); the column and the cross-section: 1 and false.
    """
    kind, n = merged["domain"]["kind"], len(merged["mixture"]["names"])
    overturns = kind != "column" and merged["mixture"]["initial"] == "light-near-base"
    for key, values in MODEL_DEFAULTS.items():
        sec, k = key.split(".")
        if isinstance(merged[sec][k], str) and merged[sec][k] != "auto":
            raise ConfigError(key, f'must be "auto" or {_AUTO_RANGES[key]} '
                                   f"(got {merged[sec][k]!r})")
        if merged[sec][k] != "auto":
            continue
        scene = "overturn" if overturns and "overturn" in values else kind
        if key == "rheology.pressure_min" and merged["domain"]["surface"] == "free":
            scene = "column"  # no lid tension: the column's floor
        pair = values.get(scene) if scene != "column" else None
        merged[sec][k] = values["column"] if pair is None else pair[0 if n <= 2 else 1]


#: the keys a column does not take, at their off values: what a column built from a
#: cross-section or box config (the linear theory's base, the hand-off) overrides
COLUMN_OFF = {"domain.surface": "lid", "domain.surface_tension": 0.0,
              "numerics.surface_diffusion": 0.0, "numerics.grad_div": 0.0}


def _validate_surface(merged: dict) -> None:
    """domain.surface = "free" (:mod:`feseg.physics.free_surface`): a cross-section or a box,
    Galerkin or SUPG species transport, no fluctuations, no friction walls (their traction
    is written on the flat lid's mesh)."""
    _num(merged, "numerics.surface_diffusion", 0.0, 100.0)
    _num(merged, "domain.surface_tension", 0.0, 1.0e6)
    _num(merged, "numerics.grad_div", 0.0, 1.0e10)
    if merged["domain"]["kind"] == "column" and merged["numerics"]["grad_div"] > 0:
        raise ConfigError("numerics.grad_div", "acts on the in-plane flow of a cross-section "
                          "or a box: must be 0 for the column (no in-plane velocity)")
    if merged["domain"]["surface"] != "free":
        for k in ("domain.surface_tension", "numerics.surface_diffusion"):
            sec, name = k.split(".")
            if merged[sec][name] > 0:
                raise ConfigError(k, 'acts on domain.surface = "free" only (the lid is '
                                  "flat): must be 0 here")
        return
    key = "domain.surface"
    if merged["domain"]["kind"] == "column":
        raise ConfigError(key, '"free" needs domain.kind = "cross-section" or "box" (the '
                          "column's surface is free already: P = 0 at y = h)")
    if merged["numerics"]["stabilisation"] not in ("auto", "supg", "none"):
        raise ConfigError(key, '"free" needs numerics.stabilisation = "auto", "supg" or "none" '
                          f"(got {merged['numerics']['stabilisation']!r})")
    if merged["fluctuations"]["enabled"]:
        raise ConfigError(key, '"free" does not take fluctuations.enabled = true yet')
    if merged["domain"]["sides"] == "friction":
        raise ConfigError(key, '"free" needs domain.sides = "periodic", "free-slip" or '
                          '"no-slip" (not "friction")')
    if merged["numerics"]["linear_solver"] not in ("auto", "mumps", "superlu_dist", "petsc"):
        raise ConfigError(key, '"free" needs a direct numerics.linear_solver ("auto", '
                          '"mumps", "superlu_dist" or "petsc"): the block preconditioners do '
                          f"not know the relief (got {merged['numerics']['linear_solver']!r})")


def warn_low_pressure_floor(cfg: Config) -> None:
    """Warn when a granular light-near-base cross-section keeps a lid floor p_min < 0.5: the
    lid carries tension in its overturn, and with a small floor the Newton solves fail there
    (called by :class:`feseg.physics.mixture.GranularMixture`)."""
    pm = cfg["rheology.pressure_min"]
    if (cfg["domain.kind"] in ("cross-section", "box") and pm < SECTION_PRESSURE_MIN
            and cfg["mixture.initial"] == "light-near-base" and cfg["domain.surface"] == "lid"):
        warnings.warn(f"rheology.pressure_min = {pm:g} in a light-near-base cross-section: the "
                      "lid carries tension in the overturn and the Newton solves fail with "
                      f"p_min < {SECTION_PRESSURE_MIN:g} (docs/stability-2d.md, section 4); "
                      f"set rheology.pressure_min = {SECTION_PRESSURE_MIN:g} or more",
                      stacklevel=2)


def _merge(raw: dict) -> dict[str, dict[str, Any]]:
    """The defaults with ``raw`` merged in; unknown sections or keys and missing required keys
    raise ConfigError."""
    merged: dict[str, dict[str, Any]] = copy.deepcopy(DEFAULTS)
    for sec, vals in raw.items():
        if sec not in merged:
            raise ConfigError(sec, f"unknown section; allowed: {', '.join(merged)}")
        if not isinstance(vals, dict):
            raise ConfigError(sec, "must be a table of keys")
        for k, v in vals.items():
            if k not in merged[sec] and f"{sec}.{k}" not in REQUIRED:
                allowed = sorted(set(merged[sec]) | {r.split(".")[1] for r in REQUIRED
                                                    if r.startswith(sec + ".")})
                raise ConfigError(f"{sec}.{k}", f"unknown key; allowed: {', '.join(allowed)}")
            if isinstance(merged[sec].get(k), dict):
                if not isinstance(v, dict):
                    raise ConfigError(f"{sec}.{k}", f"must be a table (got {v!r})")
                bad = sorted(set(v) - set(merged[sec][k]))
                if bad:
                    raise ConfigError(f"{sec}.{k}.{bad[0]}", "unknown key; allowed: "
                                      + ", ".join(merged[sec][k]))
                merged[sec][k] = {**merged[sec][k], **v}
            else:
                merged[sec][k] = v
    for key in REQUIRED:
        sec, k = key.split(".")
        if k not in merged[sec]:
            raise ConfigError(key, "is required")

    return merged


def _num(merged: dict, key: str, lo: float | None = None, hi: float | None = None, *,
         open_lo: bool = False, integer: bool = False) -> None:
    """Check that merged[key] is a finite number in [lo, hi] ((lo, hi] with open_lo)."""
    sec, k = key.split(".")
    v = merged[sec][k]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(key, f"must be a number (got {v!r})")
    if integer and int(v) != v:
        raise ConfigError(key, f"must be an integer (got {v!r})")
    if not math.isfinite(v):
        raise ConfigError(key, f"must be finite (got {v!r})")
    rng = f"{'(' if open_lo else '['}{lo}, {hi if hi is not None else 'inf'}]"
    if lo is not None and (v < lo or (open_lo and v == lo)):
        raise ConfigError(key, f"must lie in {rng} (got {v!r})")
    if hi is not None and v > hi:
        raise ConfigError(key, f"must lie in {rng} (got {v!r})")
    merged[sec][k] = int(v) if integer else float(v)

def _choice(merged: dict, key: str) -> None:
    """Check that merged[key] is one of its allowed words."""
    sec, k = key.split(".")
    if merged[sec][k] not in _CHOICES[key]:
        raise ConfigError(key, f"must be one of {', '.join(_CHOICES[key])} "
                               f"(got {merged[sec][k]!r})")


def _validate_mixture(merged: dict) -> None:
    """mixture.*: names, density ratios, composition, initial state."""
    mix = merged["mixture"]
    names = mix["names"]
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise ConfigError("mixture.names", "must be a non-empty list of strings")
    if len(set(names)) != len(names) or not all(n.isidentifier() for n in names):
        raise ConfigError("mixture.names", "names must be unique identifiers (letters, digits, _)")
    n = len(names)
    for key in ("density_ratios", "composition"):
        v = mix[key]
        if not isinstance(v, list) or len(v) != n or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v
        ):
            raise ConfigError(f"mixture.{key}",
                              f"must be a list of {n} finite numbers, one per name (got {v!r})")
        mix[key] = [float(x) for x in v]
    if any(r <= 0 for r in mix["density_ratios"]):
        raise ConfigError("mixture.density_ratios", "must all be > 0 (allowed range (0, inf))")
    comp = mix["composition"]
    if any(x <= 0 or x > 1 for x in comp):
        raise ConfigError("mixture.composition",
                          f"each value must lie in (0, 1] (got {comp}); a species with no "
                          "grains has no centre of mass: leave it out of mixture.names")
    if abs(sum(comp) - 1.0) > COMPOSITION_TOL:
        raise ConfigError("mixture.composition",
                          f"must sum to 1 within {COMPOSITION_TOL:g} (got {sum(comp):.8g})")
    mix["composition"] = [x / sum(comp) for x in comp]  # exact sum 1
    init = mix["initial"]
    if not isinstance(init, str):
        raise ConfigError("mixture.initial", "must be a string")
    if init not in INITIAL_KINDS:
        p = Path(init)
        if not p.is_file():
            raise ConfigError(
                "mixture.initial",
                f"must be one of {', '.join(INITIAL_KINDS)} or a readable CSV file "
                f"(y,f_1..f_N; a relative path is relative to the config file's folder); "
                f"{init!r} is neither",
            )
        mix["initial"] = str(p.resolve())
    _num(merged, "mixture.interface_width", 0.0)
    vel = mix["initial_velocity"]
    if not isinstance(vel, str):
        raise ConfigError("mixture.initial_velocity", "must be a string")
    if vel not in _CHOICES["mixture.initial_velocity"]:
        p = Path(vel)
        if not p.is_file():
            raise ConfigError("mixture.initial_velocity",
                              f"must be one of {', '.join(_CHOICES['mixture.initial_velocity'])}"
                              f" or a readable CSV file (y,v_x; a relative path is relative to "
                              f"the config file's folder); {vel!r} is neither")
        mix["initial_velocity"] = str(p.resolve())


def _validate_physics(merged: dict) -> None:
    """chute.*, segregation.*, rheology.*."""
    _num(merged, "chute.theta_deg", 0.0, 90.0, open_lo=True)
    _num(merged, "chute.h_min", 0.0, open_lo=True)
    _num(merged, "segregation.c", 0.0, open_lo=True)
    _num(merged, "segregation.b", 0.0)
    if merged["segregation"]["pressure_floor"] != "auto":
        if isinstance(merged["segregation"]["pressure_floor"], str):
            raise ConfigError("segregation.pressure_floor",
                              'must be "auto" or a number in [0.0, 10.0]')
        _num(merged, "segregation.pressure_floor", 0.0, 10.0)
    rh = merged["rheology"]
    _num(merged, "rheology.mu_s", 0.0, open_lo=True)
    _num(merged, "rheology.mu_m", 0.0, open_lo=True)
    if rh["mu_m"] <= rh["mu_s"]:
        raise ConfigError("rheology.mu_m", f"must exceed rheology.mu_s = {rh['mu_s']:.4g}")
    _num(merged, "rheology.I0", 0.0, open_lo=True)
    _num(merged, "rheology.phi_max", 0.0, 1.0, open_lo=True)
    _num(merged, "rheology.beta", 0.0)
    _choice(merged, "rheology.anisotropy")
    _num(merged, "rheology.a_constant", 0.0, 1.0)
    _num(merged, "rheology.shear_rate_eps", 0.0, 1.0, open_lo=True)
    _num(merged, "rheology.pressure_min", 0.0, 1.0, open_lo=True)
    _num(merged, "rheology.fit_I_max", 0.0, 100.0)
    _choice(merged, "rheology.regularisation")


def _validate_numerics(merged: dict) -> None:
    """numerics.*."""
    nu = merged["numerics"]
    _num(merged, "numerics.cells", 2, 10**7, integer=True)
    _num(merged, "numerics.degree", 1, 3, integer=True)
    _num(merged, "numerics.t_start", 0.0)
    _num(merged, "numerics.t_end", 0.0, open_lo=True)
    if nu["t_start"] >= nu["t_end"]:
        raise ConfigError("numerics.t_start", f"must be below numerics.t_end = {nu['t_end']:g}")
    _choice(merged, "numerics.integrator")
    if not isinstance(nu["adaptive"], bool):
        raise ConfigError("numerics.adaptive", "must be true or false")
    _num(merged, "numerics.dt", 0.0, open_lo=True)
    _num(merged, "numerics.dt_min", 0.0, open_lo=True)
    _num(merged, "numerics.dt_max", 0.0, open_lo=True)
    _num(merged, "numerics.v_rtol", 0.0, 1.0, open_lo=True)
    _num(merged, "numerics.f_atol", 0.0, 1.0, open_lo=True)
    if isinstance(nu["plane_rtol"], str) and nu["plane_rtol"] != "auto":
        raise ConfigError("numerics.plane_rtol", f'must be "auto" or a number in [0, 1] '
                          f"(got {nu['plane_rtol']!r})")
    if nu["plane_rtol"] != "auto":
        _num(merged, "numerics.plane_rtol", 0.0, 1.0)
    _num(merged, "numerics.bounds_tolerance", 0.0, 0.5)
    _num(merged, "numerics.max_rejections", 1, 1000, integer=True)
    _choice(merged, "numerics.layer_height")
    _resolve_h_rtol(merged)
    _choice(merged, "numerics.stabilisation")
    _num(merged, "numerics.sharpening_speed", 0.0, 100.0, open_lo=True)
    if nu["stabilisation"] == "interface-sharpening" and not \
            merged["mixture"]["interface_width"] > 0.0:
        raise ConfigError("mixture.interface_width", "must be > 0 with numerics.stabilisation "
                          "= interface-sharpening: it is the width eps the sharpening keeps")
    if nu["dt_min"] >= nu["dt"]:
        raise ConfigError("numerics.dt_min", f"must be below numerics.dt = {nu['dt']:g}")
    if nu["dt_min"] > nu["dt_max"]:
        raise ConfigError("numerics.dt_min", f"must not exceed numerics.dt_max = {nu['dt_max']:g}")
    _num(merged, "numerics.surface_grading", 0.0, 0.9)
    _num(merged, "numerics.snes_atol", 0.0)
    _num(merged, "numerics.snes_rtol", 0.0, 1.0)
    _num(merged, "numerics.snes_max_it", 1, 1000, integer=True)
    _num(merged, "numerics.jacobian_lag", 1, 100, integer=True)
    _num(merged, "numerics.jacobian_contraction", 0.0, 0.99)
    if not isinstance(merged["numerics"]["jacobian_lag_persists"], bool):
        raise ConfigError("numerics.jacobian_lag_persists", 'must be true, false or "auto"')
    _choice(merged, "numerics.linear_solver")
    _num(merged, "numerics.quadrature_degree", 0, 12, integer=True)
    if nu["linear_solver"].startswith("schur") and merged["domain"]["kind"] == "column":
        raise ConfigError("numerics.linear_solver", "the block preconditioners (schur-lu, "
                          "schur-gamg) need a saddle point: use them with domain.kind = "
                          "cross-section; the column takes auto, mumps, superlu_dist or petsc")


def _validate_output(merged: dict) -> None:
    """output.*."""
    nu = merged["numerics"]
    out = merged["output"]
    _num(merged, "output.every", 0.0, open_lo=True)
    _num(merged, "output.xdmf_every", 0.0, open_lo=True)
    _num(merged, "output.checkpoint_every", 0.0, open_lo=True)
    _num(merged, "output.checkpoint_wall_s", 0.0, 1e7)
    _num(merged, "output.progress_every_s", 0.0)
    for key in ("every", "xdmf_every"):
        if nu["t_end"] / out[key] > 1e6:
            raise ConfigError(f"output.{key}", f"gives more than 10^6 outputs to t_end = "
                              f"{nu['t_end']:g}: use at least {nu['t_end'] / 1e6:.3g}")
    if not isinstance(out["profile_average"], bool):
        raise ConfigError("output.profile_average", "must be true or false")
    pt = out["profile_times"]
    if not isinstance(pt, list) or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in pt):
        raise ConfigError("output.profile_times", f"must be a list of times (got {pt!r})")
    if any(not math.isfinite(x) or x < 0 for x in pt):
        raise ConfigError("output.profile_times", f"times must be finite and >= 0 (got {pt!r})")
    out["profile_times"] = sorted(float(x) for x in pt)


def _validate_handoff(merged: dict) -> None:
    """handoff.*: the switch from the cross-section to the column (:mod:`feseg.handoff`)."""
    ho = merged["handoff"]
    if not isinstance(ho["to_column"], bool):
        raise ConfigError("handoff.to_column", "must be true or false")
    if ho["to_column"] and merged["domain"]["kind"] != "cross-section":
        raise ConfigError("handoff.to_column", 'needs domain.kind = "cross-section" (a column '
                          "run is 1D already)")
    _num(merged, "handoff.ke_fraction", 0.0, 1.0, open_lo=True)
    _num(merged, "handoff.amplitude_max", 0.0, 1.0, open_lo=True)
    _num(merged, "handoff.inversion_max", 0.0, 1.0, open_lo=True)
    _num(merged, "handoff.check_every", 0.0, open_lo=True)
    _num(merged, "handoff.at", 0.0)


#: ``numerics.plane_rtol = "auto"`` in the cross-section and the box: sigma_1 within 0.9 % and
#: t_cross within 0.3 % of their time-converged values (docs/work-precision-2d.md section 2)
PLANE_RTOL_AUTO = 1.0e-3
#: numerics.h_rtol = "auto": this times the tightest of v_rtol and f_atol, at most H_RTOL_MAX
#: (1e-6 for every tolerance down to 1e-5, which all results before "auto" used)
H_RTOL_RATIO, H_RTOL_MAX = 0.1, 1.0e-6

#: the coarsest noise interval: ``fluctuations.interval`` is NOISE_BASE_INTERVAL / 2^k, and the
#: increments of every k refine one Brownian path (halving the interval resolves the same noise)
NOISE_BASE_INTERVAL = 64.0
NOISE_MAX_LEVEL = 20


def noise_interval_level(tau: float) -> int | None:
    """k with tau = NOISE_BASE_INTERVAL / 2^k, 0 <= k <= NOISE_MAX_LEVEL; None otherwise."""
    k = round(math.log2(NOISE_BASE_INTERVAL / tau))
    ok = 0 <= k <= NOISE_MAX_LEVEL and abs(NOISE_BASE_INTERVAL / 2.0**k - tau) <= 1e-12 * tau
    return k if ok else None


def _validate_fluctuations(merged: dict) -> None:
    """fluctuations.*: the grains' stochastic species flux (:mod:`feseg.physics.fluctuations`)."""
    fl = merged["fluctuations"]
    if not isinstance(fl["enabled"], bool):
        raise ConfigError("fluctuations.enabled", "must be true or false")
    if fl["enabled"] and merged["domain"]["kind"] == "column":
        raise ConfigError("fluctuations.enabled", 'needs domain.kind = "cross-section" or "box" '
                          "(the column's width average has no fluctuations to resolve)")
    if fl["enabled"] and len(merged["mixture"]["names"]) < 2:
        raise ConfigError("fluctuations.enabled", "needs at least two species")
    _num(merged, "fluctuations.length_x", 0.0, 1.0e6, open_lo=True)
    _num(merged, "fluctuations.seed", 0.0, 2.0**62, integer=True)
    _num(merged, "fluctuations.interval", 0.0, NOISE_BASE_INTERVAL, open_lo=True)
    tau = merged["fluctuations"]["interval"]
    if noise_interval_level(tau) is None:
        raise ConfigError("fluctuations.interval", f"must be {NOISE_BASE_INTERVAL:g} / 2^k, "
                          f"0 <= k <= {NOISE_MAX_LEVEL} (64, 32, ..., 2, 1, 0.5, ...: the "
                          f"refinements of one Brownian path; got {tau!r})")
    if fl["enabled"]:
        t0 = merged["numerics"]["t_start"]
        if abs(t0 / tau - round(t0 / tau)) > 1e-6:
            raise ConfigError("numerics.t_start", f"must be a multiple of fluctuations.interval "
                              f"= {tau:g} with fluctuations (each kick carries one whole "
                              f"interval's noise; got {t0:g})")
        if merged["numerics"]["plane_rtol"] not in ("auto", 0, 0.0):
            raise ConfigError("numerics.plane_rtol", "must be 0 (or auto) with fluctuations: "
                              "the in-plane velocity answers every kick at once (the steps "
                              "land on the kicks instead, docs/instability-2d.md section 9)")
    _resolve_plane_rtol(merged)
    _num(merged, "fluctuations.correlation_length", 0.0, 20.0)
    _choice(merged, "fluctuations.landing")
    _choice(merged, "fluctuations.species_error")


def _resolve_h_rtol(merged: dict) -> None:
    """``numerics.h_rtol = "auto"``: min(H_RTOL_MAX, H_RTOL_RATIO min(v_rtol, f_atol)), so the
    height fixed point's residue stays below the step controller's tolerances (at h_rtol =
    1e-6 a run with v_rtol = f_atol = 1e-7 saw it in its error estimate and stopped at dt_min,
    t = 0.08). A number must lie in (0, 1e-2]."""
    nu = merged["numerics"]
    if nu["h_rtol"] == "auto":
        nu["h_rtol"] = min(H_RTOL_MAX, H_RTOL_RATIO * min(nu["v_rtol"], nu["f_atol"]))
    elif isinstance(nu["h_rtol"], str):
        raise ConfigError("numerics.h_rtol", f'must be "auto" or a number in (0, 1e-2] (got '
                          f"{nu['h_rtol']!r})")
    _num(merged, "numerics.h_rtol", 0.0, 1.0e-2, open_lo=True)


def _resolve_plane_rtol(merged: dict) -> None:
    """``numerics.plane_rtol = "auto"``: PLANE_RTOL_AUTO in the cross-section and the box
    (time-converged to 1 % in sigma_1 and t_cross, docs/work-precision-2d.md section 2), 0 in
    the column (no in-plane flow) and with fluctuations (the steps land on the kicks)."""
    nu = merged["numerics"]
    if nu["plane_rtol"] == "auto":
        off = merged["domain"]["kind"] == "column" or merged["fluctuations"]["enabled"]
        nu["plane_rtol"] = 0.0 if off else PLANE_RTOL_AUTO


def _validate_domain(merged: dict) -> None:
    """domain.*, numerics.cells_z and mixture.perturbation (the cross-section's keys)."""
    dom, nu, mix = merged["domain"], merged["numerics"], merged["mixture"]
    for key in ("kind", "sides", "surface"):
        if dom[key] not in _CHOICES[f"domain.{key}"]:
            raise ConfigError(f"domain.{key}", f"must be one of "
                              f"{', '.join(_CHOICES[f'domain.{key}'])} (got {dom[key]!r})")
    w = dom["width"]
    if isinstance(w, bool) or not isinstance(w, (int, float)) or not 0 < w <= 1e4:
        raise ConfigError("domain.width", f"must be a number in (0, 1e4] d (got {w!r})")
    dom["width"] = float(w)
    length = dom["length"]
    if (isinstance(length, bool) or not isinstance(length, (int, float))
            or not 0 < length <= 1e4):
        raise ConfigError("domain.length", f"must be a number in (0, 1e4] d (got {length!r})")
    dom["length"] = float(length)
    _choice(merged, "numerics.mesh")
    _num(merged, "numerics.wall_grading", 0.0, 0.9)
    if nu["wall_grading"] > 0 and (nu["mesh"] != "gmsh" or dom["sides"] == "periodic"
                                   or dom["kind"] != "cross-section"):
        raise ConfigError("numerics.wall_grading", 'grades a walled cross-section toward its '
                          'side walls: needs numerics.mesh = "gmsh", domain.kind = '
                          '"cross-section" and domain.sides other than "periodic"')
    cx = nu["cells_x"]
    if isinstance(cx, bool) or not isinstance(cx, int) or not 0 <= cx <= 10**5 or cx == 1:
        raise ConfigError("numerics.cells_x", "must be an integer >= 2, or 0 for cells of "
                          f"aspect ~1 (got {cx!r})")
    cz = nu["cells_z"]
    if isinstance(cz, bool) or not isinstance(cz, int) or not 0 <= cz <= 10**5 or cz == 1:
        raise ConfigError("numerics.cells_z", "must be an integer >= 2, or 0 for cells of "
                          f"aspect ~1 (got {cz!r})")
    pert = mix["perturbation"]
    amp, mode, seed = pert["amplitude"], pert["mode"], pert["seed"]
    if isinstance(amp, bool) or not isinstance(amp, (int, float)) or not 0 <= amp <= 5.0:
        raise ConfigError("mixture.perturbation.amplitude",
                          f"must be a number in [0, 5] d (got {amp!r})")
    if isinstance(mode, bool) or not isinstance(mode, int) or not 0 <= mode <= 1000:
        raise ConfigError("mixture.perturbation.mode",
                          f"must be an integer in [0, 1000]; 0 = seeded random (got {mode!r})")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError("mixture.perturbation.seed", f"must be an integer >= 0 (got {seed!r})")
    lam = pert["min_wavelength"]
    # the longest mode: W periodic, 2 W between walls (a cross-section only: the box's random
    # start needs periodic sides)
    longest = dom["width"] * (1.0 if dom["sides"] == "periodic" else 2.0)
    if isinstance(lam, bool) or not isinstance(lam, (int, float)) or not math.isfinite(lam):
        raise ConfigError("mixture.perturbation.min_wavelength", f"must be a number in d "
                          f"(got {lam!r})")
    if lam < 2.0 or (lam > 2.0 and dom["kind"] != "column" and mode == 0 and amp > 0
                     and lam > longest):
        raise ConfigError("mixture.perturbation.min_wavelength",
                          f"must be a number in [2, {longest:g}] d (2 d up to the longest "
                          f"mode of the width) (got {lam!r})")
    pert["min_wavelength"] = float(lam)
    shift = pert["shift"]
    if isinstance(shift, bool) or not isinstance(shift, (int, float)) or not math.isfinite(shift):
        raise ConfigError("mixture.perturbation.shift", f"must be a number in d (got {shift!r})")
    if dom["kind"] == "box" and dom["sides"] != "periodic" and mode == 0 and amp > 0:
        raise ConfigError("mixture.perturbation.mode", "0 (random oblique modes) needs "
                          'domain.sides = "periodic" in the box; use a wall mode n >= 1')
    mw = dom["wall_friction"]
    if isinstance(mw, bool) or not isinstance(mw, (int, float)) or not 0 < mw <= 2.0:
        raise ConfigError("domain.wall_friction", f"must be a number in (0, 2] (got {mw!r})")
    dom["wall_friction"] = float(mw)
    if dom["sides"] != "periodic" and shift != 0:
        raise ConfigError("mixture.perturbation.shift", "must be 0 with side walls (the "
                          "wall modes are pinned to the walls)")
    pert["amplitude"], pert["shift"] = float(amp), float(shift)


def _check_steady_flow_exists(cfg: Config) -> None:
    """Require mu_s < tan(theta)/(1 - a0 tan(theta)) < mu_m, a0 = a(I = 0).

    This is the range the issue specifies. For the variable a(I) it is deliberately stricter
    than root existence: a(I) = (0.35 - 0.27 I)/3 is a fit for I < 0.5, and steeper chutes
    (whose roots have I > 1.3, beyond the fit and past the mu(I) well-posedness limit) are
    refused rather than extrapolated.
    """
    rh = cfg.sections["rheology"]
    t = math.tan(cfg.theta)
    kind = rh["anisotropy"]
    a0 = {"variable": 0.35 / 3.0, "constant": rh["a_constant"], "off": 0.0}[kind]
    if 1.0 - a0 * t <= 0:
        raise ConfigError("chute.theta_deg", "1 - a tan(theta) must be positive")
    ratio = t / (1.0 - a0 * t)
    if not rh["mu_s"] < ratio < rh["mu_m"]:
        lo = math.degrees(math.atan(_theta_for(rh["mu_s"], a0)))
        hi = math.degrees(math.atan(_theta_for(rh["mu_m"], a0)))
        raise ConfigError(
            "chute.theta_deg",
            f"no steady flow: tan(theta)/(1 - a tan(theta)) = {ratio:.4f} must lie between "
            f"mu_s = {rh['mu_s']:.4f} and mu_m = {rh['mu_m']:.4f}, i.e. theta in "
            f"({lo:.2f}, {hi:.2f}) deg (got {cfg['chute.theta_deg']})",
        )


def _theta_for(mu: float, a: float) -> float:
    """tan(theta) solving tan/(1 - a tan) = mu."""
    return mu / (1.0 + a * mu)
