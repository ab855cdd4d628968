"""The physics every model stands on: kinematics, the mu(I) rheology, segregation and diffusion,
the grains' fluctuations, the closure chain and the weak forms (nothing here knows a geometry)."""
