"""The cases of Kumawat, Sahu & Tripathi (arXiv:2407.13412) that the regime maps mark, in the
map's own keys (``density_ratio`` is the heaviest species' ratio, ``mixture.composition`` of a
binary mixture the first (light) species' fraction), with what the paper found: the 1D model matches
the DEM ("1D"), or the DEM overturns in the y-z plane ("2D": the light-near-base starts, the
paper's section 7)."""

from __future__ import annotations

_BASE = {"chute.theta_deg": 25.0, "chute.h_min": 24.0}

#: one dict a case: the map keys, ``n_species``, ``label`` and the paper's ``verdict``
PAPER_CASES: list[dict] = [
    {**_BASE, "n_species": 2, "density_ratio": 2.0, "mixture.initial": "mixed",
     "mixture.composition": 0.5, "label": "1:2 mixed", "verdict": "1D"},
    {**_BASE, "n_species": 2, "density_ratio": 2.0, "mixture.initial": "mixed",
     "mixture.composition": 0.2, "label": "1:2 mixed, 20 % light", "verdict": "1D"},
    {**_BASE, "n_species": 2, "density_ratio": 2.0, "mixture.initial": "mixed",
     "mixture.composition": 0.8, "label": "1:2 mixed, 80 % light", "verdict": "1D"},
    {**_BASE, "n_species": 2, "density_ratio": 3.0, "mixture.initial": "mixed",
     "mixture.composition": 0.5, "label": "1:3 mixed", "verdict": "1D"},
    {**_BASE, "chute.theta_deg": 29.0, "n_species": 2, "density_ratio": 3.0,
     "mixture.initial": "mixed", "mixture.composition": 0.5, "label": "1:3 mixed, 29 deg",
     "verdict": "1D"},
    {**_BASE, "n_species": 2, "density_ratio": 1.5, "mixture.initial": "heavy-near-base",
     "mixture.composition": 0.5, "label": "1:1.5 heavy near base", "verdict": "1D"},
    {**_BASE, "n_species": 2, "density_ratio": 2.0, "mixture.initial": "light-near-base",
     "mixture.composition": 0.5, "label": "1:2 light near base", "verdict": "2D"},
    {**_BASE, "n_species": 3, "density_ratio": 3.0, "mixture.initial": "mixed",
     "label": "1:2:3 mixed", "verdict": "1D"},
    {**_BASE, "n_species": 3, "density_ratio": 3.0, "mixture.initial": "heavy-near-base",
     "label": "1:2:3 heavy near base", "verdict": "1D"},
    {**_BASE, "n_species": 3, "density_ratio": 3.0, "mixture.initial": "light-near-base",
     "label": "1:2:3 light near base", "verdict": "2D"},
]

__all__ = ["PAPER_CASES"]
