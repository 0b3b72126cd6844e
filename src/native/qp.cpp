#include "qp.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "numeric.hpp"

namespace qpik {

namespace {
using num::kInf;
constexpr double kEps = std::numeric_limits<double>::epsilon();

using num::dot;
using num::finite_all;
}  // namespace

const char* status_name(QPStatus s) {
  switch (s) {
    case QPStatus::kSolved: return "solved";
    case QPStatus::kInfeasible: return "infeasible";
    case QPStatus::kIterationLimit: return "iteration limit";
    case QPStatus::kNonFinite: return "non-finite input";
    case QPStatus::kNotConvex: return "H not positive definite";
    case QPStatus::kDegenerate: return "dependent constraints";
  }
  return "unknown";
}

DenseQP::DenseQP(int n) : n_(n) {
  const std::size_t nn = static_cast<std::size_t>(n) * n;
  L_.assign(nn, 0.0);
  dinv_.assign(n, 0.0);
  J_.assign(nn, 0.0);
  R_.assign(nn, 0.0);
  d_.assign(n, 0.0);
  z_.assign(n, 0.0);
  r_.assign(n + 1, 0.0);
  u_.assign(n + 1, 0.0);
  active_.assign(n + 1, -1);
  reserve(0, 0);
}

void DenseQP::reserve(int m, int p) {
  const int need = 2 * n_ + std::max(m, 0) + std::max(p, 0);
  if (need > cap_) {
    cons_.resize(need);
    is_active_.resize(need);
    cap_ = need;
  }
}

double DenseQP::normal_dot(const Con& k, const double* v) const {
  if (!k.row) return k.sign * v[k.var];
  return k.sign * dot(k.row, v, n_);
}

// d = J' n_k (J column-major: column i is contiguous).
void DenseQP::compute_d(const Con& k) {
  const int n = n_;
  const double* J = J_.data();
  if (!k.row) {
    for (int i = 0; i < n; ++i) d_[i] = k.sign * J[i * n + k.var];
    return;
  }
  for (int i = 0; i < n; ++i) d_[i] = k.sign * dot(J + static_cast<std::size_t>(i) * n, k.row, n);
}

// J = L^-T, needed only once a constraint enters the active set: M = L^-1 column by
// column (column k of M in M_'s row k, contiguous), then J(r, i) = M(i, r) (J
// column-major: J[i * n + r]). R starts empty.
void DenseQP::make_j() {
  const int n = n_;
  const double* L = L_.data();
  const double* dinv = dinv_.data();
  double* J = J_.data();
  // Row i of M = L^-1 is (e_i - sum_{j<i} L(i,j) M_j) / L(i,i): axpys over the rows
  // already formed, written straight into J's column i (J(r, i) = M(i, r)).
  for (int i = 0; i < n; ++i) {
    double* Ji = J + static_cast<std::size_t>(i) * n;
    const double* Li = L + static_cast<std::size_t>(i) * n;
    std::fill(Ji, Ji + n, 0.0);
    Ji[i] = 1.0;
    for (int j = 0; j < i; ++j) {
      const double a = Li[j];
      if (a == 0.0) continue;
      const double* Jj = J + static_cast<std::size_t>(j) * n;
      for (int r = 0; r <= j; ++r) Ji[r] -= a * Jj[r];
    }
    for (int r = 0; r <= i; ++r) Ji[r] *= dinv[i];
  }
  std::fill(R_.begin(), R_.end(), 0.0);
  have_j_ = true;
}

// z = J2 d2: the primal step direction (columns iq.. of J).
void DenseQP::update_z() {
  const int n = n_;
  std::fill(z_.begin(), z_.end(), 0.0);
  for (int c = iq_; c < n; ++c) {
    const double dc = d_[c];
    const double* col = J_.data() + static_cast<std::size_t>(c) * n;
    for (int r = 0; r < n; ++r) z_[r] += dc * col[r];
  }
}

// r = R^-1 d1: the change of the active multipliers (back substitution).
void DenseQP::update_r() {
  const int n = n_;
  for (int i = iq_ - 1; i >= 0; --i) {
    double acc = d_[i];
    for (int j = i + 1; j < iq_; ++j) acc -= R_[static_cast<std::size_t>(j) * n + i] * r_[j];
    r_[i] = acc / R_[static_cast<std::size_t>(i) * n + i];
  }
}

// Givens rotations zero d[iq+1..n) into d[iq], rotating J alike; d[0..iq] becomes R's new
// column. False when the new normal is (numerically) dependent on the active ones.
bool DenseQP::add_constraint(double& r_norm) {
  const int n = n_;
  double* J = J_.data();
  for (int j = n - 1; j >= iq_ + 1; --j) {
    double cc = d_[j - 1];
    double ss = d_[j];
    const double h = std::hypot(cc, ss);
    if (h == 0.0) continue;
    d_[j] = 0.0;
    ss /= h;
    cc /= h;
    if (cc < 0.0) {
      cc = -cc;
      ss = -ss;
      d_[j - 1] = -h;
    } else {
      d_[j - 1] = h;
    }
    const double xny = ss / (1.0 + cc);
    double* a = J + static_cast<std::size_t>(j - 1) * n;
    double* b = J + static_cast<std::size_t>(j) * n;
    for (int k = 0; k < n; ++k) {
      const double t1 = a[k];
      const double t2 = b[k];
      a[k] = t1 * cc + t2 * ss;
      b[k] = xny * (t1 + a[k]) - t2;
    }
  }
  ++iq_;
  double* rc = R_.data() + static_cast<std::size_t>(iq_ - 1) * n;
  for (int i = 0; i < iq_; ++i) rc[i] = d_[i];
  const double diag = std::abs(d_[iq_ - 1]);
  if (diag <= kEps * r_norm) return false;
  r_norm = std::max(r_norm, diag);
  return true;
}

// Remove the active constraint at position l (the pending one at iq_ shifts down too) and
// restore R's triangular form with Givens rotations (applied to J's columns as well).
void DenseQP::delete_constraint(int l) {
  const int n = n_;
  double* R = R_.data();
  double* J = J_.data();
  is_active_[active_[l]] = 0;
  for (int i = l; i < iq_ - 1; ++i) {
    active_[i] = active_[i + 1];
    u_[i] = u_[i + 1];
    std::copy(R + static_cast<std::size_t>(i + 1) * n, R + static_cast<std::size_t>(i + 2) * n,
              R + static_cast<std::size_t>(i) * n);
  }
  active_[iq_ - 1] = active_[iq_];
  u_[iq_ - 1] = u_[iq_];
  active_[iq_] = -1;
  u_[iq_] = 0.0;
  for (int j = 0; j < n; ++j) R[static_cast<std::size_t>(iq_ - 1) * n + j] = 0.0;
  --iq_;
  if (iq_ == 0) return;
  auto Rij = [R, n](int i, int j) -> double& { return R[static_cast<std::size_t>(j) * n + i]; };
  for (int j = l; j < iq_; ++j) {
    double cc = Rij(j, j);
    double ss = Rij(j + 1, j);
    const double h = std::hypot(cc, ss);
    if (h == 0.0) continue;
    cc /= h;
    ss /= h;
    Rij(j + 1, j) = 0.0;
    if (cc < 0.0) {
      Rij(j, j) = -h;
      cc = -cc;
      ss = -ss;
    } else {
      Rij(j, j) = h;
    }
    const double xny = ss / (1.0 + cc);
    for (int k = j + 1; k < iq_; ++k) {
      const double t1 = Rij(j, k);
      const double t2 = Rij(j + 1, k);
      Rij(j, k) = t1 * cc + t2 * ss;
      Rij(j + 1, k) = xny * (t1 + Rij(j, k)) - t2;
    }
    double* a = J + static_cast<std::size_t>(j) * n;
    double* b = J + static_cast<std::size_t>(j + 1) * n;
    for (int k = 0; k < n; ++k) {
      const double t1 = a[k];
      const double t2 = b[k];
      a[k] = t1 * cc + t2 * ss;
      b[k] = xny * (a[k] + t1) - t2;
    }
  }
}

// The minimum of the objective on A x = b from the unconstrained minimum x:
// W = L^-1 A' (n x p, row i holds entry i of every column: the substitution's inner loop
// is an axpy over the p columns) = Q [R; 0], then x -= L^-T Q [R'^-1 (A x - b); 0].
// Columns of A before i0 are zero in every row, and so are W's rows before i0 (they are
// skipped). O((n - i0)^2 p + (n - i0) p^2 + n^2) instead of the dual method's Givens
// sweeps over J (O(n^2) per equality, after forming J = L^-T in O(n^3)).
bool DenseQP::equality_step(const double* A, const double* b, int p, double* x, int i0) {
  const int n = n_;
  const std::size_t pn = static_cast<std::size_t>(p) * n;
  const std::size_t pp = static_cast<std::size_t>(p) * p;
  if (eqW_.size() < pn) eqW_.resize(pn);
  if (eqK_.size() < pp) eqK_.resize(pp);
  if (eqV_.size() < pn) eqV_.resize(pn);
  if (n - i0 < p) return false;
  const double* L = L_.data();
  const double* dinv = dinv_.data();
  double* W = eqW_.data();
  double* K = eqK_.data();
  for (int i = i0; i < n; ++i) {
    double* wi = W + static_cast<std::size_t>(i) * p;
    for (int k = 0; k < p; ++k) wi[k] = A[static_cast<std::size_t>(k) * n + i];
    const double* Li = L + static_cast<std::size_t>(i) * n;
    for (int j = i0; j < i; ++j) {
      const double a = Li[j];
      if (a == 0.0) continue;
      const double* wj = W + static_cast<std::size_t>(j) * p;
      for (int k = 0; k < p; ++k) wi[k] -= a * wj[k];
    }
    const double di = dinv[i];
    for (int k = 0; k < p; ++k) wi[k] *= di;
  }
  // W = Q [R; 0] by Householder reflections (column k's reflector in V's column k, on
  // rows i0 + k ..; R in K's upper triangle): orthogonal, so R's conditioning is W's, not
  // its square's (the normal equations W'W would square it, and the contacts of a
  // floating base with a nearly singular H make W ill-conditioned).
  double* V = eqV_.data();
  double rmax = 0.0;
  for (int k = 0; k < p; ++k) {
    const int top = i0 + k;
    double norm2 = 0.0;
    for (int i = top; i < n; ++i) {
      const double w = W[static_cast<std::size_t>(i) * p + k];
      norm2 += w * w;
    }
    const double norm = std::sqrt(norm2);
    const double w0 = W[static_cast<std::size_t>(top) * p + k];
    const double alpha = w0 > 0.0 ? -norm : norm;
    double vtv = 0.0;
    for (int i = top; i < n; ++i) {
      double v = W[static_cast<std::size_t>(i) * p + k];
      if (i == top) v -= alpha;
      V[static_cast<std::size_t>(i) * p + k] = v;
      vtv += v * v;
    }
    K[static_cast<std::size_t>(k) * p + k] = alpha;
    rmax = std::max(rmax, std::abs(alpha));
    if (!(std::abs(alpha) > 1e-13 * rmax) || !(vtv > 0.0)) return false;  // dependent
    const double f = 2.0 / vtv;
    for (int j = k + 1; j < p; ++j) {
      double s = 0.0;
      for (int i = top; i < n; ++i)
        s += V[static_cast<std::size_t>(i) * p + k] * W[static_cast<std::size_t>(i) * p + j];
      s *= f;
      for (int i = top; i < n; ++i)
        W[static_cast<std::size_t>(i) * p + j] -= s * V[static_cast<std::size_t>(i) * p + k];
      K[static_cast<std::size_t>(k) * p + j] = W[static_cast<std::size_t>(top) * p + j];
    }
  }
  // A x_new = b with x_new = x - L^-T Q [0; z; 0], R' z = A x - b (A = W' L').
  double* zq = u_.data();  // n + 1 entries
  std::fill(zq, zq + n, 0.0);
  for (int i = 0; i < p; ++i) {
    double res = dot(A + static_cast<std::size_t>(i) * n, x, n) - b[i];
    for (int k = 0; k < i; ++k) res -= K[static_cast<std::size_t>(k) * p + i] * zq[i0 + k];
    zq[i0 + i] = res / K[static_cast<std::size_t>(i) * p + i];
  }
  for (int k = p - 1; k >= 0; --k) {  // y = H_0 ... H_{p-1} [0; z; 0]
    const int top = i0 + k;
    double s = 0.0, vtv = 0.0;
    for (int i = top; i < n; ++i) {
      const double v = V[static_cast<std::size_t>(i) * p + k];
      s += v * zq[i];
      vtv += v * v;
    }
    s *= 2.0 / vtv;
    for (int i = top; i < n; ++i) zq[i] -= s * V[static_cast<std::size_t>(i) * p + k];
  }
  // x -= L^-T y.
  double* y = z_.data();
  std::copy(zq, zq + n, y);
  for (int i = n - 1; i >= 0; --i) {
    const double* Li = L + static_cast<std::size_t>(i) * n;
    const double xi = y[i] * dinv[i];
    x[i] -= xi;
    for (int k = 0; k < i; ++k) y[k] -= xi * Li[k];
  }
  return true;
}

// H = L L' (L lower, row-major) column by column (Crout): column j's entries below the
// diagonal are independent contiguous dot products of finished rows, so they overlap in
// the pipeline instead of each waiting for the previous one's division. With rev, of H
// with its variables in reverse order. False when H is not positive definite.
bool DenseQP::factor(const double* H, bool rev) {
  const int n = n_;
  double* L = L_.data();
  double* dinv = dinv_.data();
  auto h = [H, n, rev](int i, int j) {
    return rev ? H[static_cast<std::size_t>(n - 1 - i) * n + (n - 1 - j)]
               : H[static_cast<std::size_t>(i) * n + j];
  };
  for (int j = 0; j < n; ++j) {
    double* Lj = L + static_cast<std::size_t>(j) * n;
    const double diag = h(j, j) - dot(Lj, Lj, j);
    if (!(diag > 0.0)) return false;
    const double ljj = std::sqrt(diag);
    Lj[j] = ljj;
    const double inv = 1.0 / ljj;
    dinv[j] = inv;
    for (int i = j + 1; i < n; ++i) {
      double* Li = L + static_cast<std::size_t>(i) * n;
      Li[j] = (h(i, j) - dot(Li, Lj, j)) * inv;  // H's lower triangle
    }
  }
  return true;
}

// x = -H^-1 c with the factor: L y = -c (forward), L' x = y (backward, as sweeps over L's
// rows).
void DenseQP::unconstrained(const double* c, double* x) {
  const int n = n_;
  const double* L = L_.data();
  const double* dinv = dinv_.data();
  double* y = z_.data();
  for (int i = 0; i < n; ++i) {
    const double* Li = L + static_cast<std::size_t>(i) * n;
    y[i] = (-c[i] - dot(Li, y, i)) * dinv[i];
  }
  for (int i = n - 1; i >= 0; --i) {
    const double* Li = L + static_cast<std::size_t>(i) * n;
    const double xi = y[i] * dinv[i];
    x[i] = xi;
    for (int k = 0; k < i; ++k) y[k] -= xi * Li[k];
  }
}

// Equalities only, every inequality inactive at their minimum: that minimum in the
// variable order (as given or reversed) in which A's rows have the longer run of leading
// zero columns (a floating base's feet: the base and the legs come first in the model's
// order, so reversed). False when it does not apply or an inequality is violated (x is
// then scratch).
bool DenseQP::equality_only(const double* H, const double* c, const double* lb,
                            const double* ub, const double* G, const double* h, int m,
                            const double* A, const double* b, int p, double* x) {
  const int n = n_;
  int first = n, last = -1;
  for (int k = 0; k < p; ++k) {
    const double* a = A + static_cast<std::size_t>(k) * n;
    int f = 0, l = n - 1;
    while (f < n && a[f] == 0.0) ++f;
    while (l >= 0 && a[l] == 0.0) --l;
    first = std::min(first, f);
    last = std::max(last, l);
  }
  if (last < 0) return false;  // zero rows: the dual method judges them
  const bool rev = (n - 1 - last) > first;
  const double* Ao = A;
  const double* co = c;
  if (rev) {
    const std::size_t pn = static_cast<std::size_t>(p) * n;
    if (revA_.size() < pn + 2 * static_cast<std::size_t>(n)) revA_.resize(pn + 2 * n);
    double* Ar = revA_.data();
    for (int k = 0; k < p; ++k)
      for (int i = 0; i < n; ++i)
        Ar[static_cast<std::size_t>(k) * n + i] = A[static_cast<std::size_t>(k) * n + n - 1 - i];
    double* cr = Ar + pn;
    for (int i = 0; i < n; ++i) cr[i] = c[n - 1 - i];
    Ao = Ar;
    co = cr;
  }
  if (!factor(H, rev)) return false;
  double* xs = rev ? revA_.data() + static_cast<std::size_t>(p) * n + n : x;
  unconstrained(co, xs);
  if (!equality_step(Ao, b, p, xs, rev ? n - 1 - last : first)) return false;
  if (rev)
    for (int i = 0; i < n; ++i) x[i] = xs[n - 1 - i];
  // The inequalities, as the dual method reads them (normal' x >= rhs within feas_tol).
  for (int i = 0; i < n; ++i) {
    if (lb[i] > -kInf && x[i] - lb[i] < -feas_tol * (1.0 + std::abs(lb[i]))) return false;
    if (ub[i] < kInf && ub[i] - x[i] < -feas_tol * (1.0 + std::abs(ub[i]))) return false;
  }
  for (int i = 0; i < m; ++i) {
    if (!(h[i] < kInf)) continue;
    const double s = h[i] - dot(G + static_cast<std::size_t>(i) * n, x, n);
    if (s < -feas_tol * (1.0 + std::abs(h[i]))) return false;
  }
  return true;
}


QPStatus DenseQP::solve(const double* H, const double* c, const double* lb, const double* ub,
                        const double* G, const double* h, int m, const double* A,
                        const double* b, int p, double* x) {
  return solve_impl(H, nullptr, c, lb, ub, G, h, m, A, b, p, x);
}

QPStatus DenseQP::solve_factored(const double* R, const double* c, const double* lb,
                                 const double* ub, const double* G, const double* h, int m,
                                 const double* A, const double* b, int p, double* x) {
  return solve_impl(nullptr, R, c, lb, ub, G, h, m, A, b, p, x);
}

QPStatus DenseQP::solve_impl(const double* H, const double* R, const double* c,
                             const double* lb, const double* ub, const double* G,
                             const double* h, int m, const double* A, const double* b, int p,
                             double* x) {
  const int n = n_;
  iterations_ = 0;
  iq_ = 0;
  violation_ = 0.0;
  eq_step_used_ = false;
  if (m < 0 || p < 0) return QPStatus::kNonFinite;
  reserve(m, p);  // no-op once the adapter has reserved its row counts

  // --- inputs: NaN anywhere, inf where it has no meaning -----------------------------
  const std::size_t nn = static_cast<std::size_t>(n) * n;
  if (!finite_all(H ? H : R, nn) || !finite_all(c, n)) return QPStatus::kNonFinite;
  if (m && !finite_all(G, static_cast<std::size_t>(m) * n)) return QPStatus::kNonFinite;
  if (p && (!finite_all(A, static_cast<std::size_t>(p) * n) || !finite_all(b, p)))
    return QPStatus::kNonFinite;
  for (int i = 0; i < n; ++i) {
    if (std::isnan(lb[i]) || std::isnan(ub[i])) return QPStatus::kNonFinite;
  }
  for (int i = 0; i < m; ++i) {
    if (std::isnan(h[i])) return QPStatus::kNonFinite;
  }
  for (int i = 0; i < n; ++i) {
    if (lb[i] > ub[i] || lb[i] == kInf || ub[i] == -kInf) return QPStatus::kInfeasible;
  }
  for (int i = 0; i < m; ++i) {
    if (h[i] == -kInf) return QPStatus::kInfeasible;
  }

  // --- equalities only: their range-space step, when no inequality is active --------
  bool fixed = false;
  for (int i = 0; i < n && !fixed; ++i) fixed = lb[i] == ub[i];
  if (p && !R && !fixed && p <= n && equality_only(H, c, lb, ub, G, h, m, A, b, p, x)) {
    iterations_ = 1;
    iq_ = p;
    eq_step_used_ = true;
    return QPStatus::kSolved;
  }

  // --- H = L L' (L lower, row-major), the unconstrained minimum x = -H^-1 c ----------
  double* L = L_.data();
  double* dinv = dinv_.data();
  if (R) {  // H = R'R: L = R' (R upper, row-major), a non-zero diagonal made positive
    for (int i = 0; i < n; ++i) {
      const double* Ri = R + static_cast<std::size_t>(i) * n;
      const double sgn = Ri[i] < 0.0 ? -1.0 : 1.0;
      if (!(Ri[i] != 0.0)) return QPStatus::kNotConvex;
      for (int j = i; j < n; ++j) L[static_cast<std::size_t>(j) * n + i] = sgn * Ri[j];
      dinv[i] = 1.0 / L[static_cast<std::size_t>(i) * n + i];
    }
  } else if (!factor(H, false)) {
    return QPStatus::kNotConvex;
  }
  unconstrained(c, x);
  have_j_ = false;

  // --- constraints: equalities first, then inequalities (normal' x >= rhs) ----------
  int nc = 0;
  for (int i = 0; i < p; ++i) cons_[nc++] = Con{A + static_cast<std::size_t>(i) * n, 0, 1.0, b[i]};
  for (int i = 0; i < n; ++i) {
    if (lb[i] == ub[i]) cons_[nc++] = Con{nullptr, i, 1.0, lb[i]};
  }
  const int neq = nc;
  for (int i = 0; i < n; ++i) {
    if (lb[i] == ub[i]) continue;
    if (lb[i] > -kInf) cons_[nc++] = Con{nullptr, i, 1.0, lb[i]};
    if (ub[i] < kInf) cons_[nc++] = Con{nullptr, i, -1.0, -ub[i]};
  }
  for (int i = 0; i < m; ++i) {
    if (h[i] < kInf) cons_[nc++] = Con{G + static_cast<std::size_t>(i) * n, 0, -1.0, -h[i]};
  }
  std::fill(is_active_.begin(), is_active_.begin() + nc, std::uint8_t{0});
  const int limit = iter_limit > 0 ? iter_limit : 10 * (n + nc) + 100;
  double r_norm = 1.0;

  // --- equalities: each a full step onto its hyperplane -----------------------------
  if (neq > n) return QPStatus::kDegenerate;
  if (neq) make_j();
  for (int k = 0; k < neq; ++k) {
    const Con& con = cons_[k];
    compute_d(con);
    update_z();
    update_r();
    double dd2 = 0.0;
    for (int i = iq_; i < n; ++i) dd2 += d_[i] * d_[i];
    const double t2 = dd2 > 0.0 ? (con.rhs - normal_dot(con, x)) / dd2 : 0.0;
    for (int i = 0; i < n; ++i) x[i] += t2 * z_[i];
    u_[iq_] = t2;
    for (int i = 0; i < iq_; ++i) u_[i] -= t2 * r_[i];
    active_[iq_] = k;
    is_active_[k] = 1;
    if (!add_constraint(r_norm)) return QPStatus::kDegenerate;
  }

  // --- inequalities: add the most violated one until none is --------------------------
  for (;;) {
    if (++iterations_ > limit) return QPStatus::kIterationLimit;
    int ip = -1;
    double worst = 0.0;
    for (int k = neq; k < nc; ++k) {
      if (is_active_[k] == 1) continue;
      const Con& con = cons_[k];
      const double s = normal_dot(con, x) - con.rhs;
      // A row set aside at a degenerate vertex (2, below) counts again only when it is
      // violated beyond dep_tol.
      const double tol = is_active_[k] == 2 ? dep_tol : feas_tol;
      if (s < -tol * (1.0 + std::abs(con.rhs)) && s < worst) {
        worst = s;
        ip = k;
      }
    }
    if (ip < 0) return QPStatus::kSolved;
    if (!have_j_) make_j();
    const Con& con = cons_[ip];
    double sp = worst;
    u_[iq_] = 0.0;
    active_[iq_] = ip;
    for (;;) {
      if (++iterations_ > limit) return QPStatus::kIterationLimit;
      compute_d(con);
      update_z();
      update_r();
      // Dual step length: the first active inequality whose multiplier reaches zero.
      double t1 = kInf;
      int l = -1;
      for (int i = neq; i < iq_; ++i) {
        if (r_[i] > 0.0) {
          const double v = u_[i] / r_[i];
          if (v < t1) {
            t1 = v;
            l = i;
          }
        }
      }
      // Primal step length: onto the violated constraint, unless n_ip is in the span of
      // the active normals (|d2| ~ roundoff relative to |d|).
      double dd = 0.0;
      double dd2 = 0.0;
      for (int i = 0; i < n; ++i) dd += d_[i] * d_[i];
      for (int i = iq_; i < n; ++i) dd2 += d_[i] * d_[i];
      const double t2 = dd2 > 1e-20 * dd ? -sp / dd2 : kInf;
      const double t = std::min(t1, t2);
      if (t == kInf) {
        // n_ip is in the span of the active normals and no multiplier limits the dual
        // step: the active constraints fix n_ip'x. At a degenerate vertex (more
        // constraints through the solution than unknowns: a lower priority level whose
        // higher levels and bounds leave a single point) the row is then only violated
        // by the roundoff of reaching that vertex; that is not infeasibility. Set such a
        // row aside (it counts again if it becomes violated beyond dep_tol).
        if (sp >= -dep_tol * (1.0 + std::abs(con.rhs))) {
          is_active_[ip] = 2;
          active_[iq_] = -1;
          break;
        }
        violation_ = -sp;
        return QPStatus::kInfeasible;
      }
      if (t2 == kInf) {  // dual step only: drop the blocking constraint
        for (int i = 0; i < iq_; ++i) u_[i] -= t * r_[i];
        u_[iq_] += t;
        delete_constraint(l);
        continue;
      }
      for (int i = 0; i < n; ++i) x[i] += t * z_[i];
      for (int i = 0; i < iq_; ++i) u_[i] -= t * r_[i];
      u_[iq_] += t;
      if (t == t2) {  // full step: ip becomes active
        if (!add_constraint(r_norm)) return QPStatus::kDegenerate;
        is_active_[ip] = 1;
        break;
      }
      delete_constraint(l);  // partial step: drop the blocking constraint, retry ip
      sp = normal_dot(con, x) - con.rhs;
      if (sp >= 0.0) {  // satisfied by the partial step after all (roundoff)
        active_[iq_] = -1;
        break;
      }
    }
  }
}

}  // namespace qpik
