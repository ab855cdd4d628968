"""Analyses on top of the models: the linear stability of column states to cross-slope modes
and the dispersion scans of `feseg stability`."""
