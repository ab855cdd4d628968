"""The overturn's timing with the grains' fluctuations as its only seed: an ensemble of
light-near-base cross-sections (or boxes), no hand-chosen perturbation.

Each member is the demo's case (``demos/configs/section_*_light_near_base.toml``, or the box)
with ``mixture.perturbation.amplitude = 0`` and ``fluctuations.enabled = true``, differing only
in ``fluctuations.seed``. Per member: the time the light and heavy centres of mass cross, the
time the mode-1 amplitude of f_light reaches 0.05, its e-folding rate while 1e-3 < amp < 3e-2,
the surface arrival of every species (the lid mean of f_i reaching 0.1 and 0.5), and the cost.
The members are spread over the MPI ranks (each on one rank). The sections' members step with
``fluctuations.landing = "direct"``, with which their documented ensembles were run; the box's
with the default, "even" (``--set`` overrides either).

    .venv/bin/mpiexec -n 2 .venv/bin/python -m benchmarks.onset_fluctuations --seeds 1:8
    .venv/bin/mpiexec -n 2 .venv/bin/python -m benchmarks.onset_fluctuations \
        --case ternary --seeds 1:4
    .venv/bin/python -m benchmarks.onset_fluctuations --seeds 1:8 --interval 1 --tag tau1

(``--out DIR`` keeps each member's outputs in DIR/seed_<s>, with a checkpoint every
``--checkpoint-every`` time units, and ``--resume`` goes on from them; ``--progress S`` prints
its progress every S seconds: for the box, whose members are slow and run across sessions,
docs/instability-2d.md section 9) and
writes ``benchmarks/results/onset_fluctuations_<tag>.csv`` (one row a member, a header with the
command) and ``..._<tag>.npz`` (each member's diagnostics every ``output.every``), and prints
the ensemble's mean and standard deviation.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import tempfile
import time
from pathlib import Path

import dolfinx_solver  # noqa: F401  (first: loads the wheel's MPI and PETSc)
from mpi4py import MPI

import numpy as np

from feseg.io.output import read_csv
from feseg.io.timeseries import crossing, e_folding_rate, first_reaching
from feseg.params import load_config, parse_override
from feseg.run import SimulationError, simulate

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = {
    "binary": ROOT / "demos" / "configs" / "section_binary_r2_25deg_light_near_base.toml",
    "ternary": ROOT / "demos" / "configs" / "section_ternary_321_25deg_light_near_base.toml",
    "box": ROOT / "demos" / "configs" / "box_binary_r2_25deg_light_near_base.toml",
}
RESULTS = ROOT / "benchmarks" / "results"
#: the diagnostics kept per member in the npz
SERIES = ("ycom", "surface_f", "amp")


def member_config(args: argparse.Namespace, seed: int) -> object:
    """The case's config with the noise as the only seed."""
    over = {"mixture.perturbation": {"amplitude": 0.0},
            "fluctuations.enabled": True, "fluctuations.seed": seed,
            "fluctuations.interval": args.interval, "fluctuations.length_x": args.length_x,
            "fluctuations.correlation_length": args.correlation_length,
            "numerics.t_end": args.t_end, "numerics.bounds_tolerance": args.bounds_tolerance,
            "output.every": args.every, "output.progress_every_s": args.progress,
            "output.profile_times": [], "output.xdmf_every": args.t_end,
            "output.checkpoint_every": args.checkpoint_every if args.out else 1e9}
    if args.case != "box":  # the sections' documented ensembles were run with it
        over["fluctuations.landing"] = "direct"
    if args.cells:
        over["numerics.cells"] = args.cells
    if args.cells_z:
        over["numerics.cells_z"] = args.cells_z
    if args.cells_x:
        over["numerics.cells_x"] = args.cells_x
    over.update(parse_override(item) for item in args.set)
    return load_config(CONFIGS[args.case], over)


def run_member(args: argparse.Namespace, seed: int) -> tuple[dict, dict]:
    """One member: its row of results and its diagnostics series."""
    cfg = member_config(args, seed)
    tic = time.perf_counter()
    keep = Path(args.out) / f"seed_{seed}" if args.out else None
    with tempfile.TemporaryDirectory() as scratch:
        tmp = str(keep) if keep else scratch
        try:
            resume = bool(args.resume and keep and (keep / "checkpoint.h5").exists())
            res = simulate(cfg, tmp, comm=MPI.COMM_SELF, progress=args.progress > 0,
                           prefix=f"onset_fl_{args.case}_", resume=resume)
            stats, why, clipped = res.stats, "", res.model.fluctuations.clipped
        except SimulationError as exc:  # a failed member is a row with its reason
            stats, why, clipped = None, str(exc), math.nan
        col = read_csv(Path(tmp) / "diagnostics.csv")
    wall = time.perf_counter() - tic
    names = cfg.names
    row = {"seed": seed, "failed": why[:160].replace(",", ";")}
    if col["t"].size:
        t = col["t"]
        row["t_cross"] = crossing(t, col[f"ycom_{names[0]}"], col[f"ycom_{names[-1]}"])
        amp = col[f"amp_{names[0]}_1"]
        row["t_amp_0.05"] = first_reaching(t, amp, 0.05)
        lo, hi = first_reaching(t, amp, 1e-3), first_reaching(t, amp, 3e-2)
        row["sigma1"] = e_folding_rate(t, amp, lo, hi) if math.isfinite(hi) else math.nan
        for tk in (100.0, 200.0):
            row[f"amp1_{tk:g}"] = float(np.interp(tk, t, amp))
        for n in names:
            row[f"t_surface_{n}"] = first_reaching(t, col[f"surface_f_{n}"], 0.1)
            row[f"t_top_{n}"] = first_reaching(t, col[f"surface_f_{n}"], 0.5)
        row["t_last"] = float(t[-1])
    if stats is not None:
        row.update(steps=stats.steps, newton_its=stats.newton_its, rejected=stats.rejected)
    row.update(clipped=clipped, wall_s=wall)
    series = {k: v for k, v in col.items() if k == "t" or k.startswith(SERIES)}
    print(f"[rank {MPI.COMM_WORLD.rank}] " + ", ".join(
        f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in row.items()),
        file=sys.stderr, flush=True)
    return row, series


def parse_seeds(text: str) -> list[int]:
    """``1:8`` (inclusive) or ``1,3,5``."""
    if ":" in text:
        a, b = (int(v) for v in text.split(":"))
        return list(range(a, b + 1))
    return [int(v) for v in text.split(",")]


def summary(rows: list[dict]) -> str:
    """Mean +- standard deviation (and the range) of every timing over the members."""
    keys = [k for k in rows[0] if k.startswith(("t_", "sigma", "amp1_"))]
    out = []
    for k in keys:
        v = np.array([r.get(k, math.nan) for r in rows], dtype=float)
        v = v[np.isfinite(v)]
        if v.size:
            sd = v.std(ddof=1) if v.size > 1 else math.nan
            out.append(f"{k}: {v.mean():.4g} +- {sd:.3g} (min {v.min():.4g}, max "
                       f"{v.max():.4g}, n = {v.size})")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> None:
    """The ensemble over the ranks, its CSV, npz and summary."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=sorted(CONFIGS), default="binary")
    ap.add_argument("--seeds", default="1:8")
    ap.add_argument("--interval", type=float, default=2.0)
    ap.add_argument("--length-x", type=float, default=20.0)
    ap.add_argument("--correlation-length", type=float, default=1.0)
    ap.add_argument("--cells", type=int, default=24, help="0: the config's")
    ap.add_argument("--cells-z", type=int, default=20, help="0: the config's")
    ap.add_argument("--cells-x", type=int, default=0, help="box: 0: the config's")
    ap.add_argument("--t-end", type=float, default=600.0)
    ap.add_argument("--every", type=float, default=5.0)
    ap.add_argument("--bounds-tolerance", type=float, default=2e-2)
    ap.add_argument("--set", action="append", default=[], help="KEY=VALUE (numbers or words)")
    ap.add_argument("--tag", default="")
    ap.add_argument("--out", default="", help="keep each member's output in OUT/seed_<s>")
    ap.add_argument("--checkpoint-every", type=float, default=10.0,
                    help="with --out: a checkpoint every this many time units")
    ap.add_argument("--resume", action="store_true",
                    help="with --out: go on from each member's checkpoint, where it has one")
    ap.add_argument("--progress", type=float, default=0.0,
                    help="print progress every this many seconds (0: none)")
    args = ap.parse_args(argv)
    world = MPI.COMM_WORLD
    seeds = parse_seeds(args.seeds)
    mine = [run_member(args, s) for s in seeds[world.rank::world.size]]
    gathered = world.gather(mine, root=0)
    if world.rank != 0:
        return
    members = sorted((m for part in gathered for m in part), key=lambda m: m[0]["seed"])
    rows = [m[0] for m in members]
    tag = args.tag or f"{args.case}_tau{args.interval:g}_lx{args.length_x:g}"
    RESULTS.mkdir(exist_ok=True)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    cmd = "python -m benchmarks.onset_fluctuations " + " ".join(sys.argv[1:] if argv is None
                                                               else argv)
    lines = [f"# {cmd}",
             f"# machine: {platform.node() or 'vm'} python {platform.python_version()}, "
             f"{world.size} rank(s), one member a rank", ",".join(keys)]
    lines += [",".join(f"{r.get(k, '')}" if not isinstance(r.get(k), float) else
                       f"{r[k]:.6g}" for k in keys) for r in rows]
    (RESULTS / f"onset_fluctuations_{tag}.csv").write_text("\n".join(lines) + "\n")
    np.savez_compressed(RESULTS / f"onset_fluctuations_{tag}.npz",
                        **{f"s{m[0]['seed']}_{k}": v for m in members for k, v in m[1].items()})
    print(f"{args.case}, {len(rows)} members, interval {args.interval:g}, length_x "
          f"{args.length_x:g}, correlation_length {args.correlation_length:g}:")
    print(summary(rows))


if __name__ == "__main__":
    main()
