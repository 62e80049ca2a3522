/* ---------------------------------------------------------------- dlcc_driver.h (hand-written, dlcc_sym/compiled/c)
 * What the scalar driver (dlcc_driver.c) and the lane drivers (dlcc_lanes.c) share. This model's sizes and inputs
 * come from the generated #defines above: DLCC_SZ_ARG, DLCC_SZ_RES, DLCC_SZ_IW, DLCC_SZ_W (the kernels' work
 * arrays), DLCC_NHOIST (the array of the hoisted invariant values c, at least 1) and DLCC_NHOISTED (their number),
 * and the lists of inputs DLCC_INVARIANT(F) (p, the task's, trial_load, the limits': what stays fixed along a
 * trajectory), DLCC_REFERENCE(F) (p, the task's: the reference path's) and DLCC_EXTRA(F) (the inputs after
 * no_load, dlcc_model.h), F(name, size) for each input in the kernels' order; the drivers name them as their C
 * parameters of the same names. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef DLCC_LANE_MIN
#define DLCC_LANE_MIN 2  /* the fewest designs run in lanes: a single one takes the scalar kernels */
#endif
#ifndef DLCC_PAD_MAX_M
/* a group that is not full is padded to DLCC_L lanes only on grids of at most this many points: there the
 * integration steps dominate and a lane costs ~0.45 of a scalar design (two designs padded to four: ~0.9 of two
 * scalar runs); on longer grids the lanes save less (~0.65 at m = 1e3, ~0.9 at 1e5, where the outputs' memory
 * traffic dominates) and two padded designs took 1.7x the scalar time at m = 1e5 (dlcc bench) */
#define DLCC_PAD_MAX_M 100
#endif

/* a kernel's inputs, for F(name, size) lists: arg[a++] = the input (the kernels' order, csource.check_inputs);
 * DLCC_ARG_OWN lane l's own in dlcc_many's stacked inputs */
#define DLCC_ARG(name, size) arg[a++] = name;
#define DLCC_ARG_OWN(name, size) arg[a++] = name + idx[l] * (size);
/* the inputs passed on: as they are, or design d's of the stacked ones */
#define DLCC_PASS(name, size) , name
#define DLCC_PASS_DESIGN(name, size) , name + d * (size)
/* dlcc_many's extra[i] as the inputs of their names (next_extra: extra's next) */
#define DLCC_FROM_EXTRA(name, size) const double* name = *next_extra++;

/* integrator steps per grid interval on an m-point grid (chain.steps.min_total_steps spread over the points) */
static long long dlcc_substeps(long long m) {
  long long points = m > 1 ? m : 1;
  long long s = (DLCC_MIN_TOTAL_STEPS + points - 1) / points;
  return s > 1 ? s : 1;
}
