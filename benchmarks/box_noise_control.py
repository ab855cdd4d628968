"""The noisy box's step control: the species error judged by its x-mean (the rolls) against
every node ("full", the tau-resolved run) and against a 10x tighter x-mean run, paired (the same
seed, so the same kicks), and the even landing on the kicks against the direct one.

The box is the demo box's cross-section (2 d cells, h_min = 24, W = 20) on a shorter downslope
length L = 8 (4 cells in x), 1 rank a run; the runs behind the table (the first three with the
former landing, ``direct``, with which they were run: add ``--set fluctuations.landing=direct``
to repeat them today):

    .venv/bin/python -m benchmarks.onset_fluctuations --case box --seeds 1 --cells 0 \
        --cells-z 0 --cells-x 4 --set domain.length=8 --t-end 20 --every 1 \
        --set fluctuations.species_error=full --tag boxval_l8_full
    .venv/bin/python -m benchmarks.onset_fluctuations --case box --seeds 1 --cells 0 \
        --cells-z 0 --cells-x 4 --set domain.length=8 --t-end 20 --every 1 --tag boxval_l8_xmean
    .venv/bin/python -m benchmarks.onset_fluctuations --case box --seeds 1 --cells 0 \
        --cells-z 0 --cells-x 4 --set domain.length=8 --t-end 20 --every 1 \
        --set numerics.f_atol=1e-4 --set numerics.v_rtol=1e-4 --tag boxval_l8_xmean_tight
    .venv/bin/python -m benchmarks.onset_fluctuations --case box --seeds 1 --cells 0 \
        --cells-z 0 --cells-x 4 --set domain.length=8 --t-end 20 --every 1 \
        --tag boxval_l8_xmean_even

and this script prints the paired table from their ``benchmarks/results/onset_fluctuations_*``
files (the "full" run stops where it fails, at t = 6.08 on the bounds):

    .venv/bin/python -m benchmarks.box_noise_control
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
RUNS = {"full": "boxval_l8_full", "x-mean": "boxval_l8_xmean",
        "x-mean, 10x tighter": "boxval_l8_xmean_tight",
        "x-mean, even landing": "boxval_l8_xmean_even"}
KEYS = ("amp_light_1", "amp_light_2", "ycom_light")


def load(tag: str) -> tuple[dict, dict]:
    """(the member's series of seed 1, its CSV row) of an onset_fluctuations tag."""
    data = np.load(RESULTS / f"onset_fluctuations_{tag}.npz")
    series = {k[3:]: data[k] for k in data.files if k.startswith("s1_")}
    lines = [ln for ln in (RESULTS / f"onset_fluctuations_{tag}.csv").read_text().splitlines()
             if not ln.startswith("#")]
    row = dict(zip(lines[0].split(","), lines[1].split(","), strict=True))
    return series, row


def paired_table(a: dict, b: dict, times: list[float]) -> list[str]:
    """Rows 't, key a/b (relative difference)' at the times both series have."""
    out = []
    for t in times:
        ia, ib = np.flatnonzero(np.isclose(a["t"], t)), np.flatnonzero(np.isclose(b["t"], t))
        if not (ia.size and ib.size):
            continue
        cells = []
        for k in KEYS:
            va, vb = float(a[k][ia[0]]), float(b[k][ib[0]])
            rel = (vb - va) / abs(va) if va else math.nan
            cells.append(f"{k} {va:.4g} / {vb:.4g} ({100 * rel:+.2f} %)")
        out.append(f"t = {t:4.0f}: " + ", ".join(cells))
    return out


def main() -> None:
    """Print the two paired comparisons and the runs' cost."""
    runs = {name: load(tag) for name, tag in RUNS.items()}
    for name, (_, row) in runs.items():
        print(f"{name:>20}: t_last {row['t_last']}, steps {row.get('steps', '-')}, "
              f"rejected {row.get('rejected', '-')}, wall {float(row['wall_s']):.0f} s"
              + (f", failed: {row['failed'][:70]}" if row["failed"] else ""))
    print("\nfull / x-mean (the tau-resolved run until it fails):")
    print("\n".join(paired_table(runs["full"][0], runs["x-mean"][0], [2, 3, 4, 5, 6])))
    print("\nx-mean / x-mean 10x tighter:")
    print("\n".join(paired_table(runs["x-mean"][0], runs["x-mean, 10x tighter"][0],
                                 [4, 6, 10, 14, 20])))
    print("\nx-mean, even landing (the default) / x-mean 10x tighter:")
    print("\n".join(paired_table(runs["x-mean, even landing"][0],
                                 runs["x-mean, 10x tighter"][0], [4, 6, 10, 14, 20])))


if __name__ == "__main__":
    main()
