#!/bin/bash
# The 100-point map with the verdict at the default base times on 2 ranks (whole process).
cd "$(dirname "$0")/../.." && rm -rf out/map_speed/map_auto
exec .venv/bin/mpiexec -n 2 .venv/bin/feseg map demos/configs/binary_r2_25deg_light_near_base.toml \
    --vary density_ratio=1.25:4:10 --vary chute.theta_deg=21:31:10 \
    --no-plots --quiet --out out/map_speed/map_auto
