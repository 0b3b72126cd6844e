// Bindings of the tick's kernels (kernels.hpp): every shape, layout offset and index is
// checked here, before a kernel reads or writes anything (ValueError); dtypes and
// contiguity are checked by nanobind (TypeError, arrays are never converted).
#include "tick.hpp"

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <chrono>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "args.hpp"
#include "constraints.hpp"
#include "kernels.hpp"
#include "mj.hpp"
#include "qp.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace qpik {

using args::Arr;
using args::CArr;
using args::CIdx;
using args::expect;

namespace {

using Idx = nb::ndarray<int64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

[[noreturn]] void bad(const std::string& msg) { throw nb::value_error(msg.c_str()); }

int64_t len(const CArr& a) { return a.ndim() == 0 ? 1 : static_cast<int64_t>(a.shape(0)); }

void check_indices(const int64_t* idx, int64_t n, int64_t lo, int64_t hi, const char* name) {
  for (int64_t i = 0; i < n; ++i)
    if (idx[i] < lo || idx[i] >= hi)
      bad(std::string(name) + "[" + std::to_string(i) + "] = " + std::to_string(idx[i]) +
          " out of range [" + std::to_string(lo) + ", " + std::to_string(hi) + ")");
}

// 6 x nv scratch for frame_rows: on the stack for small nv.
struct Scratch {
  double stack[6 * 64];
  std::vector<double> heap;
  double* get(int64_t nv) {
    if (nv <= 64) return stack;
    heap.resize(6 * static_cast<size_t>(nv));
    return heap.data();
  }
};

// Validated view of the workspace's layout (see qpik/ik/qp/workspace.py).
struct Layout {
  int64_t nv, k, nb, nf, mode, nfree, ncom, comrow;
  const int64_t* lay;
};

Layout check_layout(const Arr& ws, const CIdx& iw, const CIdx& lay) {
  if (static_cast<int64_t>(lay.shape(0)) != L_SIZE)
    bad("lay has " + std::to_string(lay.shape(0)) + " slots, expected " +
        std::to_string(L_SIZE) + " (qpik/ik/qp/workspace.py and src/native/tick.hpp disagree)");
  if (ws.ndim() != 1) bad("ws must be 1-D");
  const int64_t* L = lay.data();
  Layout o{L[L_NV], L[L_K], L[L_NB], L[L_NF], L[L_MODE], L[L_NFREE], L[L_NCOM], L[L_COMROW], L};
  if (o.nv < 1 || o.k < 0 || o.nf < 0 || o.nfree < 0 || o.nb < o.nv)
    bad("lay: bad counts (nv=" + std::to_string(o.nv) + ", k=" + std::to_string(o.k) +
        ", nb=" + std::to_string(o.nb) + ", nf=" + std::to_string(o.nf) + ")");
  if (o.mode < 0 || o.mode > 2) bad("lay: posture mode must be 0, 1 or 2");
  if (o.ncom != 0 && o.ncom != 1) bad("lay: the CoM count must be 0 or 1");
  if (6 * o.nf > o.k) bad("lay: the frame rows do not fit in W");
  if (o.ncom && (o.comrow < 0 || o.comrow + 3 > o.k)) bad("lay: the CoM rows do not fit in W");
  if (6 * o.nfree > o.nb - o.nv) bad("lay: the floating-base rows do not fit in upper/lower");
  const int64_t nv = o.nv, nf = o.nf;
  const int64_t pe = o.mode ? nv : 0;
  const struct {
    int slot;
    int64_t size;
  } regions[] = {
      {L_W, o.k * nv},   {L_R, o.k},          {L_UP, o.nb},        {L_LO, o.nb},
      {L_E, 6 * nf},     {L_CE, 3 * o.ncom},  {L_PE, pe},          {L_H, nv * nv},
      {L_C, nv},         {L_DADD, nv},        {L_CADD, nv},        {L_COEF, nv},
      {L_MASK, nv},      {L_D2P, nv},         {L_CPOST, nv},       {L_HI, nv},
      {L_LOW, nv},       {L_PGAIN, nv},       {L_VMAX, nv},        {L_TGT, 7 * nf},
      {L_COST, 6 * nf},  {L_GL, 2 * nf},      {L_CIN, 8 * o.ncom}, {L_JAC, 6 * nf * nv},
      {L_SRD, 4 * nf},
      {L_G, (o.nb - nv) * nv},
  };
  const int64_t size = static_cast<int64_t>(ws.shape(0));
  for (const auto& r : regions)
    if (L[r.slot] < 0 || L[r.slot] + r.size > size)
      bad("lay: region " + std::to_string(r.slot) + " [" + std::to_string(L[r.slot]) + ", +" +
          std::to_string(r.size) + ") outside ws (" + std::to_string(size) + ")");
  const int64_t isize = static_cast<int64_t>(iw.shape(0));
  if (L[L_IDS] < 0 || L[L_IDS] + nf > isize || L[L_QADR] < 0 || L[L_QADR] + nv > isize ||
      L[L_FB] < 0 || L[L_FB] + 2 * o.nfree > isize)
    bad("lay: an index region lies outside iw (" + std::to_string(isize) + ")");
  return o;
}

nb::tuple assemble_checked(const Layout& o, Arr& ws, const CIdx& iw, const CArr& xmat,
                           const CArr& xpos, const CArr& qpos, const CArr& q_target,
                           const CArr& body_xmat, const CArr& subtree_com, double scale,
                           double mu_extra, double post_lm) {
  const int64_t nv = o.nv, nf = o.nf, nfree = o.nfree;
  const int64_t* L = o.lay;
  const int64_t* I = iw.data();
  expect(qpos, "qpos", {-1});
  if (nf) {
    expect(xmat, "xmat", {-1, 9});
    expect(xpos, "xpos", {static_cast<int64_t>(xmat.shape(0)), 3});
    check_indices(I + L[L_IDS], nf, 0, static_cast<int64_t>(xmat.shape(0)), "frame ids");
  }
  if (o.ncom) {
    expect(subtree_com, "subtree_com", {-1, 3});
    if (subtree_com.shape(0) < 2) bad("subtree_com needs the row of body 1");
  }
  if (o.mode == POSTURE_PLAIN) {
    if (len(qpos) < nv) bad("qpos is shorter than nv");
    expect(q_target, "q_target", {-1});
    if (len(q_target) < nv) bad("q_target is shorter than nv");
  }
  const double* hi = ws.data() + L[L_HI];
  const double* lo = ws.data() + L[L_LOW];
  const int64_t* qadr = I + L[L_QADR];
  const int64_t nq = len(qpos);
  for (int64_t i = 0; i < nv; ++i)
    if (!(hi[i] == kern::kInf && lo[i] == -kern::kInf) && (qadr[i] < 0 || qadr[i] >= nq))
      bad("qpos address of dof " + std::to_string(i) + " out of range");
  if (nfree) {
    expect(body_xmat, "body_xmat", {-1, 9});
    check_indices(I + L[L_FB], nfree, 0, static_cast<int64_t>(body_xmat.shape(0)),
                  "floating-base bodies");
    check_indices(I + L[L_FB] + nfree, nfree, 0, nv - 2, "floating-base first dofs");
  }
  double mu, c_norm2, margin;
  {
    nb::gil_scoped_release nogil;
    Scratch scratch;
    assemble_core(ws.data(), I, L, xmat.data(), xpos.data(), qpos.data(), nq, q_target.data(),
                  body_xmat.data(), subtree_com.data(), scale, mu_extra, post_lm,
                  scratch.get(nv), &mu, &c_norm2, &margin);
  }
  return nb::make_tuple(mu, c_norm2, margin);
}

nb::tuple assemble(Arr ws, CIdx iw, CIdx lay, CArr xmat, CArr xpos, CArr qpos, CArr q_target,
                   CArr body_xmat, CArr subtree_com, double scale, double mu_extra,
                   double post_lm) {
  return assemble_checked(check_layout(ws, iw, lay), ws, iw, xmat, xpos, qpos, q_target,
                          body_xmat, subtree_com, scale, mu_extra, post_lm);
}

// The usual tick in one call: the world Jacobians of the core frame batch (into the
// workspace's frame Jacobians) and of the CoM task (into its rows of W), through MuJoCo's
// C API on the model/data given once, then the assembly. Holds references to the mujoco
// objects, so their addresses stay valid.
class Tick {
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
    int64_t count = 0;
    switch (kind) {
      case mjOBJ_BODY: count = m_->nbody; break;
      case mjOBJ_GEOM: count = m_->ngeom; break;
      case mjOBJ_SITE: count = m_->nsite; break;
      default: bad("kind " + std::to_string(kind) + " is not mjOBJ_BODY, mjOBJ_GEOM or mjOBJ_SITE");
    }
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
  // stage that needs Python (returning which):
  //   0 committed: q integrated, kinematics updated, v in `out`
  //   1 the QP is not finite or a joint is outside its range (nothing solved)
  //   2 the solver did not solve it (status in the result)
  //   3 the solution failed the check (bounds or rows)
  //   4 the integrated configuration was not finite (the old one is restored)
  // On 1-4 the configuration is untouched and the workspace holds the assembled QP.
  void bind(Arr ws, CIdx iw, CIdx lay, DenseQP* qp) {
    if (qp == nullptr) throw nb::type_error("qp must be a DenseQP");
    const Layout o = check_layout(ws, iw, lay);
    check(o);
    if (qp->n() != o.nv) bad("qp was made for n = " + std::to_string(qp->n()) + ", not nv");
    const int64_t* L = o.lay;
    const int64_t* I = iw.data();
    const int64_t nobj = kind_ == mjOBJ_BODY ? m_->nbody : kind_ == mjOBJ_GEOM ? m_->ngeom
                                                                                : m_->nsite;
    check_indices(I + L[L_IDS], o.nf, 0, nobj, "frame ids");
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
    const Layout& o = o_;
    const int64_t nv = o.nv;
    expect(out, "out", {nv});
    if (a_on_) expect(v_prev, "v_prev", {nv});
    if (o.mode == POSTURE_PLAIN) {
      expect(q_target, "q_target", {-1});
      if (len(q_target) < nv) bad("q_target is shorter than nv");
    }
    const int64_t* L = o.lay;
    const int64_t* I = iw_.data();
    double* ws = ws_.data();
    const double* xmat = kind_ == mjOBJ_BODY ? d_->xmat : kind_ == mjOBJ_GEOM ? d_->geom_xmat
                                                                               : d_->site_xmat;
    const double* xpos = kind_ == mjOBJ_BODY ? d_->xpos : kind_ == mjOBJ_GEOM ? d_->geom_xpos
                                                                               : d_->site_xpos;
    double mu = 0.0, c_norm2 = 0.0, margin = 0.0, solve_time = 0.0, norm2 = 0.0;
    int code = 0, qp_status = 0, relaxed = -1;
    {
      nb::gil_scoped_release nogil;
      jacobians(ws, L);
      Scratch scratch;
      assemble_core(ws, I, L, xmat, xpos, d_->qpos, m_->nq, q_target.data(), d_->xmat,
                    d_->subtree_com, scale, mu_extra, post_lm, scratch.get(nv), &mu, &c_norm2,
                    &margin);
      if (c_rows_ || s_rows_) {
        if (!(extra_rows(scale) < kern::kInf)) c_norm2 = kern::kInf;
      }
      if (!(c_norm2 < kern::kInf) || margin != margin || margin < -1e-9) {
        code = 1;
      } else {
        const int m = static_cast<int>(o.nb - nv);
        double* upper = ws + L[L_UP];
        double* lower = ws + L[L_LO];
        const double* G = ws + L[L_G];
        if (a_on_)
          relaxed = kern::command_bounds(d_->qpos, I + L[L_QADR], ws + L[L_HI], ws + L[L_LOW],
                                         ws + L[L_PGAIN], a_max_.data(), v_prev.data(), dt,
                                         a_give_tol_, upper, lower, a_relaxed_.data(), nv);
        const double* A = c_rows_ ? c_A_.data() : nullptr;
        const double* b = c_rows_ ? c_b_.data() : nullptr;
        const auto t0 = std::chrono::steady_clock::now();
        qp_status = static_cast<int>(qp_->solve(ws + L[L_H], ws + L[L_C], lower, upper, G,
                                                upper + nv, m, A, b, static_cast<int>(c_rows_),
                                                x_.data()));
        solve_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        if (qp_status != 0) {
          code = 2;
        } else {
          const kern::Check r = kern::check_solution(x_.data(), lower, upper, out.data(), G,
                                                     upper + nv, nv, m);
          norm2 = r.norm2;
          if (!(r.moved2 <= tol2 &&
                (r.excess <= bound_tol || r.excess <= bound_tol * (1.0 + r.h_max)) &&
                equalities_met(out.data(), bound_tol))) {
            code = 3;
          } else {
            // A checked command is finite, but an unbounded dof's could still carry q
            // past the largest double: keep the old q and restore it then.
            const auto& api = mj();
            const size_t nq = static_cast<size_t>(m_->nq);
            std::memcpy(q_old_.data(), d_->qpos, nq * sizeof(double));
            api.integrate_pos(m_, d_->qpos, out.data(), dt);
            double qq = 0.0;
            for (size_t i = 0; i < nq; ++i) qq += d_->qpos[i] * d_->qpos[i];
            if (!(qq < kern::kInf)) {
              std::memcpy(d_->qpos, q_old_.data(), nq * sizeof(double));
              code = 4;
            } else {
              api.kinematics(m_, d_);
              api.com_pos(m_, d_);
            }
          }
        }
      }
    }
    return nb::make_tuple(code, mu, c_norm2, margin, qp_->iterations(), solve_time, norm2,
                          qp_->active(), relaxed);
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
    int64_t count = 0;
    switch (kind) {
      case mjOBJ_BODY: count = m_->nbody; break;
      case mjOBJ_GEOM: count = m_->ngeom; break;
      case mjOBJ_SITE: count = m_->nsite; break;
      default: bad(std::string(what) + " frame kind " + std::to_string(kind) + " is not a body, geom or site");
    }
    if (id < 0 || id >= count)
      bad(std::string(what) + " frame id " + std::to_string(id) + " out of range");
  }

  const double* frame_xmat(int64_t kind) const {
    return kind == mjOBJ_BODY ? d_->xmat : kind == mjOBJ_GEOM ? d_->geom_xmat : d_->site_xmat;
  }
  const double* frame_xpos(int64_t kind) const {
    return kind == mjOBJ_BODY ? d_->xpos : kind == mjOBJ_GEOM ? d_->geom_xpos : d_->site_xpos;
  }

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
};

}  // namespace

void assemble_core(double* ws, const int64_t* I, const int64_t* L, const double* xmat,
                   const double* xpos, const double* qpos, int64_t nq, const double* q_target,
                   const double* body_xmat, const double* subtree_com, double scale,
                   double mu_extra, double post_lm, double* jb, double* mu_out,
                   double* c_norm2_out, double* margin_out) {
  const int64_t nv = L[L_NV], k = L[L_K], nb = L[L_NB], nf = L[L_NF];
  (void)nb;
  double* W = ws + L[L_W];
  double* r = ws + L[L_R];
  double mu = mu_extra;
  if (nf) {
    double srd_total = 0.0;
    mu += kern::frame_rows(xmat, xpos, I + L[L_IDS], nf, ws + L[L_TGT], ws + L[L_JAC],
                           ws + L[L_COST], ws + L[L_GL], scale, W, r, ws + L[L_E], nv, jb,
                           ws + L[L_SRD], &srd_total);
    mu += srd_total;
  }
  if (L[L_NCOM]) {
    const int64_t o = L[L_COMROW];
    const double* cin = ws + L[L_CIN];
    double* ce = ws + L[L_CE];
    for (int i = 0; i < 3; ++i) ce[i] = subtree_com[3 + i] - cin[i];
    const double ss = kern::scale_rows(W + o * nv, r + o, ce, cin + 3, cin[6] * scale, 3, nv);
    mu += cin[7] * ss / (scale * scale);
  }
  double* H = ws + L[L_H];
  double* c = ws + L[L_C];
  const double* d_add = ws + L[L_DADD];
  const double* c_add = ws + L[L_CADD];
  const int64_t mode = L[L_MODE];
  const double* d2p = ws + L[L_D2P];
  double* c_post = ws + L[L_CPOST];
  if (mode) {
    double* pe = ws + L[L_PE];
    const double* coef = ws + L[L_COEF];
    double ss;
    if (mode == POSTURE_PLAIN)
      ss = kern::posture_diag_plain(qpos, q_target, pe, d2p, coef, c_post, nv);
    else
      ss = kern::posture_diag(pe, ws + L[L_MASK], d2p, coef, c_post, nv);
    mu += post_lm * ss;
  }
  kern::gram(W, r, k, nv, H, c);
  double c_norm2 = 0.0;
  for (int64_t i = 0; i < nv; ++i) {
    double ci = c[i] + c_add[i];
    if (mode) {
      H[i * nv + i] += d_add[i] + d2p[i] + mu;
      ci += c_post[i];
    } else {
      H[i * nv + i] += d_add[i] + mu;
    }
    c[i] = ci;
    c_norm2 += ci * ci;
  }
  double* upper = ws + L[L_UP];
  double* lower = ws + L[L_LO];
  const double margin =
      kern::box_bounds(qpos, nq, I + L[L_QADR], ws + L[L_HI], ws + L[L_LOW], ws + L[L_PGAIN],
                       ws + L[L_VMAX], scale, upper, lower, nv);
  const int64_t nfree = L[L_NFREE];
  if (nfree) kern::free_rows(body_xmat, I + L[L_FB], I + L[L_FB] + nfree, nfree, ws + L[L_G], nv);
  *mu_out = mu;
  *c_norm2_out = c_norm2;
  *margin_out = margin;
}

void bind_tick(nb::module_& m) {
  m.def("compiled_slots", [] {
    nb::list out;
    for (int i = 0; i <= L_SIZE; ++i) out.append(i);
    return nb::tuple(out);
  }, "The layout slots (L_NV ... L_SIZE) as this build numbers them.");

  m.def("assemble", &assemble, "ws"_a.noconvert(), "iw"_a.noconvert(), "lay"_a.noconvert(),
        "xmat"_a.noconvert(), "xpos"_a.noconvert(), "qpos"_a.noconvert(),
        "q_target"_a.noconvert(), "body_xmat"_a.noconvert(), "subtree_com"_a.noconvert(),
        "scale"_a, "mu_extra"_a, "post_lm"_a,
        "One tick's QP in the workspace (see qpik.ik.qp.kernels.assemble); returns (mu, "
        "|c|^2, position margin).");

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
           "the data's qpos and its kinematics (mj_kinematics, mj_comPos). Returns (code, "
           "mu, |c|^2, position margin, iterations, solve time [s], |v|^2, active set size, "
           "dofs relaxed by the acceleration limit or -1 when it was not applied); "
           "code 0: committed, 1: not finite or outside the range, 2: not solved, 3: "
           "check failed, 4: non-finite integration (1-4 leave qpos untouched).");

  m.def(
      "singular_damping",
      [](CArr xmat, CIdx ids, CArr jac, CArr cost, Arr srd) {
        expect(srd, "srd", {-1, 4});
        const int64_t nf = static_cast<int64_t>(srd.shape(0));
        expect(ids, "ids", {nf});
        expect(xmat, "xmat", {-1, 9});
        expect(jac, "jac", {nf, 6, -1});
        expect(cost, "cost", {nf, 6});
        check_indices(ids.data(), nf, 0, static_cast<int64_t>(xmat.shape(0)), "ids");
        return kern::singular_damping(xmat.data(), ids.data(), jac.data(), cost.data(), nf,
                                      static_cast<int64_t>(jac.shape(2)), srd.data());
      },
      "xmat"_a.noconvert(), "ids"_a.noconvert(), "jac"_a.noconvert(), "cost"_a.noconvert(),
      "srd"_a.noconvert(),
      "Singularity-robust damping of nf frame tasks (see kernels.hpp): writes sigma_min "
      "and lambda^2 into srd (nf, 4) and returns the term for H's diagonal.");

  m.def(
      "scale_rows",
      [](Arr W, Arr r, CArr e, CArr cost, double g) {
        expect(W, "W", {-1, -1});
        const int64_t n = static_cast<int64_t>(W.shape(0));
        expect(r, "r", {n});
        expect(e, "e", {n});
        expect(cost, "cost", {n});
        return kern::scale_rows(W.data(), r.data(), e.data(), cost.data(), g, n,
                                static_cast<int64_t>(W.shape(1)));
      },
      "W"_a.noconvert(), "r"_a.noconvert(), "e"_a.noconvert(), "cost"_a.noconvert(), "g"_a);

  m.def(
      "posture_diag",
      [](Arr e, CArr mask, CArr d2, CArr coef, Arr c_add) {
        expect(e, "e", {-1});
        const int64_t n = static_cast<int64_t>(e.shape(0));
        expect(mask, "mask", {n});
        expect(d2, "d2", {n});
        expect(coef, "coef", {n});
        expect(c_add, "c_add", {n});
        return kern::posture_diag(e.data(), mask.data(), d2.data(), coef.data(), c_add.data(),
                                  n);
      },
      "e"_a.noconvert(), "mask"_a.noconvert(), "d2"_a.noconvert(), "coef"_a.noconvert(),
      "c_add"_a.noconvert());

  m.def(
      "posture_diag_plain",
      [](CArr q, CArr target, Arr e, CArr d2, CArr coef, Arr c_add) {
        expect(e, "e", {-1});
        const int64_t n = static_cast<int64_t>(e.shape(0));
        expect(q, "q", {-1});
        expect(target, "target", {-1});
        if (len(q) < n || len(target) < n) bad("q and target must have at least len(e) entries");
        expect(d2, "d2", {n});
        expect(coef, "coef", {n});
        expect(c_add, "c_add", {n});
        return kern::posture_diag_plain(q.data(), target.data(), e.data(), d2.data(),
                                        coef.data(), c_add.data(), n);
      },
      "q"_a.noconvert(), "target"_a.noconvert(), "e"_a.noconvert(), "d2"_a.noconvert(),
      "coef"_a.noconvert(), "c_add"_a.noconvert());

  m.def(
      "box_bounds",
      [](CArr q, CIdx qadr, CArr hi, CArr lo, CArr pgain, CArr vmax, double scale, Arr ub,
         Arr lb) {
        expect(ub, "ub", {-1});
        const int64_t n = static_cast<int64_t>(ub.shape(0));
        expect(q, "q", {-1});
        expect(qadr, "qadr", {n});
        expect(hi, "hi", {n});
        expect(lo, "lo", {n});
        expect(pgain, "pgain", {n});
        expect(vmax, "vmax", {n});
        expect(lb, "lb", {n});
        const int64_t nq = len(q);
        for (int64_t i = 0; i < n; ++i)
          if (!(hi.data()[i] == kern::kInf && lo.data()[i] == -kern::kInf) &&
              (qadr.data()[i] < 0 || qadr.data()[i] >= nq))
            bad("qadr[" + std::to_string(i) + "] out of range");
        return kern::box_bounds(q.data(), nq, qadr.data(), hi.data(), lo.data(), pgain.data(),
                                vmax.data(), scale, ub.data(), lb.data(), n);
      },
      "q"_a.noconvert(), "qadr"_a.noconvert(), "hi"_a.noconvert(), "lo"_a.noconvert(),
      "pgain"_a.noconvert(), "vmax"_a.noconvert(), "scale"_a, "ub"_a.noconvert(),
      "lb"_a.noconvert());

  m.def(
      "bound_deviation",
      [](CArr x, CArr lb, CArr ub, Arr out) {
        expect(x, "x", {-1});
        const int64_t n = static_cast<int64_t>(x.shape(0));
        expect(lb, "lb", {n});
        expect(ub, "ub", {n});
        expect(out, "out", {n});
        return kern::bound_deviation(x.data(), lb.data(), ub.data(), out.data(), n);
      },
      "x"_a.noconvert(), "lb"_a.noconvert(), "ub"_a.noconvert(), "out"_a.noconvert());

  m.def(
      "free_rows",
      [](CArr xmat, CIdx bodies, CIdx dof0, Arr G) {
        expect(xmat, "xmat", {-1, 9});
        const int64_t n = static_cast<int64_t>(bodies.shape(0));
        expect(dof0, "dof0", {n});
        expect(G, "G", {-1, -1});
        const int64_t nv = static_cast<int64_t>(G.shape(1));
        if (static_cast<int64_t>(G.shape(0)) < 6 * n) bad("G has fewer than 6 rows per base");
        check_indices(bodies.data(), n, 0, static_cast<int64_t>(xmat.shape(0)), "bodies");
        check_indices(dof0.data(), n, 0, nv - 2, "dof0");
        kern::free_rows(xmat.data(), bodies.data(), dof0.data(), n, G.data(), nv);
      },
      "xmat"_a.noconvert(), "bodies"_a.noconvert(), "dof0"_a.noconvert(), "G"_a.noconvert());

  m.def(
      "row_excess",
      [](CArr G, CArr h, CArr x) {
        expect(x, "x", {-1});
        const int64_t n = static_cast<int64_t>(x.shape(0));
        expect(G, "G", {-1, n});
        const int64_t rows = static_cast<int64_t>(G.shape(0));
        expect(h, "h", {rows});
        return kern::row_excess(G.data(), h.data(), x.data(), rows, n);
      },
      "G"_a.noconvert(), "h"_a.noconvert(), "x"_a.noconvert());

  m.def(
      "check_solution",
      [](CArr x, CArr lb, CArr ub, Arr out, CArr G, CArr h) {
        expect(x, "x", {-1});
        const int64_t n = static_cast<int64_t>(x.shape(0));
        expect(lb, "lb", {n});
        expect(ub, "ub", {n});
        expect(out, "out", {n});
        expect(G, "G", {-1, n});
        const int64_t rows = static_cast<int64_t>(G.shape(0));
        expect(h, "h", {rows});
        const kern::Check r = kern::check_solution(x.data(), lb.data(), ub.data(), out.data(),
                                                   G.data(), h.data(), n, rows);
        return nb::make_tuple(r.moved2, r.norm2, r.excess, r.h_max);
      },
      "x"_a.noconvert(), "lb"_a.noconvert(), "ub"_a.noconvert(), "out"_a.noconvert(),
      "G"_a.noconvert(), "h"_a.noconvert(),
      "(|x - clip(x)|^2, |clip(x)|^2, max(G clip(x) - h), max finite |h|); clip(x) into out.");
}

}  // namespace qpik
