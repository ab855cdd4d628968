"""The box (or the section) at several resolutions: the observables of docs/box-3d.md side by
side, and each run's difference from the finest (the last one given).

    python -m benchmarks.box_resolution RUN_DIR [RUN_DIR ...] [--times 100,200,250]

Each RUN_DIR holds a ``diagnostics.csv`` of a box or cross-section run. Printed per run:

* the e-folding rate of the streamwise-invariant in-plane energy, the slope of ln E over
  t = 50-150 and 100-250 (E = ``ke_kx0`` in the box, ``ke_plane`` in the section), and for the
  box that of ``ke_kx_nonzero`` over t = 10-60;
* the ratio ke_kx_nonzero / ke_kx0 at t = 10 and 60 (box);
* y_com of both species at ``--times``;
* the crossing time (y_com,light = y_com,heavy), if the run reaches it.

The runs of docs/box-3d.md, section 4 (2 d and 1.5 d cells; the sections on the same y-z
meshes):

    mpiexec -n 2 feseg run demos/configs/box_binary_r2_25deg_light_near_base.toml --out BOX2
    mpiexec -n 2 feseg run demos/configs/box_binary_r2_25deg_light_near_base.toml --out BOX15 \\
        --set numerics.cells=16 --set numerics.cells_z=13 --set numerics.cells_x=13
    feseg run demos/configs/section_binary_r2_25deg_light_near_base.toml --out SEC2 \\
        --set numerics.cells=12 --set numerics.cells_z=10 --set numerics.t_end=500 \\
        --set mixture.interface_width=2.0 --set mixture.initial_velocity=bagnold
    (SEC15: the same with cells = 16, cells_z = 13; SEC1: 24 and 20)

These runs were made with the former step control: add ``--set numerics.plane_rtol=0`` (and
``--set numerics.t_end=500`` where no t_end is given) to reproduce the numbers of
docs/box-3d.md (benchmarks.STUDY_CONTROLLER).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from feseg.io.output import read_csv
from feseg.io.timeseries import crossing
from feseg.io.timeseries import e_folding_rate as rate

WINDOWS = ((50.0, 150.0), (100.0, 250.0))


def at(t: np.ndarray, v: np.ndarray, when: float) -> float:
    """v at the output time ``when`` (linear interpolation; nan outside the run)."""
    if when < t[0] or when > t[-1]:
        return float("nan")
    return float(np.interp(when, t, v))


def observables(run: Path, times: list[float]) -> dict[str, float]:
    """The docstring's observables of one run, by name."""
    d = read_csv(run / "diagnostics.csv")
    t = d["t"]
    box = "ke_kx0" in d
    energy = d["ke_kx0"] if box else d["ke_plane"]
    out: dict[str, float] = {}
    for t0, t1 in WINDOWS:
        out[f"rate {t0:g}-{t1:g}"] = rate(t, energy, t0, t1) if t[-1] >= t1 else float("nan")
    if box:
        out["rate kx!=0 10-60"] = rate(t, d["ke_kx_nonzero"], 10.0, 60.0)
        for when in (10.0, 60.0):
            out[f"kx!=0/kx0 at {when:g}"] = (at(t, d["ke_kx_nonzero"], when)
                                            / at(t, d["ke_kx0"], when))
    for when in times:
        for name in ("light", "heavy"):
            out[f"ycom_{name} at {when:g}"] = at(t, d[f"ycom_{name}"], when)
    out["crossing"] = crossing(t, d["ycom_light"], d["ycom_heavy"])
    return out


def main() -> None:
    """Command line (module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", type=Path, nargs="+")
    p.add_argument("--times", default="100,200,250")
    a = p.parse_args()
    times = [float(v) for v in a.times.split(",")]
    obs = [observables(r, times) for r in a.runs]
    keys = list(dict.fromkeys(k for o in obs for k in o))
    ref = obs[-1]
    print(f"{'':22s}" + "".join(f"{r.name[-18:]:>20s}" for r in a.runs))
    for k in keys:
        vals = [o.get(k, float("nan")) for o in obs]
        print(f"{k:22s}" + "".join(f"{v:20.5g}" for v in vals))
        if k in ref and np.isfinite(ref[k]) and ref[k] != 0:
            rel = [(v - ref[k]) / abs(ref[k]) for v in vals[:-1]]
            print(f"{'  vs the last':22s}" + "".join(f"{r:+19.2%} " for r in rel))


if __name__ == "__main__":
    main()
