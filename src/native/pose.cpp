// qpik.solve_pose's search in one native call (qpik._native.PoseSearch; the Python glue is
// qpik/ik/solve/pose_native.py, the reference qpik/ik/solve/pose_search.py): every search and restart of a
// solve without the GIL and without per-iteration Python.
//
// Each iteration, at q (the problem's mjData.qpos), as pose.py's _Errors.update and
// _advance do, with the same MuJoCo routines in the same order:
//   mj_kinematics, mj_comPos, the frame Jacobians (mj_jacSite / mj_jacBody / mj_jacGeom);
//   e: per frame p_target - p [m] and quat2vel(q_target * conj(q)) [rad];
//   the damped step dq = J'(JJ' + lambda I)^-1 e (m <= nv; else (J'J + lambda I)^-1 J'e);
//   when q + dq leaves the joint limits, the box-constrained QP
//     minimize 0.5 |J dq - e|^2 + 0.5 max(lambda, 1e-9) |dq|^2,  q_min - q <= dq <= q_max - q
//   solved exactly by DenseQP (bounds as bounds), its answer clipped into the box;
//   q advanced (q + dq, or mj_integratePos for other joints), clipped into the limits.
// lambda: NR 1e-10, DLS `damping`, LM lm_gain |e|^2 + damping. A search stops converged
// (every frame within tolerance), exhausted, stalled (|e|^2 above stall_ratio^2 of its value
// stall_window iterations earlier), on the time limit, or when the QP fails; a restart
// draws the sampled joints uniformly within their limits from numpy's PCG64 stream, whose
// state the caller passes and gets back advanced (so the draws are numpy's
// Generator.uniform's, bit for bit, whatever thread runs the solve).
#include "pose.hpp"

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "args.hpp"
#include "batch.hpp"
#include "mj.hpp"
#include "numeric.hpp"
#include "qp.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace qpik {

namespace {

using args::Arr;
using args::CArr;
using args::CIdx;
using args::expect;

using args::bad;

constexpr double kNrDamping = 1e-10;  // pose.py's _NR_DAMPING

// numpy's PCG64 (XSL-RR 128/64, the default bit generator of numpy.random.default_rng):
// step, then output; next_double and Generator.uniform as numpy computes them.
struct Pcg64 {
  __uint128_t state = 0, inc = 0;
  static constexpr __uint128_t kMult =
      (static_cast<__uint128_t>(2549297995355413924ULL) << 64) | 4865540595714422341ULL;
  uint64_t next64() {
    state = state * kMult + inc;
    const uint64_t x = static_cast<uint64_t>(state >> 64) ^ static_cast<uint64_t>(state);
    const unsigned rot = static_cast<unsigned>(state >> 122);
    return (x >> rot) | (x << ((64u - rot) & 63u));
  }
  double next_double() { return static_cast<double>(next64() >> 11) * (1.0 / 9007199254740992.0); }
  double uniform(double lo, double hi) { return lo + (hi - lo) * next_double(); }
};

enum Method : int { NR = 0, DLS = 1, LM = 2 };
// Why a search ended (pose.py's _Stop).
enum Stop : int { CONVERGED = 0, EXHAUSTED = 1, STALLED = 2, TIME = 3, BACKEND = 4 };

struct Settings {
  int method;
  double ptol, rtol;
  int max_iterations, max_restarts;
  double damping, lm_gain;
  int stall_window;
  double stall_ratio;
};

struct Frame {
  int kind, id;
  int row_p, row_r;  // rows of e / J, or -1 without that target
};

class PoseSearch {
 public:
  PoseSearch(nb::handle model, nb::handle data, CIdx kinds, CIdx ids, CIdx has_p, CIdx has_r,
             bool simple, CArr lower, CArr upper, CIdx dof, CIdx adr, CIdx sample_adr,
             CArr sample_lo, CArr sample_hi) {
    nb::module_ mujoco = nb::module_::import_("mujoco");
    if (!nb::isinstance(model, mujoco.attr("MjModel")))
      throw nb::type_error("model must be a mujoco.MjModel");
    if (!nb::isinstance(data, mujoco.attr("MjData")))
      throw nb::type_error("data must be a mujoco.MjData");
    m_ = reinterpret_cast<const mjModel*>(nb::cast<uintptr_t>(model.attr("_address")));
    d_ = reinterpret_cast<mjData*>(nb::cast<uintptr_t>(data.attr("_address")));
    if (nb::len(nb::object(data.attr("qpos"))) != static_cast<size_t>(m_->nq) ||
        nb::len(nb::object(data.attr("qvel"))) != static_cast<size_t>(m_->nv))
      bad("data was not made for model");
    nv_ = m_->nv;
    nq_ = m_->nq;
    if (nv_ < 1) bad("the model has no degrees of freedom");
    const int64_t nf = static_cast<int64_t>(kinds.shape(0));
    if (nf < 1) bad("no frames");
    expect(ids, "ids", {nf});
    expect(has_p, "has_p", {nf});
    expect(has_r, "has_r", {nf});
    int row = 0;
    for (int64_t f = 0; f < nf; ++f) {
      const int64_t k = kinds.data()[f], id = ids.data()[f];
      int64_t count = 0;
      switch (k) {
        case mjOBJ_BODY: count = m_->nbody; break;
        case mjOBJ_GEOM: count = m_->ngeom; break;
        case mjOBJ_SITE: count = m_->nsite; break;
        default: bad("kinds[" + std::to_string(f) + "] is not a body, geom or site");
      }
      if (id < 0 || id >= count) bad("ids[" + std::to_string(f) + "] out of range");
      Frame fr{static_cast<int>(k), static_cast<int>(id), -1, -1};
      if (has_p.data()[f]) fr.row_p = row, row += 3;
      if (has_r.data()[f]) fr.row_r = row, row += 3;
      if (fr.row_p < 0 && fr.row_r < 0) bad("frame " + std::to_string(f) + " has no target");
      frames_.push_back(fr);
    }
    rows_ = row;
    simple_ = simple;
    if (simple) {
      if (nq_ != nv_) bad("simple needs nq == nv");
      expect(lower, "lower", {nv_});
      expect(upper, "upper", {nv_});
    } else {
      const int64_t nl = static_cast<int64_t>(dof.shape(0));
      expect(adr, "adr", {nl});
      expect(lower, "lower", {nl});
      expect(upper, "upper", {nl});
      for (int64_t i = 0; i < nl; ++i) {
        if (dof.data()[i] < 0 || dof.data()[i] >= nv_) bad("dof index out of range");
        if (adr.data()[i] < 0 || adr.data()[i] >= nq_) bad("qpos address out of range");
      }
      dof_.assign(dof.data(), dof.data() + nl);
      adr_.assign(adr.data(), adr.data() + nl);
    }
    lower_.assign(lower.data(), lower.data() + lower.shape(0));
    upper_.assign(upper.data(), upper.data() + upper.shape(0));
    for (size_t i = 0; i < lower_.size(); ++i)
      if (!(lower_[i] <= upper_[i])) bad("lower must not exceed upper");
    const int64_t ns = static_cast<int64_t>(sample_adr.shape(0));
    expect(sample_lo, "sample_lo", {ns});
    expect(sample_hi, "sample_hi", {ns});
    for (int64_t i = 0; i < ns; ++i)
      if (sample_adr.data()[i] < 0 || sample_adr.data()[i] >= nq_)
        bad("sample address out of range");
    s_adr_.assign(sample_adr.data(), sample_adr.data() + ns);
    s_lo_.assign(sample_lo.data(), sample_lo.data() + ns);
    s_hi_.assign(sample_hi.data(), sample_hi.data() + ns);
    const size_t m = static_cast<size_t>(rows_), n = static_cast<size_t>(nv_);
    e_.assign(m, 0.0);
    J_.assign(m * n, 0.0);
    A_.assign(m * m, 0.0);
    y_.assign(m, 0.0);
    dq_.assign(n, 0.0);
    H_.assign(n * n, 0.0);
    c_.assign(n, 0.0);
    qn_.assign(static_cast<size_t>(nq_), 0.0);
    lb_.assign(n, -num::kInf);
    ub_.assign(n, num::kInf);
    x_.assign(n, 0.0);
    spare_.assign(6 * n, 0.0);
    best_q_.assign(static_cast<size_t>(nq_), 0.0);
    q_init_.assign(static_cast<size_t>(nq_), 0.0);
    lo_.assign(dof_.size(), 0.0);
    hi_.assign(dof_.size(), 0.0);
    targets_p_.assign(3 * frames_.size(), 0.0);
    targets_q_.assign(4 * frames_.size(), 0.0);
    qp_ = std::make_unique<DenseQP>(nv_);
    model_ = nb::borrow(model);
    data_ = nb::borrow(data);
  }

  int rows() const { return rows_; }

  // The settings of the next solves (method 0 NR / 1 DLS / 2 LM, tolerances [m], [rad],
  // iteration and restart counts, damping, LM gain, stall window and ratio).
  void configure(int method, double ptol, double rtol, int max_iterations, int max_restarts,
                 double damping, double lm_gain, int stall_window, double stall_ratio) {
    if (method < NR || method > LM) bad("method must be 0 (NR), 1 (DLS) or 2 (LM)");
    if (max_iterations < 1 || max_restarts < 0 || stall_window < 1)
      bad("max_iterations and stall_window must be >= 1, max_restarts >= 0");
    if (!(ptol > 0.0) || !(rtol > 0.0)) bad("the tolerances must be > 0");
    std::lock_guard<std::mutex> lock(busy_);
    s_ = Settings{method, ptol, rtol, max_iterations, max_restarts, damping, lm_gain,
                  stall_window, stall_ratio};
  }

  // One solve with the configured settings; see the file's comment. time_limit [s] from
  // now; the restarts draw from the PCG64 state (state, inc) given as 64-bit halves.
  // Returns (q: the best configuration (nq,), read-only; converged; the last search's
  // stop; iterations; restarts; position error [m]; orientation error [rad]; a search
  // ended on a QP failure; numbers drawn; the state's high and low halves after them).
  nb::tuple solve(CArr q_init, CArr positions, CArr quats, double time_limit,
                  uint64_t state_hi, uint64_t state_lo, uint64_t inc_hi, uint64_t inc_lo) {
    const int64_t nf = static_cast<int64_t>(frames_.size());
    expect(q_init, "q_init", {nq_});
    expect(positions, "positions", {nf, 3});
    expect(quats, "quats", {nf, 4});
    Pcg64 gen;
    gen.state = (static_cast<__uint128_t>(state_hi) << 64) | state_lo;
    gen.inc = (static_cast<__uint128_t>(inc_hi) << 64) | inc_lo;
    const size_t nq = static_cast<size_t>(nq_);
    double* q = new double[nq];
    nb::capsule owner(q, [](void* p) noexcept { delete[] static_cast<double*>(p); });
    Result out;
    {
      nb::gil_scoped_release nogil;
      std::lock_guard<std::mutex> lock(busy_);  // the problem's mjData is the iterate
      std::memcpy(q_init_.data(), q_init.data(), nq * sizeof(double));
      std::memcpy(targets_p_.data(), positions.data(), 3 * nf * sizeof(double));
      std::memcpy(targets_q_.data(), quats.data(), 4 * nf * sizeof(double));
      out = run(s_, time_limit, gen);
      std::memcpy(q, best_q_.data(), nq * sizeof(double));
    }
    const size_t shape[1] = {nq};
    nb::ndarray<nb::numpy, const double, nb::ndim<1>> q_arr(q, 1, shape, owner);
    return nb::make_tuple(q_arr, out.converged, static_cast<int>(out.stop), out.iterations,
                          out.restarts, best_pos_, best_rot_, out.backend_failed, out.draws,
                          static_cast<uint64_t>(gen.state >> 64),
                          static_cast<uint64_t>(gen.state));
  }

  // solve() for one item of a batch (solve_many), without the GIL: the best configuration
  // into q_out (nq), (converged, stop, iterations, restarts, position error, orientation
  // error, a QP failed, draws, time [s]) into o (kPoseCols); words: the item's
  // SeedSequence's generate_state(4, uint64), seeded as numpy's PCG64 seeds from it.
  void solve_item(const double* q_init, const double* p, const double* quat, double time_limit,
                  const uint64_t* words, double* q_out, double* o) {
    // numpy's PCG64(SeedSequence) seeding from the sequence's generate_state(4, uint64).
    Pcg64 gen;
    const __uint128_t seed = (static_cast<__uint128_t>(words[0]) << 64) | words[1];
    gen.inc = (((static_cast<__uint128_t>(words[2]) << 64) | words[3]) << 1) | 1u;
    gen.state = gen.inc;  // 0 * mult + inc
    gen.state = (gen.state + seed) * Pcg64::kMult + gen.inc;
    const auto t0 = Clock::now();
    const size_t nq = static_cast<size_t>(nq_), nf = frames_.size();
    std::lock_guard<std::mutex> lock(busy_);
    std::memcpy(q_init_.data(), q_init, nq * sizeof(double));
    std::memcpy(targets_p_.data(), p, 3 * nf * sizeof(double));
    std::memcpy(targets_q_.data(), quat, 4 * nf * sizeof(double));
    const Result out = run(s_, time_limit, gen);
    std::memcpy(q_out, best_q_.data(), nq * sizeof(double));
    const double vals[9] = {double(out.converged),      double(out.stop),
                            double(out.iterations),     double(out.restarts),
                            best_pos_,                  best_rot_,
                            double(out.backend_failed), double(out.draws),
                            std::chrono::duration<double>(Clock::now() - t0).count()};
    std::memcpy(o, vals, sizeof(vals));
  }

  int64_t nq() const { return nq_; }
  int64_t frame_count() const { return static_cast<int64_t>(frames_.size()); }

 private:
  using Clock = std::chrono::steady_clock;

  struct Result {
    bool converged = false, backend_failed = false;
    Stop stop = EXHAUSTED;
    int iterations = 0, restarts = 0;
    int64_t draws = 0;
  };

  // pose.py's _solve.
  Result run(const Settings& s, double time_limit, Pcg64& gen) {
    // Clamped to [0, 1e9 s]: a longer budget (any finite one solve_pose accepts) would
    // overflow the clock's nanoseconds; 30 years is no limit in practice.
    const double budget = time_limit > 0.0 ? (time_limit < 1e9 ? time_limit : 1e9) : 0.0;
    const Clock::time_point deadline =
        Clock::now() +
        std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(budget));
    double* q = d_->qpos;
    const size_t nq = static_cast<size_t>(nq_);
    std::memcpy(q, q_init_.data(), nq * sizeof(double));
    clip(q);
    std::memcpy(best_q_.data(), q, nq * sizeof(double));
    best_cost_ = best_pos_ = best_rot_ = num::kInf;
    Result o;
    for (int attempt = 0; attempt <= s.max_restarts; ++attempt) {
      if (attempt) {
        o.restarts = attempt;
        std::memcpy(q, q_init_.data(), nq * sizeof(double));
        for (size_t i = 0; i < s_adr_.size(); ++i) q[s_adr_[i]] = gen.uniform(s_lo_[i], s_hi_[i]);
        o.draws += static_cast<int64_t>(s_adr_.size());
      }
      o.stop = search(s, deadline, o.iterations);
      if (o.stop == CONVERGED) {
        o.converged = true;
        return o;
      }
      if (o.stop == TIME) break;
      o.backend_failed = o.backend_failed || o.stop == BACKEND;
    }
    return o;
  }

  // pose.py's _search: iterate from q until convergence, a stall, the iteration or time
  // limit; the best configuration into best_q_.
  Stop search(const Settings& s, Clock::time_point deadline, int& iterations) {
    double* q = d_->qpos;
    const double ratio2 = s.stall_ratio * s.stall_ratio;
    history_.clear();
    for (int k = 0; k <= s.max_iterations; ++k) {
      update(k < s.max_iterations);
      const double cost = pymax(pos_ / s.ptol, rot_ / s.rtol);  // 1: at tolerance
      if (cost < best_cost_) {
        best_cost_ = cost;
        best_pos_ = pos_;
        best_rot_ = rot_;
        std::memcpy(best_q_.data(), q, static_cast<size_t>(nq_) * sizeof(double));
        if (cost <= 1.0) return CONVERGED;
      }
      if (k == s.max_iterations) return EXHAUSTED;
      if (Clock::now() > deadline) return TIME;
      if (k >= s.stall_window && norm2_ > ratio2 * history_[k - s.stall_window]) return STALLED;
      history_.push_back(norm2_);
      double lam;
      if (s.method == LM)
        lam = s.lm_gain * norm2_ + s.damping;
      else if (s.method == DLS)
        lam = s.damping;
      else
        lam = kNrDamping;
      ++iterations;
      if (!advance(q, lam)) return BACKEND;
    }
    return EXHAUSTED;
  }

  static double pymax(double a, double b) { return b > a ? b : a; }

  // pose.py's _Errors.update: e, J (with `jacobian`) and the largest frame errors at q.
  void update(bool jacobian) {
    const auto& api = mj();
    api.kinematics(m_, d_);
    if (jacobian) api.com_pos(m_, d_);
    const size_t n = static_cast<size_t>(nv_);
    double pos = 0.0, rot = 0.0, norm2 = 0.0;
    double quat[4], neg[4], dq[4];
    for (size_t f = 0; f < frames_.size(); ++f) {
      const Frame& fr = frames_[f];
      if (jacobian) {
        double* jp = fr.row_p >= 0 ? J_.data() + fr.row_p * n : spare_.data();
        double* jr = fr.row_r >= 0 ? J_.data() + fr.row_r * n : spare_.data() + 3 * n;
        switch (fr.kind) {
          case mjOBJ_BODY: api.jac_body(m_, d_, jp, jr, fr.id); break;
          case mjOBJ_GEOM: api.jac_geom(m_, d_, jp, jr, fr.id); break;
          default: api.jac_site(m_, d_, jp, jr, fr.id); break;
        }
      }
      const double* xpos = fr.kind == mjOBJ_BODY   ? d_->xpos + 3 * fr.id
                           : fr.kind == mjOBJ_GEOM ? d_->geom_xpos + 3 * fr.id
                                                   : d_->site_xpos + 3 * fr.id;
      const double* xmat = fr.kind == mjOBJ_BODY   ? d_->xmat + 9 * fr.id
                           : fr.kind == mjOBJ_GEOM ? d_->geom_xmat + 9 * fr.id
                                                   : d_->site_xmat + 9 * fr.id;
      if (fr.row_p >= 0) {
        double* ep = e_.data() + fr.row_p;
        const double* pt = targets_p_.data() + 3 * f;
        for (int i = 0; i < 3; ++i) ep[i] = pt[i] - xpos[i];
        const double nrm = api.norm3(ep);
        norm2 += nrm * nrm;
        pos = pymax(pos, nrm);
      }
      if (fr.row_r >= 0) {
        double* er = e_.data() + fr.row_r;
        api.mat2quat(quat, xmat);
        api.neg_quat(neg, quat);
        api.mul_quat(dq, targets_q_.data() + 4 * f, neg);
        api.quat2vel(er, dq, 1.0);
        const double nrm = api.norm3(er);
        norm2 += nrm * nrm;
        rot = pymax(rot, nrm);
      }
    }
    pos_ = pos;
    rot_ = rot;
    norm2_ = norm2;
  }

  void clip(double* q) const {
    if (simple_) {
      for (int i = 0; i < nv_; ++i) {
        double v = q[i];
        v = upper_[i] < v ? upper_[i] : v;  // np.minimum(q, upper), then np.maximum(q, lower)
        v = lower_[i] > v ? lower_[i] : v;
        q[i] = v;
      }
    } else {
      for (size_t i = 0; i < adr_.size(); ++i) {
        double v = q[adr_[i]];
        v = lower_[i] > v ? lower_[i] : v;  // minimum(maximum(q, lower), upper)
        v = upper_[i] < v ? upper_[i] : v;
        q[adr_[i]] = v;
      }
    }
  }

  // pose.py's _advance: the iteration's QP, its step applied to q (within the limits).
  // False when the bounded QP fails (q unchanged).
  bool advance(double* q, double lam) {
    const auto& api = mj();
    const int m = rows_, nv = nv_;
    const size_t n = static_cast<size_t>(nv);
    double* J = J_.data();
    double* e = e_.data();
    double* dq = dq_.data();
    if (m <= nv) {
      // The unconstrained minimizer in its dual form J'(JJ' + lambda I)^-1 e.
      double* A = A_.data();
      api.mul_mat_mat_t(A, J, J, m, nv, m);
      for (int i = 0; i < m; ++i) A[i * (m + 1)] += lam;
      api.chol_factor(A, m, 0.0);
      api.chol_solve(y_.data(), A, e, m);
      api.mul_mat_t_vec(dq, J, y_.data(), m, nv);
    } else {
      double* H = H_.data();
      api.mul_mat_t_mat(H, J, J, m, nv, nv);
      for (int i = 0; i < nv; ++i) H[i * (nv + 1)] += lam;
      api.mul_mat_t_vec(c_.data(), J, e, m, nv);
      api.chol_factor(H, nv, 0.0);
      api.chol_solve(dq, H, c_.data(), nv);
    }
    double* lb = lb_.data();
    double* ub = ub_.data();
    if (simple_) {
      double* qn = qn_.data();
      bool inside = true;
      for (int i = 0; i < nv; ++i) {
        qn[i] = q[i] + dq[i];
        inside = inside && qn[i] >= lower_[i] && qn[i] <= upper_[i];
      }
      if (inside) {
        std::memcpy(q, qn, n * sizeof(double));  // inside the bounds: the QP's solution too
        return true;
      }
      for (int i = 0; i < nv; ++i) {
        const double l = lower_[i] - q[i], u = upper_[i] - q[i];
        lb[i] = l < 0.0 ? l : 0.0;  // q is inside its limits, so 0 is feasible
        ub[i] = u > 0.0 ? u : 0.0;
      }
    } else {
      bool inside = true;
      for (size_t i = 0; i < adr_.size(); ++i) {
        lo_[i] = lower_[i] - q[adr_[i]];
        hi_[i] = upper_[i] - q[adr_[i]];
        const double d = dq[dof_[i]];
        inside = inside && d >= lo_[i] && d <= hi_[i];
      }
      if (inside) {
        api.integrate_pos(m_, q, dq, 1.0);
        clip(q);
        return true;
      }
      for (size_t i = 0; i < adr_.size(); ++i) {
        lb[dof_[i]] = lo_[i] < 0.0 ? lo_[i] : 0.0;
        ub[dof_[i]] = hi_[i] > 0.0 ? hi_[i] : 0.0;
      }
    }
    double* H = H_.data();
    double* c = c_.data();
    api.mul_mat_t_mat(H, J, J, m, nv, nv);
    const double reg = lam > 1e-9 ? lam : 1e-9;
    for (int i = 0; i < nv; ++i) H[i * (nv + 1)] += reg;
    api.mul_mat_t_vec(c, J, e, m, nv);
    for (int i = 0; i < nv; ++i) c[i] = -c[i];
    double* x = x_.data();
    const QPStatus st = qp_->solve(H, c, lb, ub, nullptr, nullptr, 0, nullptr, nullptr, 0, x);
    if (st != QPStatus::kSolved || !num::finite_all(x, n)) return false;
    for (int i = 0; i < nv; ++i) {
      double v = x[i];
      v = lb[i] > v ? lb[i] : v;
      v = ub[i] < v ? ub[i] : v;
      x[i] = v;
    }
    if (simple_) {
      for (int i = 0; i < nv; ++i) q[i] += x[i];
    } else {
      api.integrate_pos(m_, q, x, 1.0);
    }
    clip(q);  // rounding: q + (upper - q) can exceed upper by an ulp
    return true;
  }

  const mjModel* m_ = nullptr;
  mjData* d_ = nullptr;
  nb::object model_, data_;
  int nv_ = 0, nq_ = 0, rows_ = 0;
  bool simple_ = true;
  std::vector<Frame> frames_;
  std::vector<double> lower_, upper_;
  std::vector<int64_t> dof_, adr_, s_adr_;
  std::vector<double> s_lo_, s_hi_;
  std::vector<double> e_, J_, A_, y_, dq_, H_, c_, qn_, lb_, ub_, x_, spare_, lo_, hi_;
  std::vector<double> best_q_, q_init_, targets_p_, targets_q_, history_;
  std::unique_ptr<DenseQP> qp_;
  double pos_ = 0.0, rot_ = 0.0, norm2_ = 0.0;
  double best_cost_ = 0.0, best_pos_ = 0.0, best_rot_ = 0.0;
  Settings s_{LM, 1e-5, 1e-4, 100, 50, 1e-6, 0.1, 5, 0.5};  // solve_pose's defaults
  std::mutex busy_;
};

constexpr int64_t kPoseCols = 9;
using CWords = nb::ndarray<const uint64_t, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

// Many solves of one problem on the pool: item i from q_init[i], targets positions[i],
// quats[i], seeded by words[i], on searches[slot] (one per thread: each its own mjData).
void solve_many(nb::list searches, CArr q_init, CArr positions, CArr quats, double time_limit,
                CWords words, Arr q_out, Arr out) {
  std::vector<PoseSearch*> s;
  for (nb::handle h : searches) s.push_back(&nb::cast<PoseSearch&>(h));
  if (s.empty()) bad("solve_many needs at least one PoseSearch");
  const int64_t nq = s[0]->nq(), nf = s[0]->frame_count();
  for (const PoseSearch* p : s)
    if (p->nq() != nq || p->frame_count() != nf) bad("solve_many: the searches differ");
  const int64_t n = static_cast<int64_t>(q_init.shape(0));
  expect(q_init, "q_init", {n, nq});
  expect(positions, "positions", {n, nf, 3});
  expect(quats, "quats", {n, nf, 4});
  expect(words, "words", {n, 4});
  expect(q_out, "q_out", {n, nq});
  expect(out, "out", {n, kPoseCols});
  std::atomic<int64_t> next{0};
  const int workers = static_cast<int>(std::min<int64_t>(static_cast<int64_t>(s.size()), n));
  pool_run(workers < 1 ? 1 : workers, [&](int slot) {
    ReleaseIfHeld nogil;
    PoseSearch* p = s[static_cast<size_t>(slot)];
    for (int64_t i; (i = next.fetch_add(1)) < n;)
      p->solve_item(q_init.data() + i * nq, positions.data() + i * nf * 3,
                    quats.data() + i * nf * 4, time_limit, words.data() + i * 4,
                    q_out.data() + i * nq, out.data() + i * kPoseCols);
  });
}

}  // namespace

void bind_pose(nb::module_& m) {
  nb::class_<PoseSearch>(m, "PoseSearch")
      .def(nb::init<nb::handle, nb::handle, CIdx, CIdx, CIdx, CIdx, bool, CArr, CArr, CIdx, CIdx,
                    CIdx, CArr, CArr>(),
           "model"_a, "data"_a, "kinds"_a.noconvert(), "ids"_a.noconvert(),
           "has_p"_a.noconvert(), "has_r"_a.noconvert(), "simple"_a, "lower"_a.noconvert(),
           "upper"_a.noconvert(), "dof"_a.noconvert(), "adr"_a.noconvert(),
           "sample_adr"_a.noconvert(), "sample_lo"_a.noconvert(), "sample_hi"_a.noconvert(),
           "solve_pose's problem on (model, data): the frames (mjtObj kind, id, has a "
           "position / orientation target), the joint limits (simple: (nv,) bounds with "
           "+-inf; else the limited joints' dof, qpos address and bounds) and the restarts' "
           "sampled qpos addresses and ranges. data.qpos is the iterate.")
      .def_prop_ro("rows", &PoseSearch::rows, "Rows of the error vector (3 per target kind).")
      .def("configure", &PoseSearch::configure, "method"_a, "position_tolerance"_a,
           "orientation_tolerance"_a, "max_iterations"_a, "max_restarts"_a, "damping"_a,
           "lm_gain"_a, "stall_window"_a, "stall_ratio"_a,
           "The settings of the next solves: method 0 NR / 1 DLS / 2 LM, tolerances [m] "
           "and [rad], iterations per search, restarts, damping, LM gain, stall window and "
           "ratio (solve_pose's meanings).")
      .def("solve", &PoseSearch::solve, "q_init"_a.noconvert(), "positions"_a.noconvert(),
           "quats"_a.noconvert(), "time_limit"_a, "state_hi"_a, "state_lo"_a, "inc_hi"_a,
           "inc_lo"_a,
           "Every search of one solve without the GIL: from q_init (nq,), targets "
           "positions (nf, 3) [m] and unit quats (nf, 4) wxyz, time_limit [s] from now; "
           "the restarts draw from numpy's PCG64 state (state, inc as 64-bit halves). "
           "Returns (q (nq,) read-only: the best configuration, converged, last stop: 0 "
           "converged, 1 iteration limit, 2 stalled, 3 time limit, 4 QP failure, "
           "iterations, restarts, position error [m], orientation error [rad], a QP "
           "failed, numbers drawn, state high and low halves after them).");
  m.def("solve_many", &solve_many, "searches"_a, "q_init"_a.noconvert(),
        "positions"_a.noconvert(), "quats"_a.noconvert(), "time_limit"_a,
        "words"_a.noconvert(), "q_out"_a.noconvert(), "out"_a.noconvert(),
        "PoseSearch.solve for n items on len(searches) threads of the batch pool (one search "
        "per thread), without the GIL: item i from q_init[i] (n, nq), positions[i] (n, nf, "
        "3), quats[i] (n, nf, 4), its restarts' PCG64 seeded from words[i] (its "
        "SeedSequence's generate_state(4, uint64)), "
        "time_limit [s] from its start; the best q into q_out[i], (converged, stop, "
        "iterations, restarts, position error, orientation error, QP failed, draws, time "
        "[s]) into out[i].");
}

}  // namespace qpik
