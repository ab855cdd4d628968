#!/bin/bash
# The same 100 points as 100 `feseg run` processes, two at a time (one per core).
cd "$(dirname "$0")/../.." && rm -rf out/map_speed/loop && mkdir -p out/map_speed/loop
.venv/bin/python - <<'PY' | xargs -P 2 -L 1 .venv/bin/feseg run demos/configs/binary_r2_25deg_mixed.toml --quiet
import numpy as np
for i, r in enumerate(np.linspace(1.25, 4, 10)):
    for j, th in enumerate(np.linspace(21, 31, 10)):
        print(f"--set mixture.density_ratios=[1.0,{r:.10g}] --set chute.theta_deg={th:.10g} "
              f"--out out/map_speed/loop/p{i}_{j}")
PY
