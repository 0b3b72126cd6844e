// The free kernels' bindings, all in one place: kinematics() (mj_kinematics, mj_comPos and
// frame Jacobians on the mujoco package's MjModel/MjData), the tick's assembly (assemble, and
// compiled_slots for the layout check at import), its pieces (scale_rows, posture_diag,
// box_bounds, check_solution, ...), frame_rows and the SE(3) operations (se3.hpp).
// Every shape, layout offset and index is checked here, before a kernel reads or writes
// anything (ValueError); dtypes and contiguity are checked by nanobind (TypeError, arrays
// are never converted).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <cstdint>
#include <string>
#include <vector>

#include "args.hpp"
#include "kernels.hpp"
#include "layout.hpp"
#include "mj.hpp"
#include "se3.hpp"
#include "tick.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace qpik {

using args::Arr;
using args::CArr;
using args::CIdx;
using args::expect;

namespace {

nb::tuple assemble(Arr ws, CIdx iw, CIdx lay, CArr xmat, CArr xpos, CArr qpos, CArr q_target,
                   CArr body_xmat, CArr subtree_com, double scale, double mu_extra,
                   double post_lm) {
  return assemble_checked(check_layout(ws, iw, lay), ws, iw, xmat, xpos, qpos, q_target,
                          body_xmat, subtree_com, scale, mu_extra, post_lm);
}

nb::handle g_model_type, g_data_type;  // mujoco.MjModel, mujoco.MjData (bind_kernels)

// --- kinematics --------------------------------------------------------------------------

void kinematics(nb::handle model, nb::handle data, CIdx kinds, CIdx ids, Arr jac) {
  if (!nb::isinstance(model, g_model_type))
    throw nb::type_error("model must be a mujoco.MjModel");
  if (!nb::isinstance(data, g_data_type)) throw nb::type_error("data must be a mujoco.MjData");
  auto* m = reinterpret_cast<const mjModel*>(nb::cast<uintptr_t>(model.attr("_address")));
  auto* d = reinterpret_cast<mjData*>(nb::cast<uintptr_t>(data.attr("_address")));
  const size_t dnq = nb::len(nb::object(data.attr("qpos")));
  const size_t dnv = nb::len(nb::object(data.attr("qvel")));
  if (dnq != static_cast<size_t>(m->nq) || dnv != static_cast<size_t>(m->nv))
    throw nb::value_error(("data (nq=" + std::to_string(dnq) + ", nv=" + std::to_string(dnv) +
                           ") was not made for model (nq=" + std::to_string(m->nq) +
                           ", nv=" + std::to_string(m->nv) + ")")
                              .c_str());
  const int64_t nf = static_cast<int64_t>(ids.shape(0));
  expect(kinds, "kinds", {nf});
  expect(jac, "jac", {nf, 6, m->nv});
  const int64_t* kp = kinds.data();
  const int64_t* ip = ids.data();
  for (int64_t f = 0; f < nf; ++f) {
    int64_t count;
    switch (kp[f]) {
      case mjOBJ_BODY: count = m->nbody; break;
      case mjOBJ_GEOM: count = m->ngeom; break;
      case mjOBJ_SITE: count = m->nsite; break;
      default:
        throw nb::value_error(("kinds[" + std::to_string(f) + "] = " + std::to_string(kp[f]) +
                               " is not mjOBJ_BODY, mjOBJ_GEOM or mjOBJ_SITE")
                                  .c_str());
    }
    if (ip[f] < 0 || ip[f] >= count)
      throw nb::value_error(("ids[" + std::to_string(f) + "] = " + std::to_string(ip[f]) +
                             " out of range [0, " + std::to_string(count) + ")")
                                .c_str());
  }
  const auto& api = mj();
  api.kinematics(m, d);
  api.com_pos(m, d);
  double* out = jac.data();
  const size_t nv = static_cast<size_t>(m->nv);
  for (int64_t f = 0; f < nf; ++f) {
    double* jp = out + static_cast<size_t>(f) * 6 * nv;
    double* jr = jp + 3 * nv;
    const int id = static_cast<int>(ip[f]);
    switch (kp[f]) {
      case mjOBJ_BODY: api.jac_body(m, d, jp, jr, id); break;
      case mjOBJ_GEOM: api.jac_geom(m, d, jp, jr, id); break;
      default: api.jac_site(m, d, jp, jr, id); break;
    }
  }
}

// --- SE(3) -------------------------------------------------------------------------------

void frame_rows_check(int64_t nf, int64_t nv, const CArr& xmat, const CArr& xpos,
                      const CIdx& ids, const CArr& targets, const CArr& jac, const CArr& cost,
                      const CArr& gain_lm, const Arr& W, const Arr& r, const Arr& E) {
  expect(xmat, "xmat", {-1, 9});
  expect(xpos, "xpos", {static_cast<int64_t>(xmat.shape(0)), 3});
  expect(targets, "targets", {nf, 7});
  expect(jac, "jac", {nf, 6, nv});
  expect(cost, "cost", {nf, 6});
  expect(gain_lm, "gain_lm", {nf, 2});
  expect(W, "W", {6 * nf, nv});
  expect(r, "r", {6 * nf});
  expect(E, "E", {nf, 6});
  const int64_t nobj = static_cast<int64_t>(xmat.shape(0));
  for (int64_t f = 0; f < nf; ++f) {
    if (ids.data()[f] < 0 || ids.data()[f] >= nobj)
      throw nb::value_error(("ids[" + std::to_string(f) + "] out of range").c_str());
  }
}

// Rows of nf frame tasks (mink's FrameTask) in velocity units; see kernels.frame_rows.
double frame_rows(CArr xmat, CArr xpos, CIdx ids, CArr targets, CArr jac, CArr cost,
                  CArr gain_lm, double scale, Arr W, Arr r, Arr E) {
  const int64_t nf = static_cast<int64_t>(ids.shape(0));
  const int64_t nv = jac.ndim() == 3 ? static_cast<int64_t>(jac.shape(2)) : -1;
  frame_rows_check(nf, nv, xmat, xpos, ids, targets, jac, cost, gain_lm, W, r, E);
  std::vector<double> jb(6 * static_cast<size_t>(nv > 0 ? nv : 1));
  return kern::frame_rows(xmat.data(), xpos.data(), ids.data(), nf, targets.data(),
                                jac.data(), cost.data(), gain_lm.data(), scale, W.data(),
                                r.data(), E.data(), nv, jb.data());
}

void se3_ops(CArr xmat, CArr xpos, CArr target, Arr pose, Arr err, Arr jl) {
  expect(xmat, "xmat", {9});
  expect(xpos, "xpos", {3});
  expect(target, "target", {7});
  expect(pose, "pose", {7});
  expect(err, "err", {6});
  expect(jl, "jl", {6, 6});
  double* P = pose.data();
  se3::mat_to_quat(xmat.data(), P);
  for (int i = 0; i < 3; ++i) P[4 + i] = xpos.data()[i];
  double tmp[7];
  se3::inverse_multiply(P, target.data(), tmp);
  se3::log(tmp, err.data());
  se3::inverse_multiply(target.data(), P, tmp);
  se3::jlog(tmp, jl.data());
}

void copy3(const double in[3][3], double* out) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out[3 * i + j] = in[i][j];
}

}  // namespace

void bind_outcome(nb::module_& m) {
  nb::enum_<Outcome>(m, "Outcome", nb::is_arithmetic(),
                     "What a native step (Tick.step) or priority run (Levels.run) did; an "
                     "IntEnum (equal to its int code).")
      .value("COMMITTED", Outcome::kCommitted,
             "Tick: q integrated and its kinematics updated. Levels: every level solved.")
      .value("NOT_FINITE", Outcome::kNotFinite,
             "The QP is not finite or a joint is outside its range: nothing solved.")
      .value("NOT_SOLVED", Outcome::kNotSolved, "The QP solver did not solve it.")
      .value("CHECK_FAILED", Outcome::kCheckFailed,
             "The solution failed the check (bounds, rows or equalities).")
      .value("NONFINITE_STEP", Outcome::kNonFiniteStep,
             "The integrated configuration was not finite (q restored).");
}

void bind_kernels(nb::module_& m) {
  nb::module_ mujoco = nb::module_::import_("mujoco");
  g_model_type = mujoco.attr("MjModel").inc_ref();
  g_data_type = mujoco.attr("MjData").inc_ref();
  m.def("kinematics", &kinematics, "model"_a, "data"_a, "kinds"_a.noconvert(),
          "ids"_a.noconvert(), "jac"_a.noconvert(),
          "mj_kinematics and mj_comPos on (model, data), then the world Jacobian of each "
          "frame (kinds[f] an mjtObj: body, geom or site; ids[f] its id) into jac[f] "
          "(nf, 6, nv): translation rows first.");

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

  m.def("frame_rows", &frame_rows, "xmat"_a.noconvert(), "xpos"_a.noconvert(),
          "ids"_a.noconvert(), "targets"_a.noconvert(), "jac"_a.noconvert(),
          "cost"_a.noconvert(), "gain_lm"_a.noconvert(), "scale"_a, "W"_a.noconvert(),
          "r"_a.noconvert(), "E"_a.noconvert());
  m.def("se3_ops", &se3_ops, "xmat"_a.noconvert(), "xpos"_a.noconvert(),
          "target"_a.noconvert(), "pose"_a.noconvert(), "err"_a.noconvert(),
          "jl"_a.noconvert());
  m.def(
      "se3_log",
      [](CArr T, Arr out) {
        expect(T, "T", {7});
        expect(out, "out", {6});
        se3::log(T.data(), out.data());
      },
      "T"_a.noconvert(), "out"_a.noconvert());
  m.def(
      "se3_jlog",
      [](CArr T, Arr out) {
        expect(T, "T", {7});
        expect(out, "out", {6, 6});
        se3::jlog(T.data(), out.data());
      },
      "T"_a.noconvert(), "out"_a.noconvert());
  m.def(
      "se3_inverse_multiply",
      [](CArr a, CArr b, Arr out) {
        expect(a, "a", {7});
        expect(b, "b", {7});
        expect(out, "out", {7});
        se3::inverse_multiply(a.data(), b.data(), out.data());
      },
      "a"_a.noconvert(), "b"_a.noconvert(), "out"_a.noconvert());
  m.def(
      "mat_to_quat",
      [](CArr R, Arr out) {
        expect(R, "R", {9});
        expect(out, "out", {4});
        se3::mat_to_quat(R.data(), out.data());
      },
      "R"_a.noconvert(), "out"_a.noconvert());
  m.def(
      "so3_ljacinv",
      [](CArr w, Arr out) {
        expect(w, "omega", {3});
        expect(out, "out", {3, 3});
        double M[3][3];
        se3::ljacinv(w.data()[0], w.data()[1], w.data()[2], M);
        copy3(M, out.data());
      },
      "omega"_a.noconvert(), "out"_a.noconvert());
  m.def(
      "se3_q_matrix",
      [](CArr c, Arr out) {
        expect(c, "c", {6});
        expect(out, "out", {3, 3});
        double M[3][3];
        se3::q_matrix(c.data(), M);
        copy3(M, out.data());
      },
      "c"_a.noconvert(), "out"_a.noconvert());
}

}  // namespace qpik
