// qpik._native: the compiled foundation of qpik's native tick.
//
// * kinematics(): mj_kinematics + mj_comPos + frame Jacobians through MuJoCo's C API, on
//   the mujoco package's own MjModel/MjData (same libmujoco, bound at import).
// * DenseQP: an exact dense QP solver (Goldfarb-Idnani), preallocated workspace.
// * SE(3) operations of mink's frame task, and frame_rows (the frame-task rows).
//
// Arrays are taken without conversion (float64 / int64, C-contiguous, CPU): a wrong dtype
// or layout is a TypeError from nanobind, a wrong shape a ValueError from here.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>

#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include "args.hpp"
#include "hierarchy.hpp"
#include "kernels.hpp"
#include "mj.hpp"
#include "qp.hpp"
#include "se3.hpp"
#include "tick.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using qpik::args::Arr;
using qpik::args::CArr;
using qpik::args::CIdx;
using qpik::args::expect;

nb::handle g_model_type, g_data_type;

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
  const auto& api = qpik::mj();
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

// --- QP ----------------------------------------------------------------------------------

int qp_solve(qpik::DenseQP& qp, CArr H, CArr c, CArr lb, CArr ub, CArr G, CArr h, CArr A, CArr b,
             Arr x) {
  const int64_t n = qp.n();
  expect(H, "H", {n, n});
  expect(c, "c", {n});
  expect(lb, "lb", {n});
  expect(ub, "ub", {n});
  expect(G, "G", {-1, n});
  const int64_t m = static_cast<int64_t>(G.shape(0));
  expect(h, "h", {m});
  expect(A, "A", {-1, n});
  const int64_t p = static_cast<int64_t>(A.shape(0));
  expect(b, "b", {p});
  expect(x, "x", {n});
  return static_cast<int>(qp.solve(H.data(), c.data(), lb.data(), ub.data(), G.data(), h.data(),
                                   static_cast<int>(m), A.data(), b.data(), static_cast<int>(p),
                                   x.data()));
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
  return qpik::kern::frame_rows(xmat.data(), xpos.data(), ids.data(), nf, targets.data(),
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
  qpik::se3::mat_to_quat(xmat.data(), P);
  for (int i = 0; i < 3; ++i) P[4 + i] = xpos.data()[i];
  double tmp[7];
  qpik::se3::inverse_multiply(P, target.data(), tmp);
  qpik::se3::log(tmp, err.data());
  qpik::se3::inverse_multiply(target.data(), P, tmp);
  qpik::se3::jlog(tmp, jl.data());
}

void copy3(const double in[3][3], double* out) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out[3 * i + j] = in[i][j];
}

}  // namespace

NB_MODULE(_native, mod) {
  mod.doc() = "qpik's compiled kernels: MuJoCo kinematics, a dense QP solver, SE(3) rows.";

  // Bind to the libmujoco the mujoco package loaded: import it first, then look the
  // library up next to it and open it with RTLD_NOLOAD (the same object, never a copy).
  nb::module_ mujoco = nb::module_::import_("mujoco");
  nb::module_ errors = nb::module_::import_("qpik._errors");
  nb::object err_cls = errors.attr("NativeExtensionError");
  auto fail = [&](const std::string& msg) {
    PyErr_SetString(err_cls.ptr(), msg.c_str());
    throw nb::python_error();
  };
  const std::string mj_file = nb::cast<std::string>(mujoco.attr("__file__"));
  const std::filesystem::path mj_dir = std::filesystem::path(mj_file).parent_path();
  std::string lib;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(mj_dir, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("libmujoco.so", 0) == 0 || name.rfind("libmujoco.", 0) == 0) {
      lib = entry.path().string();
      if (name.rfind("libmujoco.so.", 0) == 0) break;  // prefer the versioned file
    }
  }
  if (lib.empty()) fail("qpik._native: no libmujoco found in " + mj_dir.string());
  const std::string why = qpik::bind_mujoco(lib);
  if (!why.empty()) fail("qpik._native: " + why);
  const int runtime = qpik::mj().version();
  auto ver = [](int v) {
    return std::to_string(v / 1000000) + "." + std::to_string((v / 1000) % 1000) + "." +
           std::to_string(v % 1000);
  };
  if (runtime != mjVERSION_HEADER) {
    fail("qpik._native was built for MuJoCo " + ver(mjVERSION_HEADER) + " but the mujoco "
         "package loaded MuJoCo " + ver(runtime) + " (" + lib + "); MuJoCo promises no ABI "
         "compatibility across releases: install mujoco==" + ver(mjVERSION_HEADER) +
         " or rebuild qpik against this mujoco (pip install --no-binary qpik qpik)");
  }
  g_model_type = mujoco.attr("MjModel").inc_ref();
  g_data_type = mujoco.attr("MjData").inc_ref();
  mod.attr("MUJOCO_VERSION") = ver(mjVERSION_HEADER);
  mod.attr("mujoco_library") = lib;

  mod.def("kinematics", &kinematics, "model"_a, "data"_a, "kinds"_a.noconvert(),
          "ids"_a.noconvert(), "jac"_a.noconvert(),
          "mj_kinematics and mj_comPos on (model, data), then the world Jacobian of each "
          "frame (kinds[f] an mjtObj: body, geom or site; ids[f] its id) into jac[f] "
          "(nf, 6, nv): translation rows first.");

  nb::enum_<qpik::QPStatus>(mod, "QPStatus", nb::is_arithmetic())
      .value("SOLVED", qpik::QPStatus::kSolved)
      .value("INFEASIBLE", qpik::QPStatus::kInfeasible)
      .value("ITERATION_LIMIT", qpik::QPStatus::kIterationLimit)
      .value("NON_FINITE", qpik::QPStatus::kNonFinite)
      .value("NOT_CONVEX", qpik::QPStatus::kNotConvex)
      .value("DEGENERATE", qpik::QPStatus::kDegenerate);

  nb::class_<qpik::DenseQP>(mod, "DenseQP")
      .def(
          "__init__",
          [](qpik::DenseQP* self, int n, int m, int p) {
            if (n < 1) throw nb::value_error("n must be >= 1");
            if (m < 0 || p < 0) throw nb::value_error("m and p must be >= 0");
            new (self) qpik::DenseQP(n);
            self->reserve(m, p);
          },
          "n"_a, "m"_a = 0, "p"_a = 0)
      .def_prop_ro("n", &qpik::DenseQP::n)
      .def_prop_ro("iterations", &qpik::DenseQP::iterations)
      .def_prop_ro("active", &qpik::DenseQP::active)
      .def_prop_ro("equality_step", &qpik::DenseQP::equality_step_used,
                   "The last solve was the equality rows' range-space step alone.")
      .def_prop_ro("violation", &qpik::DenseQP::violation)
      .def_rw("feas_tol", &qpik::DenseQP::feas_tol)
      .def_rw("dep_tol", &qpik::DenseQP::dep_tol)
      .def_rw("iter_limit", &qpik::DenseQP::iter_limit)
      .def("reserve", &qpik::DenseQP::reserve, "m"_a, "p"_a)
      .def("solve", &qp_solve, "H"_a.noconvert(), "c"_a.noconvert(), "lb"_a.noconvert(),
           "ub"_a.noconvert(), "G"_a.noconvert(), "h"_a.noconvert(), "A"_a.noconvert(),
           "b"_a.noconvert(), "x"_a.noconvert(),
           "Solve min 0.5 x'Hx + c'x s.t. lb <= x <= ub, Gx <= h, Ax = b into x; returns "
           "the QPStatus value (int).");
  mod.def("status_name", [](int s) { return qpik::status_name(static_cast<qpik::QPStatus>(s)); });

  qpik::bind_tick(mod);
  qpik::bind_collision(mod);
  qpik::bind_hierarchy(mod);

  mod.def("frame_rows", &frame_rows, "xmat"_a.noconvert(), "xpos"_a.noconvert(),
          "ids"_a.noconvert(), "targets"_a.noconvert(), "jac"_a.noconvert(),
          "cost"_a.noconvert(), "gain_lm"_a.noconvert(), "scale"_a, "W"_a.noconvert(),
          "r"_a.noconvert(), "E"_a.noconvert());
  mod.def("se3_ops", &se3_ops, "xmat"_a.noconvert(), "xpos"_a.noconvert(),
          "target"_a.noconvert(), "pose"_a.noconvert(), "err"_a.noconvert(),
          "jl"_a.noconvert());
  mod.def(
      "se3_log",
      [](CArr T, Arr out) {
        expect(T, "T", {7});
        expect(out, "out", {6});
        qpik::se3::log(T.data(), out.data());
      },
      "T"_a.noconvert(), "out"_a.noconvert());
  mod.def(
      "se3_jlog",
      [](CArr T, Arr out) {
        expect(T, "T", {7});
        expect(out, "out", {6, 6});
        qpik::se3::jlog(T.data(), out.data());
      },
      "T"_a.noconvert(), "out"_a.noconvert());
  mod.def(
      "se3_inverse_multiply",
      [](CArr a, CArr b, Arr out) {
        expect(a, "a", {7});
        expect(b, "b", {7});
        expect(out, "out", {7});
        qpik::se3::inverse_multiply(a.data(), b.data(), out.data());
      },
      "a"_a.noconvert(), "b"_a.noconvert(), "out"_a.noconvert());
  mod.def(
      "mat_to_quat",
      [](CArr R, Arr out) {
        expect(R, "R", {9});
        expect(out, "out", {4});
        qpik::se3::mat_to_quat(R.data(), out.data());
      },
      "R"_a.noconvert(), "out"_a.noconvert());
  mod.def(
      "so3_ljacinv",
      [](CArr w, Arr out) {
        expect(w, "omega", {3});
        expect(out, "out", {3, 3});
        double M[3][3];
        qpik::se3::ljacinv(w.data()[0], w.data()[1], w.data()[2], M);
        copy3(M, out.data());
      },
      "omega"_a.noconvert(), "out"_a.noconvert());
  mod.def(
      "se3_q_matrix",
      [](CArr c, Arr out) {
        expect(c, "c", {6});
        expect(out, "out", {3, 3});
        double M[3][3];
        qpik::se3::q_matrix(c.data(), M);
        copy3(M, out.data());
      },
      "c"_a.noconvert(), "out"_a.noconvert());
}
