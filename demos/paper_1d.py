"""Run every 1D case of the paper (all ``demos/demo_*.py``) and collect the results.

    .venv/bin/python demos/paper_1d.py [--out out/paper_1d] [--docs docs/figures/validation]

Each demo runs as its own process with ``--out OUT``, so that every figure lands in one folder
(OUT/*.png; feseg's full outputs and standard plots of each case in OUT/<case>/). The demos
run at full length unless ``CI`` or ``FESEG_FAST`` is set. At the end this script prints a
summary table (case, what the paper states, our numbers, the verdict, wall times), writes it
to OUT/summary.md, and with ``--docs DIR`` copies the figures of the validation page there.
The exit status is non-zero if any demo failed (its checks are in OUT/summary_<demo>.json).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

DEMO_DIR = Path(__file__).resolve().parent
DEMOS = ["demo_binary", "demo_mass_change", "demo_multicomponent",
         "demo_initial_configurations"]
#: figures of docs/validation-1d.md besides the one per case
EXTRA_FIGURES = ["main_profiles.png", "sensitivity.png", "ternary_profiles.png",
                 "fig4_mass_change.png"]


def _fmt(x: float, nd: int = 1) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if isinstance(x, float) and math.isinf(x):
        return "> end"
    return f"{x:.{nd}f}"


def ours(rec: dict) -> str:
    """Our numbers of one case, in one line."""
    parts = []
    for n, y0 in rec["ycom_initial"].items():
        parts.append(f"{n} {_fmt(y0)}→{_fmt(rec['ycom_final'][n])} "
                     f"({_fmt(rec['ycom_steady'][n])})")
    pk = rec["v_avg_peak"]
    peak = (f"v_avg peak {pk['v']:.2f} at {pk['t']:g}" if pk["interior"]
            else f"v_avg max {pk['v']:.2f} at t = {pk['t']:g}")
    t90 = rec["t90"]
    s = f"y_com {'; '.join(parts)}; {peak}"
    if not (isinstance(t90, float) and math.isnan(t90)):
        s += f"; t90 {_fmt(t90, 0)}"
    return s


def table(summaries: list[dict], in_paper: bool = True) -> list[str]:
    """Markdown rows: case, paper, ours, verdict, wall time."""
    rows = ["| case | paper | ours: y_com initial→t_end (steady); v_avg peak; t90 | verdict "
            "| checks | wall (s) |", "|---|---|---|---|---|---|"]
    for s in summaries:
        for key, rec in s["cases"].items():
            if rec.get("in_paper", True) != in_paper:
                continue
            ch = rec.get("checks", {})
            status = f"{ch.get('ok', 0)} ok" + (f", {ch['failed']} FAILED" if ch.get("failed")
                                               else "")
            if ch.get("skipped"):
                status += f", {ch['skipped']} skipped"
            wall = rec["wall_s"] + rec.get("steady_wall_s", 0.0)
            rows.append(f"| {key} | {rec.get('paper', '')} | {ours(rec)} | "
                        f"{rec.get('verdict', '')} | {status} | {wall:.1f} |")
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("out/paper_1d"))
    p.add_argument("--docs", type=Path, default=None,
                   help="copy the validation page's figures to this folder")
    p.add_argument("--only", nargs="*", default=None, help="run only these demos")
    args = p.parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    walls, failed = {}, []
    for demo in args.only or DEMOS:
        print(f"=== {demo}", flush=True)
        tic = time.perf_counter()
        rc = subprocess.run([sys.executable, str(DEMO_DIR / f"{demo}.py"), "--out", str(out)],
                            env=os.environ.copy(), check=False).returncode
        walls[demo] = time.perf_counter() - tic
        if rc != 0:
            failed.append(demo)
            print(f"=== {demo} FAILED (exit status {rc})", flush=True)
    summaries = []
    for demo in DEMOS:
        path = out / f"summary_{demo.removeprefix('demo_')}.json"
        if path.exists():
            summaries.append(json.loads(path.read_text()))
    fast = any(s.get("fast") for s in summaries)
    lines = [f"# feseg: the paper's 1D cases{' (shortened: CI / FESEG_FAST)' if fast else ''}",
             "", *table(summaries), "", "## Sensitivity runs", "", *table(summaries, False), "",
             "## Wall times of the demos (s)", "",
             "| demo | wall (s) |", "|---|---|",
             *(f"| {d} | {w:.1f} |" for d, w in walls.items()),
             f"| total | {sum(walls.values()):.1f} |"]
    text = "\n".join(lines) + "\n"
    (out / "summary.md").write_text(text)
    print(text)
    if args.docs is not None:
        args.docs.mkdir(parents=True, exist_ok=True)
        names = [rec["figure"] for s in summaries for rec in s["cases"].values()
                 if rec.get("figure")]
        for name in dict.fromkeys([*names, *EXTRA_FIGURES]):
            if (out / name).exists():
                shutil.copy(out / name, args.docs / name)
        print(f"figures copied to {args.docs}")
    if failed:
        print(f"FAILED demos: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
