#!/bin/bash
# map.sh's 100-point 1D-only map run from another tree of feseg (a git worktree of an earlier
# commit, say), with this checkout's venv: the "before" of a before/after pair.
#   git worktree add --detach /tmp/head d3f382e
#   farm-bench -n 3 --warmup 1 --timeout 1200 --vs "benchmarks/map_speed/map_in.sh /tmp/head" \
#       -- benchmarks/map_speed/map.sh
venv="$(cd "$(dirname "$0")/../.." && pwd)/.venv"
cd "${1:?usage: map_in.sh TREE}" && rm -rf out/map_speed/map
exec "$venv/bin/mpiexec" -n 2 "$venv/bin/python" -m feseg.cli map \
    demos/configs/binary_r2_25deg_mixed.toml \
    --vary density_ratio=1.25:4:10 --vary chute.theta_deg=21:31:10 --no-stability \
    --no-plots --quiet --out out/map_speed/map
