"""Stage 1, the model: what the robot is and how it may move.

`robot` (parameters: links, motors, base), `support` (the support polygon), `kinematics` (geometry, the no-slip
row), `dynamics` (Newton–Euler), `redundancy` (the redundancy families: add yours here), `timelaw` (the time laws),
`correction` (B-spline corrections of the redundancy variables). Imports nothing from a later stage.
"""
