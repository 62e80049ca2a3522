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

/* ---- the capacity reduction (pipeline/capacity.py: capacity, motion_codes), written once for the scalar pass
 * (dlcc_reduce: one design) and the lanes (dlcc_lane_reduce_point: DLCC_L designs in lockstep). Its state s has
 * the fields c_max, lo_ok_max (values), k, joint, side, broken, all_bad, n_unrealizable (whole numbers or truths);
 * the includer defines the types and their exact operations, which these macros expand to at the point of use:
 *   DLCC_R_V, DLCC_R_T   a value (double, dlcc_v) and a truth or small whole number (int: a truth 0 or 1;
 *                        dlcc_m: a mask 0 or -1)
 *   DLCC_R_VSEL(t, a, b), DLCC_R_MSEL(t, a, b)  a where the truth t holds, else b (values; whole numbers)
 *   DLCC_R_KEEP(t, x)   x where t holds, else +0.0
 *   DLCC_R_AND, DLCC_R_OR, DLCC_R_NOT   on truths; DLCC_R_ONES(t): 1 where t holds, else 0 (to count)
 *   DLCC_R_LT, DLCC_R_GT, DLCC_R_GE (values), DLCC_R_MLT, DLCC_R_MEQ (whole numbers): truths
 *   DLCC_R_S(x), DLCC_R_I(x)   a double, a whole number, as the state's type
 *   DLCC_R_NONFINITE(x)   x infinite or NaN;  DLCC_R_CODE_OK(code)   (int)code == DLCC_OK
 *   DLCC_R_INT(x)   a small whole number held in a double, as a whole number (truncated as (int) does) */
#define DLCC_REDUCE_START(s)                                                                                       \
  do {                                                                                                             \
    (s)->c_max = DLCC_R_S(HUGE_VAL); (s)->lo_ok_max = DLCC_R_S(-HUGE_VAL);                                         \
    (s)->k = DLCC_R_I(-1); (s)->joint = DLCC_R_I(-1); (s)->side = DLCC_R_I(0);                                     \
    (s)->broken = DLCC_R_I(0); (s)->all_bad = DLCC_R_NOT(DLCC_R_I(0)); (s)->n_unrealizable = DLCC_R_I(0);          \
  } while (0)

/* A point's motion code into motion from bad (a non-finite motion or torque), the task residual and J_a's
 * Hadamard ratio: NOT_FOLLOWED (sticky once the residual is too large or not finite: never back on the task),
 * NONFINITE, SINGULAR, or OK */
#define DLCC_REDUCE_MOTION(s, bad, resid, ratio, singular_tol, residual_tol, motion)                               \
  do {                                                                                                             \
    (s)->broken = DLCC_R_OR((s)->broken, DLCC_R_OR(DLCC_R_OR(bad, DLCC_R_NONFINITE(resid)),                        \
                                                   DLCC_R_GT(resid, DLCC_R_S(residual_tol))));                     \
    motion = DLCC_R_MSEL((s)->broken, DLCC_R_I(DLCC_NOT_FOLLOWED), DLCC_R_I(DLCC_OK));                             \
    motion = DLCC_R_MSEL(bad, DLCC_R_I(DLCC_NONFINITE), motion);                                                   \
    motion = DLCC_R_MSEL(DLCC_R_AND(DLCC_R_MEQ(motion, DLCC_R_I(DLCC_OK)),                                         \
                                    DLCC_R_NOT(DLCC_R_GE(ratio, DLCC_R_S(singular_tol)))),                         \
                         DLCC_R_I(DLCC_SINGULAR), motion);                                                         \
  } while (0)

/* Column j (counted) at point k: its interval [c_lo, c_hi], reason code and side, given the point's motion code.
 * A bad point (its motion's code or the column's) counts as unrealizable with c_hi 0 and no lower bound; the
 * smallest c_hi (the first point where it is smallest) decides, with its point, column and side; the admissible
 * points' largest c_lo is the lower bound. */
#define DLCC_REDUCE_COLUMN(s, kv, jv, motion, code, c_hi, c_lo, side_of)                                           \
  do {                                                                                                             \
    const DLCC_R_T ok_ = DLCC_R_AND(DLCC_R_MEQ(motion, DLCC_R_I(DLCC_OK)), DLCC_R_CODE_OK(code));                  \
    const DLCC_R_V hi_ = DLCC_R_KEEP(ok_, c_hi), lo_ = DLCC_R_VSEL(ok_, c_lo, DLCC_R_S(HUGE_VAL));                  \
    DLCC_R_T upd_, side_;                                                                                          \
    (s)->n_unrealizable += DLCC_R_ONES(DLCC_R_NOT(ok_));                                                           \
    (s)->all_bad = DLCC_R_AND((s)->all_bad, DLCC_R_NOT(ok_));                                                      \
    upd_ = DLCC_R_AND(ok_, DLCC_R_GT(lo_, (s)->lo_ok_max));                                                        \
    (s)->lo_ok_max = DLCC_R_VSEL(upd_, lo_, (s)->lo_ok_max);                                                       \
    upd_ = DLCC_R_OR(DLCC_R_MLT((s)->k, DLCC_R_I(0)), DLCC_R_LT(hi_, (s)->c_max));                                 \
    side_ = DLCC_R_INT(side_of);  /* read here: earlier, GCC schedules the lanes' loop ~2 instructions longer */ \
    (s)->c_max = DLCC_R_VSEL(upd_, hi_, (s)->c_max);                                                               \
    (s)->k = DLCC_R_MSEL(upd_, kv, (s)->k);                                                                        \
    (s)->joint = DLCC_R_MSEL(upd_, jv, (s)->joint);                                                                \
    (s)->side = DLCC_R_MSEL(upd_, side_, (s)->side);                                                              \
  } while (0)

/* One design's capacity from the reduction's end state (any: some column counted), as capacity.capacity ends */
static inline void dlcc_reduce_end(dlcc_capacity_t* cap, int any, double c_max, long long k, int joint, int side,
                                   int all_bad, double lo_ok_max, long long n_unrealizable, double trial_load) {
  double c_min;
  cap->m_load = HUGE_VAL; cap->c_max = HUGE_VAL; cap->c_min = 0.0; cap->k = -1; cap->joint = -1; cap->side = 0;
  cap->n_unrealizable = n_unrealizable;
  if (!any) return;  /* no counted column: no limit */
  cap->c_max = c_max; cap->k = k; cap->joint = joint; cap->side = side;
  c_min = all_bad ? 0.0 : lo_ok_max;  /* no admissible point: no lower bound, as capacity.capacity() */
  cap->c_min = c_min;
  cap->m_load = c_min <= c_max ? c_max * trial_load : 0.0;
}
