"""Stage 4, the compiled path: the pipeline generated to C, compiled once, cached on disk, called through ctypes.

Modules by concern: `kernels` (the SX kernels and their VM twin), `trig` (their sin/cos as plain arithmetic, the
same IEEE operations in the VM, the C and the lanes), `csource` (the C header, the driver loop and the
post-processing of CasADi's code), `lanes` (the per-step kernels again over vectors of designs, for `dlcc_many`),
`build` (compiler and on-disk cache), `runtime` (the ctypes wrapper and the
libraries loaded in this process), `backend` (which path evaluates a trajectory), `export` (`dlcc codegen`).

The pipeline is generated as five CasADi SX kernels and one hand-written C loop, so that one compiled library
serves every grid size m (map/mapaccum would fix m at generation time):

* ``setup``   (p, waypoints, durations, trial_load, stall, no_load) -> c, the trajectory-invariant values of the
  other kernels (parameter products, reciprocals, motor slopes, breakpoints), once per trajectory;
* ``point``   (q, t, p, ..., c) -> everything at one grid point: rates (eqs 8–9), det J_a, the residual, both
  Newton–Euler passes (eqs 10–15), wheel torques, speeds, and the load interval [c_lo, c_hi] with its reason code
  (eqs 16–22);
* ``fused``   the same plus the integrator step from that point (`chain.steps.hermite_step`: dt, the previous step and
  the previous point's rates as inputs) and whether that step must be an RK4 step instead (`Model.restart_expr`);
* ``substep`` the step alone, for the remaining substeps of a coarse grid; ``rk4`` one classical RK4 step.
* ``other``   (q, t, ..., the point's c_lo, c_hi, code, side, c) -> the load intervals of the point's other side
  (`Model.point_other`: the reference's side before an acceleration jump; at t = 0 and T the robot at rest),
  intersected with the point's (`limits.intersect_function`), and which side decided: called only at the points
  that ``point``/``fused`` flag (output ``jump``), and at T for the rest after the end when T is not on the grid.

The driver ``dlcc_trajectory(m, ...)`` walks the grid: at point k it calls ``fused`` with
dt = (t[k+1] − t[k]) / S (and ``rk4`` where a restart is due), then ``substep`` S − 1 times at ti = t[k] + i·dt,
exactly the time arithmetic of `Model.advance`, with S = `Model.substeps(m)`. Numeric parameters (robot, motors,
waypoints, durations, grid, trial load) are inputs, so the library depends on the model structure only. J_a is
solved by `block_solve` (block triangular form, then small blocks directly, QR inside larger irreducible blocks)
instead of one dense QR; see docs/design.md, "Code generation".
"""
