// qpik._native.Tick: the usual tick in one call (Jacobians, assembly, the constraints'
// rows, solve, check, integration, the next kinematics) on the mjData it was built with,
// and qpik._native.Outcome, what a step did. The layout checks are layout.cpp's, the
// arithmetic kernels.hpp's and constraints.hpp's.
#include "tick.hpp"

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "args.hpp"
#include "batch.hpp"
#include "constraints.hpp"
#include "kernels.hpp"
#include "layout.hpp"
#include "mj.hpp"
#include "numeric.hpp"
#include "qp.hpp"
#include "result_obj.hpp"
#include "sources.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace qpik {

using args::Arr;
using args::CArr;
using args::CIdx;
using args::expect;

namespace {

// The usual tick in one call: the world Jacobians of the core frame batch (into the
// workspace's frame Jacobians) and of the CoM task (into its rows of W), through MuJoCo's
// C API on the model/data given once, then the assembly. Holds references to the mujoco
// objects, so their addresses stay valid.
class Tick final : public TickRun {
 public:
  Tick(nb::handle model, nb::handle data, int64_t kind, CIdx ids, bool com) {
    nb::module_ mujoco = nb::module_::import_("mujoco");
    if (!nb::isinstance(model, mujoco.attr("MjModel")))
      throw nb::type_error("model must be a mujoco.MjModel");
    if (!nb::isinstance(data, mujoco.attr("MjData")))
      throw nb::type_error("data must be a mujoco.MjData");
    m_ = reinterpret_cast<const mjModel*>(nb::cast<uintptr_t>(model.attr("_address")));
    d_ = reinterpret_cast<mjData*>(nb::cast<uintptr_t>(data.attr("_address")));
    const size_t dnq = nb::len(nb::object(data.attr("qpos")));
    const size_t dnv = nb::len(nb::object(data.attr("qvel")));
    if (dnq != static_cast<size_t>(m_->nq) || dnv != static_cast<size_t>(m_->nv))
      bad("data was not made for model");
    const int64_t count = frame_count(m_, kind);
    if (count < 0) bad("kind " + std::to_string(kind) + " is not mjOBJ_BODY, mjOBJ_GEOM or mjOBJ_SITE");
    const int64_t nf = static_cast<int64_t>(ids.shape(0));
    check_indices(ids.data(), nf, 0, count, "ids");
    if (com && m_->nbody < 2) bad("a CoM task needs a model with at least one body");
    ids_.assign(ids.data(), ids.data() + nf);
    kind_ = kind;
    com_ = com;
    model_ = nb::borrow(model);
    data_ = nb::borrow(data);
  }

  // The Jacobians into ws (layout checked against this tick's frames, CoM and nv).
  void jacobians(Arr& ws, const int64_t* L) { jacobians(ws.data(), L); }

  void jacobians(double* ws, const int64_t* L) {
    const auto& api = mj();
    const int64_t nv = L[L_NV];
    const size_t nvs = static_cast<size_t>(nv);
    double* jac = ws + L[L_JAC];
    for (size_t f = 0; f < ids_.size(); ++f) {
      double* jp = jac + f * 6 * nvs;
      double* jr = jp + 3 * nvs;
      const int id = static_cast<int>(ids_[f]);
      switch (kind_) {
        case mjOBJ_BODY: api.jac_body(m_, d_, jp, jr, id); break;
        case mjOBJ_GEOM: api.jac_geom(m_, d_, jp, jr, id); break;
        default: api.jac_site(m_, d_, jp, jr, id); break;
      }
    }
    if (com_) {
      double* jc = ws + L[L_W] + L[L_COMROW] * nv;
      api.jac_subtree_com(m_, d_, jc, 1);
      // The support polygon's rows use the same Jacobian (before the task scales it).
      if (s_rows_) std::memcpy(s_jc_.data(), jc, 3 * nvs * sizeof(double));
    }
  }

  void check(const Layout& o) const {
    if (o.nv != m_->nv) bad("lay: nv differs from the model's");
    if (o.nf != static_cast<int64_t>(ids_.size())) bad("lay: frame count differs from the tick's");
    if (o.ncom != (com_ ? 1 : 0)) bad("lay: CoM task differs from the tick's");
  }

  void jacobians_py(Arr ws, CIdx iw, CIdx lay) {
    const Layout o = check_layout(ws, iw, lay);
    check(o);
    jacobians(ws, o.lay);
  }

  nb::tuple assemble(Arr ws, CIdx iw, CIdx lay, CArr xmat, CArr xpos, CArr qpos, CArr q_target,
                     CArr body_xmat, CArr subtree_com, double scale, double mu_extra,
                     double post_lm) {
    const Layout o = check_layout(ws, iw, lay);
    check(o);
    jacobians(ws, o.lay);
    nb::tuple out = assemble_checked(o, ws, iw, xmat, xpos, qpos, q_target, body_xmat,
                                     subtree_com, scale, mu_extra, post_lm);
    double extra;
    {
      nb::gil_scoped_release nogil;
      extra = extra_rows(scale);
    }
    if (extra < kern::kInf) return out;
    return nb::make_tuple(out[0], kern::kInf, out[2]);  // not finite: as |c|^2 would say
  }

  // --- constraints the tick assembles besides the tasks ------------------------------
  //
  // Exact contacts (qpik.Contact): their equality rows A v = b into A (p, nv), b (p), the
  // drift from the anchor into E (p); anchors (nc, 7) as mink's wxyz_xyz, written by
  // Python when a contact is (re)anchored.
  void set_contacts(CIdx kinds, CIdx ids, CIdx point, CArr gain, Arr anchors, Arr A, Arr b,
                    Arr E) {
    const int64_t nc = static_cast<int64_t>(kinds.shape(0));
    expect(ids, "ids", {nc});
    expect(point, "point", {nc});
    expect(gain, "gain", {nc});
    expect(anchors, "anchors", {nc, 7});
    int64_t p = 0;
    for (int64_t i = 0; i < nc; ++i) {
      check_frame(kinds.data()[i], ids.data()[i], "contact");
      if (point.data()[i] != 0 && point.data()[i] != 1) bad("point must be 0 or 1");
      p += point.data()[i] ? 3 : 6;
    }
    expect(A, "A", {p, m_->nv});
    expect(b, "b", {p});
    expect(E, "E", {p});
    c_kind_.assign(kinds.data(), kinds.data() + nc);
    c_id_.assign(ids.data(), ids.data() + nc);
    c_point_.assign(point.data(), point.data() + nc);
    c_gain_.assign(gain.data(), gain.data() + nc);
    c_anchor_ = anchors;
    c_A_ = A;
    c_b_ = b;
    c_E_ = E;
    c_rows_ = p;
    c_jac_.assign(6 * static_cast<size_t>(m_->nv), 0.0);
  }

  // The support polygon (qpik.SupportPolygonLimit): the frames whose soles (half length,
  // half width; 0, 0: the origin alone) make it, the active flags (written by Python),
  // (margin, gain, return_speed), and where its rows go: G (rows, nv), h (rows) of the
  // workspace's fixed rows; the polygon into hull (rows, 2) and (vertices, CoM's signed
  // distance inside [m]) into info (2).
  void set_support(CIdx kinds, CIdx ids, CArr half, CArr active, CArr params, Arr G, Arr h,
                   Arr hull, Arr info) {
    const int64_t ns = static_cast<int64_t>(kinds.shape(0));
    expect(ids, "ids", {ns});
    expect(half, "half", {ns, 2});
    expect(active, "active", {ns});
    expect(params, "params", {3});
    int64_t rows = 0;
    for (int64_t i = 0; i < ns; ++i) {
      check_frame(kinds.data()[i], ids.data()[i], "support");
      rows += (half.data()[2 * i] == 0.0 && half.data()[2 * i + 1] == 0.0) ? 1 : 4;
    }
    expect(G, "G", {rows, m_->nv});
    expect(h, "h", {rows});
    expect(hull, "hull", {rows, 2});
    expect(info, "info", {2});
    if (m_->nbody < 2) bad("a support polygon needs a model with at least one body");
    s_kind_.assign(kinds.data(), kinds.data() + ns);
    s_id_.assign(ids.data(), ids.data() + ns);
    s_half_.assign(half.data(), half.data() + 2 * ns);
    s_active_ = active;
    s_params_.assign(params.data(), params.data() + 3);
    s_G_ = G;
    s_h_ = h;
    s_hull_ = hull;
    s_info_ = info;
    s_rows_ = rows;
    s_n_ = ns;
    s_pts_.assign(2 * static_cast<size_t>(rows), 0.0);
    s_jc_.assign(3 * static_cast<size_t>(m_->nv), 0.0);
  }

  // The acceleration limit in step(): per-dof a (nv,) [rad/s^2 or m/s^2] (inf: none)
  // with braking toward the position limits; relaxed (nv) marks the dofs on which the
  // acceleration box gave way at the last step.
  void set_acceleration(CArr a, Arr relaxed, double give_tol) {
    expect(a, "a", {m_->nv});
    expect(relaxed, "relaxed", {m_->nv});
    a_max_.assign(a.data(), a.data() + m_->nv);
    a_relaxed_ = relaxed;
    a_give_tol_ = give_tol;
    a_on_ = true;
  }

  // --- the whole usual tick in one call --------------------------------------------
  //
  // bind() fixes the workspace and the solver once (their layout and indices checked
  // then); step() runs Jacobians -> assembly -> solve -> check -> integration -> the next
  // tick's kinematics, all on the mjData the Tick was built with, and stops at the first
  // stage that needs Python, returning which as an Outcome (tick.hpp): kCommitted (q
  // integrated, kinematics updated, v in `out`), kNotFinite, kNotSolved, kCheckFailed,
  // kNonFiniteStep. On all but kCommitted the configuration is untouched and the
  // workspace holds the assembled QP.
  void bind(Arr ws, CIdx iw, CIdx lay, DenseQP* qp) {
    if (qp == nullptr) throw nb::type_error("qp must be a DenseQP");
    const Layout o = check_layout(ws, iw, lay);
    check(o);
    if (qp->n() != o.nv) bad("qp was made for n = " + std::to_string(qp->n()) + ", not nv");
    const int64_t* L = o.lay;
    const int64_t* I = iw.data();
    check_indices(I + L[L_IDS], o.nf, 0, frame_count(m_, kind_), "frame ids");
    const double* hi = ws.data() + L[L_HI];
    const double* lo = ws.data() + L[L_LOW];
    for (int64_t i = 0; i < o.nv; ++i)
      if (!(hi[i] == kern::kInf && lo[i] == -kern::kInf) &&
          (I[L[L_QADR] + i] < 0 || I[L[L_QADR] + i] >= m_->nq))
        bad("qpos address of dof " + std::to_string(i) + " out of range");
    check_indices(I + L[L_FB], o.nfree, 0, m_->nbody, "floating-base bodies");
    check_indices(I + L[L_FB] + o.nfree, o.nfree, 0, o.nv - 2, "floating-base first dofs");
    qp->reserve(static_cast<int>(o.nb - o.nv), static_cast<int>(c_rows_));
    ws_ = ws;
    iw_ = iw;
    lay_ = lay;
    o_ = o;
    qp_ = qp;
    x_.assign(static_cast<size_t>(o.nv), 0.0);
    q_old_.assign(static_cast<size_t>(m_->nq), 0.0);
    bound_ = true;
  }

  nb::tuple step(Arr out, CArr q_target, double scale, double mu_extra, double post_lm,
                 double dt, double tol2, double bound_tol, CArr v_prev) {
    if (!bound_) throw nb::value_error("Tick.step before Tick.bind");
    const int64_t nv = o_.nv;
    expect(out, "out", {nv});
    if (a_on_) expect(v_prev, "v_prev", {nv});
    if (o_.mode == POSTURE_PLAIN) {
      expect(q_target, "q_target", {-1});
      if (len(q_target) < nv) bad("q_target is shorter than nv");
    }
    const Result res = timing_ ? core<StageTimer>(out.data(), q_target.data(), scale, mu_extra,
                                                  post_lm, dt, tol2, bound_tol, v_prev.data())
                               : core<NoTimer>(out.data(), q_target.data(), scale, mu_extra,
                                               post_lm, dt, tol2, bound_tol, v_prev.data());
    return nb::make_tuple(res.code, res.mu, res.c_norm2, res.margin, qp_->iterations(),
                          res.solve_time, res.norm2, qp_->active(), res.relaxed);
  }

  // --- the controller's fast tick: the tasks' inputs read here, the record written ----
  //
  // set_sources() names the tasks whose inputs run() copies into the workspace each tick
  // (what Assembler._prepare does in Python): the core frames' tasks (target, cost, gain,
  // LM damping), the CoM task and the posture task (or None), and the rows of W the stall
  // detection reads (the first `task_rows`). run() then does the whole tick and, when it
  // commits, writes the tick's record into row `row` of `records` (rows of [v (nv) | q
  // (nq) | the telemetry block]); it returns -1 (and touches no state but the inputs'
  // slots of the workspace) when an input is not a float64 array of the expected size or
  // a target is unset: the caller then gathers in Python (and raises what it raises).
  void set_sources(nb::list frames, nb::object com, nb::object posture, int64_t task_rows) {
    if (!bound_) throw nb::value_error("Tick.set_sources before Tick.bind");
    if (nb::len(frames) != ids_.size()) bad("set_sources: one task per core frame");
    if (com.is_none() == com_) bad("set_sources: a CoM task exactly when the tick has one");
    if (posture.is_none() != (o_.mode == POSTURE_NONE))
      bad("set_sources: a posture task exactly when the layout has one");
    if (task_rows < 0 || task_rows > o_.k) bad("set_sources: task_rows outside W");
    sources_.bind(frames, com, posture, m_->nq, m_->nv);
    task_rows_ = task_rows;
    record_ = static_cast<int64_t>(o_.nv + m_->nq + o_.lay[L_H]);
    has_sources_ = true;
  }

  int64_t record_width() const override { return record_; }
  void set_result(nb::handle cls, nb::handle ctx, nb::handle ok, nb::handle qp, nb::handle clock,
                  double stuck_v2, double stuck_e2) {
    result_.bind(cls, ctx, ok, qp, clock, stuck_v2, stuck_e2);
  }

  // records None: the last block given (RecordBlock). t_start (the clock's, after set_result):
  // a committed tick that does not stall comes back as its CommittedResult.
  nb::object run(double dt, double damping, double tol2, double bound_tol,
                 nb::handle records_in, int64_t row, std::optional<double> t_start) {
    if (!has_sources_) throw nb::value_error("Tick.run before Tick.set_sources");
    Arr& records = records_.take(records_in, record_);
    if (row < 0 || row >= static_cast<int64_t>(records.shape(0))) bad("row out of range");
    if (!run_read(dt, records.data() + row * record_)) return nb::int_(-1);
    RunOut r;
    run_compute(dt, damping, tol2, bound_tol, r);
    if (r.code == Outcome::kCommitted && t_start && result_.ready() &&
        !result_.may_stall(r.norm2, r.r2 * dt * dt)) {
      PyObject* o = result_.make(dt, *t_start, r.solve_time, r.iterations, records_.ptr(),
                                 row, r.active, r.mu, r.c_norm2, r.margin);
      if (o == nullptr) nb::raise_python_error();
      return nb::steal(o);
    }
    return nb::make_tuple(r.code, r.iterations, r.solve_time, r.norm2, r.r2, r.active, r.mu,
                          r.c_norm2, r.margin, r.relaxed);
  }

  // run()'s halves (batch.hpp): the inputs with the GIL, then the tick and the record.
  bool run_read(double dt, double* rec) override {
    if (!has_sources_) throw nb::value_error("Tick.run before Tick.set_sources");
    if (a_on_) return false;  // the acceleration box reads the previous command
    rec_ = rec;
    post_lm_ = 0.0;
    return sources_.read(ws_.data(), o_.lay, o_.mode, com_, 1.0 / dt, m_, d_, &post_lm_);
  }

  void run_compute(double dt, double damping, double tol2, double bound_tol,
                   RunOut& r) override {
    const double scale = 1.0 / dt;
    double* rec = rec_;
    const Result res = timing_ ? core<StageTimer>(rec, sources_.q_target(), scale, damping, post_lm_,
                                                  dt, tol2, bound_tol, nullptr)
                               : core<NoTimer>(rec, sources_.q_target(), scale, damping, post_lm_, dt,
                                               tol2, bound_tol, nullptr);
    r = RunOut{res.code, qp_->iterations(), res.solve_time, res.norm2, 0.0, qp_->active(),
               res.mu, res.c_norm2, res.margin, res.relaxed};
    if (res.code == Outcome::kCommitted) {
      const int64_t nv = o_.nv, nq = m_->nq;
      const double* ws = ws_.data();
      std::memcpy(rec + nv, d_->qpos, static_cast<size_t>(nq) * sizeof(double));
      std::memcpy(rec + nv + nq, ws, static_cast<size_t>(o_.lay[L_H]) * sizeof(double));
      r.r2 = num::dot(ws + o_.lay[L_R], ws + o_.lay[L_R], static_cast<size_t>(task_rows_));
    }
  }

  // The stage timer (off by default; off, step() is compiled without it).
  bool timing() const { return timing_; }
  void set_timing(bool on) { timing_ = on; }
  void reset_stage_times() {
    for (int s = 0; s < S_COUNT; ++s) stage_s_[s] = 0.0, stage_n_[s] = 0;
  }
  // name -> (total time [s], times the stage ran) since the last reset.
  nb::dict stage_times() const {
    static const char* const names[S_COUNT] = {"jacobians", "rows",  "gram",      "bounds",
                                               "solve",     "check", "integrate", "kinematics"};
    nb::dict out;
    for (int s = 0; s < S_COUNT; ++s) out[names[s]] = nb::make_tuple(stage_s_[s], stage_n_[s]);
    return out;
  }

  struct Result {
    Outcome code;
    double mu, c_norm2, margin, solve_time, norm2;
    int relaxed;
  };

  // The tick on checked arguments (out (nv,), q_target (>= nv) in the plain posture mode,
  // v_prev (nv,) when the acceleration box is on): Jacobians -> assembly -> solve ->
  // check -> integration -> the next kinematics, without the GIL.
  template <class Timer>
  Result core(double* out, const double* q_target, double scale, double mu_extra,
              double post_lm, double dt, double tol2, double bound_tol, const double* v_prev) {
    Timer timer{stage_s_, stage_n_};
    const Layout& o = o_;
    const int64_t nv = o.nv;
    const int64_t* L = o.lay;
    const int64_t* I = iw_.data();
    double* ws = ws_.data();
    const double* xmat = frame_xmat(kind_);
    const double* xpos = frame_xpos(kind_);
    double mu = 0.0, c_norm2 = 0.0, margin = 0.0, solve_time = 0.0, norm2 = 0.0;
    Outcome code = Outcome::kCommitted;
    int qp_status = 0, relaxed = -1;
    {
      ReleaseIfHeld nogil;  // a batch's pool thread holds no GIL
      timer.start();
      jacobians(ws, L);
      timer.lap(S_JACOBIANS);
      Scratch scratch;
      assemble_core(ws, I, L, xmat, xpos, d_->qpos, m_->nq, q_target, d_->xmat,
                    d_->subtree_com, scale, mu_extra, post_lm, scratch.get(nv), &mu, &c_norm2,
                    &margin, timer);
      if (c_rows_ || s_rows_) {
        if (!(extra_rows(scale) < kern::kInf)) c_norm2 = kern::kInf;
        timer.lap(S_ROWS);
      }
      // A configuration written behind the controller's back whose |q|^2 overflows (a
      // quaternion of 1e308s, say) would integrate into a zero quaternion: hand it back.
      if (!(c_norm2 < kern::kInf) || margin != margin || margin < -1e-9 ||
          !num::norm2_finite(d_->qpos, static_cast<std::size_t>(m_->nq))) {
        code = Outcome::kNotFinite;
      } else {
        const int m = static_cast<int>(o.nb - nv);
        double* upper = ws + L[L_UP];
        double* lower = ws + L[L_LO];
        const double* G = ws + L[L_G];
        if (a_on_) {
          relaxed = kern::command_bounds(d_->qpos, I + L[L_QADR], ws + L[L_HI], ws + L[L_LOW],
                                         ws + L[L_PGAIN], a_max_.data(), v_prev, dt,
                                         a_give_tol_, upper, lower, a_relaxed_.data(), nv);
          timer.lap(S_BOUNDS);
        }
        const double* A = c_rows_ ? c_A_.data() : nullptr;
        const double* b = c_rows_ ? c_b_.data() : nullptr;
        const auto t0 = std::chrono::steady_clock::now();
        qp_status = static_cast<int>(qp_->solve(ws + L[L_H], ws + L[L_C], lower, upper, G,
                                                upper + nv, m, A, b, static_cast<int>(c_rows_),
                                                x_.data()));
        solve_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        timer.lap(S_SOLVE);
        if (qp_status != 0) {
          code = Outcome::kNotSolved;
        } else {
          const kern::Check r = kern::check_solution(x_.data(), lower, upper, out, G,
                                                     upper + nv, nv, m);
          norm2 = r.norm2;
          const bool ok = r.moved2 <= tol2 &&
                          (r.excess <= bound_tol || r.excess <= bound_tol * (1.0 + r.h_max)) &&
                          equalities_met(out, bound_tol);
          timer.lap(S_CHECK);
          if (!ok) {
            code = Outcome::kCheckFailed;
          } else {
            // A checked command is finite, but an unbounded dof's could still carry q
            // past the largest double: keep the old q and restore it then.
            const auto& api = mj();
            const size_t nq = static_cast<size_t>(m_->nq);
            std::memcpy(q_old_.data(), d_->qpos, nq * sizeof(double));
            api.integrate_pos(m_, d_->qpos, out, dt);
            const bool finite = num::norm2_finite(d_->qpos, nq);
            timer.lap(S_INTEGRATE);
            if (!finite) {
              std::memcpy(d_->qpos, q_old_.data(), nq * sizeof(double));
              code = Outcome::kNonFiniteStep;
            } else {
              api.kinematics(m_, d_);
              api.com_pos(m_, d_);
              timer.lap(S_KINEMATICS);
            }
          }
        }
      }
    }
    return Result{code, mu, c_norm2, margin, solve_time, norm2, relaxed};
  }

  // Each contact's rows meet A x = b within tol (1 + max |b| of its rows), as
  // Assembler.unmet_constraints judges them.
  bool equalities_met(const double* x, double tol) const {
    const double* A = c_A_.data();
    const double* b = c_b_.data();
    const size_t nvs = static_cast<size_t>(m_->nv);
    int64_t row = 0;
    for (size_t c = 0; c < c_id_.size(); ++c) {
      const int64_t k = c_point_[c] ? 3 : 6;
      double res = 0.0, bmax = 0.0;
      for (int64_t i = row; i < row + k; ++i) {
        const double* a = A + static_cast<size_t>(i) * nvs;
        double s = 0.0;
        for (size_t j = 0; j < nvs; ++j) s += a[j] * x[j];
        res = kern::pymax(res, std::fabs(s - b[i]));
        bmax = kern::pymax(bmax, std::fabs(b[i]));
      }
      if (!(res <= tol * (1.0 + bmax))) return false;
      row += k;
    }
    return true;
  }

 private:
  void check_frame(int64_t kind, int64_t id, const char* what) const {
    const int64_t count = frame_count(m_, kind);
    if (count < 0)
      bad(std::string(what) + " frame kind " + std::to_string(kind) + " is not a body, geom or site");
    if (id < 0 || id >= count)
      bad(std::string(what) + " frame id " + std::to_string(id) + " out of range");
  }
  const double* frame_xmat(int64_t kind) const { return qpik::frame_xmat(d_, kind); }
  const double* frame_xpos(int64_t kind) const { return qpik::frame_xpos(d_, kind); }

  // The contacts' and the support polygon's rows at the current kinematics (scale = 1/dt).
  // Returns a sum of squares of what they wrote: not finite when any of it is not.
  double extra_rows(double scale) {
    double total = 0.0;
    const auto& api = mj();
    const int64_t nv = m_->nv;
    const size_t nvs = static_cast<size_t>(nv);
    if (c_rows_) {
      double* A = c_A_.data();
      double* b = c_b_.data();
      double* E = c_E_.data();
      const double* anchors = c_anchor_.data();
      double* jp = c_jac_.data();
      double* jr = jp + 3 * nvs;
      const double one[6] = {1.0, 1.0, 1.0, 1.0, 1.0, 1.0};
      const double gl[2] = {1.0, 0.0};
      double r[6];
      int64_t row = 0;
      for (size_t c = 0; c < c_id_.size(); ++c) {
        const int id = static_cast<int>(c_id_[c]);
        switch (c_kind_[c]) {
          case mjOBJ_BODY: api.jac_body(m_, d_, jp, jr, id); break;
          case mjOBJ_GEOM: api.jac_geom(m_, d_, jp, jr, id); break;
          default: api.jac_site(m_, d_, jp, jr, id); break;
        }
        const double* anchor = anchors + 7 * c;
        const double fac = -c_gain_[c] * scale;
        double* Ac = A + static_cast<size_t>(row) * nvs;
        if (c_point_[c]) {
          const double* x = frame_xpos(c_kind_[c]) + 3 * id;
          for (int i = 0; i < 3; ++i) {
            E[row + i] = x[i] - anchor[4 + i];
            b[row + i] = E[row + i] * fac;
          }
          std::memcpy(Ac, jp, 3 * nvs * sizeof(double));
          row += 3;
        } else {
          const int64_t fid = id;
          Scratch scratch;
          kern::frame_rows(frame_xmat(c_kind_[c]), frame_xpos(c_kind_[c]), &fid, 1, anchor, jp,
                           one, gl, 1.0, Ac, r, E + row, nv, scratch.get(nv));
          for (int i = 0; i < 6; ++i) b[row + i] = E[row + i] * fac;
          row += 6;
        }
      }
      for (int64_t i = 0; i < c_rows_ * nv; ++i) total += A[i] * A[i];
      for (int64_t i = 0; i < c_rows_; ++i) total += b[i] * b[i];
    }
    if (s_rows_) {
      const double* active = s_active_.data();
      double* pts = s_pts_.data();
      int n = 0;
      bool finite = true;
      for (int64_t f = 0; f < s_n_; ++f) {
        if (!(active[f] != 0.0)) continue;
        const double* R = frame_xmat(s_kind_[f]) + 9 * s_id_[f];
        const double* x = frame_xpos(s_kind_[f]) + 3 * s_id_[f];
        const double hl = s_half_[2 * f], hw = s_half_[2 * f + 1];
        if (hl == 0.0 && hw == 0.0) {
          pts[2 * n] = x[0];
          pts[2 * n + 1] = x[1];
          ++n;
          continue;
        }
        const double corners[4][2] = {{hl, hw}, {-hl, hw}, {-hl, -hw}, {hl, -hw}};
        for (const auto& k : corners) {
          pts[2 * n] = k[0] * R[0] + k[1] * R[1] + x[0];
          pts[2 * n + 1] = k[0] * R[3] + k[1] * R[4] + x[1];
          ++n;
        }
      }
      for (int i = 0; i < 2 * n; ++i) finite = finite && std::isfinite(pts[i]);
      const double* com = d_->subtree_com + 3;
      finite = finite && std::isfinite(com[0]) && std::isfinite(com[1]);
      double* hull = s_hull_.data();
      double* info = s_info_.data();
      const int h = finite ? kern::convex_hull(pts, n, 1e-7, s_sort_, s_chain_, hull) : 0;
      if (!com_) api.jac_subtree_com(m_, d_, s_jc_.data(), 1);  // else jacobians() did
      info[0] = h;
      info[1] = kern::support_rows(hull, h, com, s_jc_.data(), s_params_[0], s_params_[1],
                                   s_params_[2], 1.0 / scale, s_G_.data(), s_h_.data(),
                                   s_rows_, nv);
      if (!finite) {
        info[1] = kern::kNaN;
        total = kern::kNaN;
      }
      const double* G = s_G_.data();
      for (int64_t i = 0; i < h * nv && h >= 3; ++i) total += G[i] * G[i];
    }
    return total;
  }

  const mjModel* m_ = nullptr;
  mjData* d_ = nullptr;
  std::vector<int64_t> ids_;
  int64_t kind_ = mjOBJ_SITE;
  bool com_ = false;
  nb::object model_, data_;
  // bind()'s state
  bool bound_ = false;
  Arr ws_;
  CIdx iw_, lay_;
  Layout o_{};
  DenseQP* qp_ = nullptr;
  std::vector<double> x_, q_old_;
  // set_contacts()
  std::vector<int64_t> c_kind_, c_id_, c_point_;
  std::vector<double> c_gain_, c_jac_;
  Arr c_anchor_, c_A_, c_b_, c_E_;
  int64_t c_rows_ = 0;
  // set_support()
  std::vector<int64_t> s_kind_, s_id_;
  std::vector<double> s_half_, s_params_, s_pts_, s_jc_;
  std::vector<std::pair<double, double>> s_sort_, s_chain_;
  CArr s_active_;
  Arr s_G_, s_h_, s_hull_, s_info_;
  int64_t s_rows_ = 0, s_n_ = 0;
  // set_acceleration()
  std::vector<double> a_max_;
  Arr a_relaxed_;
  double a_give_tol_ = 0.0;
  bool a_on_ = false;
  // set_sources()
  bool has_sources_ = false;
  TaskSources sources_;
  int64_t task_rows_ = 0, record_ = 0;
  double* rec_ = nullptr;  // run_read()'s record, for run_compute()
  double post_lm_ = 0.0;
  RecordBlock records_;
  ResultMaker result_;  // set_result()
  // the stage timer
  bool timing_ = false;
  double stage_s_[S_COUNT] = {};
  int64_t stage_n_[S_COUNT] = {};
};

}  // namespace

TickRun& tick_run(nb::handle tick) { return nb::cast<Tick&>(tick); }

void bind_tick(nb::module_& m) {
  nb::class_<Tick>(m, "Tick")
      .def(nb::init<nb::handle, nb::handle, int64_t, CIdx, bool>(), "model"_a, "data"_a,
           "kind"_a, "ids"_a.noconvert(), "com"_a)
      .def("jacobians", &Tick::jacobians_py, "ws"_a.noconvert(), "iw"_a.noconvert(),
           "lay"_a.noconvert(),
           "Only the Jacobians (core frames, CoM) into the workspace (for tests).")
      .def("assemble", &Tick::assemble, "ws"_a.noconvert(), "iw"_a.noconvert(),
           "lay"_a.noconvert(), "xmat"_a.noconvert(), "xpos"_a.noconvert(),
           "qpos"_a.noconvert(), "q_target"_a.noconvert(), "body_xmat"_a.noconvert(),
           "subtree_com"_a.noconvert(), "scale"_a, "mu_extra"_a, "post_lm"_a,
           "The Jacobians of the core frames and the CoM into the workspace, then "
           "assemble(): the usual tick's assembly in one call.")
      .def("bind", &Tick::bind, "ws"_a.noconvert(), "iw"_a.noconvert(), "lay"_a.noconvert(),
           "qp"_a, nb::keep_alive<1, 5>(),
           "Fix the workspace and the DenseQP step() uses (checked here, once).")
      .def("set_contacts", &Tick::set_contacts, "kinds"_a.noconvert(), "ids"_a.noconvert(),
           "point"_a.noconvert(), "gain"_a.noconvert(), "anchors"_a.noconvert(),
           "A"_a.noconvert(), "b"_a.noconvert(), "E"_a.noconvert(),
           "The exact contacts whose rows A v = b assemble() and step() write (before bind).")
      .def("set_support", &Tick::set_support, "kinds"_a.noconvert(), "ids"_a.noconvert(),
           "half"_a.noconvert(), "active"_a.noconvert(), "params"_a.noconvert(),
           "G"_a.noconvert(), "h"_a.noconvert(), "hull"_a.noconvert(), "info"_a.noconvert(),
           "The support polygon whose rows assemble() and step() write.")
      .def("set_acceleration", &Tick::set_acceleration, "a"_a.noconvert(),
           "relaxed"_a.noconvert(), "give_tol"_a,
           "The acceleration limit (with braking) step() puts on the velocity box.")
      .def("step", &Tick::step, "out"_a.noconvert(), "q_target"_a.noconvert(), "scale"_a,
           "mu_extra"_a, "post_lm"_a, "dt"_a, "tol2"_a, "bound_tol"_a,
           "v_prev"_a.noconvert(),
           "The usual tick in one call: Jacobians, assembly, solve, check, integration of "
           "the data's qpos and its kinematics (mj_kinematics, mj_comPos). Returns (outcome, "
           "mu, |c|^2, position margin, iterations, solve time [s], |v|^2, active set size, "
           "dofs relaxed by the acceleration limit or -1 when it was not applied); outcome "
           "an Outcome (all but COMMITTED leave qpos untouched).")
      .def("set_sources", &Tick::set_sources, "frames"_a, "com"_a.none(), "posture"_a.none(),
           "task_rows"_a,
           "The tasks whose inputs run() reads each tick (after bind): the core frames' "
           "tasks, the CoM task and the posture task (or None), and the task rows of W.")
      .def_prop_ro("record_width", &Tick::record_width,
                   "Width of a record row of run(): nv + nq + the telemetry block.")
      .def("run", &Tick::run, "dt"_a, "damping"_a, "tol2"_a, "bound_tol"_a,
           "records"_a.none(), "row"_a, "t_start"_a = nb::none(),
           "The controller's fast tick: the tasks' inputs (set_sources) read, then step()'s "
           "whole tick; when it commits, v, q and the telemetry block into records[row] "
           "(records None: the last block given). "
           "Returns -1 when an input needs the Python gather, else (outcome, iterations, "
           "solve time [s], |v|^2, |r_task|^2, active set size, mu, |c|^2, position margin, "
           "relaxed); with t_start (set_result) a committed tick that does not stall "
           "returns its result object.")
      .def("set_result", &Tick::set_result, "cls"_a, "ctx"_a, "ok"_a, "qp"_a, "clock"_a,
           "stuck_v2"_a, "stuck_e2"_a,
           "How run() builds a committed tick's result (result_obj.hpp).")
      .def_prop_rw("timing", &Tick::timing, &Tick::set_timing,
                   "Time each stage of step() (off by default: step() then runs without "
                   "the timer).")
      .def("stage_times", &Tick::stage_times,
           "Per stage of step() (jacobians, rows, gram, bounds, solve, check, integrate, "
           "kinematics): (total time [s], times it ran) since the last reset, while timing.")
      .def("reset_stage_times", &Tick::reset_stage_times, "Zero the stage times.");
}

}  // namespace qpik
