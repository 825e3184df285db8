// The posture QP's interior-point method as one CUDA kernel, one warp per problem, with an
// XLA FFI handler (vfi_jax/qp/backends/cuda.py builds, loads and calls it; docs/qp.md, "The CUDA
// kernel").
//
// It is vfi_jax/qp/backends/pallas.py (the fused Pallas kernel, itself vfi_jax.qp.ipm.IPM step for
// step for the posture structure) ported step for step: the same start, Mehrotra predictor-corrector,
// stopping and infeasibility tests, shifted retries of a non-finite step, the saved iterate,
// the same statuses and iteration counts (up to rounding: the benchmark's first 8,192 problems
// agree in status, their iterations to 3). The layout and the order of work differ:
//
//   * one warp (32 lanes) solves one problem; lane j holds velocity q̇_j (n <= 32; lanes
//     j >= n are padded velocities with H = 1 and no rows or bounds, so they stay 0), and
//     the m rows are dealt out MR per lane (row r = lane + 32 k, k < MR; rows >= m are
//     padded: W = 0, soft = 0, p_s = 1, unbounded);
//   * W (m x n, rows of n | 1 words), A (p x n) and the Cholesky factor L of each iteration
//     (n rows of 33 words) sit in the warp's shared memory: odd strides, so lane-strided and
//     lane-contiguous reads are both free of bank conflicts (19.7 KB a warp for n = 25,
//     m = 64); H (symmetric) is read from global memory, lane i reading its column i
//     (coalesced): shared memory then allows 11 warps a multiprocessor (one a block);
//   * n is a compile-time constant (QP_N); the loops of the products with W and H and of the
//     substitutions are unrolled 4-5 times (QP_ROLL), the Newton matrix's fully, and the
//     predictor and corrector are two passes of one loop: the iteration's code is then small
//     enough for the instruction cache (measured: stalls for instructions were most of the
//     time of a fully unrolled build);
//   * the reduced Newton matrix K = H + Wᵀ diag(ω) W + AᵀA/δ + diag(d_q + reg): its product
//     Wᵀ diag(ω) W on the FP64 tensor cores (mma m8n8k4, the lower 8 x 8 tiles), through
//     shared memory into registers, lane i holding row i (n values, every index a
//     compile-time constant), and factored there column by column (right-looking; one
//     square root and one division a column, for 1 / L[j][j]; each lane writes its entry of
//     the column to shared memory, where the others read it); the substitutions read L[i][j] (forward) and
//     L[j][i] (backward) from there, multiplying by the reciprocal of the diagonal where
//     pallas.py divides (1-ulp differences);
//   * the residuals of an iterate are computed once, after the step that made it, and carried;
//   * every reduction over a problem's vector (sums, norms, step lengths) is a butterfly of
//     __shfl_xor_sync, so every lane holds the same value and the warp branches as one;
//   * each warp stops at its own convergence.
//
// Build (qp/backends/cuda.py): nvcc -O3 -arch=sm_90 -std=c++17 -shared -Xcompiler -fPIC -Xptxas -v
//   -I<jax.ffi.include_dir()> -DQP_N=<n> -DQP_MR=<rows per lane> -DQP_P=<equalities>
//   -DQP_H_SHARED=<0|1> -DQP_SHIFT_GROWTH=<IPMSettings.shift_growth> [-DQP_MAXRREG=R -maxrregcount=R];
//   no fast math. The method's other constants (IPMSettings) are the handler's attributes.
//   scripts/qp_cuda_driver.cu includes this file with QP_STANDALONE (the kernel alone, for profilers).
// Exports the FFI handlers qp_ipm_f64 and qp_ipm_f32 (same kernel, float64 and float32).
// One file of some 850 lines: the kernel, its warp helpers and the handler are one translation
// unit (the driver and the host emulation include it whole), and the kernel's steps read in
// the order of pallas.py's.

#include <cfloat>
#include <cmath>
#include <cstdint>

#ifdef QP_HOST_EMULATION  // checks on a CPU: a header emulating the warp (a thread per lane)
#include QP_HOST_EMULATION
#else
#include <cuda_runtime.h>
#ifndef QP_STANDALONE  // scripts/qp_cuda_driver.cu includes the kernel alone, for profilers
#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;
#endif
#endif

#ifndef QP_MR
#define QP_MR 2  // rows per lane: m <= 32 * QP_MR
#endif
#ifndef QP_P
#define QP_P 1  // equalities (p <= QP_P; padded rows are zero)
#endif
#ifndef QP_N
#define QP_N 25  // velocities n (<= 32): a compile-time constant (loop bounds, register arrays)
#endif
#ifndef QP_ROLL
#define QP_ROLL 1  // 1: the loops of the products and substitutions unrolled 4-5 times, not fully
                   // (the iteration's code then fits the instruction cache better)
#endif
#ifndef QP_SHIFT_GROWTH
#define QP_SHIFT_GROWTH 100  // the dynamic shift's factor at each failure and finite step (IPMSettings)
#endif
#ifndef QP_H_SHARED
#define QP_H_SHARED 0  // 1: H in shared memory too (padded 32 x 32); 0: read from global memory
                       // (measured on an H100: 0 is 1.2-1.3x faster, shared memory sets the warps per SM)
#endif

namespace {

constexpr unsigned FULL = 0xffffffffu;
constexpr int LD = 33;  // shared-memory row stride of L and A (words of T)

// Words of T in one warp's shared memory for n velocities: W (32 MR rows of n | 1 words: an
// odd stride), L (n rows of LD), A (P rows of LD), and H (32 rows of LD) with QP_H_SHARED.
__host__ __device__ inline int smem_words(int n, int mr, int p, int h_shared) {
  return 32 * mr * (n | 1) + n * LD + p * LD + 32 * LD * h_shared;
}

// Statuses (qp.Status)
constexpr int SOLVED = 0, MAX_ITER = 1, P_INF = 2, D_INF = 3, NUM_ERR = 5;

template <typename T> struct Lim;
template <> struct Lim<double> {
  static __device__ double eps() { return DBL_EPSILON; }
  static __device__ double tiny() { return DBL_MIN; }
};
template <> struct Lim<float> {
  static __device__ float eps() { return FLT_EPSILON; }
  static __device__ float tiny() { return FLT_MIN; }
};

// Per-call constants, computed in Python from IPMSettings exactly as the Pallas kernel computes them.
struct Consts {
  double tol, reg, delta, max_shift, tol_inf, theta, theta2, first_shift, step_fraction;
  int max_iter, warm;
};

template <typename T> __device__ __forceinline__ T bcast(T v, int src) { return __shfl_sync(FULL, v, src); }

// jnp.maximum / jnp.minimum: NaN if either is NaN (fmax/fmin would drop it)
template <typename T> __device__ __forceinline__ T nmax(T a, T b) { return (a > b || a != a) ? a : b; }
template <typename T> __device__ __forceinline__ T nmin(T a, T b) { return (a < b || a != a) ? a : b; }

template <typename T> __device__ __forceinline__ T wsum(T v) {
#pragma unroll
  for (int o = 16; o; o >>= 1) v += __shfl_xor_sync(FULL, v, o);
  return v;
}
template <typename T> __device__ __forceinline__ T wmax(T v) {
#pragma unroll
  for (int o = 16; o; o >>= 1) v = nmax(v, __shfl_xor_sync(FULL, v, o));
  return v;
}
template <typename T> __device__ __forceinline__ T wmin(T v) {
#pragma unroll
  for (int o = 16; o; o >>= 1) v = nmin(v, __shfl_xor_sync(FULL, v, o));
  return v;
}
__device__ __forceinline__ int wsum_i(int v) {
#pragma unroll
  for (int o = 16; o; o >>= 1) v += __shfl_xor_sync(FULL, v, o);
  return v;
}

__device__ __forceinline__ double tabs(double v) { return fabs(v); }
__device__ __forceinline__ float tabs(float v) { return fabsf(v); }
// 1 / √v, each step correctly rounded: CUDA's rsqrt (within 1 ulp, 6 % faster in all) sent one of
// the benchmark's first 8,192 problems to NUMERICAL_ERROR where the XLA path solves it
__device__ __forceinline__ double trsqrt(double v) { return 1.0 / sqrt(v); }
__device__ __forceinline__ float trsqrt(float v) { return 1.0f / sqrtf(v); }

// D = A B + D for one 8 x 8 x 4 float64 tile on the tensor cores (PTX mma.m8n8k4 .f64; sm_80+):
// lane (g, t) = (lane / 4, lane % 4) gives A[g][t] and B[t][g] and holds D[g][2t], D[g][2t + 1]
__device__ __forceinline__ void mma_m8n8k4(double (&d)[2], double a, double b) {
#ifdef QP_HOST_EMULATION
  qp_mma_m8n8k4(d, a, b);
#else
  asm("mma.sync.aligned.m8n8k4.row.col.f64.f64.f64.f64 {%0, %1}, {%2}, {%3}, {%0, %1};"
      : "+d"(d[0]), "+d"(d[1])
      : "d"(a), "d"(b));
#endif
}

template <typename T> __device__ __forceinline__ bool finite(T v) { return (v - v) == T(0); }

// One problem's iterate as this lane holds it. Row groups are one array of NG = 2 MR + 1
// entries per lane: [0, MR) the VFI rows (W q̇ − soft·s), MR the velocity bound of q̇_lane,
// (MR, 2 MR] the slack bounds (s). y (the P equality multipliers) is held by every lane.
template <typename T, int MR, int P> struct State {
  static constexpr int NG = 2 * MR + 1;
  T xq, xs[MR], y[P];
  T zu[NG], zl[NG], tu[NG], tl[NG];
};

template <typename T, int MR, int P> struct Res {
  static constexpr int NG = 2 * MR + 1;
  T r_dq, r_ds[MR], r_e[P], r_u[NG], r_l[NG], gap;
  int status;
};

template <typename T, int MR, int P> struct Solver {
  static constexpr int NG = 2 * MR + 1;
  using St = State<T, MR, P>;
  using Rs = Res<T, MR, P>;

  // shared memory of this warp
  const T* Ws;  // (32 MR, WLD): W, zero-padded rows
  const T* Hg;  // (n, n): H in global memory (symmetric: lane i reads column i, coalesced)
  const T* Hs;  // (32, LD): H padded with the identity, in shared memory (QP_H_SHARED)
  T* Ls;        // (n, LD): this iteration's Cholesky factor (row i, column j), zero above
  const T* As;  // (P, LD): A, zero-padded
  static constexpr int n = QP_N, WLD = QP_N | 1;  // W's row stride: odd
  static constexpr int UR = QP_ROLL ? 4 : 32, UC = QP_ROLL ? 5 : QP_N;  // unrolling: rows, columns
  static constexpr int NT = (QP_N + 7) / 8, NTILES = NT * (NT + 1) / 2;  // K's 8 x 8 tiles: per side, lower
  int lane, m;
  // data held by this lane
  T q, obj0, q_scale, n_act, a[P], b[P], soft[MR], ps[MR];
  bool up[NG], dn[NG];
  T hi0[NG], lo0[NG];
  // constants
  T tol, reg, delta, inv_delta, tol_inf, eps;
  // the factorisation of the current Newton matrix
  T sigma[MR], couple[MR], dinv;  // dinv: 1 / L[lane][lane] (1 on padded lanes)

  // ---- products with the structure (kkt.Posture): x = (q̇, s), Cx = W q̇ − soft·s ----
  __device__ void Wx(T v, T out[MR]) const {  // (W v)_r, rows r of this lane
#pragma unroll
    for (int k = 0; k < MR; ++k) out[k] = T(0);
#pragma unroll UC
    for (int j = 0; j < n; ++j) {
      T vj = bcast(v, j);
#pragma unroll
      for (int k = 0; k < MR; ++k) out[k] += Ws[(lane + 32 * k) * WLD + j] * vj;
    }
  }
  __device__ T WTz(const T z[MR]) const {  // (Wᵀ z)_lane
    T acc = T(0);
#pragma unroll
    for (int k = 0; k < MR; ++k) {
#pragma unroll UR
      for (int rr = 0; rr < 32; ++rr) {
        int r = 32 * k + rr;
        if (r >= m) break;
        T wr = lane < n ? Ws[r * WLD + lane] : T(0);
        acc += wr * bcast(z[k], rr);
      }
    }
    return acc;
  }
  __device__ T h_at(int j) const {  // H[lane][j] (j < n; 0 on padded lanes)
#if QP_H_SHARED
    return Hs[lane * LD + j];
#else
    return lane < n ? Hg[j * n + lane] : T(0);
#endif
  }
  __device__ T Hx(T v) const {  // (H v)_lane, H padded with the identity
    T acc = T(0);
#pragma unroll UC
    for (int j = 0; j < n; ++j) acc += h_at(j) * bcast(v, j);
    return lane < n ? acc : v;
  }
  __device__ void Ax(T v, T out[P]) const {  // A v, every lane
#pragma unroll
    for (int k = 0; k < P; ++k) out[k] = wsum(a[k] * v);
  }
  __device__ T ATy(const T y[P]) const {  // (Aᵀ y)_lane
    T acc = T(0);
#pragma unroll
    for (int k = 0; k < P; ++k) acc += a[k] * y[k];
    return acc;
  }
  __device__ void g(T xq, const T xs[MR], T out[NG]) const {  // the three row groups
    T wx[MR];
    Wx(xq, wx);
#pragma unroll
    for (int k = 0; k < MR; ++k) {
      out[k] = wx[k] - soft[k] * xs[k];
      out[MR + 1 + k] = xs[k];
    }
    out[MR] = xq;
  }

  // ---- the Newton matrix (pallas.py: factor) ----
  __device__ void factor(const T d[NG], T shift) {
    T omega[MR];
#pragma unroll
    for (int k = 0; k < MR; ++k) {
      T d_c = d[k], d_s = d[MR + 1 + k] + reg;
      sigma[k] = ps[k] + soft[k] * d_c + d_s;
      omega[k] = d_c * (ps[k] + d_s) / sigma[k];
      couple[k] = soft[k] * d_c / sigma[k];
    }
    // (W ω)ᵀ W on the FP64 tensor cores (mma m8n8k4, float64 whatever T is): the lower 8 x 8
    // tiles (I >= J) of the zero-padded NT8 x NT8 matrix, summed over the rows four at a time.
    // Lane (g, t) = (lane / 4, lane % 4) holds A[g][t] = ω_r W[r][8I + g] and B[t][g] = W[r][8J + g]
    // (r = 4 ks + t) and the tile's C[g][2t + c] = K[8I + g][8J + 2t + c], c = 0, 1.
    const int g = lane >> 2, t4 = lane & 3;
    double acc[NTILES][2];
#pragma unroll
    for (int e = 0; e < NTILES; ++e) acc[e][0] = acc[e][1] = 0.0;
#pragma unroll
    for (int k = 0; k < MR; ++k) {  // rows 32 k + 4 ks + t
#pragma unroll UR
      for (int ks = 0; ks < 8; ++ks) {
        if (32 * k + 4 * ks >= m) break;  // the rows beyond are zero
        const T* wr = Ws + (32 * k + 4 * ks + t4) * WLD;
        const double om = double(bcast(omega[k], 4 * ks + t4));
        double fa[NT], fb[NT];  // the fragments of A and B for each block of 8 columns
#pragma unroll
        for (int X = 0; X < NT; ++X) {
          const bool in = 8 * X + g < n;
          fb[X] = in ? double(wr[8 * X + g]) : 0.0;
          fa[X] = in ? om * fb[X] : 0.0;
        }
#pragma unroll
        for (int I = 0; I < NT; ++I)
#pragma unroll
          for (int J = 0; J <= I; ++J) mma_m8n8k4(acc[I * (I + 1) / 2 + J], fa[I], fb[J]);
      }
    }
    __syncwarp();  // the last solve's reads of L are done: K's tiles go where L will be
#pragma unroll
    for (int I = 0; I < NT; ++I)
#pragma unroll
      for (int J = 0; J <= I; ++J)
#pragma unroll
        for (int c = 0; c < 2; ++c) {
          const int row = 8 * I + g, col = 8 * J + 2 * t4 + c;
          if (row < n && col < n) Ls[row * LD + col] = T(acc[I * (I + 1) / 2 + J][c]);
        }
    __syncwarp();
    T K[n];  // H + (W ω)ᵀ W, row `lane`: the lower triangle's row, the upper part read as its column
#pragma unroll
    for (int j = 0; j < n; ++j) K[j] = lane < n ? Ls[j <= lane ? lane * LD + j : j * LD + lane] + h_at(j) : T(0);
    const T dq = d[MR] + reg;
#pragma unroll
    for (int j = 0; j < n; ++j) {
      T aa = T(0);
#pragma unroll
      for (int k = 0; k < P; ++k) aa += a[k] * As[k * LD + j];
      T v = K[j];
      v = v + aa * inv_delta;
      if (j == lane) {
        v = v + dq;
        v = v + shift * v;
      }
      K[j] = v;
    }
    // Cholesky, right-looking, one column per step (pallas.py: _factor); L into shared memory,
    // from where every lane reads the column's entries it needs (one load, not two shuffles)
    __syncwarp();
    dinv = T(1);
#pragma unroll
    for (int j = 0; j < n; ++j) {
      T rpiv = trsqrt(bcast(K[j], j));  // 1 / L[j][j]: the column's one square root and division
      T l = lane >= j ? K[j] * rpiv : T(0);
      if (lane < n) Ls[lane * LD + j] = l;
      if (lane == j) dinv = rpiv;
      __syncwarp();
#pragma unroll
      for (int c = j + 1; c < n; ++c) K[c] -= l * Ls[c * LD + j];
    }
    __syncwarp();
  }

  // K⁻¹ r by forward and back substitution (pallas.py: _cho_solve, with a product by the
  // reciprocal of the diagonal for its quotient: a division's latency off each step); lanes >= n get 0
  __device__ T cho_solve(T r) const {
    T y = T(0);
#pragma unroll UC
    for (int j = 0; j < n; ++j) {  // L y = r, column j of L at step j
      T yj = bcast(r * dinv, j);
      r -= yj * (lane < n ? Ls[lane * LD + j] : T(0));
      if (lane == j) y = yj;
    }
    T x = T(0);
#pragma unroll UC
    for (int i = 0; i < n; ++i) {  // Lᵀ x = y, row j of L at step j = n − 1 − i
      int j = n - 1 - i;
      T xj = bcast(y * dinv, j);
      y -= xj * Ls[j * LD + lane];
      if (lane == j) x = xj;
    }
    return x;
  }

  // solve(r1q, r1s, w, r2) → (dq, ds, dy, dg) of the regularised Newton system
  __device__ void solve(T r1q, const T r1s[MR], const T w[NG], const T r2[P], St& st_out, T dg[NG]) const {
    T rq = r1q - w[MR] + ATy(r2) * inv_delta;
    T rs[MR], tmp[MR];
#pragma unroll
    for (int k = 0; k < MR; ++k) {
      rs[k] = r1s[k] - w[MR + 1 + k] + soft[k] * w[k];
      tmp[k] = couple[k] * rs[k] - w[k];
    }
    T dq = cho_solve(rq + WTz(tmp));
    T Wdq[MR];
    Wx(dq, Wdq);
    T adq[P];
    Ax(dq, adq);
#pragma unroll
    for (int k = 0; k < MR; ++k) {
      T ds = rs[k] / sigma[k] + couple[k] * Wdq[k];
      st_out.xs[k] = ds;
      dg[k] = Wdq[k] - soft[k] * ds;
      dg[MR + 1 + k] = ds;
    }
#pragma unroll
    for (int k = 0; k < P; ++k) st_out.y[k] = (adq[k] - r2[k]) * inv_delta;
    st_out.xq = dq;
    dg[MR] = dq;
  }

  // ---- residuals and tests (pallas.py: residuals) ----
  __device__ void residuals(const St& s, Rs& R) const {
    T gx[NG];
    g(s.xq, s.xs, gx);
    T Pq = Hx(s.xq), Ps[MR];
    T zc[NG];
#pragma unroll
    for (int e = 0; e < NG; ++e) zc[e] = s.zu[e] - s.zl[e];
    T aty = ATy(s.y);
    T zr[MR];
#pragma unroll
    for (int k = 0; k < MR; ++k) zr[k] = zc[k];
    T wtz = WTz(zr);
    T CTs[MR], ray_s[MR];
    T ray_q = aty + wtz + zc[MR];
    R.r_dq = Pq + q + ray_q;
    T loc_dres = tabs(R.r_dq), loc_PqPs = tabs(Pq), loc_CT = tabs(wtz), loc_zx = tabs(zc[MR]);
    T loc_ray = tabs(ray_q), loc_x = tabs(s.xq);
    T sum_xPx = s.xq * Pq;
#pragma unroll
    for (int k = 0; k < MR; ++k) {
      Ps[k] = ps[k] * s.xs[k];
      CTs[k] = -soft[k] * zc[k];
      ray_s[k] = CTs[k] + zc[MR + 1 + k];
      R.r_ds[k] = Ps[k] + ray_s[k];
      loc_dres = nmax(loc_dres, tabs(R.r_ds[k]));
      loc_PqPs = nmax(loc_PqPs, tabs(Ps[k]));
      loc_CT = nmax(loc_CT, tabs(CTs[k]));
      loc_zx = nmax(loc_zx, tabs(zc[MR + 1 + k]));
      loc_ray = nmax(loc_ray, tabs(ray_s[k]));
      loc_x = nmax(loc_x, tabs(s.xs[k]));
      sum_xPx += s.xs[k] * Ps[k];
    }
    T Axv[P];
    Ax(s.xq, Axv);
    T n_re = T(0), n_ax = T(0), n_y = T(0), yb = T(0);
#pragma unroll
    for (int k = 0; k < P; ++k) {
      R.r_e[k] = Axv[k] - b[k];
      n_re = nmax(n_re, tabs(R.r_e[k]));
      n_ax = nmax(n_ax, tabs(Axv[k]));
      n_y = nmax(n_y, tabs(s.y[k]));
      yb += b[k] * s.y[k];
    }
    T loc_pres = T(0), loc_gap = T(0), loc_z = T(0), loc_sup = T(0);
    T rise = -INFINITY;
#pragma unroll
    for (int e = 0; e < NG; ++e) {
      R.r_u[e] = up[e] ? gx[e] + s.tu[e] - hi0[e] : T(0);
      R.r_l[e] = dn[e] ? gx[e] - s.tl[e] - lo0[e] : T(0);
      loc_pres = nmax(loc_pres, nmax(tabs(R.r_u[e]), tabs(R.r_l[e])));
      loc_gap += s.tu[e] * s.zu[e] + s.tl[e] * s.zl[e];
      loc_z = nmax(loc_z, nmax(tabs(s.zu[e]), tabs(s.zl[e])));
      loc_sup += hi0[e] * s.zu[e] - lo0[e] * s.zl[e];
      rise = nmax(rise, nmax(up[e] ? gx[e] : T(-INFINITY), dn[e] ? -gx[e] : T(-INFINITY)));
    }
    T pres = nmax(n_re, wmax(loc_pres));
    T dres = wmax(loc_dres);
    T gap = wsum(loc_gap);
    T qx = wsum(q * s.xq);
    T obj = T(0.5) * wsum(sum_xPx) + qx + obj0;
    T n_PqPs = wmax(loc_PqPs);
    T d_scale = nmax(nmax(q_scale, n_PqPs), nmax(wmax(tabs(aty)), nmax(wmax(loc_CT), wmax(loc_zx))));
    bool d_ok = dres <= tol * d_scale;
    bool converged = (pres <= tol) && d_ok && (gap <= tol * nmax(eps, tabs(obj)));
    T z_norm = nmax(n_y, wmax(loc_z));
    T support = yb + wsum(loc_sup);
    bool p_inf = (pres > tol) && (wmax(loc_ray) <= tol_inf * z_norm) && (support < -tol_inf * z_norm);
    T x_norm = wmax(loc_x);
    rise = wmax(rise);
    bool d_inf = !d_ok && (n_PqPs <= tol_inf * x_norm) && (n_ax <= tol_inf * x_norm) &&
                 (rise <= tol_inf * x_norm) && (qx < -tol_inf * x_norm);
    R.gap = gap;
    R.status = converged ? SOLVED : p_inf ? P_INF : d_inf ? D_INF : MAX_ITER;
  }

  // ---- the Newton step and its largest feasible length (pallas.py: newton, max_step) ----
  __device__ T newton(const St& s, const Rs& R, const T rc_u[NG], const T rc_l[NG], St& d) const {
    T w[NG];
#pragma unroll
    for (int e = 0; e < NG; ++e)
      w[e] = (up[e] ? (rc_u[e] + s.zu[e] * R.r_u[e]) / s.tu[e] : T(0)) -
             (dn[e] ? (rc_l[e] - s.zl[e] * R.r_l[e]) / s.tl[e] : T(0));
    T r1s[MR], r2[P], dg[NG];
#pragma unroll
    for (int k = 0; k < MR; ++k) r1s[k] = -R.r_ds[k];
#pragma unroll
    for (int k = 0; k < P; ++k) r2[k] = -R.r_e[k];
    solve(-R.r_dq, r1s, w, r2, d, dg);
    T amax = INFINITY;
#pragma unroll
    for (int e = 0; e < NG; ++e) {
      d.tu[e] = up[e] ? -R.r_u[e] - dg[e] : T(0);
      d.tl[e] = dn[e] ? R.r_l[e] + dg[e] : T(0);
      d.zu[e] = up[e] ? (rc_u[e] - s.zu[e] * d.tu[e]) / s.tu[e] : T(0);
      d.zl[e] = dn[e] ? (rc_l[e] - s.zl[e] * d.tl[e]) / s.tl[e] : T(0);
      if (up[e] && d.tu[e] < 0) amax = nmin(amax, -s.tu[e] / d.tu[e]);
      if (dn[e] && d.tl[e] < 0) amax = nmin(amax, -s.tl[e] / d.tl[e]);
      if (up[e] && d.zu[e] < 0) amax = nmin(amax, -s.zu[e] / d.zu[e]);
      if (dn[e] && d.zl[e] < 0) amax = nmin(amax, -s.zl[e] / d.zl[e]);
    }
    return wmin(amax);
  }

  __device__ void weights(const St& s, T d[NG]) const {
#pragma unroll
    for (int e = 0; e < NG; ++e)
      d[e] = (up[e] ? s.zu[e] / s.tu[e] : T(0)) + (dn[e] ? s.zl[e] / s.tl[e] : T(0));
  }

  // Σ of the outputs' entries (x, y, signed z) and of z_u + z_l: finite or not (pallas.py's finish)
  __device__ bool out_finite(const St& s) const {
    T t = s.xq;
#pragma unroll
    for (int k = 0; k < MR; ++k) t += s.xs[k];
#pragma unroll
    for (int e = 0; e < NG; ++e) t += (s.zu[e] - s.zl[e]) + (s.zu[e] + s.zl[e]);
    if (lane == 0) {
#pragma unroll
      for (int k = 0; k < P; ++k) t += s.y[k];
    }
    return finite(wsum(t));
  }

  // the outputs of one problem: x = (q̇, s) (n + m), y (p), signed z (m + n + m); zeros if !ok
  __device__ void write(const St& s, bool ok, int p, T* x, T* y, T* zc) const {
    if (lane < n) {
      x[lane] = ok ? s.xq : T(0);
      zc[m + lane] = ok ? s.zu[MR] - s.zl[MR] : T(0);
    }
#pragma unroll
    for (int k = 0; k < MR; ++k) {
      int r = lane + 32 * k;
      if (r < m) {
        x[n + r] = ok ? s.xs[k] : T(0);
        zc[r] = ok ? s.zu[k] - s.zl[k] : T(0);
        zc[m + n + r] = ok ? s.zu[MR + 1 + k] - s.zl[MR + 1 + k] : T(0);
      }
    }
    if (lane == 0) {
#pragma unroll
      for (int k = 0; k < P; ++k)
        if (k < p) y[k] = ok ? s.y[k] : T(0);
    }
  }
};

template <typename T, int MR, int P>
#ifdef QP_MAXRREG  // nvcc's -maxrregcount caps the registers; launch bounds would override it
__global__ void qp_ipm_kernel(
#else
__global__ void __launch_bounds__(32 * 4) qp_ipm_kernel(
#endif
    const T* __restrict__ H, const T* __restrict__ qv, const T* __restrict__ W, const T* __restrict__ softv,
    const T* __restrict__ psv, const T* __restrict__ A, const T* __restrict__ bv, const T* __restrict__ lo,
    const T* __restrict__ hi, const T* __restrict__ x0, const T* __restrict__ obj0v, T* __restrict__ xout,
    T* __restrict__ yout, T* __restrict__ zout, int32_t* __restrict__ itout, int32_t* __restrict__ stout,
    int64_t batch, int m, int p, Consts c) {
  using S = Solver<T, MR, P>;
  using St = State<T, MR, P>;
  using Rs = Res<T, MR, P>;
  constexpr int NG = 2 * MR + 1;
#ifdef QP_HOST_EMULATION
  unsigned char* smem_raw = qp_host_smem();
#else
  extern __shared__ unsigned char smem_raw[];
#endif
  const int lane = threadIdx.x & 31, warp = threadIdx.x >> 5;
  const int64_t prob = int64_t(blockIdx.x) * (blockDim.x >> 5) + warp;
  if (prob >= batch) return;  // the whole warp
  constexpr int n = QP_N, WLD = QP_N | 1;
  const int WORDS = smem_words(n, MR, P, QP_H_SHARED);
  T* sm = reinterpret_cast<T*>(smem_raw) + size_t(warp) * WORDS;
  T* Ws = sm;
  T* Ls = Ws + 32 * MR * WLD;
  T* As = Ls + n * LD;
  T* Hs = As + P * LD;  // (QP_H_SHARED only)
  const int nm = 2 * m + n;
  H += prob * n * n;
  qv += prob * n;
  W += prob * m * n;
  softv += prob * m;
  psv += prob * m;
  A += prob * p * n;
  bv += prob * p;
  lo += prob * nm;
  hi += prob * nm;
  x0 += prob * (n + m);
  xout += prob * (n + m);
  yout += prob * p;
  zout += prob * nm;

  // the problem's matrices into shared memory, padded
  for (int i = lane; i < WORDS; i += 32) sm[i] = T(0);
  __syncwarp();
  for (int i = lane; i < m * n; i += 32) Ws[(i / n) * WLD + i % n] = W[i];
  for (int i = lane; i < p * n; i += 32) As[(i / n) * LD + i % n] = A[i];
#if QP_H_SHARED
  for (int i = lane; i < 32 * 32; i += 32) {
    int r = i >> 5, col = i & 31;
    Hs[r * LD + col] = (r < n && col < n) ? H[r * n + col] : (r == col ? T(1) : T(0));
  }
#endif
  __syncwarp();

  S s;
  s.Ws = Ws; s.Hg = H; s.Hs = Hs; s.Ls = Ls; s.As = As;
  s.lane = lane; s.m = m;
  s.tol = T(c.tol); s.reg = T(c.reg); s.delta = T(c.delta); s.inv_delta = T(1) / s.delta; s.tol_inf = T(c.tol_inf);
  s.eps = Lim<T>::eps();
  s.q = lane < n ? qv[lane] : T(0);
  s.obj0 = obj0v[prob];
#pragma unroll
  for (int k = 0; k < P; ++k) {
    s.a[k] = (k < p && lane < n) ? A[k * n + lane] : T(0);
    s.b[k] = k < p ? bv[k] : T(0);
  }
  int cnt = 0;
#pragma unroll
  for (int e = 0; e < NG; ++e) {
    int idx;
    bool valid;
    if (e < MR) { int r = lane + 32 * e; valid = r < m; idx = r; }
    else if (e == MR) { valid = lane < n; idx = m + lane; }
    else { int r = lane + 32 * (e - MR - 1); valid = r < m; idx = m + n + r; }
    T l = valid ? lo[idx] : T(-INFINITY), h = valid ? hi[idx] : T(INFINITY);
    s.up[e] = h < T(INFINITY);
    s.dn[e] = l > T(-INFINITY);
    s.hi0[e] = s.up[e] ? h : T(0);
    s.lo0[e] = s.dn[e] ? l : T(0);
    cnt += int(s.up[e]) + int(s.dn[e]);
  }
#pragma unroll
  for (int k = 0; k < MR; ++k) {
    int r = lane + 32 * k;
    s.soft[k] = r < m ? softv[r] : T(0);
    s.ps[k] = r < m ? psv[r] : T(1);
  }
  s.n_act = nmax(T(wsum_i(cnt)), T(1));
  s.q_scale = nmax(s.eps, wmax(tabs(s.q)));

  // start (ipm.IPM.start)
  St st;
  T theta = T(c.theta), theta2 = T(c.theta2);
  if (c.warm) {
    st.xq = lane < n ? x0[lane] : T(0);
#pragma unroll
    for (int k = 0; k < MR; ++k) {
      int r = lane + 32 * k;
      st.xs[k] = r < m ? x0[n + r] : T(0);
    }
  } else {
    T d[NG], w[NG], r1s[MR], dg[NG];
#pragma unroll
    for (int e = 0; e < NG; ++e) {
      d[e] = T(int(s.up[e])) + T(int(s.dn[e]));
      w[e] = T(0);
    }
#pragma unroll
    for (int k = 0; k < MR; ++k) r1s[k] = T(0);
    s.factor(d, T(0));
    St tmp;
    s.solve(-s.q, r1s, w, s.b, tmp, dg);
    st.xq = tmp.xq;
#pragma unroll
    for (int k = 0; k < MR; ++k) st.xs[k] = tmp.xs[k];
  }
  {
    T gx[NG];
    s.g(st.xq, st.xs, gx);
#pragma unroll
    for (int e = 0; e < NG; ++e) {
      st.tu[e] = s.up[e] ? nmax(s.hi0[e] - gx[e], theta) : T(1);
      st.tl[e] = s.dn[e] ? nmax(gx[e] - s.lo0[e], theta) : T(1);
      st.zu[e] = s.up[e] ? theta2 / st.tu[e] : T(0);
      st.zl[e] = s.dn[e] ? theta2 / st.tl[e] : T(0);
    }
#pragma unroll
    for (int k = 0; k < P; ++k) st.y[k] = T(0);
  }
  Rs R;  // the residuals of st, carried from the step that made it
  s.residuals(st, R);
  int status = R.status;
  int it = 0;
  bool failed = false, saved_ok = false;
  T shift = T(0);
  const T first = T(c.first_shift), max_shift = T(c.max_shift), frac = T(c.step_fraction);
  const T tiny = Lim<T>::tiny();

  while (status == MAX_ITER && it < c.max_iter) {
    {
      T d[NG];
      s.weights(st, d);
      s.factor(d, shift);
    }
    T mu = R.gap / s.n_act;
    // predictor (affine scaling), then Mehrotra's centring σ = (μ_aff / μ)³ and the corrector:
    // two passes of one loop, so the Newton step's code is there once
    T rc_u[NG], rc_l[NG];
#pragma unroll
    for (int e = 0; e < NG; ++e) {
      rc_u[e] = -st.tu[e] * st.zu[e];
      rc_l[e] = -st.tl[e] * st.zl[e];
    }
    St nw;
    T a_max;
#pragma unroll 1
    for (int pass = 0;; ++pass) {
      a_max = s.newton(st, R, rc_u, rc_l, nw);
      if (pass == 1) break;
      const T a_aff = nmin(T(1), a_max);
      T loc = T(0);
#pragma unroll
      for (int e = 0; e < NG; ++e)
        loc += (st.tu[e] + a_aff * nw.tu[e]) * (st.zu[e] + a_aff * nw.zu[e]) +
               (st.tl[e] + a_aff * nw.tl[e]) * (st.zl[e] + a_aff * nw.zl[e]);
      T mu_aff = wsum(loc) / s.n_act;
      T ratio = mu_aff / nmax(mu, tiny);
      ratio = ratio != ratio ? ratio : (ratio < T(0) ? T(0) : (ratio > T(1) ? T(1) : ratio));
      const T sig = ratio * ratio * ratio;
      // corrector: centring plus the second-order term of the complementarity
#pragma unroll
      for (int e = 0; e < NG; ++e) {
        rc_u[e] = s.up[e] ? -st.tu[e] * st.zu[e] + sig * mu - nw.tu[e] * nw.zu[e] : T(0);
        rc_l[e] = s.dn[e] ? -st.tl[e] * st.zl[e] + sig * mu - nw.tl[e] * nw.zl[e] : T(0);
      }
    }
    T alpha = nmin(T(1), frac * a_max);
    nw.xq = st.xq + alpha * nw.xq;
#pragma unroll
    for (int k = 0; k < MR; ++k) nw.xs[k] = st.xs[k] + alpha * nw.xs[k];
#pragma unroll
    for (int k = 0; k < P; ++k) nw.y[k] = st.y[k] + alpha * nw.y[k];
#pragma unroll
    for (int e = 0; e < NG; ++e) {
      nw.zu[e] = st.zu[e] + alpha * nw.zu[e];
      nw.zl[e] = st.zl[e] + alpha * nw.zl[e];
      nw.tu[e] = st.tu[e] + alpha * nw.tu[e];
      nw.tl[e] = st.tl[e] + alpha * nw.tl[e];
    }
    Rs NR;
    s.residuals(nw, NR);
    // a non-finite step is discarded and retried with a growing diagonal shift (ipm.IPM.step)
    T tot = nw.xq + NR.r_dq;
#pragma unroll
    for (int k = 0; k < MR; ++k) tot += nw.xs[k] + NR.r_ds[k];
#pragma unroll
    for (int e = 0; e < NG; ++e) tot += nw.zu[e] + nw.zl[e] + nw.tu[e] + nw.tl[e];
    if (lane == 0) {
#pragma unroll
      for (int k = 0; k < P; ++k) tot += nw.y[k];
    }
    const bool fin = finite(wsum(tot));
    if (!fin && !failed) {  // keep the iterate before the first non-finite step
      saved_ok = s.out_finite(st);
      s.write(st, saved_ok, p, xout, yout, zout);
      failed = true;
    }
    constexpr T growth = T(QP_SHIFT_GROWTH);
    T new_shift = fin ? (shift > first ? shift / growth : T(0)) : nmax(growth * shift, first);
    status = fin ? NR.status : (new_shift > max_shift ? NUM_ERR : status);
    if (fin) {
      st = nw;
      R = NR;
    }
    shift = new_shift;
    ++it;
  }

  // finish (ipm.IPM.finish)
  const bool revert = failed && (status == MAX_ITER || status == NUM_ERR);
  bool ok;
  if (revert) {
    ok = saved_ok;
    if (!ok) s.write(st, false, p, xout, yout, zout);
  } else {
    ok = s.out_finite(st);
    s.write(st, ok, p, xout, yout, zout);
  }
  if (!(ok && !revert)) status = NUM_ERR;
  if (lane == 0) {
    itout[prob] = it;
    stout[prob] = status;
  }
}

#if defined(QP_HOST_EMULATION) || defined(QP_STANDALONE)
}  // namespace
#else

template <ffi::DataType DT>
ffi::Error qp_ipm_impl(cudaStream_t stream, ffi::Buffer<DT> H, ffi::Buffer<DT> q, ffi::Buffer<DT> W,
                       ffi::Buffer<DT> soft, ffi::Buffer<DT> ps, ffi::Buffer<DT> A, ffi::Buffer<DT> b,
                       ffi::Buffer<DT> lo, ffi::Buffer<DT> hi, ffi::Buffer<DT> x0, ffi::Buffer<DT> obj0,
                       ffi::ResultBuffer<DT> x, ffi::ResultBuffer<DT> y, ffi::ResultBuffer<DT> zc,
                       ffi::ResultBuffer<ffi::S32> its, ffi::ResultBuffer<ffi::S32> status, double tol,
                       int32_t max_iter, int32_t warm, double reg, double delta, double max_shift,
                       double tol_inf, double theta, double theta2, double first_shift,
                       double step_fraction, int32_t warps) {
  using T = ffi::NativeType<DT>;
  auto hd = H.dimensions(), wd = W.dimensions(), ad = A.dimensions();
  if (hd.size() < 2 || wd.size() < 2 || ad.size() < 2)
    return ffi::Error::InvalidArgument("qp_ipm: H, W and A need at least two dimensions");
  const int64_t n = hd[hd.size() - 1], m = wd[wd.size() - 2], p = ad[ad.size() - 2];
  if (n != QP_N) return ffi::Error::InvalidArgument("qp_ipm: n differs from this build's QP_N");
  if (m > 32 * QP_MR) return ffi::Error::InvalidArgument("qp_ipm: more rows than this build's 32 * QP_MR");
  if (p > QP_P) return ffi::Error::InvalidArgument("qp_ipm: more equalities than this build's QP_P");
  const int64_t batch = int64_t(H.element_count()) / (n * n);
  if (batch == 0) return ffi::Error::Success();
  if (warps < 1 || warps > 4) return ffi::Error::InvalidArgument("qp_ipm: warps per block must be 1 to 4");
  Consts c{tol, reg, delta, max_shift, tol_inf, theta, theta2, first_shift, step_fraction, max_iter, warm};
  const size_t shmem = size_t(smem_words(int(n), QP_MR, QP_P, QP_H_SHARED)) * sizeof(T) * warps;
  auto kernel = qp_ipm_kernel<T, QP_MR, QP_P>;
  if (shmem > 48 * 1024) {
    cudaError_t e = cudaFuncSetAttribute(kernel, cudaFuncAttributeMaxDynamicSharedMemorySize, int(shmem));
    if (e != cudaSuccess) return ffi::Error::Internal(std::string("qp_ipm: ") + cudaGetErrorString(e));
  }
  const int64_t blocks = (batch + warps - 1) / warps;
  kernel<<<dim3(unsigned(blocks)), dim3(32 * warps), shmem, stream>>>(
      H.typed_data(), q.typed_data(), W.typed_data(), soft.typed_data(), ps.typed_data(), A.typed_data(),
      b.typed_data(), lo.typed_data(), hi.typed_data(), x0.typed_data(), obj0.typed_data(), x->typed_data(),
      y->typed_data(), zc->typed_data(), its->typed_data(), status->typed_data(), batch, int(m),
      int(p), c);
  cudaError_t e = cudaGetLastError();
  if (e != cudaSuccess) return ffi::Error::Internal(std::string("qp_ipm launch: ") + cudaGetErrorString(e));
  return ffi::Error::Success();
}

}  // namespace

#define QP_BIND(DT)                                     \
  ffi::Ffi::Bind()                                      \
      .Ctx<ffi::PlatformStream<cudaStream_t>>()         \
      .Arg<ffi::Buffer<DT>>() /* H */                   \
      .Arg<ffi::Buffer<DT>>() /* q */                   \
      .Arg<ffi::Buffer<DT>>() /* W */                   \
      .Arg<ffi::Buffer<DT>>() /* soft */                \
      .Arg<ffi::Buffer<DT>>() /* p_s */                 \
      .Arg<ffi::Buffer<DT>>() /* A */                   \
      .Arg<ffi::Buffer<DT>>() /* b */                   \
      .Arg<ffi::Buffer<DT>>() /* lo */                  \
      .Arg<ffi::Buffer<DT>>() /* hi */                  \
      .Arg<ffi::Buffer<DT>>() /* x0 */                  \
      .Arg<ffi::Buffer<DT>>() /* obj0 */                \
      .Ret<ffi::Buffer<DT>>() /* x */                   \
      .Ret<ffi::Buffer<DT>>() /* y */                   \
      .Ret<ffi::Buffer<DT>>() /* z (signed) */          \
      .Ret<ffi::Buffer<ffi::S32>>() /* iterations */    \
      .Ret<ffi::Buffer<ffi::S32>>() /* status */        \
      .Attr<double>("tol")                              \
      .Attr<int32_t>("max_iter")                        \
      .Attr<int32_t>("warm")                            \
      .Attr<double>("reg")                              \
      .Attr<double>("delta")                            \
      .Attr<double>("max_shift")                        \
      .Attr<double>("tol_inf")                          \
      .Attr<double>("theta")                            \
      .Attr<double>("theta2")                           \
      .Attr<double>("first_shift")                      \
      .Attr<double>("step_fraction")                    \
      .Attr<int32_t>("warps")

XLA_FFI_DEFINE_HANDLER_SYMBOL(qp_ipm_f64, qp_ipm_impl<ffi::F64>, QP_BIND(ffi::F64));
XLA_FFI_DEFINE_HANDLER_SYMBOL(qp_ipm_f32, qp_ipm_impl<ffi::F32>, QP_BIND(ffi::F32));
#endif  // QP_HOST_EMULATION || QP_STANDALONE
