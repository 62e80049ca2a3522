
/* ---------------------------------------------------------------- dlcc_continuous.h (hand-written, dlcc_sym/compiled/c)
 * The continuous torque, in a model exported with continuous torques (dlcc codegen on such a config).
 *
 * Only dlcc_continuous counts it. dlcc_capacity, dlcc_reduce, dlcc_many and dlcc_reduce_lanes reduce the per-point
 * limits alone: their m_load is the load without the continuous torque, larger where a motor's RMS decides. Call
 * dlcc_continuous on each design's outputs and capacity after them (with dlcc_many, give it `out`: the RMS reads
 * the per-point torques), as main.c does after dlcc_capacity. */

/* The continuous-torque limit of dlcc_trajectory's outputs `out` on the grid t[0..m-1] over [0, duration] (s), met
 * with the per-point capacity `cap` (dlcc_capacity's, updated in place), as the evaluator does
 * (limits/continuous.py, pipeline.capacity.with_path): per motor j (DLCC_NJ: arm joints, wheel_right, wheel_left)
 * its continuous torque continuous[j] (N m; NaN: none), mean(tau^2) = (sum_k w_k tau_k^2 + dwell[0] hold(0)^2 +
 * dwell[1] hold(T)^2) / (dwell[0] + duration + dwell[1]) with tau = tau_nl + m tau_l/trial_load, w_k the
 * trapezoidal rule's weights (the last point held over [t_m, T] where the grid stops short of T), and the admissible
 * loads lo[j]..hi[j] (kg, written; lo > hi: none; 0..HUGE_VAL without a continuous torque). The holding torques at
 * rest are inputs: hold_nl[j] and hold_l[j] in the start pose q(0), hold_nl[DLCC_NJ + j] and hold_l[DLCC_NJ + j] in
 * the end pose q(T) (N m, and N m per kg of load at the tool point; the model's Newton-Euler at zero rates, which
 * the library's kernels do not give: results.json's hold_tau_nl and hold_tau_l, or zeros without dwells). A motor
 * counts where counted[j] != 0 (dlcc_capacity's first DLCC_NJ columns). Where it decides m_load, cap->k = -1 (no
 * point), cap->joint the binding motor and cap->side 0. Returns 0, or 1 if m < 1. */
int dlcc_continuous(long long m, const double* t, double duration, double* const* out, const double* continuous,
                    const double* dwell, const double* hold_nl, const double* hold_l, const int* counted,
                    double trial_load, dlcc_capacity_t* cap, double* lo, double* hi);
