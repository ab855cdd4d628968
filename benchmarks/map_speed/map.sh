#!/bin/bash
# The 100-point 1D-only map of docs/regime-maps.md section 5 on 2 ranks (whole process).
cd "$(dirname "$0")/../.." && rm -rf out/map_speed/map
exec .venv/bin/mpiexec -n 2 .venv/bin/feseg map demos/configs/binary_r2_25deg_mixed.toml \
    --vary density_ratio=1.25:4:10 --vary chute.theta_deg=21:31:10 --no-stability \
    --no-plots --quiet --out out/map_speed/map
