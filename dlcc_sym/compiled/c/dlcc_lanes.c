/* ---------------------------------------------------------------- dlcc_lanes.c (hand-written, dlcc_sym/compiled/c)
 * The lane drivers: the point lanes of one trajectory (dlcc_point_lanes, for dlcc_trajectory) and DLCC_L designs
 * in lockstep (dlcc_lane_group, for dlcc_many), with the capacity reduction in lanes. They call the lane kernels
 * dlcc_v_step, dlcc_v_substep and dlcc_v_post generated above (compiled/lanes.py) and the scalar kernels for the
 * rare steps; this model's sizes come from the generated #defines: DLCC_NCUT (the step's cut values), the tile
 * of the point outputs from det on (DLCC_T_<OUTPUT> its first vector, DLCC_NTILE its size, DLCC_TILE(F) each
 * output's F(NAME)), and the inputs' lists of dlcc_driver.c (DLCC_INVARIANT, DLCC_REFERENCE, DLCC_EXTRA). */
#ifdef DLCC_LANES
#if defined(DLCC_CUT_STRIDE) && DLCC_CUT_STRIDE != DLCC_L
#error "the step kernel's cut stride is not the lane width"
#endif

#define DLCC_COUNT(name, size) + 1
#define DLCC_NINV (0 DLCC_INVARIANT(DLCC_COUNT))  /* the trajectory-invariant inputs */
#define DLCC_TILE_AT(name) tile + DLCC_T_##name,

/* The point outputs from det on of the DLCC_L grid points k0.. of one trajectory in lanes (the post kernel: fused's
 * instructions for them, the values it shares with the step taken from the step kernel's cut output, lane l of
 * cv for point k0 + l): from their q (out[0]) and t, written lane by lane into the outputs (and into a tile of lane
 * vectors, unused here). inv: the invariant inputs (p, task, trial load, limits, c) as lane vectors. Each lane
 * gets the bits of the scalar fused kernel at its point. */
static void dlcc_point_lanes(long long k0, const double* t, const dlcc_v* cv, const dlcc_v* const* inv,
                             double* const* out) {
  dlcc_v q[DLCC_NQ], tk, tile[DLCC_NTILE];
  double* dst[(DLCC_N_OUT - 3) * DLCC_L];
  const dlcc_v* varg[7 + DLCC_NINV + 2];  /* q, t, five integrator inputs post does not read, inv, cv */
  dlcc_v* vres[] = {DLCC_TILE(DLCC_TILE_AT)};
  int r, l;
  for (r = 0; r < DLCC_NQ; ++r) {
#define DLCC_E(l) out[0][(k0 + l) * DLCC_NQ + r]
    q[r] = DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
  }
#define DLCC_E(l) t[k0 + l]
  tk = DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
  for (r = 0; r < DLCC_N_OUT - 3; ++r)
    for (l = 0; l < DLCC_L; ++l) dst[r * DLCC_L + l] = out[3 + r] + l * dlcc_out_rows[3 + r];
  varg[0] = q; varg[1] = &tk;
  for (r = 2; r < 7; ++r) varg[r] = 0;
  for (r = 0; r <= DLCC_NINV; ++r) varg[7 + r] = inv[r];
  varg[8 + DLCC_NINV] = cv;
  dlcc_v_post(varg, vres, dst, k0);
}

static void dlcc_gather(dlcc_v* to, const double* from, long long stride, int n, const long long* idx) {
  int e;
  for (e = 0; e < n; ++e) {
#define DLCC_E(l) from[idx[l] * stride + e]
    to[e] = DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
  }
}

/* dlcc_reduce's running state, lane by lane (masks: all bits set for true) */
typedef struct {
  dlcc_v c_max, lo_ok_max;
  dlcc_m k, joint, side, broken, all_bad, n_unrealizable;
} dlcc_lane_cap;

static inline dlcc_m dlcc_msplat(long long x) { dlcc_m v = {0}; return v + x; }
static inline dlcc_m dlcc_msel(dlcc_m k, dlcc_m a, dlcc_m b) { return (k & a) | (~k & b); }
static inline dlcc_v dlcc_vsel(dlcc_m k, dlcc_v a, dlcc_v b) { return (dlcc_v)((k & (dlcc_m)a) | (~k & (dlcc_m)b)); }
/* infinite or NaN: all exponent bits set */
static inline dlcc_m dlcc_vnonfinite(dlcc_v x) {
  const dlcc_m e = dlcc_msplat(0x7ff0000000000000LL);
  return ((dlcc_m)x & e) == e;
}

/* the reduction's operations on DLCC_L designs in lockstep (lane vectors and masks; DLCC_REDUCE_* in dlcc_driver.h):
 * comparisons and selects only, so each lane's capacity is the bits of dlcc_reduce on its design's outputs */
#define DLCC_R_V dlcc_v
#define DLCC_R_T dlcc_m
#define DLCC_R_VSEL(t, a, b) dlcc_vsel(t, a, b)
#define DLCC_R_MSEL(t, a, b) dlcc_msel(t, a, b)
#define DLCC_R_KEEP(t, x) ((dlcc_v)((dlcc_m)(x) & (t)))  /* +0.0 where not t */
#define DLCC_R_AND(a, b) ((a) & (b))
#define DLCC_R_OR(a, b) ((a) | (b))
#define DLCC_R_NOT(t) (~(t))
#define DLCC_R_ONES(t) ((t) & dlcc_msplat(1))
#define DLCC_R_LT(a, b) ((dlcc_m)((a) < (b)))
#define DLCC_R_GT(a, b) ((dlcc_m)((a) > (b)))
#define DLCC_R_GE(a, b) ((dlcc_m)((a) >= (b)))
#define DLCC_R_MLT(a, b) ((a) < (b))
#define DLCC_R_MEQ(a, b) ((a) == (b))
#define DLCC_R_S(x) DLCC_SPLAT(x)
#define DLCC_R_I(x) dlcc_msplat(x)
#define DLCC_R_NONFINITE(x) dlcc_vnonfinite(x)
/* (int)code == DLCC_OK (0): -1 < code < 1; NaN is not (x86 converts it to INT_MIN) */
#define DLCC_R_CODE_OK(code) ((dlcc_m)((code) > DLCC_SPLAT(-1.0)) & (dlcc_m)((code) < DLCC_SPLAT(1.0)))
#define DLCC_R_INT(x) __builtin_convertvector(x, dlcc_m)  /* a small whole number: (int) per lane */

static void dlcc_lane_reduce_start(dlcc_lane_cap* s) { DLCC_REDUCE_START(s); }

/* Point k of each lane (its q, rates and tile), as one iteration of dlcc_reduce's loop: returns the motion codes */
static inline dlcc_m dlcc_lane_reduce_point(dlcc_lane_cap* s, long long k, const dlcc_v* q, const dlcc_v* qd,
                                            const dlcc_v* qdd, const dlcc_v* tile, const int* counted,
                                            double singular_tol, double residual_tol) {
  dlcc_m bad = dlcc_msplat(0), motion;
  const dlcc_m kv = dlcc_msplat(k);
  int r, j;
  for (r = 0; r < DLCC_NQ; ++r) bad |= dlcc_vnonfinite(q[r]) | dlcc_vnonfinite(qd[r]) | dlcc_vnonfinite(qdd[r]);
  for (r = 0; r < DLCC_NJ; ++r) bad |= dlcc_vnonfinite(tile[DLCC_T_TAU_NL + r]);
  for (r = 0; r < DLCC_NJ; ++r) bad |= dlcc_vnonfinite(tile[DLCC_T_TAU_L + r]);
  DLCC_REDUCE_MOTION(s, bad, tile[DLCC_T_RESIDUAL], tile[DLCC_T_DET_RATIO], singular_tol, residual_tol, motion);
  for (j = 0; j < DLCC_NC; ++j) {
    if (!counted[j]) continue;
    DLCC_REDUCE_COLUMN(s, kv, dlcc_msplat(j), motion, tile[DLCC_T_CODE + j], tile[DLCC_T_C_HI + j],
                       tile[DLCC_T_C_LO + j], tile[DLCC_T_SIDE + j]);
  }
  return motion;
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

/* Each lane's capacity, as dlcc_reduce ends */
static void dlcc_lane_reduce_end(const dlcc_lane_cap* s, const int* counted, const long long* idx,
                                 const double* trial_load, dlcc_capacity_t* cap) {
  int j, l, any = 0;
  for (j = 0; j < DLCC_NC; ++j) any |= counted[j] != 0;
  for (l = 0; l < DLCC_L; ++l)
    dlcc_reduce_end(cap + idx[l], any, s->c_max[l], s->k[l], (int)s->joint[l], (int)s->side[l], s->all_bad[l] != 0,
                    s->lo_ok_max[l], s->n_unrealizable[l], trial_load[idx[l]]);
}

#define DLCC_LANE_INPUT(name, size) in_##name,
#define DLCC_LANE_DECL(name, size) dlcc_v in_##name[size];
#define DLCC_LANE_GATHER(name, size) dlcc_gather(in_##name, name, size, size, idx);

/* Lane l's limits at grid point kk intersected with another side's at pose ql, time tis (the other kernel, as
 * dlcc_other_at), in the tile and, unless ol (lane l's outputs) is NULL, in its design's outputs. Inline: called
 * at the rests of every design, a call of its own was ~80 instructions more per design than the code in place. */
static inline void dlcc_lane_other(int l, long long kk, const double* ql, double tis, const long long* idx,
                                   const double* p, const double* waypoints, const double* durations,
                                   const double* trial_load, const double* stall,
                                   const double* no_load DLCC_EXTRA(DLCC_PARAM), const double* cs, dlcc_v* tile,
                                   double* const* ol) {
  const casadi_real* arg[DLCC_SZ_ARG];
  casadi_real* res[DLCC_SZ_RES];
  casadi_int iw[DLCC_SZ_IW];
  casadi_real w[DLCC_SZ_W];
  double other[4][DLCC_NC], lim[4][DLCC_NC];
  int r, a = 0;
  for (r = 0; r < DLCC_NC; ++r) {
    lim[0][r] = tile[DLCC_T_C_LO + r][l]; lim[1][r] = tile[DLCC_T_C_HI + r][l];
    lim[2][r] = tile[DLCC_T_CODE + r][l]; lim[3][r] = tile[DLCC_T_SIDE + r][l];
  }
  arg[a++] = ql; arg[a++] = &tis; DLCC_INVARIANT(DLCC_ARG_OWN)
  arg[a++] = lim[0]; arg[a++] = lim[1]; arg[a++] = lim[2]; arg[a++] = lim[3]; arg[a++] = cs;
  for (r = 0; r < 4; ++r) res[r] = other[r];
  dlcc_other(arg, res, iw, w, 0);
  for (r = 0; r < DLCC_NC; ++r) {
    tile[DLCC_T_C_LO + r][l] = other[0][r]; tile[DLCC_T_C_HI + r][l] = other[1][r];
    tile[DLCC_T_CODE + r][l] = other[2][r]; tile[DLCC_T_SIDE + r][l] = other[3][r];
    if (ol) {
      ol[DLCC_OUT_C_LO][kk * DLCC_NC + r] = other[0][r]; ol[DLCC_OUT_C_HI][kk * DLCC_NC + r] = other[1][r];
      ol[DLCC_OUT_CODE][kk * DLCC_NC + r] = other[2][r]; ol[DLCC_OUT_SIDE][kk * DLCC_NC + r] = other[3][r];
    }
  }
}

/* dlcc_trajectory then dlcc_reduce for the DLCC_L designs idx[0..DLCC_L-1] (as dlcc_many lays them out) in
 * lockstep: the step, post and substep kernels in lanes, each lane the bits of the scalar kernel; the rare steps
 * (the setup, an RK4 restart, the last point, a point's other side) by the scalar kernels themselves, for the
 * lanes whose own flags ask for them. Each point's outputs go to a tile of lane vectors, which the capacity
 * reduction reads in lanes (dlcc_lane_reduce_point: dlcc_reduce's decisions, lane by lane), and, unless out is
 * NULL, lane by lane into the designs' outputs as the kernels compute them (out NULL: only cap is written;
 * motion_code may be NULL too). A design may fill two lanes (padding): it writes the same bits twice. */
static void dlcc_lane_group(long long m, const long long* idx, const double* q0, const double* t, const double* p,
                            const double* waypoints, const double* durations, const double* trial_load,
                            const double* stall, const double* no_load, const double* const* extra,
                            double* const* out, const int* counted, double singular_tol, double residual_tol,
                            dlcc_capacity_t* cap, long long* motion_code) {
  const double* const* next_extra = extra;
  DLCC_EXTRA(DLCC_FROM_EXTRA)
  DLCC_INVARIANT(DLCC_LANE_DECL)
  const casadi_real* arg[DLCC_SZ_ARG];
  casadi_real* res[DLCC_SZ_RES];
  casadi_int iw[DLCC_SZ_IW];
  casadi_real w[DLCC_SZ_W];
  double cs[DLCC_L][DLCC_NHOIST], qs[DLCC_NQ], ql[DLCC_NQ], rk[DLCC_NQ], dts, tis;
  double pt[2 * DLCC_NQ + DLCC_NTILE];  /* the scalar point kernel's outputs (qdot, qddot, the tile's) */
  dlcc_v c[DLCC_NHOIST], q[DLCC_NQ], qa[DLCC_NQ], qb[DLCC_NQ], fp[DLCC_NQ], gp[DLCC_NQ], fa[DLCC_NQ], ga[DLCC_NQ];
  dlcc_v qd[DLCC_NQ], qdd[DLCC_NQ];  /* the rates at the point */
  dlcc_v cv[DLCC_NCUT];  /* the step's cut values, read by post */
  dlcc_v tile[DLCC_NTILE];  /* the point's outputs from det on */
  dlcc_v tk = DLCC_ZERO, tn = DLCC_ZERO, dt, dtp = DLCC_ZERO, history = DLCC_ZERO, restart, ti, sv, tend;
  int tail[DLCC_L];  /* the lanes whose grid stops short of T */
  dlcc_lane_cap state;
  dlcc_m motion;
  double* dst[(DLCC_N_OUT - 1) * DLCC_L];  /* lane l's output r+1: dst[r*DLCC_L + l] */
  double* const* sdst = out ? dst : 0;  /* the lane kernels' scattered writes: none without outputs */
  double* const* o[DLCC_L];
  const double* tl[DLCC_L];  /* lane l's grid */
  double* o0[DLCC_L];  /* lane l's q */
  long long kk, i, s = dlcc_substeps(m);
  int r, l, e, jumps, a;
  (void)next_extra;
  for (l = 0; l < DLCC_L; ++l) {
    tl[l] = t + idx[l] * m;
    o[l] = out ? out + idx[l] * DLCC_N_OUT : 0;
    o0[l] = out ? o[l][0] : 0;
    for (r = 0; r < DLCC_N_OUT - 1; ++r) dst[r * DLCC_L + l] = out ? o[l][r + 1] : 0;
  }
  DLCC_INVARIANT(DLCC_LANE_GATHER)
  for (l = 0; l < DLCC_L; ++l) {  /* the trajectory-invariant values, by the scalar setup kernel */
    a = 0;
    DLCC_INVARIANT(DLCC_ARG_OWN)
    res[0] = cs[l];
    dlcc_setup(arg, res, iw, w, 0);
  }
  for (e = 0; e < DLCC_NHOIST; ++e) {
#define DLCC_E(l) cs[l][e]
    c[e] = DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
  }
  dlcc_gather(q, q0, DLCC_NQ, DLCC_NQ, idx);
  for (r = 0; r < DLCC_NQ; ++r) { fp[r] = DLCC_ZERO; gp[r] = DLCC_ZERO; }
  dlcc_lane_reduce_start(&state);
  sv = DLCC_SPLAT((double)s);
  for (kk = 0; kk < m; ++kk) {
#define DLCC_E(l) tl[l][kk]
    tk = DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
    if (out)
      for (r = 0; r < DLCC_NQ; ++r) dlcc_scatter(o0, kk * DLCC_NQ + r, q[r]);
    if (kk + 1 < m) {
#define DLCC_E(l) tl[l][kk + 1]
      tn = DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
      dt = (tn - tk) / sv;
      if (kk == 0) dtp = dt;
      {
        const dlcc_v* varg[] = {q, &tk, &dt, &dtp, &history, fp, gp, DLCC_INVARIANT(DLCC_LANE_INPUT) c};
        dlcc_v* vres[] = {qd, qdd, qa, &restart, cv};
        dlcc_v_step(varg, vres, sdst, kk);  /* qdot, qddot: the designs' outputs 1, 2 (with outputs) */
      }
      {
        const dlcc_v* varg[] = {q, &tk, 0, 0, 0, 0, 0, DLCC_INVARIANT(DLCC_LANE_INPUT) c, cv};
        dlcc_v* vres[] = {DLCC_TILE(DLCC_TILE_AT)};
        dlcc_v_post(varg, vres, sdst ? sdst + 2 * DLCC_L : 0, kk);  /* the point's other outputs, from det on */
      }
      for (l = 0; l < DLCC_L; ++l)
        if (restart[l] != 0.0) {  /* this lane's step is an RK4 step: the scalar kernel, as dlcc_trajectory */
          dts = dt[l];
          for (r = 0; r < DLCC_NQ; ++r) ql[r] = q[r][l];
          a = 0;
          arg[a++] = ql; arg[a++] = tl[l] + kk; arg[a++] = &dts; DLCC_REFERENCE(DLCC_ARG_OWN) arg[a++] = cs[l];
          res[0] = rk;
          dlcc_rk4(arg, res, iw, w, 0);
          for (r = 0; r < DLCC_NQ; ++r) qa[r][l] = rk[r];
        }
      for (r = 0; r < DLCC_NQ; ++r) { fp[r] = qd[r]; gp[r] = qdd[r]; }
      dtp = dt;
      history = DLCC_SPLAT(1.0);
      for (i = 1; i < s; ++i) {
        ti = tk + (double)i * dt;
        {
          const dlcc_v* varg[] = {qa, &ti, &dt, &dtp, &history, fp, gp, DLCC_REFERENCE(DLCC_LANE_INPUT) c};
          dlcc_v* vres[] = {qb, &restart, fa, ga};
          dlcc_v_substep(varg, vres, 0, 0);
        }
        for (l = 0; l < DLCC_L; ++l)
          if (restart[l] != 0.0) {
            dts = dt[l]; tis = ti[l];
            for (r = 0; r < DLCC_NQ; ++r) qs[r] = qa[r][l];
            a = 0;
            arg[a++] = qs; arg[a++] = &tis; arg[a++] = &dts; DLCC_REFERENCE(DLCC_ARG_OWN) arg[a++] = cs[l];
            res[0] = rk;
            dlcc_rk4(arg, res, iw, w, 0);
            for (r = 0; r < DLCC_NQ; ++r) qb[r][l] = rk[r];
          }
        for (r = 0; r < DLCC_NQ; ++r) { qa[r] = qb[r]; fp[r] = fa[r]; gp[r] = ga[r]; }
      }
    } else {
      for (l = 0; l < DLCC_L; ++l) {  /* the last point: the scalar point kernel per design */
        for (r = 0; r < DLCC_NQ; ++r) ql[r] = q[r][l];
        if (l == 0 || idx[l] != idx[l - 1]) {
          a = 0;
          arg[a++] = ql; arg[a++] = tl[l] + kk; DLCC_INVARIANT(DLCC_ARG_OWN) arg[a++] = cs[l];
          for (r = 1, e = 0; r < DLCC_N_OUT; e += dlcc_out_rows[r], ++r) res[r - 1] = pt + e;
          dlcc_point(arg, res, iw, w, 0);
        }  /* else a padding lane: the same design's bits again */
        for (r = 0; r < DLCC_NQ; ++r) { qd[r][l] = pt[r]; qdd[r][l] = pt[DLCC_NQ + r]; }
        for (e = 0; e < DLCC_NTILE; ++e) tile[e][l] = pt[2 * DLCC_NQ + e];
        if (out)
          for (r = 1, e = 0; r < DLCC_N_OUT; ++r)
            for (i = 0; i < dlcc_out_rows[r]; ++i, ++e) o[l][r][kk * dlcc_out_rows[r] + i] = pt[e];
      }
    }
    for (l = 0, jumps = 0; l < DLCC_L; ++l) jumps |= tile[DLCC_T_JUMP][l] != 0.0;
    if (jumps)
      for (l = 0; l < DLCC_L; ++l) {  /* a second side (a jump, a rest): that lane's, as dlcc_trajectory */
        if (tile[DLCC_T_JUMP][l] == 0.0) continue;
        for (r = 0; r < DLCC_NQ; ++r) ql[r] = q[r][l];
        dlcc_lane_other(l, kk, ql, tk[l], idx, p, waypoints, durations, trial_load, stall,
                        no_load DLCC_EXTRA(DLCC_PASS), cs[l], tile, o[l]);
      }
    if (kk + 1 == m) {  /* Model.tail_expr: where the grid stops short of T, the rest after the end in q(T) */
      for (e = 0, tend = DLCC_ZERO; e < DLCC_SEGMENTS; ++e) tend = tend + in_durations[e];
      for (l = 0, jumps = 0; l < DLCC_L; ++l) {
        tail[l] = tk[l] < tend[l] - DLCC_JUMP_TOL * tend[l];
        jumps |= tail[l];
      }
      if (jumps) {  /* one more interval of s steps from the last point, in lanes (dlcc_trajectory's tail) */
        for (r = 0; r < DLCC_NQ; ++r) qa[r] = q[r];
        dt = (tend - tk) / sv;
        for (i = 0; i < s; ++i) {
          ti = tk + (double)i * dt;
          {
            const dlcc_v* varg[] = {qa, &ti, &dt, &dtp, &history, fp, gp, DLCC_REFERENCE(DLCC_LANE_INPUT) c};
            dlcc_v* vres[] = {qb, &restart, fa, ga};
            dlcc_v_substep(varg, vres, 0, 0);
          }
          for (l = 0; l < DLCC_L; ++l)
            if (tail[l] && restart[l] != 0.0) {
              dts = dt[l]; tis = ti[l];
              for (r = 0; r < DLCC_NQ; ++r) qs[r] = qa[r][l];
              a = 0;
              arg[a++] = qs; arg[a++] = &tis; arg[a++] = &dts; DLCC_REFERENCE(DLCC_ARG_OWN) arg[a++] = cs[l];
              res[0] = rk;
              dlcc_rk4(arg, res, iw, w, 0);
              for (r = 0; r < DLCC_NQ; ++r) qb[r][l] = rk[r];
            }
          for (r = 0; r < DLCC_NQ; ++r) { qa[r] = qb[r]; fp[r] = fa[r]; gp[r] = ga[r]; }
          dtp = dt;
          history = DLCC_SPLAT(1.0);
        }
        for (l = 0; l < DLCC_L; ++l) {
          if (!tail[l]) continue;
          for (r = 0; r < DLCC_NQ; ++r) ql[r] = qa[r][l];
          dlcc_lane_other(l, kk, ql, tend[l], idx, p, waypoints, durations, trial_load, stall,
                          no_load DLCC_EXTRA(DLCC_PASS), cs[l], tile, o[l]);
        }
      }
    }
    motion = dlcc_lane_reduce_point(&state, kk, q, qd, qdd, tile, counted, singular_tol, residual_tol);
    if (motion_code)
      for (l = 0; l < DLCC_L; ++l) motion_code[idx[l] * m + kk] = motion[l];
    if (kk + 1 < m)
      for (r = 0; r < DLCC_NQ; ++r) q[r] = qa[r];
  }
  dlcc_lane_reduce_end(&state, counted, idx, trial_load, cap);
}

/* For tests: the reduction in lanes on DLCC_L designs' outputs as dlcc_trajectory writes them (design l's from
 * out + l * DLCC_N_OUT): cap[l] and motion_code[l * m ..] are dlcc_reduce's answer for each. */
int dlcc_reduce_lanes(long long m, double* const* out, const int* counted, double singular_tol, double residual_tol,
                      const double* trial_load, dlcc_capacity_t* cap, long long* motion_code) {
  dlcc_lane_cap state;
  dlcc_v q[DLCC_NQ], qd[DLCC_NQ], qdd[DLCC_NQ], tile[DLCC_NTILE];
  dlcc_m motion;
  long long k, idx[DLCC_L];
  int l, r, e, i;
  if (m < 1) return 1;
  for (l = 0; l < DLCC_L; ++l) idx[l] = l;
  dlcc_lane_reduce_start(&state);
  for (k = 0; k < m; ++k) {
    for (l = 0; l < DLCC_L; ++l) {
      double* const* o = out + l * DLCC_N_OUT;
      for (r = 0; r < DLCC_NQ; ++r) {
        q[r][l] = o[0][k * DLCC_NQ + r]; qd[r][l] = o[1][k * DLCC_NQ + r]; qdd[r][l] = o[2][k * DLCC_NQ + r];
      }
      for (r = 3, e = 0; r < DLCC_N_OUT; ++r)
        for (i = 0; i < dlcc_out_rows[r]; ++i, ++e) tile[e][l] = o[r][k * dlcc_out_rows[r] + i];
    }
    motion = dlcc_lane_reduce_point(&state, k, q, qd, qdd, tile, counted, singular_tol, residual_tol);
    for (l = 0; l < DLCC_L; ++l) motion_code[l * m + k] = motion[l];
  }
  dlcc_lane_reduce_end(&state, counted, idx, trial_load, cap);
  return 0;
}
#else
int dlcc_lane_width(void) { return 0; }
#endif
