// qpik._native: the compiled foundation of qpik's native tick.
//
// * the binding to the mujoco package's libmujoco (mj.cpp) and its version check;
// * DenseQP: an exact dense QP solver (Goldfarb-Idnani), preallocated workspace.
// * the tick (Tick, Outcome: tick.cpp), the free kernels (bind_kernels.cpp: assemble,
//   frame_rows, the SE(3) operations of mink's frame task, ...), the priority levels
//   (hierarchy.cpp), the collision rows (collision.cpp), solve_pose's search (pose.cpp) and
//   the batch's thread pool (batch.cpp: TickBatch, PoseSearch.solve_many).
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
#include "batch.hpp"
#include "hierarchy.hpp"
#include "mj.hpp"
#include "pose.hpp"
#include "qp.hpp"
#include "tick.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using qpik::args::Arr;
using qpik::args::CArr;
using qpik::args::CIdx;
using qpik::args::expect;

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
  mod.attr("MUJOCO_VERSION") = ver(mjVERSION_HEADER);
  mod.attr("mujoco_library") = lib;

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

  qpik::bind_outcome(mod);
  qpik::bind_tick(mod);
  qpik::bind_kernels(mod);
  qpik::bind_collision(mod);
  qpik::bind_hierarchy(mod);
  qpik::bind_pose(mod);
  qpik::bind_batch(mod);
  qpik::bind_targets(mod);
}
