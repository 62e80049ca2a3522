/* ---------------------------------------------------------------- dlcc_api.h (hand-written, dlcc_sym/compiled/c)
 * The library's functions and the capacity's type, after this model's sizes, outputs, reason codes and DLCC_EXTRA
 * above. */

/* a parameter of dlcc_trajectory for each input after no_load: DLCC_EXTRA(DLCC_PARAM) */
#define DLCC_PARAM(name, size) , const double* name

/* Evaluate the whole trajectory on the grid t[0..m-1] (s) from the start configuration q0 (DLCC_NQ):
 * p (DLCC_NP), waypoints (DLCC_NX x (DLCC_SEGMENTS+1), column-major), durations (DLCC_SEGMENTS, s),
 * trial_load (kg), stall torques and no-load speeds (DLCC_NJ each), then this model's inputs after no_load
 * (DLCC_EXTRA above, in its order). Writes out[0..DLCC_N_OUT-1] (see enum dlcc_output). Returns 0, or 1 if m < 1. */
int dlcc_trajectory(long long m, const double* q0, const double* t, const double* p, const double* waypoints,
                    const double* durations, double trial_load, const double* stall,
                    const double* no_load DLCC_EXTRA(DLCC_PARAM), double* const* out);

typedef struct {
  double m_load;   /* kg, the maximum allowable load (0 if unrealizable, HUGE_VAL with no counted joint) */
  double c_max;    /* m_load / trial_load */
  double c_min;    /* smallest admissible load coefficient */
  long long k;     /* 0-based grid index of the limit (-1 with no counted column) */
  int joint;       /* 0-based capacity column of the limit (a motor, then the support's columns) */
  int side;        /* which side decided (limits.SIDE_CODES): -1 before, +1 after an acceleration jump, -2 at rest
                      before the start, +2 at rest after the end; 0 the point itself */
  long long n_unrealizable;  /* counted (point, column) pairs that are unrealizable */
} dlcc_capacity_t;

/* Reduce dlcc_trajectory's outputs to m_load (eqs 23-25), as capacity.capacity(): counted[j] != 0 (DLCC_NC) for
 * the columns that limit the load (the paper: the arm joints), the singular and residual tolerances of Options. */
int dlcc_capacity(long long m, double* const* out, const int* counted, double singular_tol, double residual_tol,
                  double trial_load, dlcc_capacity_t* cap);

/* The same, also writing each point's motion code (DLCC_OK, DLCC_SINGULAR, DLCC_NOT_FOLLOWED, DLCC_NONFINITE) into
 * motion_code[0..m-1] unless it is NULL. */
int dlcc_reduce(long long m, double* const* out, const int* counted, double singular_tol, double residual_tol,
                double trial_load, dlcc_capacity_t* cap, long long* motion_code);

/* dlcc_trajectory then dlcc_reduce for `designs` parameter sets of this structure on grids of m points: the inputs
 * of design d follow those of design d-1 (q0 + d*DLCC_NQ, t + d*m, p + d*DLCC_NP, ..., trial_load[d]); extra[i] the
 * inputs after no_load (DLCC_EXTRA's i-th) likewise; out + d*DLCC_N_OUT its outputs, cap[d] its capacity,
 * motion_code + d*m its motion codes. out NULL: no per-point output is written, only cap (motion_code may be NULL
 * then, or always); a design left alone outside a lane group then borrows a block of its own (malloc). Returns 0,
 * 2 if that allocation fails, or the first non-zero return code. */
int dlcc_many(long long designs, long long m, const double* q0, const double* t, const double* p,
              const double* waypoints, const double* durations, const double* trial_load, const double* stall,
              const double* no_load, const double* const* extra, double* const* out, const int* counted,
              double singular_tol, double residual_tol, dlcc_capacity_t* cap, long long* motion_code);
