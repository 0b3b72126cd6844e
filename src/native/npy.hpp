// numpy arrays read without the numpy C API or the buffer protocol: the leading fields of
// numpy's PyArrayObject (numpy/ndarraytypes.h, the same layout in numpy 1 and 2), valid for
// an exact numpy.ndarray (checked by type), and numpy's types looked up once (with the GIL).
// Used by the fast tick's inputs (sources.cpp) and the fast target setters (targets.cpp).
#pragma once

#include <nanobind/nanobind.h>

namespace qpik::npy {

struct ArrayHead {
  PyObject_HEAD
  char* data;
  int nd;
  Py_ssize_t* dimensions;
  Py_ssize_t* strides;
  PyObject* base;
  PyObject* descr;
  int flags;
};
constexpr int kContiguous = 0x0001, kOwnData = 0x0004, kAligned = 0x0100,
              kWriteable = 0x0400;

struct Refs {
  PyTypeObject* ndarray = nullptr;
  PyObject* f64 = nullptr;  // numpy's float64 dtype singleton
};

inline const Refs& refs() {
  static const Refs r = [] {
    Refs out;
    nanobind::module_ np = nanobind::module_::import_("numpy");
    nanobind::object nd = np.attr("ndarray");
    nanobind::object f64 = np.attr("dtype")("float64");
    out.ndarray = reinterpret_cast<PyTypeObject*>(nd.release().ptr());  // kept for good
    out.f64 = f64.release().ptr();
    return out;
  }();
  return r;
}

// The head of obj when it is an exact numpy.ndarray of float64, 1-D of length n,
// C-contiguous and aligned; else nullptr.
inline const ArrayHead* vector_f64(PyObject* obj, Py_ssize_t n) {
  const Refs& np = refs();
  if (obj == nullptr || Py_TYPE(obj) != np.ndarray) return nullptr;
  const auto* a = reinterpret_cast<const ArrayHead*>(obj);
  if (a->descr == np.f64 && a->nd == 1 && a->dimensions[0] == n &&
      (a->flags & (kContiguous | kAligned)) == (kContiguous | kAligned))
    return a;
  return nullptr;
}

}  // namespace qpik::npy
