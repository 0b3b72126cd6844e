// The fast frame-target setter (qpik/ik/problem/pose_setters.py): FrameTask.set_target of
// a mink.SE3 checked and stored in one native call.
//
// set_pose_target(task, value) takes the plain case only: value an exact mink.SE3 whose
// wxyz_xyz is an exact, contiguous float64 numpy array (7,), finite, its quaternion's norm
// within the unit tolerance given at bind time. The norm must be the full check's bit for
// bit (numpy's dot of q with itself, whose order of summation is its BLAS's): it is
// computed in the four orders a BLAS uses for four terms (left to right, left to right
// with fused multiply-adds, and the two pairwise ones), and the value is taken only when
// all four give the same norm (always so when the norm rounds to 1). The task's target
// becomes that value, normalized: written into the task's current target array when no
// one else can see it (the task holds the only reference to its target and the target
// the only one to its array, which owns its data), else a new mink.SE3 of a copy. Returns
// False, having changed nothing, for anything else: the caller's Python check decides.
#include <nanobind/nanobind.h>

#include <cmath>
#include <cstring>

#include "npy.hpp"
#include "tick.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace qpik {

namespace {

struct PoseRefs {
  PyObject* se3 = nullptr;   // mink.SE3
  PyObject* make = nullptr;  // array (7,) -> mink.SE3 owning it
  PyObject* wxyz_xyz = nullptr;
  PyObject* target = nullptr;  // "transform_target_to_world"
  PyObject* copy = nullptr;
  double tol = 0.0;
};
PoseRefs g_refs;

void bind_pose_target(nb::handle se3, nb::handle make, double tol) {
  if (!PyType_Check(se3.ptr())) throw nb::type_error("se3 must be a type");
  if (!PyCallable_Check(make.ptr())) throw nb::type_error("make must be callable");
  if (!(tol >= 0.0 && tol < 1.0)) throw nb::value_error("tol must be in [0, 1)");
  npy::refs();
  PoseRefs r;
  r.se3 = nb::borrow(se3).release().ptr();  // kept for good
  r.make = nb::borrow(make).release().ptr();
  r.wxyz_xyz = PyUnicode_InternFromString("wxyz_xyz");
  r.target = PyUnicode_InternFromString("transform_target_to_world");
  r.copy = PyUnicode_InternFromString("copy");
  r.tol = tol;
  g_refs = r;
}

// The quaternion's norm as numpy's dot computes it, or NaN when the orders disagree.
double unit_norm(const double* q) {
  const double a0 = q[0] * q[0], a1 = q[1] * q[1], a2 = q[2] * q[2], a3 = q[3] * q[3];
  const double n = std::sqrt(((a0 + a1) + a2) + a3);
  const double n_fma = std::sqrt(std::fma(q[3], q[3], std::fma(q[2], q[2], std::fma(q[1], q[1], a0))));
  const double n_even = std::sqrt((a0 + a2) + (a1 + a3));
  const double n_pairs = std::sqrt((a0 + a1) + (a2 + a3));
  return n == n_fma && n == n_even && n == n_pairs ? n : std::nan("");
}

// The task's current target's array when only the task can see it (see the top), else
// nullptr; a new reference.
PyObject* private_target_array(PyObject* task) {
  PyObject* cur = PyObject_GetAttr(task, g_refs.target);
  if (cur == nullptr) {
    PyErr_Clear();
    return nullptr;
  }
  PyObject* arr = nullptr;
  if (Py_TYPE(cur) == reinterpret_cast<PyTypeObject*>(g_refs.se3) && Py_REFCNT(cur) == 2) {
    arr = PyObject_GetAttr(cur, g_refs.wxyz_xyz);
    if (arr == nullptr) {
      PyErr_Clear();
    } else {
      const npy::ArrayHead* a = npy::vector_f64(arr, 7);
      const int need = npy::kWriteable | npy::kOwnData;
      if (a == nullptr || (a->flags & need) != need || a->base != nullptr ||
          Py_REFCNT(arr) != 2) {
        Py_DECREF(arr);
        arr = nullptr;
      }
    }
  }
  Py_DECREF(cur);
  return arr;
}

bool set_pose_target(nb::handle task, nb::handle value) {
  if (g_refs.se3 == nullptr) throw nb::value_error("set_pose_target before bind_pose_target");
  PyObject* v = value.ptr();
  if (Py_TYPE(v) != reinterpret_cast<PyTypeObject*>(g_refs.se3)) return false;
  PyObject* w = PyObject_GetAttr(v, g_refs.wxyz_xyz);
  if (w == nullptr) {
    PyErr_Clear();
    return false;
  }
  nb::object w_ref = nb::steal(w);
  const npy::ArrayHead* a = npy::vector_f64(w, 7);
  if (a == nullptr) return false;
  double x[7];
  std::memcpy(x, a->data, sizeof(x));
  for (double xi : x)
    if (!std::isfinite(xi)) return false;
  const double n = unit_norm(x);
  if (!(std::fabs(n - 1.0) <= g_refs.tol)) return false;  // also NaN
  if (n != 1.0)
    for (int i = 0; i < 4; ++i) x[i] = x[i] / n;
  if (PyObject* mine = private_target_array(task.ptr())) {
    std::memcpy(reinterpret_cast<npy::ArrayHead*>(mine)->data, x, sizeof(x));
    Py_DECREF(mine);
    return true;
  }
  nb::object arr = nb::steal(PyObject_CallMethodNoArgs(w, g_refs.copy));
  if (!arr.is_valid()) nb::raise_python_error();
  const npy::ArrayHead* c = npy::vector_f64(arr.ptr(), 7);
  if (c == nullptr) return false;  // a copy is contiguous float64 (7,): never
  std::memcpy(c->data, x, sizeof(x));
  nb::object target = nb::steal(PyObject_CallOneArg(g_refs.make, arr.ptr()));
  if (!target.is_valid()) nb::raise_python_error();
  if (PyObject_SetAttr(task.ptr(), g_refs.target, target.ptr()) != 0) nb::raise_python_error();
  return true;
}

}  // namespace

void bind_targets(nb::module_& m) {
  m.def("bind_pose_target", &bind_pose_target, "se3"_a, "make"_a, "tol"_a,
        "Fix set_pose_target's types once: mink.SE3, the maker of a mink.SE3 owning an "
        "array (7,), and the largest |norm - 1| of a quaternion it takes.");
  m.def("set_pose_target", &set_pose_target, "task"_a, "value"_a,
        "A frame task's target set to value (a plain mink.SE3, normalized) when every "
        "check passes; False, nothing changed, when the Python check must decide.");
}

}  // namespace qpik
