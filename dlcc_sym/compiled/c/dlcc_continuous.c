/* ---------------------------------------------------------------- dlcc_continuous.c (hand-written, dlcc_sym/compiled/c)
 * The continuous torque (the RMS of each motor's torque over the cycle, limits/continuous.py) reduced from
 * dlcc_trajectory's torques, and its meet with dlcc_capacity's per-point capacity (pipeline.capacity.with_path).
 * Only a model exported with continuous torques carries it (dlcc codegen); the sums are limits/continuous.py's, in
 * the same order, so the loads are the same bits from the same torques. */

/* [lo, hi] of the loads m >= 0 with a m^2 + b m + c <= limit^2 (lo > hi: none), as continuous.quadratic_interval */
static void dlcc_quadratic_interval(double a, double b, double c, double limit, double* lo, double* hi) {
  double d = c - limit * limit, disc, q, r1, r2, l, h;
  if (!(sqrt(a > 0.0 ? a : 0.0) > DLCC_LOAD_TORQUE_EPS * limit)) {  /* the load's RMS torque is rounding noise */
    *lo = d <= 0 ? 0.0 : HUGE_VAL; *hi = d <= 0 ? HUGE_VAL : 0.0;
    return;
  }
  disc = b * b - 4 * a * d;
  if (disc < 0) { *lo = HUGE_VAL; *hi = 0.0; return; }
  q = -(b + copysign(sqrt(disc), b)) / 2;  /* the cancellation-free pair of roots q/a, d/q */
  r1 = q / a;
  r2 = q != 0 ? d / q : 0.0;
  l = r2 < r1 ? r2 : r1;
  h = r2 > r1 ? r2 : r1;
  if (h < 0) { *lo = HUGE_VAL; *hi = 0.0; return; }
  *lo = 0.0 > l ? 0.0 : l; *hi = h;  /* Python's max(lo, 0.0) */
}

/* the trapezoidal rule's weight of grid point k of t[0..m-1] over [0, duration], as continuous.weights */
static double dlcc_weight(long long m, const double* t, double duration, long long k) {
  double w = 0.0, tail;
  if (m == 1) return duration;
  if (k + 1 < m) w += (t[k + 1] - t[k]) / 2;
  if (k > 0) w += (t[k] - t[k - 1]) / 2;
  if (k + 1 == m) {  /* the grid stops short of T: the last torque held over [t_m, T] */
    tail = duration - t[k];
    w += tail > 0.0 ? tail : 0.0;
  }
  return w;
}

int dlcc_continuous(long long m, const double* t, double duration, double* const* out, const double* continuous,
                    const double* dwell, const double* hold_nl, const double* hold_l, const int* counted,
                    double trial_load, dlcc_capacity_t* cap, double* lo, double* hi) {
  const double *tau_nl = out[DLCC_OUT_TAU_NL], *tau_l = out[DLCC_OUT_TAU_L];
  double cycle = dwell[0] + duration + dwell[1], m_hi = HUGE_VAL, m_lo = -HUGE_VAL, c_max, c_min;
  long long k;
  int j, any = 0, empty = 0, binding = -1, binds;
  if (m < 1) return 1;
  for (j = 0; j < DLCC_NJ; ++j) {
    double ll = 0.0, nl = 0.0, nn = 0.0, a, b, c, x, y, w;
    lo[j] = 0.0; hi[j] = HUGE_VAL;
    if (!isfinite(continuous[j])) continue;
    for (k = 0; k < m; ++k) {  /* the grid's sums, point by point (continuous.weighted_sum) */
      w = dlcc_weight(m, t, duration, k);
      x = tau_nl[k * DLCC_NJ + j];
      y = tau_l[k * DLCC_NJ + j] / trial_load;  /* per kg, as the evaluator divides the trial load's torque */
      ll += w * y * y; nl += w * x * y; nn += w * x * x;
    }
    a = (ll + (dwell[0] * hold_l[j] * hold_l[j] + dwell[1] * hold_l[DLCC_NJ + j] * hold_l[DLCC_NJ + j])) / cycle;
    b = 2 * (nl + (dwell[0] * hold_nl[j] * hold_l[j] + dwell[1] * hold_nl[DLCC_NJ + j] * hold_l[DLCC_NJ + j]))
        / cycle;
    c = (nn + (dwell[0] * hold_nl[j] * hold_nl[j] + dwell[1] * hold_nl[DLCC_NJ + j] * hold_nl[DLCC_NJ + j]))
        / cycle;
    dlcc_quadratic_interval(a, b, c, continuous[j], lo + j, hi + j);
    if (!counted[j]) continue;
    any = 1;
    if (binding < 0 || hi[j] < hi[binding]) binding = j;  /* the first smallest, as numpy's argmin */
    if (hi[j] < m_hi) m_hi = hi[j];
    if (lo[j] > m_lo) m_lo = lo[j];
    empty |= lo[j] > hi[j];
  }
  if (!any) return 0;  /* no counted motor with a continuous torque: the per-point capacity as it is */
  if (!(isfinite(hi[binding]) || lo[binding] > hi[binding])) binding = -1;
  c_max = m_hi / trial_load < cap->c_max ? m_hi / trial_load : cap->c_max;
  c_min = m_lo / trial_load > cap->c_min ? m_lo / trial_load : cap->c_min;
  binds = m_hi < cap->m_load || (empty && cap->m_load > 0);
  cap->m_load = c_min > c_max || empty ? 0.0 : (m_hi < cap->m_load ? m_hi : cap->m_load);
  cap->c_max = c_max; cap->c_min = c_min;
  if (binds) { cap->k = -1; cap->joint = binding; cap->side = 0; }
  return 0;
}
