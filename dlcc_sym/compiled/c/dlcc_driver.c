/* ---------------------------------------------------------------- dlcc_driver.c (hand-written, dlcc_sym/compiled/c)
 * The scalar driver: the trajectory loop over CasADi's kernels (dlcc_trajectory), the capacity reduction
 * (dlcc_reduce, dlcc_capacity) and the designs' loop (dlcc_many). This model's sizes come from the generated
 * #defines above it in dlcc_model.c (see dlcc_driver.h). */

/* Point k's limits intersected with another side's (the other kernel at pose q, time tq): the side before an
 * acceleration jump, or the robot at rest at t = 0 or T (the rest after the end also in the end pose q(T) where the
 * grid stops short of T). */
static void dlcc_other_at(long long k, const double* q, const double* tq, const double* p, const double* waypoints,
                          const double* durations, const double* trial_load, const double* stall,
                          const double* no_load DLCC_EXTRA(DLCC_PARAM), const double* c, double* const* out) {
  const casadi_real* arg[DLCC_SZ_ARG];
  casadi_real* res[DLCC_SZ_RES];
  casadi_int iw[DLCC_SZ_IW];
  casadi_real w[DLCC_SZ_W];
  casadi_real other[4][DLCC_NC];  /* the other kernel's outputs, copied into out afterwards */
  casadi_real* lim[4];
  int r, a = 0;
  lim[0] = out[DLCC_OUT_C_LO] + k * DLCC_NC; lim[1] = out[DLCC_OUT_C_HI] + k * DLCC_NC;
  lim[2] = out[DLCC_OUT_CODE] + k * DLCC_NC; lim[3] = out[DLCC_OUT_SIDE] + k * DLCC_NC;
  arg[a++] = q; arg[a++] = tq; DLCC_INVARIANT(DLCC_ARG)
  arg[a++] = lim[0]; arg[a++] = lim[1]; arg[a++] = lim[2]; arg[a++] = lim[3]; arg[a++] = c;
  for (r = 0; r < 4; ++r) res[r] = other[r];
  dlcc_other(arg, res, iw, w, 0);
  for (r = 0; r < 4 * DLCC_NC; ++r) lim[r / DLCC_NC][r % DLCC_NC] = other[r / DLCC_NC][r % DLCC_NC];
}

/* Point k's outputs from det on by the scalar kernels: with `whole`, the point kernel (all of them, from q and t);
 * then, where the point has a second side (an acceleration jump, the rest at t = 0 or T), the limits intersected
 * with that side's. */
static void dlcc_point_at(long long k, int whole, const double* t, const double* p, const double* waypoints,
                          const double* durations, const double* trial_load, const double* stall,
                          const double* no_load DLCC_EXTRA(DLCC_PARAM), const double* c, double* const* out) {
  const casadi_real* arg[DLCC_SZ_ARG];
  casadi_real* res[DLCC_SZ_RES];
  casadi_int iw[DLCC_SZ_IW];
  casadi_real w[DLCC_SZ_W];
  const double* qk = out[0] + k * DLCC_NQ;
  int r, a = 0;
  if (whole) {
    arg[a++] = qk; arg[a++] = t + k; DLCC_INVARIANT(DLCC_ARG) arg[a++] = c;
    for (r = 1; r < DLCC_N_OUT; ++r) res[r - 1] = out[r] + k * dlcc_out_rows[r];
    dlcc_point(arg, res, iw, w, 0);
  }
  if (out[DLCC_OUT_JUMP][k] != 0.0)
    dlcc_other_at(k, qk, t + k, p, waypoints, durations, trial_load, stall, no_load DLCC_EXTRA(DLCC_PASS), c, out);
}

#ifdef DLCC_POINT_LANES
/* dlcc_trajectory's invariant inputs as lane vectors lv_<name> for the point lanes: declared, listed, set */
#define DLCC_LV_DECL(name, size) dlcc_v lv_##name[size];
#define DLCC_LV(name, size) lv_##name,
#define DLCC_LV_SPLAT(name, size) for (r = 0; r < (size); ++r) lv_##name[r] = DLCC_SPLAT((name)[r]);
#endif

/* The trajectory: the integration point by point (the step kernel, RK4 restarts, substeps); with lanes
 * (DLCC_POINT_LANES) the point outputs of each DLCC_L points by the post kernel in lanes once their q is known,
 * the fewer than DLCC_L left and the last point by the scalar point kernel; without, the fused kernel does both at
 * each point. The same bits either way. */
int dlcc_trajectory(long long m, const double* q0, const double* t, const double* p, const double* waypoints,
                    const double* durations, double trial_load_kg, const double* stall,
                    const double* no_load DLCC_EXTRA(DLCC_PARAM), double* const* out) {
  const casadi_real* arg[DLCC_SZ_ARG];
  casadi_real* res[DLCC_SZ_RES];
  casadi_int iw[DLCC_SZ_IW];
  casadi_real w[DLCC_SZ_W];
  casadi_real qa[DLCC_NQ], qb[DLCC_NQ], fp[DLCC_NQ], gp[DLCC_NQ], fa[DLCC_NQ], ga[DLCC_NQ];
  casadi_real dt, dtp = 0.0, ti, history = 0.0, restart, tend, c[DLCC_NHOIST];
  const double* trial_load = &trial_load_kg;
  long long k, i, s;
  int r, a = 0;
#ifdef DLCC_POINT_LANES
  dlcc_v cuts[DLCC_NCUT];  /* the step kernel's cut values of the points done.., point done + l in lane l */
  DLCC_INVARIANT(DLCC_LV_DECL)  /* the invariant inputs as lane vectors */
  dlcc_v lv_c[DLCC_NHOIST];
  const dlcc_v* inv[] = {DLCC_INVARIANT(DLCC_LV) lv_c};
  long long done = 0;  /* the points before `done` have their outputs */
#endif
  if (m < 1) return 1;
  s = dlcc_substeps(m);
  DLCC_INVARIANT(DLCC_ARG)
  res[0] = c;
  dlcc_setup(arg, res, iw, w, 0);  /* the trajectory-invariant values, once */
#ifdef DLCC_POINT_LANES
  DLCC_INVARIANT(DLCC_LV_SPLAT)
  for (r = 0; r < DLCC_NHOISTED; ++r) lv_c[r] = DLCC_SPLAT(c[r]);
#endif
  for (r = 0; r < DLCC_NQ; ++r) { out[0][r] = q0[r]; fp[r] = 0.0; gp[r] = 0.0; }
  for (k = 0; k < m; ++k) {
    double* qk = out[0] + k * DLCC_NQ;
    if (k + 1 < m) {
      dt = (t[k + 1] - t[k]) / (casadi_real)s;
      if (k == 0) dtp = dt;  /* any finite value: history 0 makes the first step an RK4 step */
      a = 0;
      arg[a++] = qk; arg[a++] = t + k; arg[a++] = &dt; arg[a++] = &dtp; arg[a++] = &history; arg[a++] = fp;
      arg[a++] = gp; DLCC_INVARIANT(DLCC_ARG) arg[a++] = c;
#ifdef DLCC_POINT_LANES
      res[0] = out[DLCC_OUT_QDOT] + k * DLCC_NQ; res[1] = out[DLCC_OUT_QDDOT] + k * DLCC_NQ;
      res[2] = qa; res[3] = &restart; res[4] = (double*)cuts + (k - done);
      dlcc_step(arg, res, iw, w, 0);
#else
      for (r = 1; r < DLCC_N_OUT; ++r) res[r - 1] = out[r] + k * dlcc_out_rows[r];
      res[DLCC_N_OUT - 1] = qa;
      res[DLCC_N_OUT] = &restart;
      dlcc_fused(arg, res, iw, w, 0);
#endif
      if (restart != 0.0) {
        a = 0;
        arg[a++] = qk; arg[a++] = t + k; arg[a++] = &dt; DLCC_REFERENCE(DLCC_ARG) arg[a++] = c;
        res[0] = qa;
        dlcc_rk4(arg, res, iw, w, 0);
      }
      for (r = 0; r < DLCC_NQ; ++r) {
        fp[r] = out[DLCC_OUT_QDOT][k * DLCC_NQ + r];
        gp[r] = out[DLCC_OUT_QDDOT][k * DLCC_NQ + r];
      }
      dtp = dt;
      history = 1.0;
      for (i = 1; i < s; ++i) {
        ti = t[k] + (casadi_real)i * dt;
        a = 0;
        arg[a++] = qa; arg[a++] = &ti; arg[a++] = &dt; arg[a++] = &dtp; arg[a++] = &history; arg[a++] = fp;
        arg[a++] = gp; DLCC_REFERENCE(DLCC_ARG) arg[a++] = c;
        res[0] = qb; res[1] = &restart; res[2] = fa; res[3] = ga;
        dlcc_substep(arg, res, iw, w, 0);
        if (restart != 0.0) {
          a = 0;
          arg[a++] = qa; arg[a++] = &ti; arg[a++] = &dt; DLCC_REFERENCE(DLCC_ARG) arg[a++] = c;
          res[0] = qb;
          dlcc_rk4(arg, res, iw, w, 0);
        }
        for (r = 0; r < DLCC_NQ; ++r) { qa[r] = qb[r]; fp[r] = fa[r]; gp[r] = ga[r]; }
      }
      for (r = 0; r < DLCC_NQ; ++r) qk[DLCC_NQ + r] = qa[r];
#ifdef DLCC_POINT_LANES
      if (k + 1 - done == DLCC_L) {  /* DLCC_L points with their q and cut values: their outputs in lanes */
        dlcc_point_lanes(done, t, cuts, inv, out);
        for (; done <= k; ++done)
          if (out[DLCC_OUT_JUMP][done] != 0.0)
            dlcc_point_at(done, 0, t, p, waypoints, durations, trial_load, stall, no_load DLCC_EXTRA(DLCC_PASS), c,
                          out);
      }
#else
      dlcc_point_at(k, 0, t, p, waypoints, durations, trial_load, stall, no_load DLCC_EXTRA(DLCC_PASS), c, out);
#endif
    } else {
#ifdef DLCC_POINT_LANES
      for (; done < k; ++done)  /* fewer than DLCC_L points left: the scalar point kernel */
        dlcc_point_at(done, 1, t, p, waypoints, durations, trial_load, stall, no_load DLCC_EXTRA(DLCC_PASS), c, out);
#endif
      dlcc_point_at(k, 1, t, p, waypoints, durations, trial_load, stall, no_load DLCC_EXTRA(DLCC_PASS), c, out);
      for (r = 0, tend = 0.0; r < DLCC_SEGMENTS; ++r) tend += durations[r];  /* T, as Model.segment_edges */
      if (t[k] < tend - DLCC_JUMP_TOL * tend) {  /* Model.tail_expr: the rest after the end in the pose q(T), by
                                                    one more interval of s steps as every other (Model.advance) */
        for (r = 0; r < DLCC_NQ; ++r) qa[r] = qk[r];
        dt = (tend - t[k]) / (casadi_real)s;
        for (i = 0; i < s; ++i) {
          ti = t[k] + (casadi_real)i * dt;
          a = 0;
          arg[a++] = qa; arg[a++] = &ti; arg[a++] = &dt; arg[a++] = &dtp; arg[a++] = &history; arg[a++] = fp;
          arg[a++] = gp; DLCC_REFERENCE(DLCC_ARG) arg[a++] = c;
          res[0] = qb; res[1] = &restart; res[2] = fa; res[3] = ga;
          dlcc_substep(arg, res, iw, w, 0);
          if (restart != 0.0) {
            a = 0;
            arg[a++] = qa; arg[a++] = &ti; arg[a++] = &dt; DLCC_REFERENCE(DLCC_ARG) arg[a++] = c;
            res[0] = qb;
            dlcc_rk4(arg, res, iw, w, 0);
          }
          for (r = 0; r < DLCC_NQ; ++r) { qa[r] = qb[r]; fp[r] = fa[r]; gp[r] = ga[r]; }
          dtp = dt;
          history = 1.0;
        }
        dlcc_other_at(k, qa, &tend, p, waypoints, durations, trial_load, stall, no_load DLCC_EXTRA(DLCC_PASS), c,
                      out);
      }
    }
  }
  return 0;
}

/* 1 if one of v[0..n-1] is infinite or NaN (all exponent bits set): a branch-free test the compiler vectorises */
static unsigned long long dlcc_nonfinite(const double* v, int n) {
  unsigned long long bad = 0, b;
  int r;
  for (r = 0; r < n; ++r) {
    memcpy(&b, v + r, sizeof b);
    bad |= (b & 0x7ff0000000000000ULL) == 0x7ff0000000000000ULL;
  }
  return bad;
}

/* the motion and the torques of point k finite */
static int dlcc_all_finite(double* const* out, long long k) {
  unsigned long long bad = 0;
  bad |= dlcc_nonfinite(out[DLCC_OUT_Q] + k * DLCC_NQ, DLCC_NQ);
  bad |= dlcc_nonfinite(out[DLCC_OUT_QDOT] + k * DLCC_NQ, DLCC_NQ);
  bad |= dlcc_nonfinite(out[DLCC_OUT_QDDOT] + k * DLCC_NQ, DLCC_NQ);
  bad |= dlcc_nonfinite(out[DLCC_OUT_TAU_NL] + k * DLCC_NJ, DLCC_NJ);
  bad |= dlcc_nonfinite(out[DLCC_OUT_TAU_L] + k * DLCC_NJ, DLCC_NJ);
  return !bad;
}

/* the reduction's operations on one design (scalars; DLCC_REDUCE_* in dlcc_driver.h) */
#define DLCC_R_V double
#define DLCC_R_T int
#define DLCC_R_VSEL(t, a, b) ((t) ? (a) : (b))
#define DLCC_R_MSEL(t, a, b) ((t) ? (a) : (b))
#define DLCC_R_KEEP(t, x) ((t) ? (x) : 0.0)
#define DLCC_R_AND(a, b) ((a) & (b))
#define DLCC_R_OR(a, b) ((a) | (b))
#define DLCC_R_NOT(t) (!(t))
#define DLCC_R_ONES(t) (t)
#define DLCC_R_LT(a, b) ((a) < (b))
#define DLCC_R_GT(a, b) ((a) > (b))
#define DLCC_R_GE(a, b) ((a) >= (b))
#define DLCC_R_MLT(a, b) ((a) < (b))
#define DLCC_R_MEQ(a, b) ((a) == (b))
#define DLCC_R_S(x) (x)
#define DLCC_R_I(x) (x)
#define DLCC_R_NONFINITE(x) (!isfinite(x))
#define DLCC_R_CODE_OK(code) ((int)(code) == DLCC_OK)
#define DLCC_R_INT(x) ((int)(x))

typedef struct {
  double c_max, lo_ok_max;
  long long k, n_unrealizable;
  int joint, side, broken, all_bad;
} dlcc_reduce_state;

int dlcc_reduce(long long m, double* const* out, const int* counted, double singular_tol, double residual_tol,
                double trial_load, dlcc_capacity_t* cap, long long* motion_code) {
  /* the running minimum in a local state (cap and motion_code could alias it for the compiler), written at the end */
  const double *c_lo = out[DLCC_OUT_C_LO], *c_hi = out[DLCC_OUT_C_HI], *codes = out[DLCC_OUT_CODE];
  const double *sides = out[DLCC_OUT_SIDE];
  const double *residual = out[DLCC_OUT_RESIDUAL], *det_ratio = out[DLCC_OUT_DET_RATIO];
  dlcc_reduce_state state, *s = &state;
  long long k;
  int j, any = 0;
  for (j = 0; j < DLCC_NC; ++j) any |= counted[j] != 0;
  DLCC_REDUCE_START(s);
  if (m < 1) {
    dlcc_reduce_end(cap, 0, 0.0, -1, -1, 0, 1, 0.0, 0, trial_load);
    return 1;
  }
  for (k = 0; k < m; ++k) {
    int motion, bad = !dlcc_all_finite(out, k);
    DLCC_REDUCE_MOTION(s, bad, residual[k], det_ratio[k], singular_tol, residual_tol, motion);
    if (motion_code) motion_code[k] = motion;
    for (j = 0; j < DLCC_NC; ++j) {
      long long at = k * DLCC_NC + j;
      if (!counted[j]) continue;
      DLCC_REDUCE_COLUMN(s, k, j, motion, codes[at], c_hi[at], c_lo[at], sides[at]);
    }
  }
  dlcc_reduce_end(cap, any, s->c_max, s->k, s->joint, s->side, s->all_bad, s->lo_ok_max, s->n_unrealizable,
                  trial_load);
  return 0;
}
#undef DLCC_R_V
#undef DLCC_R_T
#undef DLCC_R_VSEL
#undef DLCC_R_MSEL
#undef DLCC_R_KEEP
#undef DLCC_R_AND
#undef DLCC_R_OR
#undef DLCC_R_NOT
#undef DLCC_R_ONES
#undef DLCC_R_LT
#undef DLCC_R_GT
#undef DLCC_R_GE
#undef DLCC_R_MLT
#undef DLCC_R_MEQ
#undef DLCC_R_S
#undef DLCC_R_I
#undef DLCC_R_NONFINITE
#undef DLCC_R_CODE_OK
#undef DLCC_R_INT

int dlcc_capacity(long long m, double* const* out, const int* counted, double singular_tol, double residual_tol,
                  double trial_load, dlcc_capacity_t* cap) {
  return dlcc_reduce(m, out, counted, singular_tol, residual_tol, trial_load, cap, 0);
}

/* dlcc_trajectory for design d of dlcc_many's stacked inputs, into o (its DLCC_N_OUT outputs) */
static int dlcc_one(long long d, long long m, const double* q0, const double* t, const double* p,
                    const double* waypoints, const double* durations, const double* trial_load, const double* stall,
                    const double* no_load, const double* const* extra, double* const* o) {
  const double* const* next_extra = extra;
  DLCC_EXTRA(DLCC_FROM_EXTRA)
  (void)next_extra;
  return dlcc_trajectory(m, q0 + d * DLCC_NQ, t + d * m, p + d * DLCC_NP,
                         waypoints + d * DLCC_NX * (DLCC_SEGMENTS + 1), durations + d * DLCC_SEGMENTS, trial_load[d],
                         stall + d * DLCC_NJ, no_load + d * DLCC_NJ DLCC_EXTRA(DLCC_PASS_DESIGN), o);
}

int dlcc_many(long long designs, long long m, const double* q0, const double* t, const double* p,
              const double* waypoints, const double* durations, const double* trial_load, const double* stall,
              const double* no_load, const double* const* extra, double* const* out, const int* counted,
              double singular_tol, double residual_tol, dlcc_capacity_t* cap, long long* motion_code) {
  long long d = 0, e, end;
  int rc;
  if (m < 1) return 1;
  while (d < designs) {  /* DLCC_L designs at a time in lanes, each lane's capacity reduced as it goes; a remainder
                            on the scalar kernels (padded on short grids, DLCC_PAD_MAX_M, and always without
                            outputs: then the padding costs no memory traffic) */
#ifdef DLCC_LANES
    end = d + DLCC_L < designs ? d + DLCC_L : designs;
    if (end - d == DLCC_L || (end - d >= DLCC_LANE_MIN && (m <= DLCC_PAD_MAX_M || !out))) {
      long long idx[DLCC_L];
      int l;
      for (l = 0; l < DLCC_L; ++l) idx[l] = d + l < end ? d + l : end - 1;  /* padding repeats the last design */
      dlcc_lane_group(m, idx, q0, t, p, waypoints, durations, trial_load, stall, no_load, extra, out, counted,
                      singular_tol, residual_tol, cap, motion_code);
      d = end;
      continue;
    }
#else
    end = designs;
#endif
    for (e = d; e < end; ++e) {  /* one design on the scalar kernels, then its capacity (outputs in cache) */
      double* scratch = 0;
      double* own[DLCC_N_OUT];
      double* const* o = out ? out + e * DLCC_N_OUT : own;
      if (!out) {  /* no outputs wanted: this design's in a block of its own, freed after its reduction */
        long long at = 0;
        int r;
        for (r = 0; r < DLCC_N_OUT; ++r) at += dlcc_out_rows[r];
        scratch = (double*)malloc(sizeof(double) * (size_t)(at * m));
        if (!scratch) return 2;
        for (r = 0, at = 0; r < DLCC_N_OUT; at += dlcc_out_rows[r] * m, ++r) own[r] = scratch + at;
      }
      rc = dlcc_one(e, m, q0, t, p, waypoints, durations, trial_load, stall, no_load, extra, o);
      if (!rc)
        rc = dlcc_reduce(m, o, counted, singular_tol, residual_tol, trial_load[e], cap + e,
                         motion_code ? motion_code + e * m : 0);
      free(scratch);
      if (rc) return rc;
    }
    d = end;
  }
  return 0;
}
