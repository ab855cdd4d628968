"""feseg's benchmarks: each result in ``benchmarks/results`` with the command that made it."""

import tomllib
from pathlib import Path

CONFIGS = Path(__file__).resolve().parents[1] / "demos" / "configs"


def shipped(name: str) -> dict:
    """The shipped config ``demos/configs/<name>.toml`` as a dict: the paper's cases in one
    place."""
    return tomllib.loads((CONFIGS / f"{name}.toml").read_text())


#: the paper's main mixture (names, density ratios 1 : 2, 50/50), from its shipped config
BINARY = shipped("binary_r2_25deg_mixed")["mixture"]

#: the step controller the 2D/3D studies were measured with: the species and velocity errors
#: only, ``numerics.plane_rtol = 0`` (its default until the in-plane tolerance became "auto",
#: docs/work-precision-2d.md section 2). A study that pins it keeps its documented numbers.
STUDY_CONTROLLER = {"numerics.plane_rtol": 0.0}
