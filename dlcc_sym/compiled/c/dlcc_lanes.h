/* ---------------------------------------------------------------- dlcc_lanes.h (hand-written, dlcc_sym/compiled/c)
 * lanes: DLCC_L designs in lockstep, the vector types and their exact operations (compiled/lanes.py writes the
 * kernels over them). GCC vector extensions (gcc, clang); elsewhere, or with -DDLCC_NO_LANES, DLCC_LANES stays
 * undefined and dlcc_many runs the scalar kernels. */
#if (defined(__GNUC__) || defined(__clang__)) && !defined(DLCC_NO_LANES)
#define DLCC_LANES 1
/* 4 lanes in one 256-bit register with AVX, else 2 in one SSE2 register (the bits are the same either way;
 * 8 lanes with AVX-512 measured no faster on a Skylake-SP) */
#if defined(__AVX__)
#define DLCC_L 4
#define DLCC_SPLAT(x) ((dlcc_v){x, x, x, x})
/* a vector of e(0), e(1), ... for a function-like macro e of the lane (built in registers) */
#define DLCC_LANES_OF(e) ((dlcc_v){e(0), e(1), e(2), e(3)})
#else
#define DLCC_L 2
#define DLCC_SPLAT(x) ((dlcc_v){x, x})
#define DLCC_LANES_OF(e) ((dlcc_v){e(0), e(1)})
#endif
typedef double dlcc_v __attribute__((vector_size(8 * DLCC_L)));
typedef long long dlcc_m __attribute__((vector_size(8 * DLCC_L)));
#define DLCC_ZERO ((dlcc_v){0})

static inline dlcc_v dlcc_b2d(dlcc_m k) { return (dlcc_v)(k & (dlcc_m)DLCC_SPLAT(1.0)); }
static inline dlcc_v dlcc_keep(dlcc_v x, dlcc_m k) { return (dlcc_v)((dlcc_m)x & k); }
static inline dlcc_v dlcc_vfabs(dlcc_v x) { return (dlcc_v)((dlcc_m)x & ~(dlcc_m)DLCC_SPLAT(-0.0)); }
/* floor is exact: one rounding instruction on the vector where the CPU has one (9: toward -inf, no inexact
 * exception; the builtins of gcc's and clang's _mm256_floor_pd/_mm_floor_pd, without their ~1 s headers), else
 * floor per lane */
#if defined(__AVX__)
static inline dlcc_v dlcc_vfloor(dlcc_v x) { return __builtin_ia32_roundpd256(x, 9); }
#elif defined(__SSE4_1__)
static inline dlcc_v dlcc_vfloor(dlcc_v x) { return __builtin_ia32_roundpd(x, 9); }
#else
static inline dlcc_v dlcc_vfloor(dlcc_v x) {
#define DLCC_E(l) floor(x[l])
  return DLCC_LANES_OF(DLCC_E);
#undef DLCC_E
}
#endif
static inline int dlcc_all(dlcc_m k) {
  int l;
  for (l = 0; l < DLCC_L; ++l) if (!k[l]) return 0;
  return 1;
}
static inline int dlcc_any(dlcc_v x) {
  int l;
  for (l = 0; l < DLCC_L; ++l) if (x[l] != 0.0) return 1;
  return 0;
}
static inline void dlcc_scatter(double* const* to, long long at, dlcc_v x) {
  int l;
  for (l = 0; l < DLCC_L; ++l) to[l][at] = x[l];
}
#endif
