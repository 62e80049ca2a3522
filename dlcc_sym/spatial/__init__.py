"""Spatial serial arms: `urdf` (a serial arm from a URDF: chain, composite inertias, limits; the shipped URDFs in
data/) and `rnea` (its symbolic Newton–Euler with gravity on a moving root, forward kinematics). Conventions:
docs/design.md, "Spatial arms"."""
