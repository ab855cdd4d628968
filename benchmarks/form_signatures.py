"""The FFCx signatures of every form and expression the models compile: a refactoring that leaves
them unchanged leaves the generated code, and so every number, unchanged (docs/architecture.md
section 2).

    python -m benchmarks.form_signatures --out A.json          # at one commit
    python -m benchmarks.form_signatures --compare A.json      # at another: same / changed per case

Each case builds a model (and evaluates its diagnostics, profiles and XDMF fields once, so that the
lazily built forms are compiled too) and records the signature of every form and expression
passed to FFCx. Cases: the column (binary, ternary, one species, Barker-Gray with constant a),
the cross-section (SUPG, entropy viscosity, interface sharpening, wall friction, fluctuations,
ternary, Newtonian), the box with fluctuations and the linear stability's forms. On one rank.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import dolfinx_solver  # noqa: F401  (first: the wheel's MPI and PETSc)
from mpi4py import MPI

import ffcx.naming
from dolfinx import mesh

from feseg.analysis.linear_stability import FourierStability
from feseg.params import load_config
from feseg.physics.mixture import NewtonianMixture
from feseg.run import model_for

ROOT = Path(__file__).resolve().parents[1]
C = ROOT / "demos" / "configs"
SMALL = {"numerics.cells": 4, "numerics.cells_z": 4}
SECTION = C / "section_binary_r2_25deg_light_near_base.toml"

_seen: list[str] = []
_signature = ffcx.naming.compute_signature


def _recording(objects, tag):
    """ffcx.naming.compute_signature, remembering what it returns (FFCx names modules by it)."""
    s = _signature(objects, tag)
    _seen.append(s)
    return s


def _model(path: Path, over: dict, physics=None):
    cfg = load_config(path, over)
    kw = {"physics": physics} if physics else {}
    return lambda i: model_for(cfg)(cfg, MPI.COMM_SELF, prefix=f"sig{i}_", **kw)


def _stability(i: int):
    cfg = load_config(C / "binary_r2_25deg_mixed.toml")
    return FourierStability(cfg, mesh.create_interval(MPI.COMM_SELF, 8, [0.0, 24.0]),
                            prefix=f"sig{i}_")


def _newtonian(m, c, ax):
    return NewtonianMixture(m, c, ax, viscosities=(1.0, 2.0))


CASES = {
    "column binary": _model(C / "binary_r2_25deg_mixed.toml", {}),
    "column ternary": _model(C / "ternary_321_25deg_light_near_base.toml", {}),
    "column one species": _model(C / "mono_25deg_from_rest.toml", {}),
    "column Barker-Gray": _model(C / "binary_r2_25deg_mixed.toml", {
        "rheology.regularisation": "barker-gray-2017", "rheology.anisotropy": "constant"}),
    "section SUPG": _model(SECTION, SMALL),
    "section entropy viscosity": _model(SECTION, {**SMALL,
                                                  "numerics.stabilisation": "entropy-viscosity"}),
    "section sharpening": _model(SECTION, {**SMALL,
                                           "numerics.stabilisation": "interface-sharpening"}),
    "section wall friction": _model(SECTION, {**SMALL, "domain.sides": "friction"}),
    "section fluctuations": _model(SECTION, {**SMALL, "fluctuations.enabled": True}),
    "section ternary": _model(C / "section_ternary_321_25deg_light_near_base.toml", SMALL),
    "section Newtonian": _model(SECTION, {**SMALL, "numerics.stabilisation": "none"},
                                physics=_newtonian),
    "box fluctuations": _model(C / "box_binary_r2_25deg_light_near_base.toml", {
        "numerics.cells": 3, "numerics.cells_z": 2, "numerics.cells_x": 2,
        "fluctuations.enabled": True}),
    "linear stability": _stability,
}


def signatures() -> dict[str, list[str]]:
    """{case: sorted distinct signatures} of every case."""
    ffcx.naming.compute_signature = _recording
    out = {}
    try:
        for i, (name, make) in enumerate(CASES.items()):
            _seen.clear()
            m = make(i)
            if hasattr(m, "set_initial_state"):  # a model, not the stability problem
                m.set_initial_state(m.cfg)
                m.scalars(m.w.x.array)
                try:
                    m.profiles(m.w.x.array)
                    m.xdmf_fields()
                except RuntimeError as e:  # the Newtonian section's profiles (a known defect)
                    print(f"{name}: outputs not evaluated ({e})")
            out[name] = sorted(set(_seen))
    finally:
        ffcx.naming.compute_signature = _signature
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="write the signatures to this JSON file")
    ap.add_argument("--compare", type=Path, help="compare with the signatures in this file")
    args = ap.parse_args()
    now = signatures()
    if args.out:
        args.out.write_text(json.dumps(now, indent=1))
    if args.compare:
        ref = json.loads(args.compare.read_text())
        for name, sigs in now.items():
            old = set(ref.get(name, []))
            verdict = "same" if old == set(sigs) else \
                f"changed: {len(old - set(sigs))} gone, {len(set(sigs) - old)} new of {len(old)}"
            print(f"{name:28s} {len(sigs):3d} signatures  {verdict}")
    elif not args.out:
        for name, sigs in now.items():
            print(f"{name:28s} {len(sigs):3d} signatures")


if __name__ == "__main__":
    main()
