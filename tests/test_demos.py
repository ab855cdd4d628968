"""The paper demos (demos/demo_*.py) run, shortened, and pass their own checks.

Each demo runs as a subprocess with CI=1, as dolfinx's demos do under CI: the paper-length runs
end at t = 1000, the steady-state runs (t = 20000, sparse output) are kept, and every check that
needs the full length is skipped (and recorded as skipped in summary_<demo>.json). Together the
demos take about 30 s once the JIT cache is warm.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

DEMOS = sorted((Path(__file__).resolve().parent.parent / "demos").glob("demo_*.py"))


@pytest.mark.serial
@pytest.mark.parametrize("demo", DEMOS, ids=[d.stem for d in DEMOS])
def test_demo_runs_and_checks_pass(demo, tmp_path):
    env = {**os.environ, "CI": "1"}
    env.pop("FESEG_DEMO_OUT", None)
    subprocess.run([sys.executable, str(demo), "--out", str(tmp_path)], env=env, check=True,
                   cwd=tmp_path, timeout=300)
    summary = json.loads((tmp_path / f"summary_{demo.stem.removeprefix('demo_')}.json")
                         .read_text())
    assert summary["fast"] is True
    ran = [c for c in summary["checks"] if not c["skipped"]]
    assert ran and all(c["ok"] for c in ran)
    # every case has its figure and its numbers
    for rec in summary["cases"].values():
        if rec.get("figure"):
            assert (tmp_path / rec["figure"]).stat().st_size > 10_000
