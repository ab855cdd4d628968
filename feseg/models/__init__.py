"""The models: the 1D column, the 2D (y-z) cross-section and the 3D box, on one base, with their
initial states."""
