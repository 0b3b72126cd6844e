// A dense, exact QP solver: Goldfarb and Idnani's dual active-set method (Math.
// Programming 27, 1983), in the formulation of quadprog / eiquadprog (Cholesky factor,
// J = L^-T updated with Givens rotations, R upper triangular). J is formed only when a
// constraint becomes active: the usual tick, whose unconstrained minimum is feasible, costs
// one Cholesky factorization and two triangular solves.
//
//   minimize    0.5 x'Hx + c'x
//   subject to  lb <= x <= ub,  G x <= h,  A x = b
//
// H symmetric positive definite (its lower triangle is read). Bounds are kept as bounds
// (a unit normal costs O(n), not a dense row); lb == ub is an equality. The workspace is
// sized at construction (and grown by reserve()); solve() does not allocate.
#pragma once

#include <cstdint>
#include <vector>

namespace qpik {

enum class QPStatus : int {
  kSolved = 0,
  kInfeasible = 1,      // no x satisfies the constraints (also lb > ub, h = -inf)
  kIterationLimit = 2,  // iteration limit reached first
  kNonFinite = 3,       // NaN in any input, inf in H, c, G, A or b
  kNotConvex = 4,       // H is not positive definite (Cholesky failed)
  kDegenerate = 5,      // linearly dependent equalities, or a numerically dependent row
};

class DenseQP {
 public:
  explicit DenseQP(int n);

  // Make room for m inequality rows and p equality rows (allocates only when growing).
  void reserve(int m, int p);

  // Solve; x (n,) receives the solution when the status is kSolved (else the last
  // iterate). G (m, n), A (p, n) row-major; pointers may be null when m or p is 0.
  QPStatus solve(const double* H, const double* c, const double* lb, const double* ub,
                 const double* G, const double* h, int m, const double* A, const double* b,
                 int p, double* x);

  // The same, with H given by an upper triangular factor R (n, n), row-major, H = R'R:
  // from a QR factorization of the objective's rows, which keeps their condition number
  // (forming H = F'F squares it). R's diagonal must be non-zero; its lower part is not read.
  QPStatus solve_factored(const double* R, const double* c, const double* lb, const double* ub,
                          const double* G, const double* h, int m, const double* A,
                          const double* b, int p, double* x);

  int n() const { return n_; }
  int iterations() const { return iterations_; }
  int active() const { return iq_; }
  bool equality_step_used() const { return eq_step_used_; }
  // After kInfeasible: the violation of the row that proved it (0 otherwise).
  double violation() const { return violation_; }

  // A constraint counts as violated when n'x - rhs < -feas_tol (1 + |rhs|).
  double feas_tol = 1e-12;
  // A violated constraint whose normal depends on the active ones (no step can reduce its
  // violation) makes the problem infeasible only beyond dep_tol (1 + |rhs|); below, it is
  // the roundoff of a degenerate vertex and the row is set aside.
  double dep_tol = 1e-9;
  // 0: automatic (10 (n + rows) + 100).
  int iter_limit = 0;

 private:
  struct Con {
    const double* row;  // dense normal (row of G or A), or null for a bound
    int var;            // the bounded variable when row is null
    double sign;        // the normal is sign * row (or sign * e_var)
    double rhs;         // normal' x >= rhs (inequality) or == rhs (equality)
  };

  QPStatus solve_impl(const double* H, const double* R, const double* c, const double* lb,
                      const double* ub, const double* G, const double* h, int m,
                      const double* A, const double* b, int p, double* x);
  double normal_dot(const Con& k, const double* v) const;
  void compute_d(const Con& k);
  void update_z();
  void update_r();
  bool add_constraint(double& r_norm);
  void delete_constraint(int l);
  void make_j();
  // Equalities only: the range-space step x = x0 - H^-1 A' (A H^-1 A')^-1 (A x0 - b),
  // through a QR factorization of L^-1 A'; false when A's rows are (numerically)
  // dependent (the full method then decides).
  bool equality_step(const double* A, const double* b, int p, double* x, int i0);
  bool equality_only(const double* H, const double* c, const double* lb, const double* ub,
                     const double* G, const double* h, int m, const double* A,
                     const double* b, int p, double* x);
  bool factor(const double* H, bool rev);
  void unconstrained(const double* c, double* x);

  int n_;
  int cap_ = 0;  // capacity of the constraint arrays
  int iterations_ = 0;
  int iq_ = 0;  // size of the active set
  double violation_ = 0.0;
  std::vector<double> L_;      // n x n, row-major: the Cholesky factor (lower)
  std::vector<double> dinv_;   // 1 / L(i, i)
  std::vector<double> J_, R_;  // n x n, column-major
  bool have_j_ = false;
  std::vector<double> d_, z_, r_, u_;
  std::vector<Con> cons_;
  std::vector<int> active_;          // active set: constraint indices, position -> k
  std::vector<std::uint8_t> is_active_;  // 0 inactive, 1 active, 2 set aside (degenerate)
  bool eq_step_used_ = false;
  std::vector<double> eqW_, eqK_, eqV_, revA_;  // equality_step's scratch: W, V (n x p), R (p x p)
};

const char* status_name(QPStatus s);

}  // namespace qpik
