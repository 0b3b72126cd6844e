// The tick's kernels on raw arrays, ported from the numba kernels qpik used before
// (qpik/ik/qp/kernels.py up to 0.1; their reference copy is tests/ik/numba_kernels.py):
// same arguments, same loops, same order of floating-point operations. Compiled with
// -ffp-contract=off (no fused multiply-add). Arrays are row-major and contiguous; every
// shape and index is checked by the bindings (tick.cpp) before these run, so nothing here
// reads or writes out of bounds. NaN and inf go through the arithmetic (and are reported
// by the return values), never crash.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include "numeric.hpp"
#include "se3.hpp"

namespace qpik::kern {

using num::kInf;
using num::kNaN;

// Python's min/max on two floats (numba's): min(a, b) = b if b < a else a.
inline double pymin(double a, double b) { return b < a ? b : a; }
inline double pymax(double a, double b) { return b > a ? b : a; }

// Smallest eigenvalue of the symmetric n x n matrix A (row-major, n <= 6; destroyed):
// cyclic Jacobi rotations until the off-diagonal part is negligible.
inline double sym_min_eig(double* A, int n) {
  for (int sweep = 0; sweep < 30; ++sweep) {
    double off = 0.0, diag = 0.0;
    for (int i = 0; i < n; ++i) {
      diag += A[i * n + i] * A[i * n + i];
      for (int j = i + 1; j < n; ++j) off += A[i * n + j] * A[i * n + j];
    }
    if (!(off > 1e-30 * diag)) break;  // also stops on NaN
    for (int p = 0; p < n; ++p)
      for (int q = p + 1; q < n; ++q) {
        const double apq = A[p * n + q];
        if (apq == 0.0) continue;
        const double theta = (A[q * n + q] - A[p * n + p]) / (2.0 * apq);
        const double t = (theta >= 0.0 ? 1.0 : -1.0) /
                         (std::fabs(theta) + std::sqrt(theta * theta + 1.0));
        const double c = 1.0 / std::sqrt(t * t + 1.0);
        const double sn = t * c;
        for (int k = 0; k < n; ++k) {  // A <- J' A J on rows/columns p, q
          const double akp = A[k * n + p], akq = A[k * n + q];
          A[k * n + p] = c * akp - sn * akq;
          A[k * n + q] = sn * akp + c * akq;
        }
        for (int k = 0; k < n; ++k) {
          const double apk = A[p * n + k], aqk = A[q * n + k];
          A[p * n + k] = c * apk - sn * aqk;
          A[q * n + k] = sn * apk + c * aqk;
        }
      }
  }
  double m = A[0];
  for (int i = 1; i < n; ++i) m = A[i * n + i] < m ? A[i * n + i] : m;
  return m;
}

// Whether A - shift I is positive semidefinite (A symmetric g x g, row-major; A is left
// untouched): a Cholesky factorization of it that never meets a negative pivot.
inline bool psd_shifted(const double* A, int g, double shift) {
  double L[36];
  for (int j = 0; j < g; ++j) {
    double d = A[j * g + j] - shift;
    for (int k = 0; k < j; ++k) d -= L[j * g + k] * L[j * g + k];
    if (!(d > 0.0)) return false;  // also false on NaN
    const double ljj = std::sqrt(d);
    L[j * g + j] = ljj;
    for (int i = j + 1; i < g; ++i) {
      double a = A[i * g + j];
      for (int k = 0; k < j; ++k) a -= L[i * g + k] * L[j * g + k];
      L[i * g + j] = a / ljj;
    }
  }
  return true;
}

// M (N, N) = the Gram matrix of the N rows `rows` of `local` (stride nvs) over the columns
// cols[0..nc): each entry the sum over the columns in order, all entries at once
// (independent chains rather than one long chain per entry).
template <int N>
inline void row_gram(const double* local, size_t nvs, const int* rows, const size_t* cols,
                     size_t nc, double* M) {
  double acc[N][N] = {};
  const double* r[N];
#pragma GCC unroll 6
  for (int a = 0; a < N; ++a) r[a] = local + static_cast<size_t>(rows[a]) * nvs;
  for (size_t p = 0; p < nc; ++p) {
    const size_t k = cols[p];
    double v[N];
#pragma GCC unroll 6
    for (int a = 0; a < N; ++a) v[a] = r[a][k];
#pragma GCC unroll 6
    for (int a = 0; a < N; ++a)
#pragma GCC unroll 6
      for (int b = a; b < N; ++b) acc[a][b] += v[a] * v[b];
  }
  for (int a = 0; a < N; ++a)
    for (int b = a; b < N; ++b) M[a * N + b] = M[b * N + a] = acc[a][b];
}

// One frame's singularity-robust damping from its geometric Jacobian in its own frame,
// `local` (6 rows of stride nvs: [R^T J_p; R^T J_r]; only the columns `cand` are read):
// sigma = the smallest singular value over the rows of non-zero cost that some joint moves
// (a planar arm's out-of-plane row is identically zero) and over min(rows, columns)
// singular values; lambda^2 = lambda_max^2 (1 - (sigma / eps)^2) below eps, else 0.
// sd = [lambda_max, eps, sigma out (NaN at or above eps: not computed), lambda^2 out]
// (lambda_max 0: off). Returns lambda^2 c^2 (c the largest row cost): the term for H's
// diagonal, damped least squares on the task in its weighted units.
inline double srd_frame(const double* local, size_t nvs, const size_t* cand, size_t ncand,
                        const double* cost6, double* sd) {
  sd[2] = kNaN;
  sd[3] = 0.0;
  if (!(sd[0] > 0.0)) return 0.0;
  int rows[6];
  int n = 0;
  double cmax = 0.0;
  for (int i = 0; i < 6; ++i) {
    const double ci = cost6[i];
    if (!(ci > 0.0)) continue;
    const double* row = local + static_cast<size_t>(i) * nvs;
    bool any = false;
    for (size_t p = 0; p < ncand && !any; ++p) {
      const double v = row[cand[p]];
      any = v != 0.0 || v != v;
    }
    if (!any) continue;
    rows[n++] = i;
    cmax = ci > cmax ? ci : cmax;
  }
  if (n == 0) return 0.0;
  thread_local std::vector<size_t> cols;
  cols.resize(ncand);
  size_t nc = 0;
  for (size_t p = 0; p < ncand; ++p) {
    bool any = false;
    for (int a = 0; a < n && !any; ++a) {
      const double v = local[static_cast<size_t>(rows[a]) * nvs + cand[p]];
      any = v != 0.0 || v != v;
    }
    if (any) cols[nc++] = cand[p];
  }
  // The Gram matrix of the smaller side: min(n, nc) eigenvalues, the squared singular
  // values (a larger Gram would add exact zeros that are no loss of mobility).
  double M[36];
  int g = 0;
  if (static_cast<size_t>(n) <= nc) {
    g = n;
    switch (n) {
      case 6: row_gram<6>(local, nvs, rows, cols.data(), nc, M); break;
      case 5: row_gram<5>(local, nvs, rows, cols.data(), nc, M); break;
      case 4: row_gram<4>(local, nvs, rows, cols.data(), nc, M); break;
      case 3: row_gram<3>(local, nvs, rows, cols.data(), nc, M); break;
      case 2: row_gram<2>(local, nvs, rows, cols.data(), nc, M); break;
      default: row_gram<1>(local, nvs, rows, cols.data(), nc, M); break;
    }
  } else {
    g = static_cast<int>(nc);
    for (int a = 0; a < g; ++a)
      for (int b = a; b < g; ++b) {
        double acc = 0.0;
        for (int r = 0; r < n; ++r)
          acc += local[static_cast<size_t>(rows[r]) * nvs + cols[a]] *
                 local[static_cast<size_t>(rows[r]) * nvs + cols[b]];
        M[a * g + b] = M[b * g + a] = acc;
      }
  }
  // Usually far from a singularity: sigma >= eps exactly when M - eps^2 I is positive
  // semidefinite, which a Cholesky factorization of it decides in g^3 / 6 operations; the
  // eigenvalue itself is computed only below eps.
  const double eps = sd[1];
  if (psd_shifted(M, g, eps * eps)) return 0.0;
  const double ev = sym_min_eig(M, g);
  const double sigma = ev > 0.0 ? std::sqrt(ev) : (ev == ev ? 0.0 : kNaN);
  sd[2] = sigma;
  if (!(sigma < eps)) return 0.0;
  const double x = sigma / eps;
  const double lam2 = sd[0] * sd[0] * (1.0 - x * x);
  sd[3] = lam2;
  return lam2 * cmax * cmax;
}

// srd_frame of nf frame tasks from their world Jacobians `jac` (nf, 6, nv) and rotations
// xmat[ids[f]] (for frames whose rows the kernel's frame_rows does not compute).
inline double singular_damping(const double* xmat, const int64_t* ids, const double* jac,
                               const double* cost, int64_t nf, int64_t nv, double* srd) {
  const size_t nvs = static_cast<size_t>(nv);
  thread_local std::vector<double> local;
  thread_local std::vector<size_t> all;
  local.resize(6 * nvs);
  all.resize(nvs);
  for (size_t k = 0; k < nvs; ++k) all[k] = k;
  double total = 0.0;
  for (int64_t f = 0; f < nf; ++f) {
    if (!(srd[4 * f] > 0.0)) {
      srd[4 * f + 2] = kNaN;
      srd[4 * f + 3] = 0.0;
      continue;
    }
    const double* R = xmat + 9 * ids[f];
    const double* J = jac + static_cast<size_t>(f) * 6 * nvs;
    for (int i = 0; i < 6; ++i) {
      const int o = 3 * (i / 3), a = i % 3;
      double* out = local.data() + static_cast<size_t>(i) * nvs;
      for (size_t k = 0; k < nvs; ++k)
        out[k] = R[a] * J[o * nvs + k] + R[3 + a] * J[(o + 1) * nvs + k] +
                 R[6 + a] * J[(o + 2) * nvs + k];
    }
    total += srd_frame(local.data(), nvs, all.data(), nvs, cost + 6 * f, srd + 4 * f);
  }
  return total;
}

// Rows of nf frame tasks (mink's FrameTask) in velocity units: W (6 nf, nv), r (6 nf),
// E (nf, 6); returns mink's LM term in displacement units. `jb` is (6, nv) scratch. With
// `srd` (nf, 4), also each frame's singularity-robust damping (srd_frame), its H term
// added to *srd_total.
inline double frame_rows(const double* xmat, const double* xpos, const int64_t* ids,
                         int64_t nf, const double* targets, const double* jac,
                         const double* cost, const double* gain_lm, double scale, double* W,
                         double* r, double* E, int64_t nv, double* jb, double* srd = nullptr,
                         double* srd_total = nullptr) {
  const size_t nvs = static_cast<size_t>(nv);
  double pose[7], tmp[7], jl[36];
  double mu = 0.0;
  thread_local std::vector<size_t> cols, iota;
  cols.resize(nvs);
  if (iota.size() < nvs) {
    iota.resize(nvs);
    for (size_t k = 0; k < nvs; ++k) iota[k] = k;
  }
  for (int64_t f = 0; f < nf; ++f) {
    const int64_t fid = ids[f];
    const double* R = xmat + 9 * fid;
    se3::mat_to_quat(R, pose);
    const double* p = xpos + 3 * fid;
    pose[4] = p[0];
    pose[5] = p[1];
    pose[6] = p[2];
    const double* tw = targets + 7 * f;
    // Error: rminus(target, frame) = log(frame^-1 target).
    se3::inverse_multiply(pose, tw, tmp);
    double* e = E + 6 * f;
    se3::log(tmp, e);
    // Jacobian: -jlog(target^-1 frame) (Ad(frame^-1) J_world), Ad = blockdiag(R', R').
    se3::inverse_multiply(tw, pose, tmp);
    se3::jlog(tmp, jl);
    const double* J = jac + static_cast<size_t>(f) * 6 * nvs;
    // The dofs that move the frame (a column of J with a non-zero or NaN entry): in a
    // tree most columns are zero, and so are W's entries there (written as 0; the dense
    // products give +-0, equal as numbers).
    size_t cnt = 0;
    for (size_t k = 0; k < nvs; ++k) {
      bool moves = false;
      for (int rr = 0; rr < 6; ++rr) moves |= J[rr * nvs + k] != 0.0;  // NaN too
      cols[cnt] = k;
      cnt += moves;
    }
    // jb (6, cnt): the frame's geometric Jacobian in its own frame on the columns that
    // move it (compact); the singularity-robust damping reads it there.
    for (int blk = 0; blk < 2; ++blk) {
      const int o = 3 * blk;
      for (int i = 0; i < 3; ++i) {
        double* out = jb + (o + i) * cnt;
        for (size_t p = 0; p < cnt; ++p) {
          const size_t k = cols[p];
          out[p] = R[i] * J[o * nvs + k] + R[3 + i] * J[(o + 1) * nvs + k] +
                   R[6 + i] * J[(o + 2) * nvs + k];
        }
      }
    }
    if (srd != nullptr)
      *srd_total += srd_frame(jb, cnt, iota.data(), cnt, cost + 6 * f, srd + 4 * f);
    const double g = gain_lm[2 * f] * scale;
    const double lm = gain_lm[2 * f + 1];
    double ss = 0.0;
    double* Wf = W + 6 * static_cast<size_t>(f) * nvs;
    std::fill(Wf, Wf + 6 * nvs, 0.0);
    // W's entry (i, cols[p]): -c_i (jl_i . jb[:, p]), the six products summed in order;
    // per column the six rows' sums at once (independent chains, held in registers).
    const double* cf = cost + 6 * f;
    for (size_t p = 0; p < cnt; ++p) {
      double b[6];
#pragma GCC unroll 6
      for (int mm = 0; mm < 6; ++mm) b[mm] = jb[mm * cnt + p];
      double a[6];
#pragma GCC unroll 6
      for (int i = 0; i < 6; ++i) a[i] = 0.0;
#pragma GCC unroll 6
      for (int mm = 0; mm < 6; ++mm)
#pragma GCC unroll 6
        for (int i = 0; i < 6; ++i) a[i] += jl[i * 6 + mm] * b[mm];
      const size_t k = cols[p];
#pragma GCC unroll 6
      for (int i = 0; i < 6; ++i) Wf[i * nvs + k] = -cf[i] * a[i];
    }
    for (int i = 0; i < 6; ++i) {
      const double ci = cf[i];
      const double ri = e[i] * (ci * g);
      r[6 * static_cast<size_t>(f) + i] = ri;
      ss += ri * ri;
    }
    mu += lm * ss;
  }
  return mu / (scale * scale);
}

// W[i] *= cost[i], r[i] = e[i] (cost[i] g) for W (n, m); returns |r|^2.
inline double scale_rows(double* W, double* r, const double* e, const double* cost, double g,
                         int64_t n, int64_t m) {
  double ss = 0.0;
  for (int64_t i = 0; i < n; ++i) {
    const double ci = cost[i];
    double* Wi = W + i * m;
    for (int64_t k = 0; k < m; ++k) Wi[k] *= ci;
    const double ri = e[i] * (ci * g);
    r[i] = ri;
    ss += ri * ri;
  }
  return ss;
}

// e *= mask in place, c_add = coef e; returns sum d2 e^2.
inline double posture_diag(double* e, const double* mask, const double* d2, const double* coef,
                           double* c_add, int64_t n) {
  double ss = 0.0;
  for (int64_t i = 0; i < n; ++i) {
    const double ei = e[i] * mask[i];
    e[i] = ei;
    c_add[i] = coef[i] * ei;
    ss += d2[i] * (ei * ei);
  }
  return ss;
}

// e = q - target, c_add = coef e; returns sum d2 e^2.
inline double posture_diag_plain(const double* q, const double* target, double* e,
                                 const double* d2, const double* coef, double* c_add,
                                 int64_t n) {
  double ss = 0.0;
  for (int64_t i = 0; i < n; ++i) {
    const double ei = q[i] - target[i];
    e[i] = ei;
    c_add[i] = coef[i] * ei;
    ss += d2[i] * (ei * ei);
  }
  return ss;
}

// The velocity box from position and velocity limits; returns the position margin (NaN
// with ub = lb = NaN when q is not finite).
inline double box_bounds(const double* q, int64_t nq, const int64_t* qadr, const double* hi,
                         const double* lo, const double* pgain, const double* vmax,
                         double scale, double* ub, double* lb, int64_t nv) {
  for (int64_t j = 0; j < nq; ++j) {
    if (!std::isfinite(q[j])) {
      for (int64_t i = 0; i < nv; ++i) ub[i] = kNaN;
      for (int64_t i = 0; i < nv; ++i) lb[i] = kNaN;
      return kNaN;
    }
  }
  double margin = kInf;
  for (int64_t i = 0; i < nv; ++i) {
    const double h = hi[i], lw = lo[i], v = vmax[i];
    if (h == kInf && lw == -kInf) {
      ub[i] = v;
      lb[i] = -v;
      continue;
    }
    const double qi = q[qadr[i]];
    const double s = pgain[i] * scale;
    const double du = h - qi, dl = lw - qi;
    ub[i] = pymin(v, s * du);
    lb[i] = pymax(-v, s * dl);
    margin = pymin(pymin(margin, du), -dl);
  }
  return margin;
}

// out = clip(x, lb, ub); returns |x - out|^2 (inf when x is not finite).
inline double bound_deviation(const double* x, const double* lb, const double* ub, double* out,
                              int64_t n) {
  double moved2 = 0.0;
  for (int64_t i = 0; i < n; ++i) {
    const double xi = x[i];
    if (!std::isfinite(xi)) return kInf;
    const double ci = pymin(pymax(xi, lb[i]), ub[i]);
    out[i] = ci;
    const double d = xi - ci;
    moved2 += d * d;
  }
  return moved2;
}

// [R'; -R'] on the linear dofs of each floating base into G (6 n, nv).
inline void free_rows(const double* xmat, const int64_t* bodies, const int64_t* dof0, int64_t n,
                      double* G, int64_t nv) {
  for (int64_t i = 0; i < n; ++i) {
    const double* R = xmat + 9 * bodies[i];
    const int64_t d = dof0[i];
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        const double v = R[3 * b + a];
        G[(6 * i + a) * nv + d + b] = v;
        G[(6 * i + 3 + a) * nv + d + b] = -v;
      }
  }
}

// max(G x - h) over the m rows of G (m, n): -inf without rows, NaN when a row gives NaN.
inline double row_excess(const double* G, const double* h, const double* x, int64_t m,
                         int64_t n) {
  double worst = -kInf;
  for (int64_t i = 0; i < m; ++i) {
    double acc = 0.0;
    const double* Gi = G + i * n;
    for (int64_t k = 0; k < n; ++k) acc += Gi[k] * x[k];
    const double d = acc - h[i];
    if (d != d) return kNaN;
    worst = pymax(worst, d);
  }
  return worst;
}

struct Check {
  double moved2, norm2, excess, h_max;
};

inline Check check_solution(const double* x, const double* lb, const double* ub, double* out,
                            const double* G, const double* h, int64_t n, int64_t m) {
  const double moved2 = bound_deviation(x, lb, ub, out, n);
  if (!(moved2 < kInf)) return {moved2, kInf, kInf, 0.0};
  double norm2 = 0.0;
  for (int64_t i = 0; i < n; ++i) norm2 += out[i] * out[i];
  double h_max = 0.0;
  for (int64_t i = 0; i < m; ++i) {
    const double a = std::fabs(h[i]);
    if (a < kInf) h_max = pymax(h_max, a);
  }
  return {moved2, norm2, row_excess(G, h, out, m, n), h_max};
}

// One block of NB consecutive rows of W added to H's upper triangle. The block's union of
// non-zero columns is given as runs of consecutive columns (run t: columns col[t] ..
// col[t] + len[t] - 1, at first[t] in the panel), its entries copied into the panel P
// (NB, cnt). Each H entry receives the block's products in row order, accumulated in a
// register (the sums of one row at a time); the loops over a run are contiguous in H and P.
template <int NB>
inline void gram_block(const double* __restrict P, size_t cnt, const size_t* col,
                       const size_t* first, const size_t* len, size_t runs, double* __restrict H,
                       size_t n) {
  for (size_t s = 0; s < runs; ++s)
    for (size_t u = 0; u < len[s]; ++u) {
      const size_t p = first[s] + u;
      double a[NB];
#pragma GCC unroll 8
      for (int b = 0; b < NB; ++b) a[b] = P[b * cnt + p];
      double* Hi = H + (col[s] + u) * n;
      for (size_t t = s; t < runs; ++t) {
        const size_t q0 = t == s ? u : 0;
        const double* Pq = P + first[t];
        double* Hq = Hi + col[t];
        for (size_t q = q0; q < len[t]; ++q) {
          double h = Hq[q];
#pragma GCC unroll 8
          for (int b = 0; b < NB; ++b) h += a[b] * Pq[b * cnt + q];
          Hq[q] = h;
        }
      }
    }
}

// H = W'W (nv, nv) and c = r W (nv,) for W (k, nv): sums over the rows in row order, the
// upper triangle mirrored (H exactly symmetric). The rows go in blocks of 6 (a frame
// task's rows; the CoM's 3): per block only the columns where one of its rows is non-zero
// (or NaN) are visited, so each H entry receives the dense loop's products in the dense
// loop's order but for exact zeros (a tree's Jacobians are mostly zeros), each added to
// the entry held in a register. c stays dense, so a non-finite r or W entry reaches it.
inline void gram(const double* W, const double* r, int64_t k, int64_t nv, double* H, double* c) {
  constexpr int64_t kBlock = 6;
  const size_t n = static_cast<size_t>(nv);
  std::fill(H, H + n * n, 0.0);
  std::fill(c, c + n, 0.0);
  thread_local std::vector<size_t> runs_v;
  thread_local std::vector<double> panel;
  runs_v.resize(3 * n);
  panel.resize(kBlock * n);
  size_t* col = runs_v.data();
  size_t* first = col + n;
  size_t* len = first + n;
  double* P = panel.data();
  for (int64_t row0 = 0; row0 < k; row0 += kBlock) {
    const int nb = static_cast<int>(k - row0 < kBlock ? k - row0 : kBlock);
    const double* Wb = W + static_cast<size_t>(row0) * n;
    const double* rb = r + row0;
    size_t cnt = 0, runs = 0;
    bool open = false;
    for (size_t i = 0; i < n; ++i) {
      double ci = c[i];
      bool any = false;
      for (int b = 0; b < nb; ++b) {
        const double a = Wb[static_cast<size_t>(b) * n + i];
        ci += rb[b] * a;
        any |= a != 0.0;  // NaN too
      }
      c[i] = ci;
      if (any) {
        if (!open) {
          col[runs] = i;
          first[runs] = cnt;
          len[runs++] = 0;
          open = true;
        }
        ++len[runs - 1];
        for (int b = 0; b < nb; ++b) P[static_cast<size_t>(b) * n + cnt] = Wb[static_cast<size_t>(b) * n + i];
        ++cnt;
      } else {
        open = false;
      }
    }
    // The panel's rows were written with stride n: compact them to stride cnt.
    for (int b = 1; b < nb; ++b)
      std::copy(P + static_cast<size_t>(b) * n, P + static_cast<size_t>(b) * n + cnt, P + static_cast<size_t>(b) * cnt);
    switch (nb) {
      case 6: gram_block<6>(P, cnt, col, first, len, runs, H, n); break;
      case 5: gram_block<5>(P, cnt, col, first, len, runs, H, n); break;
      case 4: gram_block<4>(P, cnt, col, first, len, runs, H, n); break;
      case 3: gram_block<3>(P, cnt, col, first, len, runs, H, n); break;
      case 2: gram_block<2>(P, cnt, col, first, len, runs, H, n); break;
      default: gram_block<1>(P, cnt, col, first, len, runs, H, n); break;
    }
  }
  for (size_t i = 0; i < n; ++i)
    for (size_t j = i + 1; j < n; ++j) H[j * n + i] = H[i * n + j];
}

}  // namespace qpik::kern
