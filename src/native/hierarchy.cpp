// Strict priority levels in one native call: the lexicographic solve of
// qpik/ik/control/hierarchy.py (docs/priorities.md) over the tick's assembled workspace.
//
// Level k (from `start`) solves
//
//   minimize    1/2 v'(H_k + mu I)v + c_k'v           (H_k + mu I = R'R, by QR)
//   subject to  lb <= v <= ub,  G v <= h,  A v = b                (k = 0)
//               lb <= v <= ub,  G v <= h,  Q_k v = Q_k v_{k-1}    (k >= 1)
//
// with H_k = F_k'F_k and c_k = F_k'r_k from level k's rows of W and r plus its diagonal
// (posture/damping) terms, and Q_k an orthonormal basis of the row space of
// [A; F_0; ...; F_{k-1}] (each row scaled to unit norm), grown level by level with
// Gram-Schmidt (two passes) instead of an SVD of the whole stack: a row whose remainder
// after the projection is below rank_tol is dependent and is not kept. Each level has its
// own DenseQP (workspace allocated once, kept across ticks). Every level's answer is
// checked (bounds, rows, equalities, as qpik's Recovery.check) and clipped into the
// bounds before the next level reads it. The first level that fails stops the sequence:
// `v` then holds the level above's command and the caller continues on its general path.
#include "hierarchy.hpp"

#include <nanobind/ndarray.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "args.hpp"
#include "mj.hpp"
#include "numeric.hpp"
#include "qp.hpp"
#include "tick.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace qpik {

namespace {

using args::Arr;
using args::CArr;
using args::CIdx;
using args::expect;

using num::dot;
using num::kInf;

// The inputs of one solve (the assembled workspace's arrays), checked by the binding.
struct In {
  const double* W;        // (k, nv) weighted task rows
  const double* r;        // (k,) their residuals [1/s]
  const int64_t* rows;    // level k's rows of W: rows[offsets[k]:offsets[k+1]]
  const int64_t* offsets; // (L + 1,)
  const double* const* D2;  // (L,) each level's Hessian diagonal (nv,) (posture, damping)
  const double* const* CD;  // (L,) and its linear term (nv,)
  double mu;              // regularization on every level's diagonal
  const double *lb, *ub, *G, *h, *A, *b;
  int m, p;
  double bound_tol, tol2;
};

// What a solve did. code (an Outcome, tick.hpp) 0 kCommitted: every level solved (or
// decided); 2 kNotSolved: level `level`'s QP failed with `qp_status`; 3 kCheckFailed: its
// answer failed the check `check` (1 bounds, 2 inequality rows, 3 equality rows) by
// `excess`.
struct Out {
  Outcome code = Outcome::kCommitted;
  int level = -1, qp_status = 0, iterations = 0, check = 0, solved = 0;
  double excess = 0.0, solve_time = 0.0;
};

class Levels {
 public:
  Levels(int nv, int n_levels) : nv_(nv), L_(n_levels) {
    qps_.reserve(n_levels);
    for (int k = 0; k < n_levels; ++k) qps_.emplace_back(nv);
    const std::size_t nn = static_cast<std::size_t>(nv) * nv;
    H_.assign(nn, 0.0);
    Q_.assign(nn, 0.0);
    c_.assign(nv, 0.0);
    bq_.assign(nv, 0.0);
    x_.assign(nv, 0.0);
    y_.assign(nv, 0.0);
    u_.assign(nv, 0.0);
  }

  int nv() const { return nv_; }
  int n_levels() const { return L_; }
  int rank() const { return rank_; }
  double feas_tol() const { return qps_[0].feas_tol; }
  void set_feas_tol(double t) {
    for (auto& q : qps_) q.feas_tol = t;
  }
  double dep_tol() const { return qps_[0].dep_tol; }
  void set_dep_tol(double t) {
    for (auto& q : qps_) q.dep_tol = t;
  }

  // A row whose remainder after the projection on the basis is below rank_tol (the row
  // scaled to unit norm) is dependent.
  double rank_tol = 1e-9;

  Out solve(const In& in, int start, double* v, double* residuals) {
    const auto t0 = std::chrono::steady_clock::now();
    const int nv = nv_;
    Out out;
    rank_ = 0;
    for (int i = 0; i < in.p; ++i) add_row(in.A + static_cast<std::size_t>(i) * nv);
    for (int k = 0; k < L_; ++k) {
      if (k > 0) add_level(in, k - 1);
      if (k < start) continue;
      if (k > 0 && rank_ >= nv) break;  // no freedom left: the remaining levels are decided
      objective(in, k);
      const double* Aeq = k == 0 ? in.A : Q_.data();
      const double* beq = in.b;
      int peq = k == 0 ? in.p : rank_;
      if (k > 0) {
        for (int i = 0; i < rank_; ++i)
          bq_[i] = dot(Q_.data() + static_cast<std::size_t>(i) * nv, v, nv);
        beq = bq_.data();
      }
      DenseQP& qp = qps_[k];
      const QPStatus st = qp.solve_factored(H_.data(), c_.data(), in.lb, in.ub, in.G, in.h, in.m,
                                            Aeq, beq, peq, x_.data());
      out.iterations += qp.iterations();
      if (st != QPStatus::kSolved) {
        out.code = Outcome::kNotSolved;
        out.level = k;
        out.qp_status = static_cast<int>(st);
        out.excess = qp.violation();
        break;
      }
      if (!check(in, Aeq, beq, peq, out)) {
        out.code = Outcome::kCheckFailed;
        out.level = k;
        break;
      }
      std::copy(y_.begin(), y_.end(), v);
      ++out.solved;
    }
    for (int k = 0; k < L_; ++k) residuals[k] = residual(in, k, v);
    out.solve_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return out;
  }

 private:
  // Gram-Schmidt, two passes: append a (scaled to unit norm) to the basis unless dependent.
  void add_row(const double* a) {
    const int nv = nv_;
    if (rank_ >= nv) return;
    const double norm = std::sqrt(dot(a, a, nv));
    if (!(norm > 0.0) || !(norm < kInf)) return;
    double* u = u_.data();
    for (int i = 0; i < nv; ++i) u[i] = a[i] / norm;
    add_unit_vector();
  }

  void add_axis(int j) {
    if (rank_ >= nv_) return;
    std::fill(u_.begin(), u_.end(), 0.0);
    u_[j] = 1.0;
    add_unit_vector();
  }

  void add_unit_vector() {
    const int nv = nv_;
    double* u = u_.data();
    for (int pass = 0; pass < 2; ++pass) {
      for (int j = 0; j < rank_; ++j) {
        const double* q = Q_.data() + static_cast<std::size_t>(j) * nv;
        const double s = dot(q, u, nv);
        for (int i = 0; i < nv; ++i) u[i] -= s * q[i];
      }
    }
    const double rest = std::sqrt(dot(u, u, nv));
    if (!(rest > rank_tol)) return;
    double* q = Q_.data() + static_cast<std::size_t>(rank_) * nv;
    for (int i = 0; i < nv; ++i) q[i] = u[i] / rest;
    ++rank_;
  }

  void add_level(const In& in, int k) {
    const int nv = nv_;
    for (int64_t j = in.offsets[k]; j < in.offsets[k + 1]; ++j)
      add_row(in.W + static_cast<std::size_t>(in.rows[j]) * nv);
    const double* d2 = in.D2[k];
    for (int i = 0; i < nv; ++i) {
      if (d2[i] > 0.0) add_axis(i);
    }
  }

  // The factor R (upper triangular, H_k + mu I = R'R) of level k's objective, by Givens
  // row updates (LINPACK's dchud) of diag(sqrt(d2 + mu)) with each of its rows of W: the
  // condition number of the rows, not its square (as forming H = F'F would give, which
  // is what made badly conditioned levels fail: a level that leaves freedom has H_k's
  // small eigenvalues at mu, 1e-12 by default). And c = F_k'r_k + its diagonal terms'.
  void objective(const In& in, int k) {
    const int nv = nv_;
    double* R = H_.data();
    double* c = c_.data();
    double* w = u_.data();
    std::fill(H_.begin(), H_.end(), 0.0);
    const double* d2 = in.D2[k];
    const double* cd = in.CD[k];
    for (int i = 0; i < nv; ++i) {
      c[i] = cd[i];
      R[static_cast<std::size_t>(i) * nv + i] = std::sqrt(d2[i] + in.mu);
    }
    for (int64_t j = in.offsets[k]; j < in.offsets[k + 1]; ++j) {
      const double* row = in.W + static_cast<std::size_t>(in.rows[j]) * nv;
      const double rj = in.r[in.rows[j]];
      for (int a = 0; a < nv; ++a) {
        w[a] = row[a];
        c[a] += rj * row[a];
      }
      for (int i = 0; i < nv; ++i) {
        const double wi = w[i];
        if (wi == 0.0) continue;
        double* Ri = R + static_cast<std::size_t>(i) * nv;
        const double rho = std::hypot(Ri[i], wi);
        const double cs = Ri[i] / rho, sn = wi / rho;
        Ri[i] = rho;
        for (int b = i + 1; b < nv; ++b) {
          const double t = Ri[b];
          Ri[b] = cs * t + sn * w[b];
          w[b] = cs * w[b] - sn * t;
        }
      }
    }
  }

  // Recovery.check: clip x into the bounds (y_), then bounds, inequality rows and
  // equality rows within bound_tol (absolute, or relative to the largest finite |rhs|).
  bool check(const In& in, const double* Aeq, const double* beq, int peq, Out& out) {
    const int nv = nv_;
    const double tol = in.bound_tol;
    double moved2 = 0.0;
    for (int i = 0; i < nv; ++i) {
      const double xi = x_[i];
      const double yi = std::min(std::max(xi, in.lb[i]), in.ub[i]);
      if (!(xi == xi) || !(std::abs(xi) < kInf)) {
        moved2 = kInf;
        y_[i] = xi;
        continue;
      }
      y_[i] = yi;
      moved2 += (xi - yi) * (xi - yi);
    }
    if (!(moved2 <= in.tol2)) {
      out.check = 1;
      out.excess = std::sqrt(moved2);
      return false;
    }
    auto rows_ok = [&](const double* M, const double* rhs, int n, bool equality) {
      double worst = 0.0, rhs_max = 0.0;
      for (int i = 0; i < n; ++i) {
        const double s = dot(M + static_cast<std::size_t>(i) * nv, y_.data(), nv) - rhs[i];
        const double e = equality ? std::abs(s) : s;
        if (!(e <= worst)) worst = e;  // NaN sticks
        if (std::abs(rhs[i]) < kInf) rhs_max = std::max(rhs_max, std::abs(rhs[i]));
      }
      if (worst <= tol || worst <= tol * (1.0 + rhs_max)) return true;
      out.check = equality ? 3 : 2;
      out.excess = worst;
      return false;
    };
    if (in.m && !rows_ok(in.G, in.h, in.m, false)) return false;
    if (peq && !rows_ok(Aeq, beq, peq, true)) return false;
    return true;
  }

  // |F_k v + r_k| [1/s]: level k's rows and its diagonal rows sqrt(d2_i) e_i.
  double residual(const In& in, int k, const double* v) const {
    const int nv = nv_;
    double s = 0.0;
    for (int64_t j = in.offsets[k]; j < in.offsets[k + 1]; ++j) {
      const int64_t row = in.rows[j];
      const double e = dot(in.W + static_cast<std::size_t>(row) * nv, v, nv) + in.r[row];
      s += e * e;
    }
    const double* d2 = in.D2[k];
    const double* cd = in.CD[k];
    for (int i = 0; i < nv; ++i) {
      if (d2[i] > 0.0) {
        const double sq = std::sqrt(d2[i]);
        const double e = sq * v[i] + cd[i] / sq;
        s += e * e;
      }
    }
    return std::sqrt(s);
  }

  int nv_, L_;
  int rank_ = 0;
  std::vector<DenseQP> qps_;
  std::vector<double> H_, Q_, c_, bq_, x_, y_, u_;
};

// Levels with its arrays bound once (Levels.bind), so that a tick's call passes only
// scalars: the arrays are the assembler's workspace views (the same objects every tick),
// kept alive here.
struct BoundLevels {
  Levels levels;
  std::vector<nb::ndarray<>> keep;  // the bound arrays (references to them)
  std::vector<const double*> d2, cd;  // each level's diagonal terms
  In in{};
  double* v = nullptr;
  double* residuals = nullptr;
  bool bound = false;
  // The configuration a run may commit to (bind_model): mj_integratePos, then the next
  // tick's kinematics, as the one-call tick does.
  nb::object model_ref, data_ref;
  const mjModel* m = nullptr;
  mjData* d = nullptr;
  std::vector<double> q_old;

  BoundLevels(int nv, int n_levels) : levels(nv, n_levels) {}
};

// An (nv,) float64 C-contiguous array taken as it is (no conversion: its memory is read
// at every run).
CArr vector_arg(nb::handle item, const char* name, int64_t i, int64_t nv) {
  CArr a;
  if (!nb::try_cast(item, a, false))
    throw nb::type_error((std::string(name) + "[" + std::to_string(i) +
                          "] must be a float64 C-contiguous array").c_str());
  expect(a, name, {nv});
  return a;
}

void levels_bind(BoundLevels& self, CArr W, CArr r, CIdx rows, CIdx offsets, nb::list D2,
                 nb::list CD, CArr lb, CArr ub, CArr G, CArr h, CArr A, CArr b, Arr v,
                 Arr residuals) {
  const int64_t nv = self.levels.nv(), L = self.levels.n_levels();
  expect(W, "W", {-1, nv});
  const int64_t k = static_cast<int64_t>(W.shape(0));
  expect(r, "r", {k});
  expect(offsets, "offsets", {L + 1});
  if (static_cast<int64_t>(nb::len(D2)) != L || static_cast<int64_t>(nb::len(CD)) != L)
    throw nb::value_error("D2 and CD must have one array per level");
  expect(lb, "lb", {nv});
  expect(ub, "ub", {nv});
  expect(G, "G", {-1, nv});
  const int64_t m = static_cast<int64_t>(G.shape(0));
  expect(h, "h", {m});
  expect(A, "A", {-1, nv});
  const int64_t p = static_cast<int64_t>(A.shape(0));
  expect(b, "b", {p});
  expect(v, "v", {nv});
  expect(residuals, "residuals", {L});
  const int64_t* off = offsets.data();
  const int64_t n_rows = static_cast<int64_t>(rows.shape(0));
  if (off[0] != 0 || off[L] != n_rows)
    throw nb::value_error("offsets must start at 0 and end at len(rows)");
  for (int64_t i = 0; i < L; ++i) {
    if (off[i + 1] < off[i]) throw nb::value_error("offsets must not decrease");
  }
  for (int64_t i = 0; i < n_rows; ++i) {
    if (rows.data()[i] < 0 || rows.data()[i] >= k)
      throw nb::value_error(("rows[" + std::to_string(i) + "] out of range [0, " +
                             std::to_string(k) + ")").c_str());
  }
  self.keep = {nb::ndarray<>(W), nb::ndarray<>(r),  nb::ndarray<>(rows), nb::ndarray<>(offsets),
               nb::ndarray<>(lb), nb::ndarray<>(ub), nb::ndarray<>(G),    nb::ndarray<>(h),
               nb::ndarray<>(A),  nb::ndarray<>(b),  nb::ndarray<>(v),    nb::ndarray<>(residuals)};
  self.d2.assign(L, nullptr);
  self.cd.assign(L, nullptr);
  for (int64_t i = 0; i < L; ++i) {
    CArr d = vector_arg(D2[i], "D2", i, nv);
    CArr c = vector_arg(CD[i], "CD", i, nv);
    self.d2[i] = d.data();
    self.cd[i] = c.data();
    self.keep.emplace_back(d);
    self.keep.emplace_back(c);
  }
  self.in = In{W.data(), r.data(), rows.data(), off, self.d2.data(), self.cd.data(), 0.0,
               lb.data(), ub.data(), G.data(), h.data(), A.data(), b.data(),
               static_cast<int>(m), static_cast<int>(p), 0.0, 0.0};
  self.v = v.data();
  self.residuals = residuals.data();
  self.bound = true;
}

void levels_bind_model(BoundLevels& self, nb::handle model, nb::handle data) {
  nb::module_ mujoco = nb::module_::import_("mujoco");
  if (!nb::isinstance(model, mujoco.attr("MjModel")))
    throw nb::type_error("model must be a mujoco.MjModel");
  if (!nb::isinstance(data, mujoco.attr("MjData")))
    throw nb::type_error("data must be a mujoco.MjData");
  auto* m = reinterpret_cast<const mjModel*>(nb::cast<uintptr_t>(model.attr("_address")));
  auto* d = reinterpret_cast<mjData*>(nb::cast<uintptr_t>(data.attr("_address")));
  const size_t dnq = nb::len(nb::object(data.attr("qpos")));
  if (m->nv != self.levels.nv() || dnq != static_cast<size_t>(m->nq))
    throw nb::value_error("model and data must have nv = Levels.nv and the model's nq");
  self.model_ref = nb::borrow(model);
  self.data_ref = nb::borrow(data);
  self.m = m;
  self.d = d;
  self.q_old.assign(static_cast<size_t>(m->nq), 0.0);
}

// After every level solved: q += v dt on the manifold, then the kinematics. False (q
// restored) when the integrated configuration is not finite.
bool commit(BoundLevels& self, double dt) {
  const auto& api = mj();
  const size_t nq = static_cast<size_t>(self.m->nq);
  std::memcpy(self.q_old.data(), self.d->qpos, nq * sizeof(double));
  api.integrate_pos(self.m, self.d->qpos, self.v, dt);
  if (!num::norm2_finite(self.d->qpos, nq)) {
    std::memcpy(self.d->qpos, self.q_old.data(), nq * sizeof(double));
    return false;
  }
  api.kinematics(self.m, self.d);
  api.com_pos(self.m, self.d);
  return true;
}

nb::tuple levels_run(BoundLevels& self, double mu, int start, double bound_tol, double dt) {
  if (!self.bound) throw nb::value_error("Levels.run before Levels.bind");
  if (start < 0 || start >= self.levels.n_levels())
    throw nb::value_error("start must be in [0, n_levels)");
  In in = self.in;
  in.mu = mu;
  in.bound_tol = bound_tol;
  in.tol2 = bound_tol * bound_tol * static_cast<double>(self.levels.nv());
  if (dt > 0.0 && !self.m) throw nb::value_error("Levels.run with dt > 0 before bind_model");
  Out out;
  bool committed = false;
  {
    nb::gil_scoped_release release;
    out = self.levels.solve(in, start, self.v, self.residuals);
    if (out.code == Outcome::kCommitted && dt > 0.0) committed = commit(self, dt);
  }
  return nb::make_tuple(out.code, out.level, out.qp_status, out.iterations, out.solve_time,
                        out.check, out.excess, committed);
}

}  // namespace

void bind_hierarchy(nb::module_& m) {
  nb::class_<BoundLevels>(m, "Levels")
      .def(
          "__init__",
          [](BoundLevels* self, int nv, int n_levels) {
            if (nv < 1) throw nb::value_error("nv must be >= 1");
            if (n_levels < 1) throw nb::value_error("n_levels must be >= 1");
            new (self) BoundLevels(nv, n_levels);
          },
          "nv"_a, "n_levels"_a)
      .def_prop_ro("nv", [](const BoundLevels& s) { return s.levels.nv(); })
      .def_prop_ro("n_levels", [](const BoundLevels& s) { return s.levels.n_levels(); })
      .def_prop_ro("rank", [](const BoundLevels& s) { return s.levels.rank(); },
                   "Rows of the last equality basis built.")
      .def_prop_rw(
          "rank_tol", [](const BoundLevels& s) { return s.levels.rank_tol; },
          [](BoundLevels& s, double t) { s.levels.rank_tol = t; })
      .def_prop_rw(
          "feas_tol", [](const BoundLevels& s) { return s.levels.feas_tol(); },
          [](BoundLevels& s, double t) { s.levels.set_feas_tol(t); })
      .def_prop_rw(
          "dep_tol", [](const BoundLevels& s) { return s.levels.dep_tol(); },
          [](BoundLevels& s, double t) { s.levels.set_dep_tol(t); })
      .def("bind", &levels_bind, "W"_a.noconvert(), "r"_a.noconvert(), "rows"_a.noconvert(),
           "offsets"_a.noconvert(), "D2"_a.noconvert(), "CD"_a.noconvert(), "lb"_a.noconvert(),
           "ub"_a.noconvert(), "G"_a.noconvert(), "h"_a.noconvert(), "A"_a.noconvert(),
           "b"_a.noconvert(), "v"_a.noconvert(), "residuals"_a.noconvert(),
           "Bind the workspace: W (k, nv) and r (k,) the weighted rows, level k's rows "
           "rows[offsets[k]:offsets[k+1]], D2 / CD (one (nv,) array per level) each "
           "level's diagonal terms, the bounds, G/h, A/b; v (nv,) the command (in/out) "
           "and residuals (n_levels,) out. The arrays are kept alive and read at every run.")
      .def("bind_model", &levels_bind_model, "model"_a, "data"_a,
           "The configuration (data.qpos) a run with dt > 0 integrates (kept alive).")
      .def("run", &levels_run, "mu"_a, "start"_a, "bound_tol"_a, "dt"_a = 0.0,
           "The priority levels from `start` (v holding level start-1's command when start "
           "> 0) into v, every level's residual |F_k v + r_k| into residuals. Returns "
           "(outcome, level, qp_status, iterations, solve_time [s], check, excess): outcome "
           "an Outcome: COMMITTED every level solved or decided; NOT_SOLVED level `level`'s "
           "QP failed with qp_status (excess: the violation that proved infeasibility); "
           "CHECK_FAILED its answer failed check "
           "(1 bounds, 2 rows, 3 equalities) by excess, committed). On failure v holds "
           "the level above's command. With dt > 0 (after bind_model), when every level "
           "solved: q integrated by v dt and its kinematics updated (committed True; "
           "False and q unchanged when the result is not finite).");
}

}  // namespace qpik
